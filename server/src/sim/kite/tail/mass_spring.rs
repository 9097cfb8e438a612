//! The thesis' tail (eq. 6.1): a damped mass-spring ribbon, sub-stepped below its explicit
//! stability limit ([`stability_limit_s`]).

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::sim::line::forces::{relative_wind_split, spring_force};
use crate::sim::line::mass_spring::stability_limit_s;
use crate::sim::line::LineEnv;

/// A tail (thesis eq. 6.1): a damped mass-spring ribbon hanging from the kite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TailParams {
    /// Number of segments (nodes beyond the attachment).
    pub segments: usize,
    /// Rest length of a segment, m.
    pub segment_length_m: f32,
    /// Mass of the whole tail, kg (ripstop nylon is about 40 g/m^2).
    pub mass_kg: f32,
    /// k_tail, N/m (thesis table 7.2: 100).
    pub k_n_per_m: f32,
    /// k_d, damping along a segment, N s/m (thesis table 7.2: 1).
    pub damping_n_s_per_m: f32,
    /// Ribbon width, m.
    pub width_m: f32,
    /// Drag coefficient of the ribbon streaming along the wind, on its planform area (width x
    /// length). A fluttering flag or streamer is about 0.1 (Hoerner's flag data: skin friction
    /// plus flutter); this is the drag that pulls the tail downwind and steadies the kite.
    pub drag_coefficient: f32,
}

impl Default for TailParams {
    fn default() -> Self {
        // 1.5 m x 5 cm of ripstop: 3 g
        Self {
            segments: 10,
            segment_length_m: 0.15,
            mass_kg: 0.003,
            k_n_per_m: 100.0,
            damping_n_s_per_m: 1.0,
            width_m: 0.05,
            drag_coefficient: 0.1,
        }
    }
}

/// Drag coefficient of a ribbon across the flow, on its planform area: a flat plate normal to
/// the flow has 1.17; a ribbon twists, so across the flow it shows on average 2/pi of its width.
const RIBBON_NORMAL_CD: f32 = 1.17 * std::f32::consts::FRAC_2_PI;

/// A tail's state. Node 0 is the attachment on the kite (kinematic).
#[derive(Debug, Clone)]
pub struct Tail {
    pub params: TailParams,
    pub positions: Vec<Vec3>,
    pub velocities: Vec<Vec3>,
    /// Longest sub-step, s: half the explicit stability limit (see `substeps`).
    substep_s: f32,
}

impl Tail {
    /// A straight tail at rest from `attach` along `dir`.
    pub fn new(params: TailParams, attach: Vec3, dir: Vec3) -> Self {
        assert!(params.segments >= 1, "a tail needs at least one segment");
        assert!(
            params.segment_length_m > 0.0 && params.mass_kg > 0.0,
            "tail length and mass must be positive"
        );
        assert!(
            params.k_n_per_m > 0.0 && params.damping_n_s_per_m >= 0.0,
            "tail stiffness must be positive"
        );
        let dir = dir.try_normalize().unwrap_or(Vec3::NEG_Y);
        let positions: Vec<Vec3> = (0..=params.segments)
            .map(|i| attach + dir * (params.segment_length_m * i as f32))
            .collect();
        let m = params.mass_kg / params.segments as f32;
        // the damping is implicit (see `step`), so the springs alone set the limit; half of it
        // leaves margin for the drag and the moving attachment
        let substep_s = 0.5 * stability_limit_s(m, params.k_n_per_m, 0.0);
        Self {
            velocities: vec![Vec3::ZERO; positions.len()],
            positions,
            params,
            substep_s,
        }
    }

    /// Node mass, kg.
    pub fn node_mass_kg(&self) -> f32 {
        self.params.mass_kg / self.params.segments as f32
    }

    /// Sub-steps `step` takes for a time step `dt`: an explicit tail with k = 100 N/m and
    /// gram-scale nodes is unstable at 1/60 s, so it steps at half its springs' stability limit
    /// (20 sub-steps for the default 0.3 g nodes). Explicit damping of k_d = 1 N s/m on such a
    /// node would need 220 (its rate 4 k_d / m is 13000 /s), so the damping is implicit.
    pub fn substeps(&self, dt: f32) -> usize {
        ((dt / self.substep_s).ceil() as usize).max(1)
    }

