//! The two pair loops of the SPH wind step (thesis 5.1): the candidate test with the density
//! (eq. 5.4) and the pair forces (pressure 5.5 in its symmetric form, Monaghan's artificial
//! viscosity, viscosity 5.6), each as a scalar loop and, on x86-64 with AVX2 and FMA, as an
//! 8-wide loop chosen at run time ([`PairIsa::best`]); with AVX-512F the candidate test runs
//! 16 wide.
//!
//! After the counting sort the particle arrays are in cell order, so a stencil row of cells is a
//! contiguous run of particles: [`Candidates::neighbours`] tests eight of them per instruction
//! from the struct-of-arrays coordinates and appends those within h to the neighbour list (a
//! compress by a permutation table). [`pair_forces`] loads eight neighbours' 32-byte [`Packed`]
//! records and transposes them into eight lanes of position, density, velocity and p / rho^2.
//!
//! The SIMD and scalar paths round differently (fused multiply-adds, eight or sixteen partial
//! sums), so their results differ by float rounding. Called on the same particles of the thesis'
//! stream past a plate (the tests here), the SIMD loops find the scalar one's neighbour lists (but
//! for a candidate whose r^2 lies within 1e-6 of h^2, which the fused r^2 may round to the other
//! side) and give, within 2e-6 (measured: up to 4e-7): its density sum, relative; its pressure
//! force and viscosity sum, of the sum of the terms' bounds, each term with one of its kernel's
//! h - r taken as h and v_ij . x_ij as |v_ij| |x_ij| (a rounding of r or of v_ij . x_ij moves a
//! term by that share of its bound, however small the term); its approach speed, of the largest
//! relative speed. The AVX-512 candidate test finds the AVX2 one's lists bit for bit (the same
//! fused r^2, in the same order), but not its density sum. In a run the SIMD path's grid cells of
//! h rather than h/2 also order the particles differently, and the flow grows the differences:
//! after one step 8e-7 of rho_0 on a density and 5e-6 m/s on a speed, after 0.25 s 2e-4 of the
//! plate's force (`tests/sph.rs`). Each path is deterministic, and the choice is fixed per wind
//! (`SphWind::set_isa`, the widest path by default), so 1 and 2 threads on one machine take the
//! same path and give the same state bit for bit.

use glam::Vec3;

use super::grid::{NeighbourGrid, Stencil};

/// What the force pass reads of a neighbour, in one 32-byte record so that a neighbour costs one
/// cache access (and one 8-lane load): position, density, velocity and p / rho^2.
#[derive(Debug, Default, Clone, Copy)]
#[repr(C, align(32))]
pub(super) struct Packed {
    pub x: Vec3,
    pub rho: f32,
    pub v: Vec3,
    pub pt: f32,
}

/// An instruction set the pair loops are compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    Scalar,
    /// AVX2 with FMA, 8 lanes of f32.
    Avx2,
    /// AVX-512F for the candidate test (16 lanes, a native compress); the pair forces as `Avx2`.
    Avx512,
}

impl Isa {
    /// The CPU features the loops of `self` need.
    pub fn needs(self) -> &'static str {
        match self {
            Self::Scalar => "nothing",
            Self::Avx2 => "AVX2 and FMA",
            Self::Avx512 => "AVX2, FMA and AVX-512F",
        }
    }

    /// Whether this CPU runs `self`.
    pub fn available(self) -> bool {
        match self {
            Self::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Self::Avx2 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => Self::Avx2.available() && is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

/// The instruction set of the pair loops, one this CPU runs: [`PairIsa::new`] refuses any other,
/// and the SIMD loops' `unsafe` calls rest on that. Prints (`{:?}`) as its [`Isa`].
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct PairIsa(Isa);

impl PairIsa {
    /// The portable loops, which every CPU runs.
    pub const SCALAR: Self = Self(Isa::Scalar);

    /// `isa`, if this CPU runs it.
    pub fn new(isa: Isa) -> Result<Self, IsaUnavailable> {
        if isa.available() {
            Ok(Self(isa))
        } else {
            Err(IsaUnavailable(isa))
        }
    }

    /// The widest path this CPU runs.
    pub fn best() -> Self {
        [Isa::Avx512, Isa::Avx2]
            .into_iter()
            .find_map(|isa| Self::new(isa).ok())
            .unwrap_or(Self::SCALAR)
    }

    pub fn isa(self) -> Isa {
        self.0
    }
}

impl std::fmt::Debug for PairIsa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

/// [`PairIsa::new`] of an instruction set this CPU lacks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IsaUnavailable(pub Isa);

impl std::fmt::Display for IsaUnavailable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the {:?} pair loops need {}, which this CPU lacks",
            self.0,
            self.0.needs()
        )
    }
}

