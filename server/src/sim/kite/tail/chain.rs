//! The position-based tail: inextensible segments with ribbon drag, about a tenth of the
//! mass-spring tail's cost.

use glam::Vec3;

use super::TailSpec;
use crate::sim::quarantine::all_finite;

/// A tail: a chain of inextensible segments (position-based, so any segment mass is stable at the
/// world's step) with ribbon drag, hung from a point of the kite. It reports its pull on the kite
/// as the first segment's constraint force. The cheap alternative to the thesis' mass-spring
/// tail: no sub-steps, a few Gauss-Seidel sweeps.
#[derive(Debug, Clone)]
pub struct TailChain {
    pub positions: Vec<Vec3>,
    velocities: Vec<Vec3>,
    previous: Vec<Vec3>,
    segment_length_m: f32,
    node_mass_kg: f32,
    /// 0.5 rho CD w l is multiplied by rho at step time; this is 0.5 CD w l, m^2.
    half_cd_area_m2: f32,
}

const TAIL_ITERATIONS: usize = 4;

/// What a tail chain feels in one step: gravity, the wind at the kite, the air's density and
/// the ground it may lie on.
#[derive(Debug, Clone, Copy)]
pub struct ChainAir {
    pub gravity: Vec3,
    /// Wind velocity at the kite, m/s (one sample for the whole tail).
    pub wind: Vec3,
    /// Air density, kg/m^3.
    pub rho: f32,
    /// Height of the ground, m (`None`: no ground).
    pub ground_y_m: Option<f32>,
}

impl TailChain {
    pub fn new(spec: &TailSpec, attach: Vec3, dir: Vec3) -> TailChain {
        let n = spec.segments + 1;
        let positions: Vec<Vec3> = (0..n)
            .map(|i| attach + dir * (spec.segment_length_m * i as f32))
            .collect();
        TailChain {
            velocities: vec![Vec3::ZERO; n],
            previous: positions.clone(),
            positions,
            segment_length_m: spec.segment_length_m,
            node_mass_kg: spec.mass_per_length_kg_m * spec.segment_length_m,
            half_cd_area_m2: 0.5 * spec.drag_coefficient * spec.width_m * spec.segment_length_m,
        }
    }