    /// Advances the tail by `dt` while its attachment moves linearly from where it was to
    /// `attach_pos` (the kite's attachment point at the end of the step, moving at
    /// `attach_vel`). Returns the mean force of the tail on the kite at the attachment over the
    /// step, N (eq. 6.1: spring plus damping of the first segment).
    pub fn step(&mut self, dt: f32, env: &LineEnv, attach_pos: Vec3, attach_vel: Vec3) -> Vec3 {
        assert!(dt > 0.0 && dt.is_finite(), "tail step with dt = {dt}");
        let n = self.positions.len();
        let subs = self.substeps(dt);
        let h = dt / subs as f32;
        let m = self.node_mass_kg();
        let p = &self.params;
        let start = self.positions[0];
        let mut force_sum = Vec3::ZERO;
        let mut f = vec![Vec3::ZERO; n];
        for k in 1..=subs {
            self.positions[0] = start + (attach_pos - start) * (k as f32 / subs as f32);
            self.velocities[0] = attach_vel;
            for (i, fi) in f.iter_mut().enumerate() {
                *fi = if i == 0 { Vec3::ZERO } else { env.gravity * m };
            }
            for s in 0..n - 1 {
                let (a, b) = (self.positions[s], self.positions[s + 1]);
                let (va, vb) = (self.velocities[s], self.velocities[s + 1]);
                let fs = spring_force(a, b, va, vb, p.segment_length_m, p.k_n_per_m, 0.0);
                f[s] += fs;
                f[s + 1] -= fs;
                let drag = ribbon_drag(
                    a,
                    b,
                    0.5 * (va + vb),
                    env.wind.velocity_at(0.5 * (a + b), env.time_s),
                    p,
                    env.air_density_kg_m3,
                );
                f[s] += 0.5 * drag;
                f[s + 1] += 0.5 * drag;
            }
            // the kite feels the first segment's pull and the half of its drag lumped there
            force_sum += f[0];
            for (v, fi) in self.velocities[1..n].iter_mut().zip(&f[1..n]) {
                *v += h * *fi / m;
            }
            // eq. 6.1's damping k_d along each taut segment, implicit (backward Euler on the
            // pair's relative velocity): exact decay instead of a 220-sub-step explicit limit
            let c = p.damping_n_s_per_m;
            for s in 0..n - 1 {
                let d = self.positions[s + 1] - self.positions[s];
                let len = d.length();
                if c <= 0.0 || len <= p.segment_length_m {
                    continue;
                }
                let nrm = d / len;
                let v_rel = (self.velocities[s + 1] - self.velocities[s]).dot(nrm);
                if s == 0 {
                    // the kite end does not move within the tail: node 1 alone is damped
                    let dv = v_rel / (1.0 + c * h / m) - v_rel;
                    self.velocities[1] += dv * nrm;
                    // the kite feels the reaction of that momentum change
                    force_sum -= m * dv / h * nrm;
                } else {
                    let dv = v_rel / (1.0 + 2.0 * c * h / m) - v_rel;
                    self.velocities[s] -= 0.5 * dv * nrm;
                    self.velocities[s + 1] += 0.5 * dv * nrm;
                }
            }
            for i in 1..n {
                let before = self.positions[i];
                self.positions[i] += h * self.velocities[i];
                if crate::sim::ground::contact(&mut self.positions[i], before, env.ground_y_m) {
                    self.velocities[i] = (self.positions[i] - before) / h;
                }
            }
        }
        force_sum / subs as f32
    }
}

/// Drag on a ribbon segment from `a` to `b` moving at `v_seg` in `wind`, N: cross-flow drag of
/// the normal component of the relative wind ([`RIBBON_NORMAL_CD`]) plus the streaming drag of
/// the component along the ribbon (`drag_coefficient`), both on the planform area.
fn ribbon_drag(a: Vec3, b: Vec3, v_seg: Vec3, wind: Vec3, p: &TailParams, rho: f32) -> Vec3 {
    let Some((len, along, normal)) = relative_wind_split(a, b, v_seg, wind) else {
        return Vec3::ZERO;
    };
    let q_area = 0.5 * rho * p.width_m * len;
    q_area
        * (RIBBON_NORMAL_CD * normal.length() * normal
            + p.drag_coefficient * along.length() * along)
}