impl std::error::Error for IsaUnavailable {}

/// Constants of the pair forces: support h (m), the Spiky-gradient and viscosity-Laplacian
/// constants, particle mass (kg), 2 alpha h c of the artificial viscosity and its 0.01 h^2.
#[derive(Debug, Clone, Copy)]
pub(super) struct PairConsts {
    pub h: f32,
    pub spiky_c: f32,
    pub visc_c: f32,
    pub m: f32,
    pub av: f32,
    pub av_eps: f32,
}

/// Struct-of-arrays copy of the SPH particles' positions in cell order, padded by [`PAD`] entries
/// so an 8-lane load at any particle stays inside.
#[derive(Debug, Default)]
pub(super) struct Coords {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
}

pub(super) const PAD: usize = 8;

/// Keys a [`RangeCache`] holds.
const RANGE_SLOTS: usize = 4;

/// The candidate ranges of the last [`RANGE_SLOTS`] distinct [`NeighbourGrid::stencil_key`]s
/// searched: the next particles of the same cell (they come in cell order) reuse them. More than
/// one: the points of a cell take two keys where they lie on the cell's lower face (a lattice at
/// rest, whose layers fall on the faces of cells of twice the spacing, and alternate in id order
/// within a cell), and one slot then missed on every other particle (measured: `ranges_for` 12 %
/// of the block's step). Four, not two: on the sensors' grid, whose cells are not the particles'
/// (another origin), the points of one particle cell take up to twelve keys, and two slots missed
/// on 53 % of the queries of `kitefest bench sph-block` (fluid and walls together).
#[derive(Debug, Default)]
pub(super) struct RangeCache {
    keys: [Option<[i32; 4]>; RANGE_SLOTS],
    ranges: [Vec<(u32, u32)>; RANGE_SLOTS],
    /// The slot to refill on the next miss (the oldest).
    next: usize,
}

impl RangeCache {
    /// Forgets the ranges (the grid was rebuilt).
    pub fn clear(&mut self) {
        self.keys = [None; RANGE_SLOTS];
        self.next = 0;
    }

    /// The candidate ranges of the cells `stencil` reaches from `xi`: those of an earlier query
    /// with the same key (`NeighbourGrid::stencil_key`: the same ranges in the same order), else
    /// found anew.
    pub fn ranges_for(
        &mut self,
        grid: &NeighbourGrid,
        stencil: &Stencil,
        xi: Vec3,
    ) -> &[(u32, u32)] {
        let key = grid.stencil_key(xi, stencil);
        if key.is_some() {
            if let Some(slot) = self.keys.iter().position(|&k| k == key) {
                return &self.ranges[slot];
            }
        }
        let slot = self.next;
        self.next = (slot + 1) % RANGE_SLOTS;
        let r = &mut self.ranges[slot];
        r.clear();
        grid.for_each_range_stencil(xi, stencil, |s, e| r.push((s as u32, e as u32)));
        self.keys[slot] = key;
        &self.ranges[slot]
    }
}

impl Coords {
    /// Room for `n` particles and the padding (the caller fills `..n`).
    pub fn resize(&mut self, n: usize) {
        for c in [&mut self.x, &mut self.y, &mut self.z] {
            c.resize(n + PAD, 0.0);
        }
    }
}

/// What the candidate test reads, the same for every particle of one search pass: the grid over
/// the particles (in cell order) and the stencil of the kernel support on its cells, the
/// particles' positions (`pos`, and `coords` for the SIMD loops), h^2 and the loops to run.
#[derive(Clone, Copy)]
pub(super) struct Candidates<'a> {
    pub isa: PairIsa,
    pub grid: &'a NeighbourGrid,
    pub stencil: &'a Stencil,
    pub coords: &'a Coords,
    pub pos: &'a [Vec3],
    pub h2: f32,
}

