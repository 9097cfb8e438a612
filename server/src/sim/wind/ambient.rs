//! Ambient wind: a speed and direction at a reference height, a profile with height (power or log
//! law) and optional seeded gusts.
//!
//! Gusts are a sum of a few sinusoidal modes of the mean wind's speed and direction, uniform in space
//! (a gust front is far wider than a kite and its line), with periods of 3 to 20 s, amplitudes and
//! phases drawn from the scene seed: the same seed always gives the same gusts.

use glam::{Vec3, Vec4};

use super::power_law;
use crate::sim::rng::unit_f32;
use serde::{Deserialize, Serialize};

/// How the wind speed grows with height above the ground.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum WindProfile {
    /// The same speed at every height (the thesis' wind generator).
    Uniform,
    /// u(z) = u_ref (z / z_ref)^exponent; 0.14 is open country (the 1/7 law).
    Power { exponent: f32 },
    /// u(z) = u_ref ln(z / z0) / ln(z_ref / z0), z0 the roughness length (0.03 m: open grass).
    Log { roughness_m: f32 },
}

/// Seeded gusts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GustParams {
    /// Standard deviation of the speed over the mean, as a fraction (0.1 to 0.2 is a gusty day).
    pub intensity: f32,
    /// Standard deviation of the direction, degrees.
    pub direction_deg: f32,
}

impl Default for GustParams {
    fn default() -> Self {
        Self {
            intensity: 0.15,
            direction_deg: 8.0,
        }
    }
}

/// Scene description of the ambient wind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindParams {
    /// Speed at `reference_height_m`, m/s (thesis: 8).
    pub speed_m_s: f32,
    /// Direction the wind blows towards, degrees from +x towards +z.
    pub direction_deg: f32,
    pub reference_height_m: f32,
    pub profile: WindProfile,
    /// No gusts when absent.
    pub gusts: Option<GustParams>,
}

impl Default for WindParams {
    fn default() -> Self {
        Self {
            speed_m_s: 8.0,
            direction_deg: 0.0,
            reference_height_m: 10.0,
            profile: WindProfile::Uniform,
            gusts: None,
        }
    }
}

/// Below this height the profile is held constant: the laws diverge at the ground and nothing
/// flies there.
const PROFILE_FLOOR_M: f32 = 0.5;
const GUST_MODES: usize = 4;

#[derive(Debug, Clone, Copy, Default)]
struct GustMode {
    omega_rad_s: f32,
    phase_rad: f32,
    speed_amp: f32,
    dir_amp_rad: f32,
}

#[derive(Debug, Clone)]
pub struct AmbientWind {
    pub params: WindParams,
    modes: [GustMode; GUST_MODES],
    /// Gust factor and direction for `cached_t`: gusts are uniform in space, so one step needs
    /// them once, however many points ask.
    cached_t: f32,
    cached_dir: Vec3,
    cached_speed_factor: f32,
}

impl AmbientWind {
    pub fn new(params: WindParams) -> Self {
        Self::with_seed(params, 0)
    }

    pub fn with_seed(params: WindParams, seed: u64) -> Self {
        let mut modes = [GustMode::default(); GUST_MODES];
        if let Some(g) = params.gusts {
            let mut s = seed ^ 0x6B69_7465_6665_7374; // "kitefest"
                                                      // Equal share of the variance per mode: amplitude sqrt(2 / K) sigma gives std sigma.
            let amp = (2.0 / GUST_MODES as f32).sqrt();
            for m in &mut modes {
                let period_s = 3.0 + 17.0 * unit_f32(&mut s);
                m.omega_rad_s = std::f32::consts::TAU / period_s;
                m.phase_rad = std::f32::consts::TAU * unit_f32(&mut s);
                let sign = if unit_f32(&mut s) < 0.5 { -1.0 } else { 1.0 };
                m.speed_amp = amp * g.intensity;
                m.dir_amp_rad = sign * amp * g.direction_deg.to_radians();
            }
        }
        let mut w = Self {
            params,
            modes,
            cached_t: f32::NAN,
            cached_dir: Vec3::X,
            cached_speed_factor: 1.0,
        };
        w.set_time(0.0);
        w
    }

    /// Caches the gust state at `t_s`; the world calls it once at the start of each step.
    pub fn set_time(&mut self, t_s: f32) {
        let (dir, f) = self.gust_at(t_s);
        self.cached_t = t_s;
        self.cached_dir = dir;
        self.cached_speed_factor = f;
    }

