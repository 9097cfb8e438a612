//! splitmix64 (Steele, Lea, Flood 2014): a tiny, well-mixed generator, enough for drawing gust
//! modes from a seed and jittering the SPH emitter's particles. One home, so that every seeded
//! draw of the physics is the same generator.

/// Advances `state` and returns the next 64 mixed bits.
#[inline]
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Uniform in [0, 1): the top 24 bits of [`splitmix64`], exact in f32.
#[inline]
pub fn unit_f32(state: &mut u64) -> f32 {
    (splitmix64(state) >> 40) as f32 / (1u64 << 24) as f32
}

/// Uniform in [-1, 1): `2 u - 1` of [`unit_f32`].
#[inline]
pub fn signed_unit_f32(state: &mut u64) -> f32 {
    unit_f32(state) * 2.0 - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_matches_the_published_sequence() {
        // the first outputs for seed 0 (Vigna's reference implementation)
        let mut s = 0u64;
        assert_eq!(splitmix64(&mut s), 0xE220_A839_7B1D_CDAF);
        assert_eq!(splitmix64(&mut s), 0x6E78_9E6A_A1B9_65F4);
    }

    #[test]
    fn units_stay_in_their_ranges() {
        let mut s = 42u64;
        for _ in 0..10_000 {
            let u = unit_f32(&mut s);
            assert!((0.0..1.0).contains(&u));
            let v = signed_unit_f32(&mut s);
            assert!((-1.0..1.0).contains(&v));
        }
    }
}
