//! The four passes of one SPH sub-step (thesis 5.1-5.3), in order:
//! 1. `sort`: counting sort into grid cells, then the particle arrays are permuted into cell
//!    order, so a stencil row of cells is a contiguous run of particles (cache locality, and the
//!    8-lane candidate test of [`super::pairs`]);
//! 2. `search`: neighbour lists (wind and sensors) with the density (5.4 with the sensor volumes,
//!    5.14) and p / rho^2 summed in the same pass over the candidates;
//! 3. `forces`: pressure (5.5), viscosity (5.6) and the sensors' pressure and friction (5.15,
//!    5.17) over the stored lists, with the sensors' reactions (5.16, 5.19) per chunk;
//! 4. `integrate`: symplectic Euler with the swept distance check against the sheet (5.2).
//!
//! Every pass works on fixed chunks of `CHUNK` particles in parallel, so the result does not
//! depend on the number of threads.

use glam::Vec3;
use rayon::prelude::*;

use super::akinci::{crossing, Coupling, SensorSet};
use super::grid::{NeighbourGrid, Stencil};
use super::pairs::{pair_forces, Candidates, Packed, PairConsts, PairIsa};
use super::reach_mask::ReachMask;
use super::wind_box::{BoxFrame, Zone};
use super::{Chunk, SphWind, StepStats, CHUNK};
use crate::sim::wind::ambient::WindAtTime;

impl SphWind {
    /// Counting sort into cells and permutation of the particle arrays into cell order.
    pub(super) fn sort(&mut self) {
        let h = self.kernels.h_m;
        // Scalar: cells of h/2, whose trimmed row ranges hold about 2.5 times the neighbours,
        // against 6.5 times for cells of h. SIMD: cells of h, 9 rows of about 24 candidates
        // rather than 25 rows of about 5, which would leave most of the 8 lanes idle and pay the
        // row lookup 25 times.
        let n = self.n_active;
        let cell = if self.isa == PairIsa::SCALAR {
            0.5 * h
        } else {
            h
        };
        self.grid.build(&self.positions[..n], cell);
        let order = &self.grid.sorted;
        self.packed.resize(n, Packed::default());
        let (pos, vel) = (&self.positions, &self.velocities);
        self.packed
            .par_iter_mut()
            .with_min_len(4096)
            .zip(order.par_iter())
            .for_each(|(d, &o)| {
                d.x = pos[o as usize];
                d.v = vel[o as usize];
            });
        let packed = &self.packed;
        let c = &mut self.coords;
        c.resize(n);
        self.positions[..n]
            .par_iter_mut()
            .with_min_len(4096)
            .zip(self.velocities[..n].par_iter_mut())
            .zip(packed.par_iter())
            .zip(c.x[..n].par_iter_mut())
            .zip(c.y[..n].par_iter_mut())
            .zip(c.z[..n].par_iter_mut())
            .for_each(|(((((x, v), p), cx), cy), cz)| {
                *x = p.x;
                *v = p.v;
                (*cx, *cy, *cz) = (p.x.x, p.x.y, p.x.z);
            });
        // After the permutation a range of `sorted` is a range of particles.
        for (i, s) in self.grid.sorted.iter_mut().enumerate() {
            *s = i as u32;
        }
        let n_chunks = n.div_ceil(CHUNK);
        if self.chunks.len() < n_chunks {
            self.chunks.resize_with(n_chunks, Chunk::default);
        }
        self.densities.resize(n, 0.0);
        self.pressure_terms.resize(n, 0.0);
        self.accels.resize(n, Vec3::ZERO);
    }

