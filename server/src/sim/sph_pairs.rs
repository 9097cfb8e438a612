//! The two pair loops of the SPH wind step (thesis 5.1): the candidate test with the density
//! (eq. 5.4) and the pair forces (pressure 5.5 in its symmetric form, Monaghan's artificial
//! viscosity, viscosity 5.6), each as a scalar loop and, on x86-64 with AVX2 and FMA, as an
//! 8-wide loop chosen at run time ([`PairIsa::detect`]); with AVX-512F the candidate test runs
//! 16 wide.
//!
//! After the counting sort the particle arrays are in cell order, so a stencil row of cells is a
//! contiguous run of particles: [`neighbours`] tests eight of them per instruction from the
//! struct-of-arrays coordinates and appends those within h to the neighbour list (a compress by a
//! permutation table). [`pair_forces`] loads eight neighbours' 32-byte [`Packed`] records and
//! transposes them into eight lanes of position, density, velocity and p / rho^2.
//!
//! The SIMD and scalar paths sum in different orders (eight partial sums, fused multiply-adds,
//! and the SIMD path's grid cells of h rather than h/2 order the particles differently), so their
//! results differ by float rounding: after one step 8e-7 of rho_0 on a density and 5e-6 m/s on a
//! speed, after 0.25 s 2e-4 of the plate's force (`tests/sph.rs`). Each path is deterministic, and
//! the choice is made once per process (`SphWind::isa`), so 1 and 2 threads on one machine take
//! the same path and give the same state bit for bit.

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

/// Instruction set of the pair loops.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairIsa {
    Scalar,
    /// AVX2 with FMA, 8 lanes of f32.
    Avx2,
    /// AVX-512F for the candidate test (16 lanes, a native compress); the pair forces as `Avx2`.
    Avx512,
}

impl PairIsa {
    /// The widest path this CPU runs.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            if is_x86_feature_detected!("avx512f") {
                return Self::Avx512;
            }
            return Self::Avx2;
        }
        Self::Scalar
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

/// The candidate ranges of the last particle searched and their [`NeighbourGrid::stencil_key`]:
/// the next particle of the same cell (they come in cell order) reuses them.
#[derive(Debug, Default)]
pub(super) struct RangeCache {
    key: Option<[i32; 4]>,
    ranges: Vec<(u32, u32)>,
}

