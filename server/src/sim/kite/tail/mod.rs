//! Kite tails (thesis section 6.2, eq. 6.1): ribbons hung from a kite's trailing corners, in one of
//! two models a scene chooses: the thesis' damped mass-spring chain ([`mass_spring::Tail`], sub-stepped
//! below its explicit stability limit) or inextensible position-based segments ([`TailChain`], about
//! a tenth of the cost). Their drag pulls the trailing edge downwind: it damps a kite's roll and yaw.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::sim::line::LineEnv;
use crate::sim::quarantine::all_finite;

pub mod chain;
pub mod mass_spring;

pub use chain::TailChain;
pub use mass_spring::{Tail, TailParams};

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
                &chain::ChainAir {
                    gravity: env.gravity,
                    wind,
                    rho: env.air_density_kg_m3,
                    ground_y_m: env.ground_y_m,
                },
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