    /// Neighbour lists (wind particles and sensors within h of each particle, the particle itself
    /// included) and, from the same distances, the density with sensor volumes (5.4, 5.14) and
    /// the pressure term p / rho^2.
    pub(super) fn search(&mut self, sensors: &SensorSet) {
        let n = self.n_active;
        let n_chunks = n.div_ceil(CHUNK);
        let rebuilt = self
            .sensor_grid
            .build_unless_same(&self.sensor_x0, self.kernels.h_m);
        if rebuilt {
            self.sensor_mask = None;
        }
        let k = self.kernels;
        let m = self.mass_kg;
        let rho0 = self.rest_density;
        let eos = self.params.eos(rho0);
        let pos = &self.positions;
        let coords = &self.coords;
        let isa = self.isa;
        let grid = &self.grid;
        let sgrid = &self.sensor_grid;
        let sx = &self.sensor_x0;
        let vol = &sensors.volumes;
        let h2 = k.h2;
        let bf = self.box_frame;
        let vel = &self.velocities;
        let hide = bf.is_some() && self.params.sheet_hides;
        let sn0 = &self.sensor_n0;
        let patch = &sensors.patch_radius_m;
        self.side_velocities.resize(n, Vec3::ZERO);
        if self.stencil.as_ref().is_none_or(|(c, _)| *c != grid.cell_m) {
            self.stencil = Some((grid.cell_m, Stencil::new(k.h_m, grid.cell_m)));
        }
        let stencil = &self.stencil.as_ref().expect("stencil just built").1;
        if self
            .sensor_stencil
            .as_ref()
            .is_none_or(|(c, _)| *c != sgrid.cell_m)
        {
            self.sensor_stencil = Some((sgrid.cell_m, Stencil::new(k.h_m, sgrid.cell_m)));
        }
        let sensor_stencil = &self.sensor_stencil.as_ref().expect("stencil just built").1;
        if !rebuilt && self.sensor_mask.is_none() {
            self.sensor_mask = Some(ReachMask::new(sgrid, sensor_stencil));
        }
        let sensor_mask = self.sensor_mask.as_ref();
        // The sensors' box grown by h: a particle outside it has no sensor within h, so it skips
        // the sensor query (the kite moves, so the grid and its reach mask are rebuilt every
        // sub-step and the mask is never built in flight).
        let (s_lo, s_hi) = sx.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &x| (lo.min(x), hi.max(x)),
        );
        let (s_lo, s_hi) = (s_lo - Vec3::splat(k.h_m), s_hi + Vec3::splat(k.h_m));
        let open_sides = bf.is_some_and(|b| b.open_sides);
        let cand = Candidates {
            isa,
            grid,
            stencil,
            coords,
            pos,
            h2,
        };
        self.chunks[..n_chunks]
            .par_iter_mut()
            .zip(self.densities[..n].par_chunks_mut(CHUNK))
            .zip(self.pressure_terms[..n].par_chunks_mut(CHUNK))
            .zip(self.packed[..n].par_chunks_mut(CHUNK))
            .zip(self.side_velocities[..n].par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(ci, ((((ch, rho), pt), pk), sv))| {
                ch.nbr_start.clear();
                ch.ranges.clear();
                ch.sensor_ranges.clear();
                ch.sen_start.clear();
                ch.sen.clear();
                ch.near_sheet.clear();
                let mut len = 0usize;
                let lo = ci * CHUNK;
                for li in 0..rho.len() {
                    let xi = pos[lo + li];
                    ch.nbr_start.push(len as u32);
                    let zone = bf.map(|b| b.zone(xi));
                    let buffer = zone.is_some_and(|z| z != Zone::Interior);
                    // A buffer particle keeps no list unless the sheet's hiding or an open side
                    // reads it below.
                    let no_list = buffer && !hide && !(open_sides && zone == Some(Zone::Lateral));
                    // Sum of (h^2 - r^2)^3 over the particles within h (5.4; itself included).
                    let mut sum_w = if no_list {
                        cand.density_sum(xi, &mut ch.scratch, &mut ch.ranges)
                    } else {
                        cand.neighbours(xi, &mut ch.nbr, &mut len, &mut ch.ranges)
                    };
                    ch.sen_start.push(ch.sen.len() as u32);
                    let sen = &mut ch.sen;
                    let mut sum_s = 0.0;
                    let (mut nearest, mut nearest_r2) = (u32::MAX, f32::INFINITY);
                    let near_sensors = xi.cmpge(s_lo).all() && xi.cmple(s_hi).all();
                    let sensor_ranges =
                        if near_sensors && sensor_mask.is_none_or(|m| m.may_find(xi)) {
                            ch.sensor_ranges.ranges_for(sgrid, sensor_stencil, xi)
                        } else {
                            &[]
                        };
                    for &(s, e) in sensor_ranges {
                        for &kk in &sgrid.sorted[s as usize..e as usize] {
                            let r2 = (xi - sx[kk as usize]).length_squared();
                            if r2 < h2 {
                                sen.push(kk);
                                sum_s += vol[kk as usize] * k.poly6_r2(r2);
                                if r2 < nearest_r2 {
                                    (nearest, nearest_r2) = (kk, r2);
                                }
                            }
                        }
                    }
                    ch.near_sheet.push(nearest != u32::MAX);
                    if hide && nearest != u32::MAX {
                        // The sheet hides the particles on its other face: a neighbour whose
                        // line from this particle meets the nearest sensor's plane within a
                        // sensor's patch leaves the list and the density.
                        let (sk, nk) = (sx[nearest as usize], sn0[nearest as usize]);
                        let di = (xi - sk).dot(nk);
                        let start = ch.nbr_start[li] as usize;
                        let my_sen = &sen[ch.sen_start[li] as usize..];
                        let mut w = start;
                        for q in start..len {
                            let j = ch.nbr[q];
                            let xj = pos[j as usize];
                            let dj = (xj - sk).dot(nk);
                            let hidden = di * dj < 0.0 && {
                                let xc = xi + (xj - xi) * (di / (di - dj));
                                my_sen.iter().any(|&kk| {
                                    let pr = patch[kk as usize];
                                    (xc - sx[kk as usize]).length_squared() <= pr * pr
                                })
                            };
                            if hidden {
                                let d2 = h2 - (xj - xi).length_squared();
                                sum_w -= d2 * d2 * d2;
                            } else {
                                ch.nbr[w] = j;
                                w += 1;
                            }
                        }
                        len = w;
                    }
                    let mut r = m * k.poly6_alpha1 * sum_w + rho0 * sum_s;
                    if buffer {
                        // A buffer particle moves as its face prescribes and feels no pair
                        // force (its list is dropped), but pushes back on the interior where it
                        // is compressed; where it is short of neighbours (the box's outer face)
                        // it stands at the ambient pressure, so the faces do not pull.
                        let start = ch.nbr_start[li] as usize;
                        if zone == Some(Zone::Lateral) && bf.is_some_and(|b| b.open_sides) {
                            // An open side: the velocity of its neighbours (zero gradient
                            // across the face), weighted by the kernel.
                            let (mut wsum, mut vsum) = (0.0f32, Vec3::ZERO);
                            for &j in &ch.nbr[start..len] {
                                let w = k.poly6_r2((pos[j as usize] - xi).length_squared());
                                wsum += w;
                                vsum += vel[j as usize] * w;
                            }
                            sv[li] = if wsum > 0.0 {
                                vsum / wsum
                            } else {
                                vel[lo + li]
                            };
                        }
                        len = start;
                        ch.sen.truncate(ch.sen_start[li] as usize);
                        r = r.max(rho0);
                    }
                    let p = eos.pressure(r);
                    rho[li] = r;
                    // The jet clamps at zero (a free jet cannot pull); the box adds its
                    // background pressure and keeps the sign.
                    pt[li] = match bf {
                        Some(b) => (p + b.background_pa) / (r * r),
                        None => p.max(0.0) / (r * r),
                    };
                    pk[li].rho = rho[li];
                    pk[li].pt = pt[li];
                }
                ch.nbr_start.push(len as u32);
                ch.sen_start.push(ch.sen.len() as u32);
            });
    }

    /// The constants of the pair forces.
    pub(super) fn pair_consts(&self) -> PairConsts {
        let k = &self.kernels;
        // Monaghan's Pi_ij = -nu (v_ij . x_ij) / (|x_ij|^2 + eps h^2), nu = 2 alpha h c / (rho_i + rho_j).
        let av = 2.0 * self.params.artificial_viscosity * k.h_m * self.params.sound_speed_m_s;
        PairConsts {
            h: k.h_m,
            spiky_c: k.spiky_grad_c,
            visc_c: k.visc_lap_c,
            m: self.mass_kg,
            av,
            av_eps: 0.01 * k.h2,
        }
    }

    /// Accelerations from pressure (5.5), viscosity (5.6) and the sensors (5.15, 5.17); the
    /// sensors' reactions (5.16, 5.19) are recorded per chunk.
    pub(super) fn forces(&mut self, sensors: &SensorSet, stats: &mut StepStats) {
        let n = self.n_active;
        let k = self.kernels;
        let m = self.mass_kg;
        let mu = self.params.viscosity;
        let g = self.gravity;
        let coupling = Coupling::new(&self.params, self.rest_density);
        let rho0 = self.rest_density;
        let pk = &self.packed;
        let sx = &self.sensor_x0;
        let sv = &sensors.velocities;
        let sn = &sensors.normals;
        let vol = &sensors.volumes;
        let pc = self.pair_consts();
        let isa = self.isa;
        let n_chunks = n.div_ceil(CHUNK);
        let background_pa = self.box_frame.map_or(0.0, |b| b.background_pa);
        let push_background = self.box_frame.is_some() && self.params.sensor_push_background;
        self.accels[..n]
            .par_chunks_mut(CHUNK)
            .zip(self.chunks[..n_chunks].par_iter_mut())
            .enumerate()
            .for_each(|(ci, (acc, ch))| {
                ch.sensor_forces.clear();
                ch.wind_from_sensors = [0.0; 3];
                let mut max_a = 0.0f32;
                let mut max_app = 0.0f32;
                let mut max_rel = 0.0f32;
                for (li, acc_i) in acc.iter_mut().enumerate() {
                    let i = ci * CHUNK + li;
                    let Packed {
                        x: xi,
                        rho: rhoi,
                        v: vi,
                        pt: pti,
                    } = pk[i];
                    let list = &ch.nbr[ch.nbr_start[li] as usize..ch.nbr_start[li + 1] as usize];
                    if list.is_empty() {
                        // A buffer particle of the box (every other lists itself).
                        *acc_i = Vec3::ZERO;
                        continue;
                    }
                    // The sensors feel the gauge pressure (the box's may be negative).
                    let pt_gauge = pti - background_pa / (rhoi * rhoi);
                    let (mut a, visc, app) = pair_forces(isa, pk, i, list, &pc);
                    max_app = max_app.max(app);
                    a += visc * (mu / rhoi);
                    let mut f_s = Vec3::ZERO;
                    let mut f_push = Vec3::ZERO;
                    for &s in &ch.sen[ch.sen_start[li] as usize..ch.sen_start[li + 1] as usize] {
                        let su = s as usize;
                        let r = xi - sx[su];
                        let len = r.length();
                        max_rel = max_rel.max((vi - sv[su]).length());
                        let f = coupling.force_on_wind(
                            &k,
                            r,
                            len,
                            vi - sv[su],
                            sn[su],
                            rho0 * vol[su],
                            m,
                            rhoi,
                            pt_gauge,
                        );
                        f_s += f;
                        ch.sensor_forces.push((s, -f));
                        if push_background {
                            // The particle is pushed with the pressure its fluid neighbours push
                            // it with (background included), so it stands in equilibrium at the
                            // sheet; the sheet feels the gauge part (above).
                            let extra = coupling.sensor_pressure_on_wind(
                                &k,
                                r,
                                len,
                                sn[su],
                                rho0 * vol[su],
                                m,
                                background_pa / (rhoi * rhoi),
                            );
                            f_push += extra;
                        }
                    }
                    for c in 0..3 {
                        ch.wind_from_sensors[c] += f_s[c] as f64;
                    }
                    a += (f_s + f_push) / m;
                    max_a = max_a.max(a.length());
                    *acc_i = a + g;
                }
                ch.max_accel = max_a;
                ch.max_approach = max_app;
                ch.max_sensor_rel = max_rel;
            });
        for c in &self.chunks[..n_chunks] {
            stats.neighbour_pairs +=
                (c.nbr_start[c.nbr_start.len() - 1] as usize - (c.nbr_start.len() - 1)) as u64;
            stats.sensor_pairs += c.sen.len() as u64;
        }
    }

    /// Symplectic Euler, then the distance check against the sensor sheet (5.2): a particle that
    /// would pass a sensor's plane within its patch stops on its own side, with its normal velocity
    /// relative to the sensor removed; that momentum goes to the sensor.
    ///
    /// The check is swept: `crossing` tests where the particle meets the plane, and the sensors
    /// looked up around the end point are all those within the particle's move plus the largest
    /// sensor move and patch, which holds every sensor whose patch the particle can pass through
    /// during the sub-step, however long the move.
    pub(super) fn integrate(&mut self, dts: f32, sensors: &SensorSet) {
        let n = self.n_active;
        let n_chunks = n.div_ceil(CHUNK);
        if self
            .sensor_grid
            .build_unless_same(&self.sensor_x1, self.kernels.h_m)
        {
            self.sensor_mask = None;
        }
        let sv = &sensors.velocities;
        let patch = &sensors.patch_radius_m;
        let reach = patch.iter().copied().fold(0.0f32, f32::max)
            + dts * sv.iter().map(|v| v.length()).fold(0.0f32, f32::max);
        let advance = Advance {
            dts,
            accels: &self.accels,
            side_velocities: &self.side_velocities,
            inflow: self.inflow,
            box_frame: self.box_frame,
            wind_now: self.wind_now,
            sheet: Sheet {
                grid: &self.sensor_grid,
                x0: &self.sensor_x0,
                x1: &self.sensor_x1,
                n0: &self.sensor_n0,
                n1: &self.sensor_n1,
                velocities: sv,
                patch,
                reach,
                h_m: self.kernels.h_m,
                mass_kg: self.mass_kg,
                offset: 1e-3 * self.params.spacing_m,
            },
        };
        self.positions[..n]
            .par_chunks_mut(CHUNK)
            .zip(self.velocities[..n].par_chunks_mut(CHUNK))
            .zip(self.chunks[..n_chunks].par_iter_mut())
            .enumerate()
            .for_each(|(ci, ((xs, vs), ch))| advance.chunk(ci * CHUNK, xs, vs, ch));
    }
}

