//! The `box` formulation of the SPH wind: a box around the kites (or the kites of one line) filled
//! with particles at rest density, through which the ambient wind blows.
//!
//! Why: the thesis' emitter makes a free jet, whose pressure must be clamped at zero (suction
//! would make it contract), so the lee face of a kite feels no suction and only the impact on its
//! lower face pushes: a plate's lift comes out near Newtonian impact, CL = 2 sin^2 a cos a (0.06
//! at 10 degrees). Codes that get forces on bodies from SPH fill the domain and let the gauge
//! pressure go negative; so does this one.
//!
//! - Filled box: the region of [`super::emitter`] in its box form, filled on the first step with
//!   the emitter's lattice; its upwind face is the emitter plane, which lays a lattice layer each
//!   time the wind has carried the last one a spacing on (the re-seeding: a particle that leaves
//!   through the outflow or the sides is retired, and the inflow lays new ones at rest density),
//!   so the count stays at the box's volume over d^3 (`SphParams::box_particles`, checked
//!   against `max_particles` by the scene).
//! - Buffers, one kernel support h thick, so that every interior particle has full support:
//!   the inflow buffer (upwind face) and the lateral buffers (sides, floor and ceiling) move with
//!   the ambient wind, profile and gusts included (a far field that does not feel the kite), and
//!   so does the outflow buffer (downwind face). An outflow that kept the particles' own velocity
//!   was unstable: particles that left fast thinned the buffer, the interior behind it lost its
//!   push back and sped up (measured, no plate: 22 m/s at the outflow and the interior at 0.65
//!   rho_0 after 1 s; with the outflow at the ambient wind 0.991 rho_0 and at most 10.5 m/s).
//!   Buffer particles take no part in the pair forces (they sum their density without keeping a
//!   neighbour list, `Candidates::density_sum`), push back where compressed and stand at least
//!   at the ambient pressure (rho >= rho_0) where the outer face leaves them short of
//!   neighbours, so the faces do not pull.
//! - Pressure: `p = c^2 (rho - rho_0) + p_b` in the momentum equation (background pressure,
//!   `SphParams::background_pressure` of rho_0 c^2; at 1 the law is the isothermal gas
//!   `p = c^2 rho`, which is never in tension, so the symmetric pressure force stays repulsive at
//!   the lee-side suction and the particles do not clump: the tensile instability cannot start).
//!   We chose the background pressure in the momentum equation over the transport-velocity
//!   formulation (Adami, Hu & Adams 2013) and delta-plus shifting (Sun et al. 2018) because it
//!   costs no pass: both others need a second sum over the neighbours (a gradient of the kernel
//!   sum), and with every particle in SPH the pair loops are the whole budget. Its cost is
//!   accuracy: the `p_b` term is a regularising force of `p_b / rho` times the kernel sum's
//!   gradient, which re-orders a disturbed lattice acoustically and is damped by the artificial
//!   viscosity (measured in docs/sph-box.md).
//! - The sensors (Akinci coupling, unchanged) feel the gauge pressure `p - p_b`, which is negative
//!   where the flow is faster than the ambient wind: the lee face of a plate pulls.
//! - Measured variants, each off by default (docs/sph-box.md, "Second cut"): open sides
//!   (`SphParams::box_open_sides`: the lateral buffers take their neighbours' velocity; the box
//!   drains), the sensors pushing with the full pressure (`SphParams::sensor_push_background`)
//!   and the sheet hiding its two faces from each other (`SphParams::sheet_hides`). The plate's
//!   overshoot follows the box's cross-section (the sides move with the wind like walls) and the
//!   coupling: at the preset's sides the momentum stopped at the sheet is more than half of it.

use glam::Vec3;

use super::SphWind;
use crate::sim::wind::ambient::AmbientWind;

/// Where a particle of the box is: its interior, or one of its buffers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Zone {
    Interior,
    /// Upwind face: moves with the ambient wind.
    Inflow,
    /// Sides, floor and ceiling: move with the ambient wind.
    Lateral,
    /// Downwind face: keeps its own velocity (along-wind at least half the wind's).
    Outflow,
}

/// This step's box as the passes see it: its frame (along the wind, across, up), its extent along
/// each axis (m), the buffers' thickness (m), the background pressure (Pa) and the ambient wind
/// speed at its inflow (m/s).
#[derive(Debug, Clone, Copy)]
pub(super) struct BoxFrame {
    pub u: Vec3,
    pub e1: Vec3,
    pub e2: Vec3,
    pub s0: f32,
    pub s1: f32,
    pub a0: f32,
    pub a1: f32,
    pub b0: f32,
    pub b1: f32,
    pub buffer_m: f32,
    pub background_pa: f32,
    pub wind_speed_m_s: f32,
    /// Whether the lateral buffers take their neighbours' velocity (open sides) rather than the
    /// ambient wind's.
    pub open_sides: bool,
}

impl BoxFrame {
    #[inline(always)]
    pub fn zone(&self, x: Vec3) -> Zone {
        let (s, a, b) = (x.dot(self.u), x.dot(self.e1), x.dot(self.e2));
        let w = self.buffer_m;
        if s < self.s0 + w {
            Zone::Inflow
        } else if a < self.a0 + w || a > self.a1 - w || b < self.b0 + w || b > self.b1 - w {
            Zone::Lateral
        } else if s > self.s1 - w {
            Zone::Outflow
        } else {
            Zone::Interior
        }
    }
}

impl SphWind {
    /// This step's box (`None` without kites).
    pub(super) fn box_frame(&self, ambient: &AmbientWind, time_s: f32) -> Option<BoxFrame> {
        let r = self.region(ambient)?;
        let v = ambient.velocity_at(r.emitter_centre(), time_s);
        Some(BoxFrame {
            u: r.u,
            e1: r.e1,
            e2: r.e2,
            s0: r.s_emit,
            s1: r.s_end,
            a0: r.a0,
            a1: r.a1,
            b0: r.b0,
            b1: r.b1,
            buffer_m: self.kernels.h_m,
            background_pa: self.params.background_pressure
                * self.rest_density
                * self.params.sound_speed_m_s.powi(2),
            wind_speed_m_s: v.dot(r.u).max(0.0),
            open_sides: self.params.box_open_sides,
        })
    }

    /// Retires particles outside the box (through the outflow, the sides, or left behind as the
    /// box follows the kites) and non-finite ones; returns how many.
    pub(super) fn retire_box(&mut self, ambient: &AmbientWind) -> usize {
        let Some(region) = self.region(ambient) else {
            return 0;
        };
        let before = self.positions.len();
        let mut w = 0;
        for r in 0..before {
            let p = self.positions[r];
            if p.is_finite() && self.velocities[r].is_finite() && region.contains(p) {
                self.positions[w] = p;
                self.velocities[w] = self.velocities[r];
                w += 1;
            }
        }
        self.positions.truncate(w);
        self.velocities.truncate(w);
        before - w
    }

    /// Mean density of the box's interior particles over rho_0 after the last sub-step, and how
    /// many there were (`None` for the jet or before the first step).
    pub fn box_interior_density(&self) -> Option<(f64, usize)> {
        let b = self.box_frame?;
        let n = self.n_active.min(self.densities.len());
        let (mut sum, mut count) = (0.0f64, 0usize);
        for (x, rho) in self.positions[..n].iter().zip(&self.densities[..n]) {
            if b.zone(*x) == Zone::Interior {
                sum += *rho as f64;
                count += 1;
            }
        }
        (count > 0).then(|| (sum / count as f64 / self.rest_density as f64, count))
    }
}