impl Candidates<'_> {
    /// Appends to `nbr` (from `*len`) every particle within h of `xi` among the cells the stencil
    /// reaches (the particle itself included), and returns the sum of (h^2 - r^2)^3 over them
    /// (eq. 5.4 without its constant). `grid` must index the particles in the order of `pos` and
    /// `coords`.
    #[inline(always)]
    pub fn neighbours(
        &self,
        xi: Vec3,
        nbr: &mut Vec<u32>,
        len: &mut usize,
        cache: &mut RangeCache,
    ) -> f32 {
        match self.isa.0 {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: a `PairIsa` of `Avx2` exists only where the CPU has AVX2 and FMA
            // (`PairIsa::new`); the coordinates hold every particle of `grid` plus `PAD` entries
            // (asserted in `avx2::neighbours`).
            Isa::Avx2 => unsafe { avx2::neighbours(self, xi, nbr, len, cache) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: a `PairIsa` of `Avx512` exists only where the CPU has AVX2, FMA and
            // AVX-512F (`PairIsa::new`); loads are masked to the ranges.
            Isa::Avx512 => unsafe { avx512::neighbours(self, xi, nbr, len, cache) },
            _ => self.neighbours_scalar(xi, nbr, len),
        }
    }

    /// The sum [`Candidates::neighbours`] returns, bit for bit, without the list: a buffer
    /// particle of the box needs its density but keeps no neighbours, and the list's compress and
    /// store were most of its candidate test. AVX-512 takes the list path (its sum is not kept
    /// apart from the compress; no machine measured here has it).
    #[inline(always)]
    pub fn density_sum(&self, xi: Vec3, scratch: &mut Vec<u32>, cache: &mut RangeCache) -> f32 {
        match self.isa.0 {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as in `neighbours`.
            Isa::Avx2 => unsafe { avx2::density_sum(self, xi, cache) },
            Isa::Scalar => {
                let (pos, h2) = (self.pos, self.h2);
                let mut sum_w = 0.0f32;
                self.grid.for_each_range_stencil(xi, self.stencil, |s, e| {
                    for xj in &pos[s..e] {
                        let q = h2 - (xi - *xj).length_squared();
                        let q = if q > 0.0 { q } else { 0.0 };
                        sum_w += q * q * q;
                    }
                });
                sum_w
            }
            _ => {
                let mut len = 0;
                self.neighbours(xi, scratch, &mut len, cache)
            }
        }
    }

    #[inline(always)]
    fn neighbours_scalar(&self, xi: Vec3, nbr: &mut Vec<u32>, len: &mut usize) -> f32 {
        let (pos, h2) = (self.pos, self.h2);
        let mut sum_w = 0.0f32;
        let mut n = *len;
        self.grid.for_each_range_stencil(xi, self.stencil, |s, e| {
            if nbr.len() < n + (e - s) {
                nbr.resize(n + (e - s) + 1024, 0);
            }
            // Branch-free: every candidate is stored, and the fill `n` advances only past those
            // within h.
            for (j, xj) in (s..e).zip(&pos[s..e]) {
                let r2 = (xi - *xj).length_squared();
                nbr[n] = j as u32;
                n += (r2 < h2) as usize;
                let q = h2 - r2;
                let q = if q > 0.0 { q } else { 0.0 };
                sum_w += q * q * q;
            }
        });
        *len = n;
        sum_w
    }
}

/// Pressure and artificial-viscosity acceleration of particle `i` from its neighbours `list`, the
/// viscosity sum of eq. 5.6 before its factor mu / rho_i, and the largest speed at which a
/// neighbour approaches, m/s. The particle itself may be in `list` (it adds exactly zero).
#[inline(always)]
pub(super) fn pair_forces(
    isa: PairIsa,
    pk: &[Packed],
    i: usize,
    list: &[u32],
    k: &PairConsts,
) -> (Vec3, Vec3, f32) {
    match isa.0 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a `PairIsa` of `Avx2` or `Avx512` exists only where the CPU has AVX2 and FMA
        // (`PairIsa::new`); the loads stay in `pk` (`avx2::pair_forces` clamps the ids, and `i` is
        // bounds-checked).
        Isa::Avx2 | Isa::Avx512 => unsafe { avx2::pair_forces(pk, i, list, k) },
        _ => pair_forces_scalar(pk, i, list, k),
    }
}

