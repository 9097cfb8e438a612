//! The bits of a cache's inputs, to tell whether its result still holds: static walls give the
//! same sensor volumes and the same sensor grid every step, which is known only by comparing
//! their positions (and more) bit for bit every step.
//!
//! [`BitsKey::matches`] compares in blocks whose differences are OR-ed together without a branch
//! per element, so the compiler vectorises it: the element-wise iterator chains it replaced
//! (`Iterator::eq` over a `flat_map`) cost 4 % of `kitefest bench sph-block`'s instructions.

use glam::Vec3;

/// Elements per block of the comparison (one branch per block).
const BLOCK: usize = 256;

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

    /// Whether `stored` (of the same length) holds this part's bits.
    fn same(&self, stored: &[u32]) -> bool {
        match *self {
            Part::Vec3s(v) => same_words(stored, v, |p| [p.x, p.y, p.z].map(f32::to_bits)),
            Part::F32s(v) => same_words(stored, v, |x| [x.to_bits()]),
            Part::U32s(v) => same_words(stored, v, |x| [x]),
        }
    }

    fn extend_into(&self, out: &mut Vec<u32>) {
        match *self {
            Part::Vec3s(v) => out.extend(v.iter().flat_map(|p| [p.x, p.y, p.z].map(f32::to_bits))),
            Part::F32s(v) => out.extend(v.iter().map(|x| x.to_bits())),
            Part::U32s(v) => out.extend_from_slice(v),
        }
    }
}

/// Whether `stored` holds `words(item)` for each of `items`, in order (lengths already equal).
#[inline]
fn same_words<T: Copy, const W: usize>(
    stored: &[u32],
    items: &[T],
    words: impl Fn(T) -> [u32; W],
) -> bool {
    stored
        .chunks(W * BLOCK)
        .zip(items.chunks(BLOCK))
        .all(|(s, it)| {
            s.chunks_exact(W).zip(it).fold(0u32, |acc, (s, &t)| {
                let w = words(t);
                (0..W).fold(acc, |a, c| a | (s[c] ^ w[c]))
            }) == 0
        })
}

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
            let same = p.same(&self.bits[at..at + w]);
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
        let parts =
            |p: &[Vec3], m: &[f32]| [Part::Vec3s(p), Part::F32s(m), Part::U32s(&o)].to_vec();
        assert!(
            !key.matches(&parts(&pts, &m)),
            "an empty key matches nothing"
        );
        key.set(&parts(&pts, &m));
        assert!(key.matches(&parts(&pts, &m)));
        // One bit anywhere, -0 for 0, a shorter input, and parts in another order all differ.
        let mut moved = pts.clone();
        moved[777].y = f32::from_bits(moved[777].y.to_bits() ^ 1);
        assert!(!key.matches(&parts(&moved, &m)));
        let mut zero = pts.clone();
        zero[0].x = -0.0;
        assert!(!key.matches(&parts(&zero, &m)));
        assert!(!key.matches(&parts(&pts[1..], &m)));
        let mut heavier = m.clone();
        heavier[999] = 0.6;
        assert!(!key.matches(&parts(&pts, &heavier)));
        assert!(!key.matches(&[Part::F32s(&m), Part::Vec3s(&pts), Part::U32s(&o)]));
        key.clear();
        assert!(!key.matches(&parts(&pts, &m)));
    }
}
