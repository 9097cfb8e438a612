//! The AVX-512F candidate test (16 lanes, masked loads, a native compress).

use super::{Candidates, RangeCache};
use core::arch::x86_64::*;
use glam::Vec3;

/// As `avx2::neighbours`, 16 candidates at a time: a row of cells of h holds about 24, two
/// passes rather than three.
#[target_feature(enable = "avx512f")]
pub unsafe fn neighbours(
    cand: &Candidates,
    xi: Vec3,
    nbr: &mut Vec<u32>,
    len: &mut usize,
    cache: &mut RangeCache,
) -> f32 {
    let (grid, c, h2) = (cand.grid, cand.coords, cand.h2);
    assert!(
        c.x.len() >= grid.len() && c.y.len() == c.x.len() && c.z.len() == c.x.len(),
        "coordinates must cover the grid's particles"
    );
    let ranges = cache.ranges_for(grid, cand.stencil, xi);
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
    for &(s, e) in ranges {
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