/// One sub-step's move of the particles (`SphWind::integrate`): the sub-step, s, the particles'
/// accelerations, the inflow buffer (direction, end along it, wind speed: its particles move at
/// the wind's speed) and the sensor sheet they must not cross.
struct Advance<'a> {
    dts: f32,
    accels: &'a [Vec3],
    /// The box's open sides: the velocity each lateral buffer particle takes (`search`).
    side_velocities: &'a [Vec3],
    inflow: Option<(Vec3, f32, Vec3)>,
    /// The box's zones and the ambient wind its inflow and lateral buffers move with.
    box_frame: Option<BoxFrame>,
    wind_now: Option<WindAtTime>,
    sheet: Sheet<'a>,
}

impl Advance<'_> {
    /// Moves the chunk of particles `first..first + xs.len()` and records in `ch` what the sheet
    /// stopped.
    fn chunk(&self, first: usize, xs: &mut [Vec3], vs: &mut [Vec3], ch: &mut Chunk) {
        ch.impulses.clear();
        ch.wind_impulse = [0.0; 3];
        ch.collisions = 0;
        ch.crossings = 0;
        for (li, (x, v)) in xs.iter_mut().zip(vs.iter_mut()).enumerate() {
            (*x, *v) = self.particle(first + li, li, *x, *v, ch);
        }
    }

    /// Position and velocity of particle `i` (at `x0`, moving at `v0`) after the sub-step;
    /// `li`: its index in its chunk `ch`.
    fn particle(&self, i: usize, li: usize, x0: Vec3, v0: Vec3, ch: &mut Chunk) -> (Vec3, Vec3) {
        let mut v = match (self.inflow, self.box_frame) {
            (Some((u, s_end, v_amb)), _) if x0.dot(u) < s_end => v_amb,
            (_, Some(b)) => match b.zone(x0) {
                Zone::Interior => v0 + self.accels[i] * self.dts,
                Zone::Lateral if b.open_sides => self.side_velocities[i],
                Zone::Inflow | Zone::Lateral | Zone::Outflow => self
                    .wind_now
                    .expect("the box's step sets the wind")
                    .velocity_at(x0),
            },
            _ => v0 + self.accels[i] * self.dts,
        };
        let mut x1 = x0 + v * self.dts;
        let sheet = &self.sheet;
        // A crossing passes within a patch of a sensor, so it needs a sensor within the patch
        // plus both moves (`reach` + |x1 - x0|) of x0 at the start; a particle with none within h
        // there (the search's finding) is skipped when that is under h, with a margin for
        // rounding: the check would find nothing.
        let far = !ch.near_sheet[li] && sheet.reach + (x1 - x0).length() < 0.99 * sheet.h_m;
        if !sheet.grid.is_empty() && !far {
            // A move the sheet did not stop was just checked; a stopped one is checked again.
            let crossed = sheet.stop(x0, &mut x1, &mut v, ch) && sheet.any_crossing(x0, x1);
            ch.crossings += crossed as u64;
        }
        (x1, v)
    }
}

