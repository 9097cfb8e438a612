//! Containment of non-finite state (after rapier's quarantine): at the end of each step every kite
//! and its line are checked; a kite or line holding a NaN or an infinity is reset to its launch pose
//! by the world, which records a `SimEvent::KiteReset`. Nothing else in the world is touched, so one
//! blown-up kite never poisons the others.
//!
//! ## The check
//! Every step looks at every line node, so the check is one multiply-add per number and a single
//! test at the end ([`all_finite`]): `x * 0` is `+-0` for a finite `x` and NaN for an infinity or a
//! NaN, and a sum of zeros stays zero while one NaN makes it NaN. That catches exactly what
//! `f32::is_finite` does; the reason is looked for only once something is wrong.

use glam::Vec3;

use super::kite::Kite;
use super::line::Line;

/// Lanes of the check's sum: enough independent sums for the compiler to use vector registers.
const LANES: usize = 8;

/// True when every component of every vector is finite (neither NaN nor infinite).
#[inline]
pub fn all_finite(v: &[Vec3]) -> bool {
    let flat = flatten(v);
    let mut acc = [0f32; LANES];
    let mut chunks = flat.chunks_exact(LANES);
    for c in &mut chunks {
        for k in 0..LANES {
            acc[k] += c[k] * 0.0;
        }
    }
    for (a, x) in acc.iter_mut().zip(chunks.remainder()) {
        *a += x * 0.0;
    }
    acc.iter().sum::<f32>() == 0.0
}

/// The components of `v` as one slice.
fn flatten(v: &[Vec3]) -> &[f32] {
    const _: () = assert!(
        std::mem::size_of::<Vec3>() == 3 * std::mem::size_of::<f32>()
            && std::mem::align_of::<Vec3>() == std::mem::align_of::<f32>()
    );
    // SAFETY: glam's `Vec3` is `#[repr(C)] { x: f32, y: f32, z: f32 }` without padding (asserted
    // above), so `v.len()` vectors are `3 v.len()` contiguous, initialised `f32`s borrowed as `v` is.
    unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<f32>(), 3 * v.len()) }
}

/// Why a kite on `line` must be reset, or `None` when all its state is finite.
pub fn non_finite_reason(kite: &Kite, line: &Line) -> Option<String> {
    kite_non_finite(kite).or_else(|| line_non_finite(line))
}

/// Why a kite (with its tails) must be reset, or `None`.
pub fn kite_non_finite(kite: &Kite) -> Option<String> {
    if kite.is_finite() {
        return None;
    }
    let s = &kite.state;
    let what = if !s.position.is_finite() {
        "position"
    } else if !s.velocity.is_finite() {
        "velocity"
    } else if !s.orientation.is_finite() {
        "orientation"
    } else if !s.omega.is_finite() {
        "angular velocity"
    } else if !kite.tails.iter().all(|t| t.is_finite()) {
        "tail"
    } else {
        "force"
    };
    Some(format!("non-finite kite {what}"))
}

/// Why a line must be reset, or `None`.
pub fn line_non_finite(line: &Line) -> Option<String> {
    if all_finite(&line.positions)
        && all_finite(&line.velocities)
        && (line.tension_hand_n * 0.0 + line.tension_end_n * 0.0) == 0.0
    {
        return None;
    }
    if !line.positions.iter().all(|p| p.is_finite()) {
        return Some("non-finite line position".into());
    }
    if !line.velocities.iter().all(|v| v.is_finite()) {
        return Some("non-finite line velocity".into());
    }
    Some("non-finite line tension".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_finite_catches_every_nan_and_infinity_at_every_place() {
        for n in [0usize, 1, 2, 3, 5, 8, 33, 101] {
            let v: Vec<Vec3> = (0..n)
                .map(|i| Vec3::new(i as f32, -1e38, f32::MAX))
                .collect();
            assert!(all_finite(&v), "n {n}");
            for i in 0..3 * n {
                for bad in [f32::NAN, -f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                    let mut w = v.clone();
                    let mut c = w[i / 3].to_array();
                    c[i % 3] = bad;
                    w[i / 3] = Vec3::from_array(c);
                    assert!(!all_finite(&w), "n {n}, component {i}, {bad}");
                }
            }
        }
    }
}
