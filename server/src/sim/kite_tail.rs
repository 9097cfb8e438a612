//! Kite tails (thesis section 6.2, eq. 6.1): ribbons hung from a kite's trailing corners, in one of
//! two models a scene chooses: the thesis' damped mass-spring chain (`mass_spring::Tail`, sub-stepped
//! below its explicit stability limit) or inextensible position-based segments ([`TailChain`], about
//! a tenth of the cost). Their drag pulls the trailing edge downwind: it damps a kite's roll and yaw.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::line::LineEnv;
use super::mass_spring::{Tail, TailParams};
use super::quarantine::all_finite;

/// How a tail is stepped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TailModel {
    /// The thesis' eq. 6.1: a damped mass-spring chain (k_tail, k_d), sub-stepped below its
    /// explicit stability limit (`mass_spring::Tail`). Faithful, and about ten times the cost.
    #[default]
    MassSpring,
    /// Inextensible position-based segments ([`TailChain`]): stable at the world's step, cheap.
    Pbd,
}

/// The kite's tails.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TailSpec {
    /// Number of tails, hung from the trailing corners (predecessor code: 2).
    pub count: usize,
    pub model: TailModel,
    /// k_tail of eq. 6.1, N/m (thesis table 7.2: 100); `mass_spring` only.
    pub k_n_per_m: f32,
    /// k_d of eq. 6.1, N s/m (thesis table 7.2: 1); `mass_spring` only.
    pub damping_n_s_per_m: f32,
    /// Segments per tail (predecessor code: 10).
    pub segments: usize,
    /// 0.3 m: a 3 m tail, 2.5 kite lengths (flat kites are flown with tails of 2 to 7 lengths;
    /// with 1 m tails of ribbon drag the flat kite of the thesis scenes is laterally unstable).
    pub segment_length_m: f32,
    /// A plastic ribbon weighs about 10 g/m.
    pub mass_per_length_kg_m: f32,
    pub width_m: f32,
    /// Drag of the fluttering ribbon per its area, along the relative wind (streamers: 0.1 to
    /// 0.5); the mass-spring tail adds the cross-flow drag of a twisting ribbon.
    pub drag_coefficient: f32,
}

impl Default for TailSpec {
    fn default() -> Self {
        Self {
            count: 2,
            model: TailModel::MassSpring,
            k_n_per_m: 100.0,
            damping_n_s_per_m: 1.0,
            segments: 10,
            segment_length_m: 0.3,
            mass_per_length_kg_m: 0.01,
            width_m: 0.05,
            drag_coefficient: 0.3,
        }
    }
}

/// One tail, stepped by the model its scene entry chose.
#[derive(Debug, Clone)]
pub enum TailBody {
    MassSpring(Tail),
    Pbd(TailChain),
}

impl TailBody {
    pub fn new(spec: &TailSpec, attach: Vec3, dir: Vec3) -> TailBody {
        match spec.model {
            TailModel::MassSpring => TailBody::MassSpring(Tail::new(
                TailParams {
                    segments: spec.segments,
                    segment_length_m: spec.segment_length_m,
                    mass_kg: spec.mass_per_length_kg_m
                        * spec.segment_length_m
                        * spec.segments as f32,
                    k_n_per_m: spec.k_n_per_m,
                    damping_n_s_per_m: spec.damping_n_s_per_m,
                    width_m: spec.width_m,
                    drag_coefficient: spec.drag_coefficient,
                },
                attach,
                dir,
            )),
            TailModel::Pbd => TailBody::Pbd(TailChain::new(spec, attach, dir)),
        }
    }

    /// Nodes from the attachment to the free end.
    pub fn positions(&self) -> &[Vec3] {
        match self {
            TailBody::MassSpring(t) => &t.positions,
            TailBody::Pbd(t) => &t.positions,
        }
    }

    /// Steps the tail with its attachment at `attach_pos`; returns its pull on the kite, N.
    pub fn step(
        &mut self,
        dt: f32,
        env: &LineEnv,
        wind: Vec3,
        attach_pos: Vec3,
        attach_vel: Vec3,
    ) -> Vec3 {
        match self {
            TailBody::MassSpring(t) => t.step(dt, env, attach_pos, attach_vel),
            TailBody::Pbd(t) => t.step(
                dt,
                env.gravity,
                wind,
                env.air_density_kg_m3,
                attach_pos,
                attach_vel,
            ),
        }
    }

    pub fn is_finite(&self) -> bool {
        match self {
            TailBody::MassSpring(t) => all_finite(&t.positions) && all_finite(&t.velocities),
            TailBody::Pbd(t) => t.is_finite(),
        }
    }
}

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
    pub fn step(
        &mut self,
        dt: f32,
        gravity: Vec3,
        wind: Vec3,
        rho: f32,
        attach_pos: Vec3,
        attach_vel: Vec3,
    ) -> Vec3 {
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx") {
            // SAFETY: this CPU has AVX (checked just above).
            return unsafe { self.step_avx(dt, gravity, wind, rho, attach_pos, attach_vel) };
        }
        self.step_in(dt, gravity, wind, rho, attach_pos, attach_vel)
    }

    /// [`TailChain::step`] compiled for AVX: the same operations (no fused multiply-adds), so the
    /// same bits, in the three-operand encoding.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn step_avx(
        &mut self,
        dt: f32,
        gravity: Vec3,
        wind: Vec3,
        rho: f32,
        attach_pos: Vec3,
        attach_vel: Vec3,
    ) -> Vec3 {
        self.step_in(dt, gravity, wind, rho, attach_pos, attach_vel)
    }

    #[inline(always)]
    fn step_in(
        &mut self,
        dt: f32,
        gravity: Vec3,
        wind: Vec3,
        rho: f32,
        attach_pos: Vec3,
        attach_vel: Vec3,
    ) -> Vec3 {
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
        for ((p, v), q) in pos.iter().zip(vel.iter_mut()).zip(prev.iter()).skip(1) {
            *v = (*p - *q) / dt;
        }
        // the kite feels the reaction of what held node 1 back
        -pull_on_first * (self.node_mass_kg / (dt * dt))
    }

    pub fn is_finite(&self) -> bool {
        all_finite(&self.positions) && all_finite(&self.velocities)
    }
}
