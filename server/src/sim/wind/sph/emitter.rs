//! The wind's emitter and region (thesis 7.2) and the far wake: the emitter lays lattice layers
//! upstream of the kites as the ambient wind carries the last ones away (200 particles a step at
//! 8 m/s, at most `max_particles` alive); particles outside the region around the kites retire;
//! those well behind the kites form the ballistic far wake, which costs no SPH.

use glam::Vec3;

use super::{Formulation, SphWind};
use crate::sim::wind::ambient::AmbientWind;

impl SphWind {
    /// Stable partition: SPH particles (upstream of the far wake) first, the far wake after.
    /// The SPH particles are those inside the region's box and upstream of `active_downstream_m`
    /// behind the last kite; the rest (downstream, or thrown sideways out of the box behind the
    /// kites) are the ballistic far wake. With `active_downstream_m` infinite every particle is
    /// SPH.
    pub(super) fn partition_active(&mut self, ambient: &AmbientWind) {
        let n = self.positions.len();
        if self.params.formulation == Formulation::Box {
            // Every particle of the box is SPH: its buffers are cut off in the passes.
            self.n_active = n;
            return;
        }
        let region = match self.region(ambient) {
            Some(r) if self.open => r,
            _ => {
                self.n_active = n;
                return;
            }
        };
        self.scratch.clear();
        self.scratch_b.clear();
        let mut w = 0;
        for r in 0..n {
            let (x, v) = (self.positions[r], self.velocities[r]);
            let sph = if self.params.active_downstream_m.is_finite() {
                x.dot(region.u) <= region.s_active && region.contains(x)
            } else {
                true
            };
            if sph {
                self.positions[w] = x;
                self.velocities[w] = v;
                w += 1;
            } else {
                self.scratch.push(x);
                self.scratch_b.push(v);
            }
        }
        self.positions[w..].copy_from_slice(&self.scratch);
        self.velocities[w..].copy_from_slice(&self.scratch_b);
        self.n_active = w;
    }