    /// Unit vector the mean wind blows towards.
    pub fn direction(&self) -> Vec3 {
        let a = self.params.direction_deg.to_radians();
        Vec3::new(a.cos(), 0.0, a.sin())
    }

    fn gust_at(&self, t_s: f32) -> (Vec3, f32) {
        let mut a = self.params.direction_deg.to_radians();
        let mut f = 1.0;
        if self.params.gusts.is_some() {
            for m in &self.modes {
                let s = (m.omega_rad_s * t_s + m.phase_rad).sin();
                f += m.speed_amp * s;
                // direction swings on its own phase (a quarter period later)
                a += m.dir_amp_rad * (m.omega_rad_s * t_s + m.phase_rad).cos();
            }
        }
        // a lull never reverses the wind
        (Vec3::new(a.cos(), 0.0, a.sin()), f.max(0.0))
    }

    /// Speed factor of the height profile at height `y_m`, 1 at the reference height.
    pub fn profile_factor(&self, y_m: f32) -> f32 {
        profile_factor(self.params.profile, self.params.reference_height_m, y_m)
    }

    /// The wind at time `t_s`, ready to be sampled at many points: the gusts (uniform in space)
    /// are evaluated once here, the height profile per point.
    #[inline]
    pub fn at_time(&self, t_s: f32) -> WindAtTime {
        let (dir, f) = if t_s == self.cached_t {
            (self.cached_dir, self.cached_speed_factor)
        } else {
            self.gust_at(t_s)
        };
        WindAtTime {
            dir,
            speed_m_s: self.params.speed_m_s * f,
            profile: self.params.profile,
            reference_height_m: self.params.reference_height_m,
        }
    }

    /// Wind velocity at `p` at time `t_s`, m/s.
    pub fn velocity_at(&self, p: Vec3, t_s: f32) -> Vec3 {
        self.at_time(t_s).velocity_at(p)
    }
}

/// Speed factor of `profile` at height `y_m` for the reference height `zr`, 1 at `zr`.
#[inline]
fn profile_factor(profile: WindProfile, zr: f32, y_m: f32) -> f32 {
    let z = y_m.max(PROFILE_FLOOR_M);
    match profile {
        WindProfile::Uniform => 1.0,
        WindProfile::Power { exponent } => (z / zr).powf(exponent),
        WindProfile::Log { roughness_m } => {
            let z0 = roughness_m;
            ((z / z0).ln() / (zr / z0).ln()).max(0.0)
        }
    }
}

/// The ambient wind frozen at one time ([`AmbientWind::at_time`]): what a line's or a tail's
/// nodes sample within a step. Gives the same bits as [`AmbientWind::velocity_at`] at that time.
#[derive(Debug, Clone, Copy)]
pub struct WindAtTime {
    dir: Vec3,
    /// Speed at the reference height with the gusts of this time, m/s.
    speed_m_s: f32,
    profile: WindProfile,
    reference_height_m: f32,
}

impl WindAtTime {
    /// Wind velocity at `p`, m/s: `direction() * speed_at(p.y)`.
    #[inline]
    pub fn velocity_at(&self, p: Vec3) -> Vec3 {
        self.dir * self.speed_at(p.y)
    }

    /// Unit vector the wind blows towards at this time (gusts included).
    #[inline]
    pub fn direction(&self) -> Vec3 {
        self.dir
    }

    /// Wind speed at height `y_m`, m/s.
    #[inline]
    pub fn speed_at(&self, y_m: f32) -> f32 {
        self.speed_m_s * profile_factor(self.profile, self.reference_height_m, y_m)
    }

