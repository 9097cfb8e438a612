//! `x^e` for four lanes at once, for the wind's power-law profile `(z / z_ref)^e` at the segments
//! of a line ([`super::ambient::WindAtTime::speeds_at_x4`]): `powf` costs about 65 instructions a
//! call, this well under half of that per lane.
//!
//! ## Method
//! In f64, `x^e = 2^(e log2 x)`. `log2 x`: `x = 2^k m` with `m` in `[1/sqrt 2, sqrt 2)`, and
//! `ln m = 2 atanh(t)`, `t = (m - 1) / (m + 1)`, `|t| <= 0.172`, by its series to `t^13` (the
//! first term left out is below `5e-13`). `2^y`: `y = n + f` with `n` the nearest integer and
//! `|f| <= 1/2`, `2^f = e^(f ln 2)` by its Taylor series to degree 10 (remainder below `3e-13`),
//! scaled by `2^n` in the exponent bits. The f64 result is some `1e-12` from the exact power,
//! rounded once to f32: the correctly rounded power, as `powf` gives it but for inputs whose power
//! lies within a sliver of a rounding boundary (glibc's `powf` is good to 0.82 ulp, not 0.5). So
//! a lane is at most [`MAX_ULPS`] from `powf`, and nearly every lane is the same bits (the test
//! sweeps it).
//!
//! Lanes the method does not cover (`x` not a positive normal number, `|e log2 x| > 100`, NaN)
//! are handed to `powf`, so every input gives what `powf` gives there.

use glam::{DVec4, Vec4};

/// Largest difference from `f32::powf`, in units in the last place (the test checks it).
pub const MAX_ULPS: u32 = 1;

/// `x^e` lane by lane, within [`MAX_ULPS`] of `powf`.
#[inline(always)]
pub fn pow_x4(x: Vec4, e: f32) -> Vec4 {
    let xs = x.to_array();
    // exponent and mantissa of each lane: x = 2^k m, m in [1/sqrt 2, sqrt 2)
    let mut k = [0f64; 4];
    let mut m = [1f64; 4];
    let mut covered = true;
    for l in 0..4 {
        let b = xs[l].to_bits();
        let biased = (b >> 23) as i32; // the sign bit included: a negative lane is not covered
        covered &= (1..255).contains(&biased);
        let mut mant = f32::from_bits((b & 0x007f_ffff) | 0x3f80_0000) as f64;
        let mut kl = biased - 127;
        if mant > std::f64::consts::SQRT_2 {
            mant *= 0.5;
            kl += 1;
        }
        k[l] = kl as f64;
        m[l] = mant;
    }
    let m = DVec4::from_array(m);
    let t = (m - DVec4::ONE) / (m + DVec4::ONE);
    let t2 = t * t;
    // ln m = 2 t (1 + t^2/3 + t^4/5 + ... + t^12/13)
    let mut series = DVec4::splat(1.0 / 13.0);
    for c in [1.0 / 11.0, 1.0 / 9.0, 1.0 / 7.0, 1.0 / 5.0, 1.0 / 3.0, 1.0] {
        series = series * t2 + DVec4::splat(c);
    }
    let log2_x = DVec4::from_array(k) + (2.0 * std::f64::consts::LOG2_E) * (t * series);
    let y = e as f64 * log2_x;
    let ys = y.to_array();
    covered &= ys.iter().all(|y| y.abs() <= 100.0);
    if !covered {
        return Vec4::from_array(xs.map(|x| x.powf(e)));
    }
    // nearest integer by the 1.5 2^52 shift (exact for |y| < 2^51; `round` is a library call),
    // its value then read from the shifted number's low bits
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let shifted = y + DVec4::splat(SHIFT);
    let n = shifted - DVec4::splat(SHIFT);
    let g = (y - n) * std::f64::consts::LN_2;
    // e^g, |g| <= ln 2 / 2, Horner to degree 10
    let mut p = DVec4::splat(1.0 / 3_628_800.0);
    for c in [
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = p * g + DVec4::splat(c);
    }
    let scale = shifted
        .to_array()
        .map(|r| f64::from_bits((r.to_bits() - SHIFT.to_bits() + 1023) << 52));
    (p * DVec4::from_array(scale)).as_vec4()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f32, b: f32) -> u32 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs() as u32
    }

    #[test]
    fn within_max_ulps_of_powf_over_the_profiles_range() {
        // z / z_ref from ground level over a 100 m reference to 1 km over a 1 m one, and the
        // exponents a scene may choose (0 to 0.6)
        let mut worst = 0;
        let mut differ = 0usize;
        let mut total = 0usize;
        for e in [0.0f32, 0.07, 0.1, 0.14, 1.0 / 7.0, 0.2, 0.3, 0.45, 0.6] {
            let mut x = 0.005f32;
            while x < 1000.0 {
                let lanes = Vec4::new(x, x * 1.000_31, x * 1.000_77, x * 1.0013);
                let got = pow_x4(lanes, e);
                for l in 0..4 {
                    let u = ulps(got[l], lanes[l].powf(e));
                    worst = worst.max(u);
                    differ += (u > 0) as usize;
                    total += 1;
                }
                x *= 1.0017;
            }
        }
        assert!(worst <= MAX_ULPS, "worst {worst} ulps");
        // nearly every lane agrees to the bit (both are the power rounded, nearly always correctly)
        assert!(differ * 100 < total, "{differ} of {total} lanes differ");
    }

    #[test]
    fn lanes_out_of_the_methods_range_are_powf() {
        let odd = Vec4::new(0.0, -2.0, f32::NAN, 1e-40);
        let got = pow_x4(odd, 0.14);
        for l in 0..4 {
            let want = odd[l].powf(0.14);
            assert!(
                got[l].to_bits() == want.to_bits() || (got[l].is_nan() && want.is_nan()),
                "lane {l}: {} against {want}",
                got[l]
            );
        }
        let big = pow_x4(Vec4::splat(1e30), 100.0);
        assert_eq!(big[0], 1e30f32.powf(100.0));
    }
}