fn pair_forces_scalar(pk: &[Packed], i: usize, list: &[u32], k: &PairConsts) -> (Vec3, Vec3, f32) {
    let Packed {
        x: xi,
        rho: rhoi,
        v: vi,
        pt: pti,
    } = pk[i];
    let mut a = Vec3::ZERO;
    let mut visc = Vec3::ZERO;
    let mut max_app = 0.0f32;
    for &j in list {
        let q = pk[j as usize];
        let r = xi - q.x;
        let r2 = r.length_squared();
        let len = r2.sqrt();
        let inv_len = if len > 1e-9 { 1.0 / len } else { 0.0 };
        let d = k.h - len;
        let d = if d > 0.0 { d } else { 0.0 };
        // 5.5 in its symmetric form, -m_j (p_i/rho_i^2 + p_j/rho_j^2) grad W: the thesis prints
        // (p_i^2 + p_j^2)/(rho_i rho_j) and omits the sign.
        let vx = (vi - q.v).dot(r);
        let approach = if vx < 0.0 { vx } else { 0.0 };
        max_app = max_app.max(-approach * inv_len);
        let pi = -k.av * approach / ((rhoi + q.rho) * (r2 + k.av_eps));
        // grad W_spiky = -45 / (pi h^6) (h - r)^2 r / |r|.
        a -= r * (k.spiky_c * d * d * inv_len * (k.m * (pti + q.pt + pi)));
        // Viscosity-kernel Laplacian 45 / (pi h^6) (h - r).
        visc += (q.v - vi) * (k.m / q.rho * k.visc_c * d);
    }
    (a, visc, max_app)
}

#[cfg(target_arch = "x86_64")]
mod avx2;