    /// Steps the tail with its first node at `attach_pos`; returns its pull on the kite, N.
    pub fn step(&mut self, dt: f32, air: &ChainAir, attach_pos: Vec3, attach_vel: Vec3) -> Vec3 {
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx") {
            // SAFETY: this CPU has AVX (checked just above).
            return unsafe { self.step_avx(dt, air, attach_pos, attach_vel) };
        }
        self.step_in(dt, air, attach_pos, attach_vel)
    }

    /// [`TailChain::step`] compiled for AVX: the same operations (no fused multiply-adds), so the
    /// same bits (tested on a tail in wind), in the three-operand encoding.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn step_avx(&mut self, dt: f32, air: &ChainAir, attach_pos: Vec3, attach_vel: Vec3) -> Vec3 {
        self.step_in(dt, air, attach_pos, attach_vel)
    }

    #[inline(always)]
    fn step_in(&mut self, dt: f32, air: &ChainAir, attach_pos: Vec3, attach_vel: Vec3) -> Vec3 {
        let ChainAir {
            gravity,
            wind,
            rho,
            ground_y_m,
        } = *air;
        let n = self.positions.len();
        if n < 2 {
            return Vec3::ZERO;
        }
        let (pos, vel, prev) = (
            &mut self.positions[..n],
            &mut self.velocities[..n],
            &mut self.previous[..n],
        );
        pos[0] = attach_pos;
        vel[0] = attach_vel;
        let k = rho * self.half_cd_area_m2 / self.node_mass_kg;
        for ((p, v), q) in pos
            .iter_mut()
            .zip(vel.iter_mut())
            .zip(prev.iter_mut())
            .skip(1)
        {
            let rel = wind - *v;
            *v += dt * (gravity + k * rel.length() * rel);
            *q = *p;
            *p += dt * *v;
            // the ground, with friction, on the predicted move (sim::ground)
            crate::sim::ground::contact(p, *q, ground_y_m);
        }
        let mut pull_on_first = Vec3::ZERO;
        for _ in 0..TAIL_ITERATIONS {
            // Gauss-Seidel from the attachment out: node `s` is carried in `a` from its segment
            // with `s - 1` into its segment with `s + 1`, and stored once it is done
            let mut a = pos[0];
            for s in 0..n - 1 {
                let mut b = pos[s + 1];
                let d = b - a;
                let len = d.length();
                let c = len - self.segment_length_m;
                // a ribbon does not push
                if !(c <= 0.0 || len < 1e-9) {
                    let corr = d * (c / len);
                    if s == 0 {
                        b -= corr;
                        pull_on_first -= corr;
                    } else {
                        a += 0.5 * corr;
                        b -= 0.5 * corr;
                    }
                }
                pos[s] = a;
                a = b;
            }
            pos[n - 1] = a;
        }
        for ((p, v), q) in pos.iter_mut().zip(vel.iter_mut()).zip(prev.iter()).skip(1) {
            // pulled below the ground by the segments: lifted, without friction
            crate::sim::ground::lift(p, ground_y_m);
            *v = (*p - *q) / dt;
        }
        // the kite feels the reaction of what held node 1 back
        -pull_on_first * (self.node_mass_kg / (dt * dt))
    }

    pub fn is_finite(&self) -> bool {
        all_finite(&self.positions) && all_finite(&self.velocities)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::kite::tail::TailModel;
    use crate::sim::wind::ambient::{AmbientWind, GustParams, WindParams, WindProfile};
    use crate::sim::{AIR_DENSITY_KG_M3, GRAVITY_M_S2};

    /// The AVX build of the position-based tail (`step_avx`, what `step` runs on a CPU with AVX)
    /// gives the portable body's bits: the default ribbon of 10 segments of 0.3 m, hung from a
    /// point that flies a kite's figure eight (up to 6 m/s) about 20 m up, in a power-law wind of
    /// 8 m/s with gusts, each path stepping its own copy through 5 s at 60 Hz, every state and
    /// pull compared at each step.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx_tail_gives_the_scalar_bits() {
        if !is_x86_feature_detected!("avx") {
            eprintln!("skipped: this CPU lacks AVX");
            return;
        }
        let spec = TailSpec {
            model: TailModel::Pbd,
            ..Default::default()
        };
        let wind = AmbientWind::with_seed(
            WindParams {
                profile: WindProfile::Power { exponent: 0.14 },
                gusts: Some(GustParams::default()),
                ..Default::default()
            },
            5,
        );
        let gravity = Vec3::new(0.0, -GRAVITY_M_S2, 0.0);
        let at = |t: f32| {
            let (s, c) = (1.2 * t).sin_cos();
            let (s2, c2) = (2.4 * t).sin_cos();
            let p = Vec3::new(1.0, 20.0 + 1.5 * s2, 4.0 * s);
            let v = Vec3::new(0.0, 3.6 * c2, 4.8 * c);
            (p, v)
        };
        let (p0, _) = at(0.0);
        let mut scalar = TailChain::new(&spec, p0, Vec3::new(0.3, -1.0, 0.0).normalize());
        let mut avx = scalar.clone();
        let dt = 1.0 / 60.0;
        let mut pulled = 0.0f32;
        for step in 0..300 {
            let t = step as f32 * dt;
            let (p, v) = at(t);
            let w = wind.velocity_at(p, t);
            let air = |wind| ChainAir {
                gravity,
                wind,
                rho: AIR_DENSITY_KG_M3,
                ground_y_m: Some(0.0),
            };
            let fa = scalar.step_in(dt, &air(w), p, v);
            // SAFETY: this CPU has AVX (checked above).
            let fb = unsafe { avx.step_avx(dt, &air(w), p, v) };
            let bits = |f: Vec3, c: &TailChain| {
                let mut b = vec![f.to_array().map(f32::to_bits)];
                for x in [&c.positions, &c.velocities, &c.previous] {
                    b.extend(x.iter().map(|v| v.to_array().map(f32::to_bits)));
                }
                b
            };
            assert_eq!(bits(fa, &scalar), bits(fb, &avx), "step {step}");
            pulled = pulled.max(fa.length());
        }
        assert!(pulled > 0.1, "the tail pulls ({pulled} N)");
    }
}
