//! The AVX2/FMA pair loops (8 lanes): the candidate test with the density and the pair forces.

use super::{Candidates, Packed, PairConsts, RangeCache, PAD};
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

/// For each 8-bit lane mask, the lanes it keeps.
static KEPT: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut m = 0;
    while m < 256 {
        t[m] = (m as u32).count_ones() as u8;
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
pub unsafe fn neighbours(
    cand: &Candidates,
    xi: Vec3,
    nbr: &mut Vec<u32>,
    len: &mut usize,
    cache: &mut RangeCache,
) -> f32 {
    let (grid, c, h2) = (cand.grid, cand.coords, cand.h2);
    assert!(
        c.x.len() >= grid.len() + PAD && c.y.len() == c.x.len() && c.z.len() == c.x.len(),
        "coordinates must cover the grid's particles and the padding"
    );
    let ranges = cache.ranges_for(grid, cand.stencil, xi);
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
    // The ranges come in increasing order without overlap (rows in z then y order), so they hold
    // at most the last end less the first start candidates: one room check per particle.
    if let (Some(&(s0, _)), Some(&(_, e1))) = (ranges.first(), ranges.last()) {
        let most = (e1 - s0) as usize;
        if nbr.len() < n + most + PAD {
            nbr.resize(n + most + PAD + 1024, 0);
        }
    }
    let out = nbr.as_mut_ptr();
    let (pos, xi8) = ((px, py, pz), (xx, xy, xz));
    for &(s, e) in ranges {
        let (s, e) = (s as usize, e as usize);
        let mut j = s;
        // The candidates' ids, lane by lane, and the end of the range to mask the last eight
        // against.
        let mut ids = _mm256_add_epi32(_mm256_set1_epi32(s as i32), lanes);
        let (end, eight) = (_mm256_set1_epi32(e as i32), _mm256_set1_epi32(8));
        while j + 8 <= e {
            test8::<false>(pos, j, xi8, h2v, ids, end, &mut acc, out, &mut n);
            ids = _mm256_add_epi32(ids, eight);
            j += 8;
        }
        if j < e {
            test8::<true>(pos, j, xi8, h2v, ids, end, &mut acc, out, &mut n);
        }
    }
    *len = n;
    hsum(acc)
}

/// As [`neighbours`] without the list: the same sum from the same operations in the same order,
/// so the same bits.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn density_sum(cand: &Candidates, xi: Vec3, cache: &mut RangeCache) -> f32 {
    let (grid, c, h2) = (cand.grid, cand.coords, cand.h2);
    assert!(
        c.x.len() >= grid.len() + PAD && c.y.len() == c.x.len() && c.z.len() == c.x.len(),
        "coordinates must cover the grid's particles and the padding"
    );
    let ranges = cache.ranges_for(grid, cand.stencil, xi);
    let (px, py, pz) = (c.x.as_ptr(), c.y.as_ptr(), c.z.as_ptr());
    let (xx, xy, xz) = (
        _mm256_set1_ps(xi.x),
        _mm256_set1_ps(xi.y),
        _mm256_set1_ps(xi.z),
    );
    let h2v = _mm256_set1_ps(h2);
    let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let mut acc = _mm256_setzero_ps();
    for &(s, e) in ranges {
        let (s, e) = (s as usize, e as usize);
        let mut j = s;
        let end = _mm256_set1_epi32(e as i32);
        while j < e {
            let dx = _mm256_sub_ps(xx, _mm256_loadu_ps(px.add(j)));
            let dy = _mm256_sub_ps(xy, _mm256_loadu_ps(py.add(j)));
            let dz = _mm256_sub_ps(xz, _mm256_loadu_ps(pz.add(j)));
            let r2 = _mm256_fmadd_ps(dx, dx, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dz, dz)));
            let mut inside = _mm256_cmp_ps(r2, h2v, _CMP_LT_OQ);
            if j + 8 > e {
                let ids = _mm256_add_epi32(_mm256_set1_epi32(j as i32), lanes);
                inside = _mm256_and_ps(inside, _mm256_castsi256_ps(_mm256_cmpgt_epi32(end, ids)));
            }
            let q = _mm256_and_ps(_mm256_sub_ps(h2v, r2), inside);
            acc = _mm256_fmadd_ps(_mm256_mul_ps(q, q), q, acc);
            j += 8;
        }
    }
    hsum(acc)
}

/// The candidate test of the eight particles from `j` (ids `ids`) against `xi`: adds (h^2 -
/// r^2)^3 of those within h to `acc`, appends their ids to `out` from `*n`. With `TAIL`, lanes
/// at or past `end` (the next row's particles or the padding) are masked out; without, all
/// eight are in the range.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the loop's registers, passed to be kept in registers
unsafe fn test8<const TAIL: bool>(
    (px, py, pz): (*const f32, *const f32, *const f32),
    j: usize,
    (xx, xy, xz): (__m256, __m256, __m256),
    h2v: __m256,
    ids: __m256i,
    end: __m256i,
    acc: &mut __m256,
    out: *mut u32,
    n: &mut usize,
) {
    let dx = _mm256_sub_ps(xx, _mm256_loadu_ps(px.add(j)));
    let dy = _mm256_sub_ps(xy, _mm256_loadu_ps(py.add(j)));
    let dz = _mm256_sub_ps(xz, _mm256_loadu_ps(pz.add(j)));
    let r2 = _mm256_fmadd_ps(dx, dx, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dz, dz)));
    let mut inside = _mm256_cmp_ps(r2, h2v, _CMP_LT_OQ);
    if TAIL {
        inside = _mm256_and_ps(inside, _mm256_castsi256_ps(_mm256_cmpgt_epi32(end, ids)));
    }
    let q = _mm256_and_ps(_mm256_sub_ps(h2v, r2), inside);
    *acc = _mm256_fmadd_ps(_mm256_mul_ps(q, q), q, *acc);
    let mask = (_mm256_movemask_ps(inside) & 0xff) as usize;
    let perm = _mm256_loadu_si256(COMPRESS[mask].as_ptr() as *const __m256i);
    _mm256_storeu_si256(
        out.add(*n) as *mut __m256i,
        _mm256_permutevar8x32_epi32(ids, perm),
    );
    // A table, not `count_ones`: without the POPCNT feature (not implied by AVX2) that is a
    // dozen instructions.
    *n += KEPT[mask] as usize;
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
    let last_v = _mm256_set1_epi32(last as i32);
    for group in list.chunks(8) {
        if group.len() == 8 {
            // Eight ids at once, clamped by an unsigned min.
            let ids = _mm256_loadu_si256(group.as_ptr() as *const __m256i);
            _mm256_storeu_si256(
                idx.as_mut_ptr() as *mut __m256i,
                _mm256_min_epu32(ids, last_v),
            );
        } else {
            // The tail is padded with the particle itself, which adds exactly zero (r = 0 and
            // v_ij = 0).
            for (d, &j) in idx.iter_mut().zip(group) {
                *d = j.min(last);
            }
            idx[group.len()..].fill(i as u32);
        }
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