#[cfg(target_arch = "x86_64")]
mod avx512;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::wind::ambient::{AmbientWind, WindParams};
    use crate::sim::wind::sph::akinci::SensorSet;
    use crate::sim::wind::sph::{SphParams, SphWind};

    #[test]
    fn only_what_the_cpu_runs_is_chosen() {
        for isa in [Isa::Scalar, Isa::Avx2, Isa::Avx512] {
            match PairIsa::new(isa) {
                Ok(p) => assert!(isa.available() && p.isa() == isa),
                Err(e) => {
                    assert!(!isa.available() && e == IsaUnavailable(isa));
                    assert!(e.to_string().contains(isa.needs()), "{e}");
                }
            }
        }
        let best = PairIsa::best();
        let widest = [Isa::Avx512, Isa::Avx2, Isa::Scalar]
            .into_iter()
            .find(|isa| isa.available());
        assert_eq!(Some(best.isa()), widest);
        assert_eq!(format!("{best:?}"), format!("{:?}", best.isa()));
    }

    /// The thesis' stream (8 m/s) past a held 0.8 x 1.2 m plate of 13 x 13 sensors after 1 s (60
    /// steps), sorted and searched once more with `isa`: the particle arrays, grid, coordinates
    /// and packed records (with the densities) as the pair loops read them mid-flow.
    fn stream(isa: PairIsa) -> SphWind {
        let centre = Vec3::new(0.0, 5.0, 0.0);
        let ambient = AmbientWind::new(WindParams {
            speed_m_s: 8.0,
            ..Default::default()
        });
        let mut wind = SphWind::new(SphParams::thesis(), 3);
        wind.set_isa(isa);
        wind.set_focus(&[centre]);
        let mut sensors = SensorSet::new();
        let dt = 1.0 / 60.0;
        for s in 0..60 {
            sensors.clear();
            for i in 0..13 {
                for j in 0..13 {
                    let z = (i as f32 + 0.5) / 13.0 * 0.8 - 0.4;
                    let y = (j as f32 + 0.5) / 13.0 * 1.2 - 0.6;
                    let x = centre + Vec3::new(0.0, y, z);
                    sensors.push(x, Vec3::ZERO, 0.002, Vec3::NEG_X, 0);
                }
            }
            wind.step(dt, &ambient, s as f32 * dt, &mut sensors);
        }
        wind.sort();
        wind.search(&sensors);
        wind
    }

    /// The pair loops of `wind`'s instruction set against the scalar ones, particle by particle,
    /// within the bounds the module doc states: the same neighbour lists (but for a candidate at
    /// r^2 within 1e-6 of h^2, which the fused r^2 may round to the other side), the density sums,
    /// pressure forces, viscosity sums and approach speeds within `TOL` of their scales. Returns
    /// the neighbour lists.
    fn against_scalar(wind: &SphWind) -> Vec<Vec<u32>> {
        const TOL: f64 = 2e-6;
        let (isa, n, h, h2) = (wind.isa, wind.n_active, wind.kernels.h_m, wind.kernels.h2);
        let simd = Candidates {
            isa,
            grid: &wind.grid,
            stencil: &wind.stencil.as_ref().expect("searched").1,
            coords: &wind.coords,
            pos: &wind.positions,
            h2,
        };
        let scalar = Candidates {
            isa: PairIsa::SCALAR,
            ..simd
        };
        let (pc, pk) = (wind.pair_consts(), &wind.packed);
        let (mut cache_a, mut cache_b) = (RangeCache::default(), RangeCache::default());
        let (mut nbr_a, mut nbr_b) = (Vec::new(), Vec::new());
        let mut lists = Vec::with_capacity(n);
        // density sum, pressure force, viscosity sum, approach speed
        let mut worst = [0f64; 4];
        let (mut boundary, mut pressured) = (0usize, 0usize);
        for (i, &xi) in wind.positions[..n].iter().enumerate() {
            let (mut len_a, mut len_b) = (0, 0);
            let w_a = simd.neighbours(xi, &mut nbr_a, &mut len_a, &mut cache_a);
            let w_b = scalar.neighbours(xi, &mut nbr_b, &mut len_b, &mut cache_b);
            let (list_a, list_b) = (&nbr_a[..len_a], &nbr_b[..len_b]);
            let alone = |a: &[u32], b: &[u32]| -> Vec<u32> {
                a.iter().filter(|j| !b.contains(j)).copied().collect()
            };
            for j in alone(list_a, list_b)
                .into_iter()
                .chain(alone(list_b, list_a))
            {
                boundary += 1;
                let xj = wind.positions[j as usize];
                let r2_over_h2 = (xi.as_dvec3() - xj.as_dvec3()).length_squared() / h2 as f64;
                assert!(
                    (r2_over_h2 - 1.0).abs() < 1e-6,
                    "particle {i}: only one path finds {j}, at r^2 / h^2 = {r2_over_h2}"
                );
            }
            let (a_a, visc_a, app_a) = pair_forces(isa, pk, i, list_a, &pc);
            let (a_b, visc_b, app_b) = pair_forces(PairIsa::SCALAR, pk, i, list_a, &pc);
            // The scales: the sums of the terms' bounds, each term with one of its kernel's
            // (h - r) taken as h and v_ij . x_ij as |v_ij| |x_ij|; the largest |v_ij|.
            let (mut scale_a, mut scale_visc, mut scale_app) = (0f32, 0f32, 0f32);
            let me = pk[i];
            for &j in list_a {
                let q = pk[j as usize];
                let len = (me.x - q.x).length();
                let d = (h - len).max(0.0);
                let v_ij = (me.v - q.v).length();
                let pi = pc.av * v_ij * len / ((me.rho + q.rho) * (len * len + pc.av_eps));
                scale_a += (pc.spiky_c * d * h * pc.m * (me.pt + q.pt + pi)).abs();
                scale_visc += (pc.m / q.rho * pc.visc_c * h * v_ij).abs();
                scale_app = scale_app.max(v_ij);
            }
            pressured += (me.pt > 0.0) as usize;
            let errors = [
                (w_a - w_b, w_b),
                ((a_a - a_b).length(), scale_a),
                ((visc_a - visc_b).length(), scale_visc),
                (app_a - app_b, scale_app),
            ];
            for (w, (e, scale)) in worst.iter_mut().zip(errors) {
                let e = if scale > 0.0 { e / scale } else { e };
                *w = w.max(e.abs() as f64);
            }
            lists.push(list_a.to_vec());
        }
        let [w, a, visc, app] = worst;
        eprintln!(
            "{isa:?} against Scalar on {n} particles ({pressured} under pressure): {boundary} \
             neighbours found by one path only; density sum {w:.1e} relative, pressure force \
             {a:.1e} and viscosity sum {visc:.1e} of their terms' bounds, approach speed \
             {app:.1e} of the largest relative speed"
        );
        assert!(
            n > 5_000 && pressured > 1_000,
            "the stream has {n} SPH particles, {pressured} under pressure"
        );
        assert!(w < TOL, "density sums differ by {w:e} relative");
        assert!(a < TOL, "pressure forces differ by {a:e} of their scale");
        assert!(
            visc < TOL,
            "viscosity sums differ by {visc:e} of their scale"
        );
        assert!(
            app < TOL,
            "approach speeds differ by {app:e} of their scale"
        );
        lists
    }

    /// A buffer particle's density from `density_sum` is the list path's sum bit for bit, on
    /// every path this CPU runs (the box's buffers take it; a differing bit would change the
    /// run).
    #[test]
    fn the_density_sum_without_a_list_is_the_list_paths_bit_for_bit() {
        for isa in [Isa::Scalar, Isa::Avx2, Isa::Avx512] {
            let Ok(isa) = PairIsa::new(isa) else {
                continue;
            };
            let wind = stream(isa);
            let cand = Candidates {
                isa,
                grid: &wind.grid,
                stencil: &wind.stencil.as_ref().expect("searched").1,
                coords: &wind.coords,
                pos: &wind.positions,
                h2: wind.kernels.h2,
            };
            let (mut cache_a, mut cache_b) = (RangeCache::default(), RangeCache::default());
            let (mut nbr, mut scratch) = (Vec::new(), Vec::new());
            let mut with_neighbours = 0;
            for &xi in &wind.positions[..wind.n_active] {
                let mut len = 0;
                let listed = cand.neighbours(xi, &mut nbr, &mut len, &mut cache_a);
                let summed = cand.density_sum(xi, &mut scratch, &mut cache_b);
                assert_eq!(listed.to_bits(), summed.to_bits(), "{isa:?} at {xi}");
                with_neighbours += (len > 1) as usize;
            }
            assert!(with_neighbours > 5_000, "{isa:?}: {with_neighbours}");
        }
    }

    #[test]
    fn avx2_pair_loops_agree_with_the_scalar_ones() {
        let isa = match PairIsa::new(Isa::Avx2) {
            Ok(isa) => isa,
            Err(e) => return eprintln!("skipped: {e}"),
        };
        against_scalar(&stream(isa));
    }

    /// And the AVX-512 candidate test finds the AVX2 one's lists bit for bit.
    #[test]
    fn avx512_pair_loops_agree_with_the_scalar_ones() {
        let isa = match PairIsa::new(Isa::Avx512) {
            Ok(isa) => isa,
            Err(e) => return eprintln!("skipped: {e}"),
        };
        let wind = stream(isa);
        let lists = against_scalar(&wind);
        let avx2 = Candidates {
            isa: PairIsa::new(Isa::Avx2).expect("AVX-512 needs AVX2"),
            grid: &wind.grid,
            stencil: &wind.stencil.as_ref().expect("searched").1,
            coords: &wind.coords,
            pos: &wind.positions,
            h2: wind.kernels.h2,
        };
        let (mut cache, mut nbr) = (RangeCache::default(), Vec::new());
        for (i, &xi) in wind.positions[..wind.n_active].iter().enumerate() {
            let mut len = 0;
            avx2.neighbours(xi, &mut nbr, &mut len, &mut cache);
            assert_eq!(nbr[..len], lists[i], "particle {i}: AVX2 and AVX-512 lists");
        }
    }
}