/// The sensor sheet of one sub-step as the distance check (5.2) sees it: the grid of the sensors
/// at the end of the sub-step, their positions and normals at its start and end, their velocities
/// and patch radii, how far from a move's end a sensor whose patch the move passes can lie beyond
/// the move's length, the wind particles' mass and the offset at which a stopped particle is put
/// back.
struct Sheet<'a> {
    grid: &'a NeighbourGrid,
    x0: &'a [Vec3],
    x1: &'a [Vec3],
    n0: &'a [Vec3],
    n1: &'a [Vec3],
    velocities: &'a [Vec3],
    patch: &'a [f32],
    reach: f32,
    /// The kernel support, m: the search found the sensors within it of each particle.
    h_m: f32,
    mass_kg: f32,
    offset: f32,
}

impl Sheet<'_> {
    /// Stops a particle that moves from `x0` to `*x1` at `*v` where it would cross the sheet,
    /// removes its normal velocity relative to the sensor and records the impulse in `ch`; returns
    /// whether it did.
    fn stop(&self, x0: Vec3, x1: &mut Vec3, v: &mut Vec3, ch: &mut Chunk) -> bool {
        let mut corrected = false;
        // Up to three passes: a correction against one sensor may meet another's plane.
        for _ in 0..3 {
            let Some((k, (d0, d1))) = self.first_crossing(x0, *x1) else {
                break;
            };
            let nk = self.n1[k];
            *x1 += (self.offset.copysign(d0) - d1) * nk;
            let vn = (*v - self.velocities[k]).dot(nk);
            if vn * d0 < 0.0 {
                let dv = -vn * nk;
                *v += dv;
                ch.impulses.push((k as u32, -self.mass_kg * dv));
                for c in 0..3 {
                    ch.wind_impulse[c] += (self.mass_kg * dv[c]) as f64;
                }
            }
            ch.collisions += 1;
            corrected = true;
        }
        corrected
    }

    /// The first sensor (in grid order) whose patch the move from `x0` to `x1` passes through,
    /// with the signed distances [`crossing`] returns.
    fn first_crossing(&self, x0: Vec3, x1: Vec3) -> Option<(usize, (f32, f32))> {
        let mut hit = None;
        self.grid
            .for_each_range(x1, self.reach + (x1 - x0).length(), |s, e| {
                for &k in &self.grid.sorted[s..e] {
                    let k = k as usize;
                    if hit.is_none() {
                        hit = self.crossing(k, x0, x1).map(|c| (k, c));
                    }
                }
            });
        hit
    }

    /// Whether the move from `x0` to `x1` passes through any sensor's patch.
    fn any_crossing(&self, x0: Vec3, x1: Vec3) -> bool {
        let mut crossed = false;
        self.grid
            .for_each_range(x1, self.reach + (x1 - x0).length(), |s, e| {
                for &k in &self.grid.sorted[s..e] {
                    crossed |= self.crossing(k as usize, x0, x1).is_some();
                }
            });
        crossed
    }

    /// [`crossing`] of the move from `x0` to `x1` against sensor `k`.
    fn crossing(&self, k: usize, x0: Vec3, x1: Vec3) -> Option<(f32, f32)> {
        crossing(
            x0,
            x1,
            self.x0[k],
            self.x1[k],
            self.n0[k],
            self.n1[k],
            self.patch[k],
        )
    }
}