    /// Retires particles outside the region around the kites (and below the ground); returns how
    /// many.
    ///
    /// Behind the last kite only the far end of the region (and the ground) retires: the wake
    /// spreads sideways past the kite, and retiring it at the region's sides kept only a fifth of
    /// the 2.4 s of stream the region holds (measured: 6 200 particles of 30 000 in
    /// `thesis-single`). What leaves the box behind the kites is ballistic far wake
    /// (`partition_active`), so it costs no SPH and does not stretch the grid (measured: keeping
    /// such particles in SPH made the grid 600 000 cells for 7 000 particles).
    ///
    /// At `max_particles` the wake furthest downstream makes room for this step's layers, so the
    /// inflow never misses a layer while there is wake to drop.
    pub(super) fn retire(&mut self, dt_s: f32, ambient: &AmbientWind, time_s: f32) -> usize {
        let Some(region) = self.region(ambient) else {
            return 0;
        };
        // The last kite's plane.
        let s_wake = self
            .focus
            .iter()
            .map(|f| f.dot(region.u))
            .fold(f32::NEG_INFINITY, f32::max);
        let (u, s_end) = (region.u, region.s_end);
        let keep = |p: Vec3| {
            let s = p.dot(u);
            region.contains(p) || (s > s_wake && s <= s_end && p.y >= 0.0)
        };
        let before = self.positions.len();
        let mut w = 0;
        for r in 0..before {
            let p = self.positions[r];
            if p.is_finite() && self.velocities[r].is_finite() && keep(p) {
                self.positions[w] = p;
                self.velocities[w] = self.velocities[r];
                w += 1;
            }
        }
        self.positions.truncate(w);
        self.velocities.truncate(w);
        // This step's layers (as `emit` will lay them).
        let d = self.params.spacing_m;
        let speed = ambient
            .velocity_at(region.emitter_centre(), time_s)
            .dot(u)
            .max(0.0);
        let layers = ((self.emit_accum_m + speed * dt_s) / d).floor() as usize;
        let (na, nb) = layer_dims(&region, d);
        let over = (w + layers * na * nb).saturating_sub(self.params.max_particles);
        if over > 0 {
            let mut wake: Vec<(f32, usize)> = (0..w)
                .map(|i| (self.positions[i].dot(u), i))
                .filter(|&(s, _)| s > s_wake)
                .collect();
            let drop = over.min(wake.len());
            if drop > 0 {
                let k = wake.len() - drop;
                wake.select_nth_unstable_by(k, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let mut gone = vec![false; w];
                for &(_, i) in &wake[k..] {
                    gone[i] = true;
                }
                let mut kept = 0;
                // compacts three parallel arrays in place, reading at r and writing at kept
                #[allow(clippy::needless_range_loop)]
                for r in 0..w {
                    if !gone[r] {
                        self.positions[kept] = self.positions[r];
                        self.velocities[kept] = self.velocities[r];
                        kept += 1;
                    }
                }
                self.positions.truncate(kept);
                self.velocities.truncate(kept);
            }
        }
        before - self.positions.len()
    }

    /// Emits whole lattice layers at the emitter plane as the ambient wind carries the previous
    /// ones away (so the density is the lattice's whatever the speed and step); returns how many.
    pub(super) fn emit(&mut self, dt_s: f32, ambient: &AmbientWind, time_s: f32) -> usize {
        let Some(region) = self.region(ambient) else {
            return 0;
        };
        let d = self.params.spacing_m;
        let centre = region.emitter_centre();
        let wind = ambient.velocity_at(centre, time_s);
        let speed = wind.dot(region.u).max(0.0);
        let before = self.positions.len();
        // `emit_accum_m` is how far the newest layer has come from the emitter plane at the start
        // of the step; a layer emitted now starts `v dt` short of where it must be at the step's
        // end, so that every layer is one spacing behind the previous one.
        if !self.primed {
            // Fill from the emitter to just upstream of the kites, so they meet the wind at once.
            self.primed = true;
            self.emit_accum_m = 0.0;
            let mut s = 0.0;
            while s < region.fill_m {
                self.emit_layer(&region, s, ambient, time_s);
                s += d;
            }
        }
        let travel = speed * dt_s;
        self.emit_accum_m += travel;
        while self.emit_accum_m >= d {
            self.emit_accum_m -= d;
            self.emit_layer(&region, self.emit_accum_m - travel, ambient, time_s);
        }
        self.positions.len() - before
    }

    fn emit_layer(&mut self, region: &Region, s: f32, ambient: &AmbientWind, time_s: f32) {
        let d = self.params.spacing_m;
        let (na, nb) = layer_dims(region, d);
        if self.positions.len() + na * nb > self.params.max_particles {
            return;
        }
        let j = self.params.jitter * d;
        for ib in 0..nb {
            for ia in 0..na {
                let a = region.a0 + (ia as f32 + 0.5) * d + j * self.uniform();
                let b = region.b0 + (ib as f32 + 0.5) * d + j * self.uniform();
                let ss = s + j * self.uniform();
                let p = region.point(region.s_emit + ss, a, b);
                self.positions.push(p);
                self.velocities.push(ambient.velocity_at(p, time_s));
            }
        }
    }

    /// Uniform in [-1, 1) (splitmix64).
    fn uniform(&mut self) -> f32 {
        crate::sim::rng::signed_unit_f32(&mut self.rng)
    }

    /// The emitter's frame and the region around the kites: for the jet the emitter's square
    /// around the kites' cross-section and the long region behind them; for the box the box
    /// itself (its upwind face is the emitter plane), lifted to stand on the ground at worst.
    pub(super) fn region(&self, ambient: &AmbientWind) -> Option<Region> {
        if self.focus.is_empty() {
            return None;
        }
        let u = ambient.direction().normalize_or(Vec3::X);
        let e1 = Vec3::Y.cross(u).normalize_or(Vec3::Z);
        let e2 = u.cross(e1);
        let p = &self.params;
        let (mut s0, mut s1) = (f32::INFINITY, f32::NEG_INFINITY);
        let (mut a0, mut a1, mut b0, mut b1) = (
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
        );
        for f in &self.focus {
            s0 = s0.min(f.dot(u));
            s1 = s1.max(f.dot(u));
            a0 = a0.min(f.dot(e1));
            a1 = a1.max(f.dot(e1));
            b0 = b0.min(f.dot(e2));
            b1 = b1.max(f.dot(e2));
        }
        if p.formulation == Formulation::Box {
            let (s_emit, s_end) = (s0 - p.box_upstream_m, s1 + p.box_downstream_m);
            let (mut b0, mut b1) = (b0 - p.box_half_height_m, b1 + p.box_half_height_m);
            // The box stands on the ground at worst (e2 is up for a horizontal wind).
            if b0 < 0.0 && e2.y > 0.9 {
                (b0, b1) = (0.0, b1 - b0);
            }
            return Some(Region {
                u,
                e1,
                e2,
                s_emit,
                fill_m: s_end - s_emit,
                s_end,
                s_active: s_end,
                a0: a0 - p.box_half_width_m,
                a1: a1 + p.box_half_width_m,
                b0,
                b1,
                margin: 0.0,
                spacing: p.spacing_m,
            });
        }
        let half = 0.5 * p.emitter_side_m;
        let s_emit = s0 - p.emitter_upstream_m;
        Some(Region {
            u,
            e1,
            e2,
            s_emit,
            fill_m: p.emitter_upstream_m - 2.0 * p.spacing_m,
            s_end: s1 + p.region_downstream_m,
            s_active: s1 + p.active_downstream_m,
            a0: a0 - half,
            a1: a1 + half,
            b0: b0 - half,
            b1: b1 + half,
            margin: p.region_margin_m,
            spacing: p.spacing_m,
        })
    }

    /// This step's inflow buffer (`SphParams::inflow_buffer_m`): wind direction, end of the buffer
    /// along it (m) and the ambient wind at the emitter.
    pub(super) fn inflow_buffer(
        &self,
        ambient: &AmbientWind,
        time_s: f32,
    ) -> Option<(Vec3, f32, Vec3)> {
        let r = self.region(ambient)?;
        let v = ambient.velocity_at(r.emitter_centre(), time_s);
        Some((r.u, r.s_emit + self.params.inflow_buffer_m, v))
    }

    /// The far wake (`..n_active` excluded) moves on ballistically over the step.
    pub(super) fn advance_far_wake(&mut self, dt_s: f32) {
        let n = self.n_active;
        for (x, v) in self.positions[n..].iter_mut().zip(&self.velocities[n..]) {
            *x += *v * dt_s;
        }
    }
}

/// Lattice nodes of one emitter layer across and up the emitter's square.
fn layer_dims(region: &Region, d: f32) -> (usize, usize) {
    let na = ((region.a1 - region.a0) / d).round().max(1.0) as usize;
    let nb = ((region.b1 - region.b0) / d).round().max(1.0) as usize;
    (na, nb)
}

/// The emitter's frame and the box around the kites in which particles live.
pub(super) struct Region {
    /// Along the wind, across it (horizontal), and the third axis.
    pub u: Vec3,
    pub e1: Vec3,
    pub e2: Vec3,
    /// Emitter plane, along `u`, m.
    pub s_emit: f32,
    /// How far downstream of the emitter the first step fills, m (the jet: to just upstream of
    /// the first kite; the box: the whole box).
    pub fill_m: f32,
    /// Retirement plane downstream, along `u`, m.
    pub s_end: f32,
    /// Start of the far wake, along `u`, m.
    pub s_active: f32,
    /// Emitter cross-section along e1 and e2, m.
    pub a0: f32,
    pub a1: f32,
    pub b0: f32,
    pub b1: f32,
    pub margin: f32,
    pub spacing: f32,
}

impl Region {
    fn point(&self, s: f32, a: f32, b: f32) -> Vec3 {
        self.u * s + self.e1 * a + self.e2 * b
    }
    pub fn emitter_centre(&self) -> Vec3 {
        self.point(
            self.s_emit,
            0.5 * (self.a0 + self.a1),
            0.5 * (self.b0 + self.b1),
        )
    }
    pub fn contains(&self, p: Vec3) -> bool {
        let (s, a, b) = (p.dot(self.u), p.dot(self.e1), p.dot(self.e2));
        p.y >= 0.0
            && s >= self.s_emit - 2.0 * self.spacing
            && s <= self.s_end
            && a >= self.a0 - self.margin
            && a <= self.a1 + self.margin
            && b >= self.b0 - self.margin
            && b <= self.b1 + self.margin
    }
}