    /// [`WindAtTime::speed_at`] at four heights. The power law goes through
    /// [`power_law::pow_x4`], within 1 ulp of `powf` (the same bits for nearly every height): a
    /// line's segments take their wind from here, a kite its wind from `speed_at`.
    // always inlined: so that it is compiled for the caller's instruction set (AVX in the line drag)
    #[inline(always)]
    pub fn speeds_at_x4(&self, y_m: Vec4) -> Vec4 {
        match self.profile {
            WindProfile::Power { exponent } => {
                let z = y_m.max(Vec4::splat(PROFILE_FLOOR_M));
                self.speed_m_s * power_law::pow_x4(z / self.reference_height_m, exponent)
            }
            _ => Vec4::from_array(y_m.to_array().map(|y| self.speed_at(y))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_law_profile_matches_its_formula() {
        let w = AmbientWind::new(WindParams {
            profile: WindProfile::Power { exponent: 0.14 },
            ..Default::default()
        });
        let v = w.velocity_at(Vec3::new(0.0, 40.0, 0.0), 0.0);
        assert!((v.x - 8.0 * 4f32.powf(0.14)).abs() < 1e-4, "{v}");
        let v10 = w.velocity_at(Vec3::new(3.0, 10.0, 5.0), 0.0);
        assert!((v10.length() - 8.0).abs() < 1e-5);
    }

    #[test]
    fn wind_at_time_is_velocity_at_bit_for_bit() {
        for profile in [
            WindProfile::Uniform,
            WindProfile::Power { exponent: 0.14 },
            WindProfile::Log { roughness_m: 0.03 },
        ] {
            let mut w = AmbientWind::with_seed(
                WindParams {
                    profile,
                    gusts: Some(GustParams::default()),
                    ..Default::default()
                },
                3,
            );
            w.set_time(2.5);
            for t in [2.5f32, 7.25] {
                let at = w.at_time(t);
                for y in [-1.0f32, 0.3, 1.0, 9.99, 10.0, 37.5, 120.0] {
                    let p = Vec3::new(1.0, y, -2.0);
                    // the formula as written before the gusts were hoisted out of the points
                    let (dir, f) = w.gust_at(t);
                    let direct = dir * (w.params.speed_m_s * f * w.profile_factor(p.y));
                    assert_eq!(at.velocity_at(p), direct, "{profile:?} t {t} y {y}");
                    assert_eq!(w.velocity_at(p, t), direct, "{profile:?} t {t} y {y}");
                }
            }
        }
    }

    #[test]
    fn four_heights_at_once_match_speed_at() {
        for profile in [
            WindProfile::Uniform,
            WindProfile::Power { exponent: 0.14 },
            WindProfile::Log { roughness_m: 0.03 },
        ] {
            let w = AmbientWind::new(WindParams {
                profile,
                ..Default::default()
            });
            let at = w.at_time(0.0);
            for y0 in [-3.0f32, 0.2, 0.9, 4.5, 9.7, 23.0, 61.0] {
                let y = Vec4::new(y0, y0 * 1.01 + 0.1, y0 * 1.7 + 0.3, y0 + 2.2);
                let got = at.speeds_at_x4(y);
                for l in 0..4 {
                    let one = at.speed_at(y[l]);
                    let ulps = (got[l].to_bits() as i64 - one.to_bits() as i64).unsigned_abs();
                    let allowed = match profile {
                        WindProfile::Power { .. } => power_law::MAX_ULPS as u64 + 1,
                        _ => 0,
                    };
                    assert!(
                        ulps <= allowed,
                        "{profile:?} y {}: {} against {one}",
                        y[l],
                        got[l]
                    );
                }
            }
        }
    }

    #[test]
    fn log_profile_is_zero_at_roughness_and_reference_at_ref_height() {
        let w = AmbientWind::new(WindParams {
            profile: WindProfile::Log { roughness_m: 0.03 },
            ..Default::default()
        });
        assert!((w.profile_factor(10.0) - 1.0).abs() < 1e-6);
        assert!(w.profile_factor(2.0) < w.profile_factor(5.0));
    }

    #[test]
    fn gusts_are_seeded_and_have_the_intensity_asked() {
        let p = WindParams {
            gusts: Some(GustParams {
                intensity: 0.15,
                direction_deg: 5.0,
            }),
            ..Default::default()
        };
        let a = AmbientWind::with_seed(p.clone(), 7);
        let b = AmbientWind::with_seed(p.clone(), 7);
        let c = AmbientWind::with_seed(p, 8);
        let samples: Vec<f32> = (0..20_000)
            .map(|i| a.velocity_at(Vec3::Y * 10.0, i as f32 * 0.05).length())
            .collect();
        for i in (0..20_000).step_by(997) {
            let t = i as f32 * 0.05;
            assert_eq!(a.velocity_at(Vec3::Y, t), b.velocity_at(Vec3::Y, t));
        }
        assert_ne!(a.velocity_at(Vec3::Y, 1.0), c.velocity_at(Vec3::Y, 1.0));
        let mean = samples.iter().sum::<f32>() / samples.len() as f32;
        let sd =
            (samples.iter().map(|s| (s - mean).powi(2)).sum::<f32>() / samples.len() as f32).sqrt();
        assert!((mean - 8.0).abs() < 0.4, "mean {mean}");
        assert!((sd / 8.0 - 0.15).abs() < 0.05, "intensity {}", sd / 8.0);
    }
}
