//! The bits of a cache's inputs, to tell whether its result still holds: static walls give the
//! same sensor volumes and the same sensor grid every step, which is known only by comparing
//! their positions (and more) bit for bit every step.
//!
//! [`BitsKey::matches`] compares the arrays' memory as 32-bit words (a `memcmp`): the
//! element-wise iterator chains it replaced (`Iterator::eq` over a `flat_map`) cost 4 % of
//! `kitefest bench sph-block`'s instructions.

use glam::Vec3;

/// One array of the inputs, compared by the bits of its elements.
#[derive(Debug, Clone, Copy)]
pub enum Part<'a> {
    Vec3s(&'a [Vec3]),
    F32s(&'a [f32]),
    U32s(&'a [u32]),
}

impl Part<'_> {
    /// 32-bit words of the part.
    fn words(&self) -> usize {
        match self {
            Part::Vec3s(v) => 3 * v.len(),
            Part::F32s(v) => v.len(),
            Part::U32s(v) => v.len(),
        }
    }

    /// The part as 32-bit words.
    fn as_words(&self) -> &[u32] {
        match *self {
            // SAFETY: glam's `Vec3` is `#[repr(C)]` of three `f32` (size 12, align 4, asserted
            // below), and `f32` and `u32` have the same size and alignment, every bit pattern
            // being a valid `u32`: the slice is `3 * len` words of the same memory.
            Part::Vec3s(v) => unsafe { std::slice::from_raw_parts(v.as_ptr().cast(), 3 * v.len()) },
            // SAFETY: as above, `f32` to `u32`.
            Part::F32s(v) => unsafe { std::slice::from_raw_parts(v.as_ptr().cast(), v.len()) },
            Part::U32s(v) => v,
        }
    }

    fn extend_into(&self, out: &mut Vec<u32>) {
        out.extend_from_slice(self.as_words());
    }
}

const _: () = assert!(std::mem::size_of::<Vec3>() == 12 && std::mem::align_of::<Vec3>() == 4);

/// The inputs of the last computation, bit for bit (empty: none recorded).
#[derive(Debug, Default, Clone)]
pub struct BitsKey {
    bits: Vec<u32>,
}

impl BitsKey {
    /// Forgets the inputs (the next [`BitsKey::matches`] is false).
    pub fn clear(&mut self) {
        self.bits.clear();
    }

    /// Whether `parts`, in order, are the recorded inputs bit for bit.
    pub fn matches(&self, parts: &[Part]) -> bool {
        if self.bits.is_empty() || parts.iter().map(Part::words).sum::<usize>() != self.bits.len() {
            return false;
        }
        let mut at = 0;
        parts.iter().all(|p| {
            let w = p.words();
            let same = self.bits[at..at + w] == *p.as_words();
            at += w;
            same
        })
    }

    /// Records `parts` as the inputs.
    pub fn set(&mut self, parts: &[Part]) {
        self.bits.clear();
        for p in parts {
            p.extend_into(&mut self.bits);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_matches_its_inputs_bit_for_bit_only() {
        let pts: Vec<Vec3> = (0..1000).map(|i| Vec3::splat(i as f32 * 0.1)).collect();
        let (m, o) = (vec![0.5f32; 1000], vec![3u32; 1000]);
        let mut key = BitsKey::default();
        fn parts<'a>(p: &'a [Vec3], m: &'a [f32], o: &'a [u32]) -> [Part<'a>; 3] {
            [Part::Vec3s(p), Part::F32s(m), Part::U32s(o)]
        }
        assert!(
            !key.matches(&parts(&pts, &m, &o)),
            "an empty key matches nothing"
        );
        key.set(&parts(&pts, &m, &o));
        assert!(key.matches(&parts(&pts, &m, &o)));
        // One bit anywhere, -0 for 0, a shorter input, and parts in another order all differ.
        let mut moved = pts.clone();
        moved[777].y = f32::from_bits(moved[777].y.to_bits() ^ 1);
        assert!(!key.matches(&parts(&moved, &m, &o)));
        let mut zero = pts.clone();
        zero[0].x = -0.0;
        assert!(!key.matches(&parts(&zero, &m, &o)));
        assert!(!key.matches(&parts(&pts[1..], &m, &o)));
        let mut heavier = m.clone();
        heavier[999] = 0.6;
        assert!(!key.matches(&parts(&pts, &heavier, &o)));
        assert!(!key.matches(&[Part::F32s(&m), Part::Vec3s(&pts), Part::U32s(&o)]));
        key.clear();
        assert!(!key.matches(&parts(&pts, &m, &o)));
    }
}