impl RangeCache {
    /// Forgets the ranges (the grid was rebuilt).
    pub fn clear(&mut self) {
        self.key = None;
        self.ranges.clear();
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

/// Appends to `nbr` (from `*len`) every particle within h of `xi` among the cells `stencil`
/// reaches (the particle itself included), and returns the sum of (h^2 - r^2)^3 over them (eq.
/// 5.4 without its constant). `grid` must index the particles in the order of `pos` and `c`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn neighbours(
    isa: PairIsa,
    grid: &NeighbourGrid,
    stencil: &Stencil,
    c: &Coords,
    pos: &[Vec3],
    xi: Vec3,
    h2: f32,
    nbr: &mut Vec<u32>,
    len: &mut usize,
    cache: &mut RangeCache,
) -> f32 {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Avx2` is only chosen when the CPU has AVX2 and FMA (`PairIsa::detect`); the
        // coordinates hold every particle of `grid` plus `PAD` entries.
        PairIsa::Avx2 => unsafe { avx2::neighbours(grid, stencil, c, xi, h2, nbr, len, cache) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Avx512` is only chosen when the CPU has AVX-512F (`PairIsa::detect`, or a
        // caller that checked `available`); loads are masked to the ranges.
        PairIsa::Avx512 => unsafe { avx512::neighbours(grid, stencil, c, xi, h2, nbr, len, cache) },
        _ => {
            let _ = cache;
            let mut sum_w = 0.0f32;
            let mut n = *len;
            grid.for_each_range_stencil(xi, stencil, |s, e| {
                if nbr.len() < n + (e - s) {
                    nbr.resize(n + (e - s) + 1024, 0);
                }
                // Branch-free: every candidate is stored, and the fill `n` advances only past
                // those within h.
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
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Avx2` is only chosen when the CPU has AVX2 and FMA (`PairIsa::detect`); the
        // loads stay in `pk` (`avx2::pair_forces` clamps the ids, and `i` is bounds-checked).
        PairIsa::Avx2 | PairIsa::Avx512 => unsafe { avx2::pair_forces(pk, i, list, k) },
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
mod avx2 {
    use super::{Coords, NeighbourGrid, Packed, PairConsts, RangeCache, Stencil, PAD};
    use core::arch::x86_64::*;
    use glam::Vec3;

    /// For each 8-bit lane mask, the lanes it keeps, packed to the front (a compress).
    static COMPRESS: [[u32; 8]; 256] = {
        let mut t = [[0u32; 8]; 256];
        let mut m = 0;
        while m < 256 {
            let (mut k, mut b) = (0, 0);
            while b < 8 {
                if m & (1 << b) != 0 {
                    t[m][k] = b as u32;
                    k += 1;
                }
                b += 1;
            }
            m += 1;
        }
        t
    };

    #[inline(always)]
    unsafe fn hsum(v: __m256) -> f32 {
        let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        let s = _mm_add_ss(s, _mm_shuffle_ps(s, s, 1));
        _mm_cvtss_f32(s)
    }

    #[inline(always)]
    unsafe fn hmax(v: __m256) -> f32 {
        let s = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
        let s = _mm_max_ps(s, _mm_movehl_ps(s, s));
        let s = _mm_max_ss(s, _mm_shuffle_ps(s, s, 1));
        _mm_cvtss_f32(s)
    }

    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn neighbours(
        grid: &NeighbourGrid,
        stencil: &Stencil,
        c: &Coords,
        xi: Vec3,
        h2: f32,
        nbr: &mut Vec<u32>,
        len: &mut usize,
        cache: &mut RangeCache,
    ) -> f32 {
        assert!(
            c.x.len() >= grid.len() + PAD && c.y.len() == c.x.len() && c.z.len() == c.x.len(),
            "coordinates must cover the grid's particles and the padding"
        );
        let key = grid.stencil_key(xi, stencil);
        if key.is_none() || key != cache.key {
            cache.ranges.clear();
            let r = &mut cache.ranges;
            grid.for_each_range_stencil(xi, stencil, |s, e| r.push((s as u32, e as u32)));
            cache.key = key;
        }
        let (px, py, pz) = (c.x.as_ptr(), c.y.as_ptr(), c.z.as_ptr());
        let (xx, xy, xz) = (
            _mm256_set1_ps(xi.x),
            _mm256_set1_ps(xi.y),
            _mm256_set1_ps(xi.z),
        );
        let h2v = _mm256_set1_ps(h2);
        let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let mut acc = _mm256_setzero_ps();
        let mut n = *len;
        for &(s, e) in &cache.ranges {
            let (s, e) = (s as usize, e as usize);
            if nbr.len() < n + (e - s) + PAD {
                nbr.resize(n + (e - s) + PAD + 1024, 0);
            }
            let out = nbr.as_mut_ptr();
            let mut j = s;
            while j < e {
                let dx = _mm256_sub_ps(xx, _mm256_loadu_ps(px.add(j)));
                let dy = _mm256_sub_ps(xy, _mm256_loadu_ps(py.add(j)));
                let dz = _mm256_sub_ps(xz, _mm256_loadu_ps(pz.add(j)));
                let r2 = _mm256_fmadd_ps(dx, dx, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dz, dz)));
                // Lanes past `e` (the next row's particles or the padding) are masked out.
                let live = _mm256_cmpgt_epi32(_mm256_set1_epi32((e - j) as i32), lanes);
                let inside = _mm256_and_ps(
                    _mm256_cmp_ps(r2, h2v, _CMP_LT_OQ),
                    _mm256_castsi256_ps(live),
                );
                let q = _mm256_and_ps(_mm256_sub_ps(h2v, r2), inside);
                acc = _mm256_fmadd_ps(_mm256_mul_ps(q, q), q, acc);
                let mask = _mm256_movemask_ps(inside) as usize;
                let perm = _mm256_loadu_si256(COMPRESS[mask].as_ptr() as *const __m256i);
                let ids = _mm256_add_epi32(_mm256_set1_epi32(j as i32), lanes);
                _mm256_storeu_si256(
                    out.add(n) as *mut __m256i,
                    _mm256_permutevar8x32_epi32(ids, perm),
                );
                n += mask.count_ones() as usize;
                j += 8;
            }
        }
        *len = n;
        hsum(acc)
    }

    /// Eight 8-float rows into eight 8-lane columns.
    #[inline(always)]
    unsafe fn transpose(r: [__m256; 8]) -> [__m256; 8] {
        let t0 = _mm256_unpacklo_ps(r[0], r[1]);
        let t1 = _mm256_unpackhi_ps(r[0], r[1]);
        let t2 = _mm256_unpacklo_ps(r[2], r[3]);
        let t3 = _mm256_unpackhi_ps(r[2], r[3]);
        let t4 = _mm256_unpacklo_ps(r[4], r[5]);
        let t5 = _mm256_unpackhi_ps(r[4], r[5]);
        let t6 = _mm256_unpacklo_ps(r[6], r[7]);
        let t7 = _mm256_unpackhi_ps(r[6], r[7]);
        let u0 = _mm256_shuffle_ps(t0, t2, 0x44);
        let u1 = _mm256_shuffle_ps(t0, t2, 0xEE);
        let u2 = _mm256_shuffle_ps(t1, t3, 0x44);
        let u3 = _mm256_shuffle_ps(t1, t3, 0xEE);
        let u4 = _mm256_shuffle_ps(t4, t6, 0x44);
        let u5 = _mm256_shuffle_ps(t4, t6, 0xEE);
        let u6 = _mm256_shuffle_ps(t5, t7, 0x44);
        let u7 = _mm256_shuffle_ps(t5, t7, 0xEE);
        [
            _mm256_permute2f128_ps(u0, u4, 0x20),
            _mm256_permute2f128_ps(u1, u5, 0x20),
            _mm256_permute2f128_ps(u2, u6, 0x20),
            _mm256_permute2f128_ps(u3, u7, 0x20),
            _mm256_permute2f128_ps(u0, u4, 0x31),
            _mm256_permute2f128_ps(u1, u5, 0x31),
            _mm256_permute2f128_ps(u2, u6, 0x31),
            _mm256_permute2f128_ps(u3, u7, 0x31),
        ]
    }

    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn pair_forces(
        pk: &[Packed],
        i: usize,
        list: &[u32],
        k: &PairConsts,
    ) -> (Vec3, Vec3, f32) {
        let me = pk[i];
        // Ids are clamped into `pk` (a no-op for the lists the search builds, which index it), so
        // no load can leave the array whatever `list` holds.
        let last = pk.len() as u32 - 1;
        let base = pk.as_ptr() as *const f32;
        let set = _mm256_set1_ps;
        let (xix, xiy, xiz) = (set(me.x.x), set(me.x.y), set(me.x.z));
        let (vix, viy, viz) = (set(me.v.x), set(me.v.y), set(me.v.z));
        let (rhoi, pti) = (set(me.rho), set(me.pt));
        let (h, spiky_c, visc_m) = (set(k.h), set(k.spiky_c), set(k.visc_c * k.m));
        let (m, av, av_eps) = (set(k.m), set(k.av), set(k.av_eps));
        let (zero, one, tiny) = (_mm256_setzero_ps(), set(1.0), set(1e-9));
        let (mut ax, mut ay, mut az) = (zero, zero, zero);
        let (mut wx, mut wy, mut wz) = (zero, zero, zero);
        let mut max_app = zero;
        let mut idx = [i as u32; 8];
        for group in list.chunks(8) {
            // The tail is padded with the particle itself, which adds exactly zero (r = 0 and
            // v_ij = 0).
            for (d, &j) in idx.iter_mut().zip(group) {
                *d = j.min(last);
            }
            idx[group.len()..].fill(i as u32);
            let rows = [
                _mm256_load_ps(base.add(8 * idx[0] as usize)),
                _mm256_load_ps(base.add(8 * idx[1] as usize)),
                _mm256_load_ps(base.add(8 * idx[2] as usize)),
                _mm256_load_ps(base.add(8 * idx[3] as usize)),
                _mm256_load_ps(base.add(8 * idx[4] as usize)),
                _mm256_load_ps(base.add(8 * idx[5] as usize)),
                _mm256_load_ps(base.add(8 * idx[6] as usize)),
                _mm256_load_ps(base.add(8 * idx[7] as usize)),
            ];
            let [xj, yj, zj, rhoj, vxj, vyj, vzj, ptj] = transpose(rows);
            let rx = _mm256_sub_ps(xix, xj);
            let ry = _mm256_sub_ps(xiy, yj);
            let rz = _mm256_sub_ps(xiz, zj);
            let r2 = _mm256_fmadd_ps(rx, rx, _mm256_fmadd_ps(ry, ry, _mm256_mul_ps(rz, rz)));
            let len = _mm256_sqrt_ps(r2);
            let inv_len = _mm256_and_ps(
                _mm256_div_ps(one, len),
                _mm256_cmp_ps(len, tiny, _CMP_GT_OQ),
            );
            let d = _mm256_max_ps(_mm256_sub_ps(h, len), zero);
            let dvx = _mm256_sub_ps(vix, vxj);
            let dvy = _mm256_sub_ps(viy, vyj);
            let dvz = _mm256_sub_ps(viz, vzj);
            let vx = _mm256_fmadd_ps(dvx, rx, _mm256_fmadd_ps(dvy, ry, _mm256_mul_ps(dvz, rz)));
            let approach = _mm256_min_ps(vx, zero);
            max_app = _mm256_max_ps(
                max_app,
                _mm256_mul_ps(_mm256_sub_ps(zero, approach), inv_len),
            );
            // pi = -av approach / ((rho_i + rho_j) (r^2 + eps h^2)), Monaghan 1992.
            let pi = _mm256_div_ps(
                _mm256_mul_ps(av, _mm256_sub_ps(zero, approach)),
                _mm256_mul_ps(_mm256_add_ps(rhoi, rhoj), _mm256_add_ps(r2, av_eps)),
            );
            // Spiky gradient times -m (p_i/rho_i^2 + p_j/rho_j^2 + pi) (eq. 5.5).
            let coef = _mm256_mul_ps(
                _mm256_mul_ps(_mm256_mul_ps(spiky_c, _mm256_mul_ps(d, d)), inv_len),
                _mm256_mul_ps(m, _mm256_add_ps(_mm256_add_ps(pti, ptj), pi)),
            );
            ax = _mm256_fnmadd_ps(rx, coef, ax);
            ay = _mm256_fnmadd_ps(ry, coef, ay);
            az = _mm256_fnmadd_ps(rz, coef, az);
            // Viscosity (5.6): m / rho_j * 45 / (pi h^6) (h - r) (v_j - v_i).
            let w = _mm256_div_ps(_mm256_mul_ps(visc_m, d), rhoj);
            wx = _mm256_fnmadd_ps(dvx, w, wx);
            wy = _mm256_fnmadd_ps(dvy, w, wy);
            wz = _mm256_fnmadd_ps(dvz, w, wz);
        }
        (
            Vec3::new(hsum(ax), hsum(ay), hsum(az)),
            Vec3::new(hsum(wx), hsum(wy), hsum(wz)),
            hmax(max_app),
        )
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::{Coords, NeighbourGrid, RangeCache, Stencil};
    use core::arch::x86_64::*;
    use glam::Vec3;

    /// As `avx2::neighbours`, 16 candidates at a time: a row of cells of h holds about 24, two
    /// passes rather than three.
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn neighbours(
        grid: &NeighbourGrid,
        stencil: &Stencil,
        c: &Coords,
        xi: Vec3,
        h2: f32,
        nbr: &mut Vec<u32>,
        len: &mut usize,
        cache: &mut RangeCache,
    ) -> f32 {
        assert!(
            c.x.len() >= grid.len() && c.y.len() == c.x.len() && c.z.len() == c.x.len(),
            "coordinates must cover the grid's particles"
        );
        let key = grid.stencil_key(xi, stencil);
        if key.is_none() || key != cache.key {
            cache.ranges.clear();
            let r = &mut cache.ranges;
            grid.for_each_range_stencil(xi, stencil, |s, e| r.push((s as u32, e as u32)));
            cache.key = key;
        }
        let (px, py, pz) = (c.x.as_ptr(), c.y.as_ptr(), c.z.as_ptr());
        let (xx, xy, xz) = (
            _mm512_set1_ps(xi.x),
            _mm512_set1_ps(xi.y),
            _mm512_set1_ps(xi.z),
        );
        let h2v = _mm512_set1_ps(h2);
        let lanes = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let mut acc = _mm512_setzero_ps();
        let mut n = *len;
        for &(s, e) in &cache.ranges {
            let (s, e) = (s as usize, e as usize);
            if nbr.len() < n + (e - s) + 16 {
                nbr.resize(n + (e - s) + 16 + 1024, 0);
            }
            let out = nbr.as_mut_ptr();
            let mut j = s;
            while j < e {
                let rem = e - j;
                // Lanes past `e` are neither loaded nor kept.
                let live: __mmask16 = if rem >= 16 { 0xffff } else { (1u16 << rem) - 1 };
                let dx = _mm512_sub_ps(xx, _mm512_maskz_loadu_ps(live, px.add(j)));
                let dy = _mm512_sub_ps(xy, _mm512_maskz_loadu_ps(live, py.add(j)));
                let dz = _mm512_sub_ps(xz, _mm512_maskz_loadu_ps(live, pz.add(j)));
                let r2 = _mm512_fmadd_ps(dx, dx, _mm512_fmadd_ps(dy, dy, _mm512_mul_ps(dz, dz)));
                let inside = _mm512_mask_cmp_ps_mask(live, r2, h2v, _CMP_LT_OQ);
                let q = _mm512_maskz_sub_ps(inside, h2v, r2);
                acc = _mm512_fmadd_ps(_mm512_mul_ps(q, q), q, acc);
                let ids = _mm512_add_epi32(_mm512_set1_epi32(j as i32), lanes);
                _mm512_storeu_si512(
                    out.add(n) as *mut __m512i,
                    _mm512_maskz_compress_epi32(inside, ids),
                );
                n += inside.count_ones() as usize;
                j += 16;
            }
        }
        *len = n;
        _mm512_reduce_add_ps(acc)
    }
}
