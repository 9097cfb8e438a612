//! Fixed-radius neighbour search on a uniform grid, rebuilt every SPH sub-step.
//!
//! [`NeighbourGrid::build`] sorts point ids into cells by a counting sort (histogram, prefix sum,
//! stable scatter): the result, `sorted`, lists ids cell by cell, and within a cell in increasing id,
//! so it does not depend on the number of threads. Cells are numbered x fastest, so the cells of one
//! (y, z) row are contiguous: a query visits a few contiguous ranges of `sorted`, one per row, each
//! trimmed to the cells the query sphere can reach ([`NeighbourGrid::for_each_range`]).
//!
//! The SPH wind permutes its particle arrays into `sorted` order after each build, so the
//! neighbours of a particle are contiguous in memory and a range of `sorted` is a range of
//! particles.
//!
//! Nothing here allocates once the buffers have grown to the largest size seen.

use glam::Vec3;
use rayon::prelude::*;

use super::bits_key::{BitsKey, Part};

/// Grids with more cells than this get coarser cells (still correct, only more candidates), so a
/// stray point far away cannot make the grid eat memory.
const MAX_CELLS: usize = 1 << 22;

/// Cells per parallel block of the grid's clear and prefix sum.
const PREFIX_BLOCK: usize = 1 << 16;

/// Distinct row extents a [`Stencil`] may have (a radius of 4 cells has 10).
const MAX_HALVES: usize = 16;

/// A uniform grid over the bounding box of a point set.
#[derive(Debug, Default, Clone)]
pub struct NeighbourGrid {
    /// Corner of cell (0, 0, 0), m.
    pub origin: Vec3,
    /// Edge of a cell, m.
    pub cell_m: f32,
    /// Cells along x, y, z.
    pub dims: [usize; 3],
    /// Cell of each input point.
    cell_of: Vec<u32>,
    /// `sorted[cell_start[c]..cell_start[c + 1]]` are the points of cell c.
    pub cell_start: Vec<u32>,
    /// Input ids in cell order.
    pub sorted: Vec<u32>,
    /// The cell edge asked for and the points of the last [`NeighbourGrid::build_unless_same`],
    /// bit for bit (empty after a plain build).
    built_from: BitsKey,
}

impl NeighbourGrid {
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of points in the last build.
    pub fn len(&self) -> usize {
        self.sorted.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sorted.is_empty()
    }

    /// [`NeighbourGrid::build`], unless the grid was last built by this call from the same points
    /// and cell edge, bit for bit (sensors that do not move: the grid would come out the same).
    /// Returns whether it built.
    pub fn build_unless_same(&mut self, positions: &[Vec3], cell_m: f32) -> bool {
        let cell = [cell_m.to_bits()];
        let parts = [Part::U32s(&cell), Part::Vec3s(positions)];
        if self.built_from.matches(&parts) {
            return false;
        }
        self.build(positions, cell_m);
        self.built_from.set(&parts);
        true
    }

    /// Sorts `positions` into cells of edge about `cell_m` over their bounding box.
    pub fn build(&mut self, positions: &[Vec3], cell_m: f32) {
        self.built_from.clear();
        assert!(
            cell_m > 0.0 && cell_m.is_finite(),
            "grid cell edge must be positive, got {cell_m}"
        );
        let (lo, hi) = if positions.is_empty() {
            (Vec3::ZERO, Vec3::ZERO)
        } else {
            positions
                .par_iter()
                .with_min_len(4096)
                .map(|&p| (p, p))
                .reduce(
                    || (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
                    |a, b| (a.0.min(b.0), a.1.max(b.1)),
                )
        };
        assert!(
            lo.is_finite() && hi.is_finite(),
            "non-finite point given to the neighbour grid"
        );
        let ext = (hi - lo).max(Vec3::splat(cell_m * 1e-3));
        let mut cs = cell_m;
        let cells = |cs: f32| -> usize {
            let d = (ext / cs).floor() + Vec3::ONE;
            (d.x as f64 * d.y as f64 * d.z as f64).min(1e18) as usize
        };
        while cells(cs) > MAX_CELLS {
            cs *= 1.5;
        }
        self.origin = lo;
        self.cell_m = cs;
        let d = (ext / cs).floor() + Vec3::ONE;
        self.dims = [d.x as usize, d.y as usize, d.z as usize];
        let [nx, ny, nz] = self.dims;
        let ncells = nx * ny * nz;

        let inv = 1.0 / cs;
        self.cell_of.resize(positions.len(), 0);
        self.cell_of
            .par_iter_mut()
            .with_min_len(4096)
            .zip(positions.par_iter())
            .for_each(|(c, &p)| {
                // p >= lo, so truncation is the floor.
                let q = (p - lo) * inv;
                let x = (q.x as usize).min(nx - 1);
                let y = (q.y as usize).min(ny - 1);
                let z = (q.z as usize).min(nz - 1);
                *c = (x + nx * (y + ny * z)) as u32;
            });

        // Counting sort: histogram, inclusive prefix sum (the end of each cell), then a scatter in
        // reverse id order that moves each cell's end down to its start: stable (increasing id
        // within a cell) with no cursor array to copy.
        // Grids of millions of cells (a wide wake all in SPH) spend their time here, on the cells:
        // clear them and sum them in parallel blocks (integer sums, so the same for any thread
        // count).
        if self.cell_start.len() < ncells + 1 {
            self.cell_start.resize(ncells + 1, 0);
        }
        self.cell_start.truncate(ncells + 1);
        self.cell_start
            .par_chunks_mut(PREFIX_BLOCK)
            .for_each(|b| b.fill(0));
        for &c in &self.cell_of {
            self.cell_start[c as usize] += 1;
        }
        if ncells > 2 * PREFIX_BLOCK {
            let totals: Vec<u32> = self.cell_start[..ncells]
                .par_chunks(PREFIX_BLOCK)
                .map(|b| b.iter().sum())
                .collect();
            let mut offsets = Vec::with_capacity(totals.len());
            let mut sum = 0u32;
            for t in totals {
                offsets.push(sum);
                sum += t;
            }
            self.cell_start[..ncells]
                .par_chunks_mut(PREFIX_BLOCK)
                .zip(offsets.par_iter())
                .for_each(|(b, &o)| {
                    let mut acc = o;
                    for x in b {
                        acc += *x;
                        *x = acc;
                    }
                });
        } else {
            for c in 1..ncells {
                self.cell_start[c] += self.cell_start[c - 1];
            }
        }
        self.cell_start[ncells] = positions.len() as u32;
        self.sorted.resize(positions.len(), 0);
        for (id, &c) in self.cell_of.iter().enumerate().rev() {
            let slot = &mut self.cell_start[c as usize];
            *slot -= 1;
            self.sorted[*slot as usize] = id as u32;
        }
    }

    /// Calls `f(start, end)` for each range `sorted[start..end]` of points whose cells the sphere of
    /// `radius` around `p` can reach, in a fixed order (z, then y, then x). `p` may lie outside the
    /// grid. Candidates still need a distance test.
    #[inline]
    pub fn for_each_range(&self, p: Vec3, radius: f32, mut f: impl FnMut(usize, usize)) {
        if self.sorted.is_empty() {
            return;
        }
        let [nx, ny, nz] = self.dims;
        let cs = self.cell_m;
        let inv = 1.0 / cs;
        let q = p - self.origin;
        let r2 = radius * radius;
        let span = |lo: f32, hi: f32, n: usize| -> Option<(usize, usize)> {
            let a = floor_i(lo * inv);
            let b = floor_i(hi * inv);
            if b < 0 || a >= n as i32 {
                return None;
            }
            Some((a.max(0) as usize, (b as usize).min(n - 1)))
        };
        let Some((z0, z1)) = span(q.z - radius, q.z + radius, nz) else {
            return;
        };
        let Some((y0, y1)) = span(q.y - radius, q.y + radius, ny) else {
            return;
        };
        for z in z0..=z1 {
            let zc = z as f32 * cs;
            let ez = (zc - q.z).max(q.z - zc - cs).max(0.0);
            let rz = r2 - ez * ez;
            if rz < 0.0 {
                continue;
            }
            for y in y0..=y1 {
                let yc = y as f32 * cs;
                let ey = (yc - q.y).max(q.y - yc - cs).max(0.0);
                let rem = rz - ey * ey;
                if rem < 0.0 {
                    continue;
                }
                let half = rem.sqrt();
                let Some((x0, x1)) = span(q.x - half, q.x + half, nx) else {
                    continue;
                };
                let row = nx * (y + ny * z);
                let s = self.cell_start[row + x0] as usize;
                let e = self.cell_start[row + x1 + 1] as usize;
                if e > s {
                    f(s, e);
                }
            }
        }
    }
}

/// The rows of cells that a sphere of a fixed radius, centred anywhere in a cell, can reach: for
/// each row offset (dy, dz) from the centre's cell, half the x-extent of the sphere there, in cells.
/// The gap between a point's cell row and row dy is at least max(|dy| - 1, 0) cells, so a row is
/// reachable only if gap_y^2 + gap_z^2 < R^2, and within it the sphere spans at most
/// sqrt(R^2 - gap_y^2 - gap_z^2) cells either side of the centre along x. A query with a stencil
/// visits a few more candidates than [`NeighbourGrid::for_each_range`] (whose rows are trimmed to
/// the exact point), in the same order, but computes no square root per row.
#[derive(Debug, Clone, Default)]
pub struct Stencil {
    /// (dy, dz, index into `halves`).
    rows: Vec<(i32, i32, usize)>,
    /// The distinct half extents, in cells (a query floors each once, not once per row).
    halves: Vec<f32>,
    /// Cells beyond the grid from which the stencil can still reach it.
    reach: f32,
}

impl Stencil {
    /// The stencil of `radius` for cells of edge `cell_m`.
    pub fn new(radius: f32, cell_m: f32) -> Self {
        assert!(
            radius > 0.0 && cell_m > 0.0,
            "stencil radius and cell edge must be positive"
        );
        let r = radius / cell_m;
        let k = r.ceil() as i32;
        let gap = |d: i32| (d.abs() - 1).max(0) as f32;
        let mut rows = Vec::new();
        let mut halves: Vec<f32> = Vec::new();
        for dz in -k..=k {
            for dy in -k..=k {
                let rem = r * r - gap(dy).powi(2) - gap(dz).powi(2);
                if rem > 0.0 {
                    // A hair wider than the exact extent: rounding must never drop a neighbour.
                    let half = rem.sqrt() * (1.0 + 1e-5);
                    let idx = halves.iter().position(|&x| x == half).unwrap_or_else(|| {
                        halves.push(half);
                        halves.len() - 1
                    });
                    rows.push((dy, dz, idx));
                }
            }
        }
        assert!(
            halves.len() <= MAX_HALVES,
            "stencil radius {radius} m too large for cells of {cell_m} m"
        );
        Self {
            rows,
            halves,
            reach: (k + 1) as f32,
        }
    }
}

impl Stencil {
    /// How many cells from a query point's own cell the stencil's rows reach along x, y and z:
    /// every cell a query visits lies within these offsets of the point's cell.
    pub fn cell_extent(&self) -> [i32; 3] {
        let dx = self.halves.iter().fold(0.0f32, |a, &h| a.max(h)).ceil() as i32;
        let dy = self.rows.iter().map(|r| r.0.abs()).max().unwrap_or(0);
        let dz = self.rows.iter().map(|r| r.1.abs()).max().unwrap_or(0);
        [dx, dy, dz]
    }
}

impl NeighbourGrid {
    /// Calls `f(start, end)` for each range `sorted[start..end]` of points in the cells that
    /// `stencil` reaches around `p` (which may lie outside the grid), rows in z then y order, so
    /// candidates come in increasing `sorted` position within a row. Candidates still need a
    /// distance test.
    #[inline]
    pub fn for_each_range_stencil(
        &self,
        p: Vec3,
        stencil: &Stencil,
        mut f: impl FnMut(usize, usize),
    ) {
        if self.sorted.is_empty() {
            return;
        }
        let [nx, ny, nz] = self.dims;
        let (nx, ny, nz) = (nx as i32, ny as i32, nz as i32);
        let q = (p - self.origin) * (1.0 / self.cell_m);
        let (r, n) = (stencil.reach, Vec3::new(nx as f32, ny as f32, nz as f32));
        // Also keeps the cell coordinates below far from the i32 range.
        if !(q.cmpge(Vec3::splat(-r)).all() && q.cmple(n + Vec3::splat(r)).all()) {
            return;
        }
        let (cy, cz) = (floor_i(q.y), floor_i(q.z));
        let mut spans = [(0i32, 0i32); MAX_HALVES];
        for (s, &half) in spans.iter_mut().zip(&stencil.halves) {
            *s = (floor_i(q.x - half).max(0), floor_i(q.x + half).min(nx - 1));
        }
        for &(dy, dz, hi) in &stencil.rows {
            let (y, z) = (cy + dy, cz + dz);
            if y < 0 || y >= ny || z < 0 || z >= nz {
                continue;
            }
            let (x0, x1) = spans[hi];
            if x0 > x1 {
                continue;
            }
            let row = (nx * (y + ny * z)) as usize;
            let s = self.cell_start[row + x0 as usize] as usize;
            let e = self.cell_start[row + x1 as usize + 1] as usize;
            if e > s {
                f(s, e);
            }
        }
    }
}

impl NeighbourGrid {
    /// A key for the ranges [`NeighbourGrid::for_each_range_stencil`] visits around `p`: two
    /// points with the same key visit the same ranges in the same order, so a caller walking
    /// points in cell order can reuse them (with cells of h, the eight or so points of a cell
    /// share one key). `None` when the stencil has more than one row extent or `p` lies where the
    /// query may return early; such points are not cached.
    #[inline]
    pub fn stencil_key(&self, p: Vec3, stencil: &Stencil) -> Option<[i32; 4]> {
        if self.sorted.is_empty() || stencil.halves.len() != 1 {
            return None;
        }
        let [nx, ny, nz] = self.dims;
        let q = (p - self.origin) * (1.0 / self.cell_m);
        let n = Vec3::new(nx as f32, ny as f32, nz as f32);
        if !(q.cmpge(Vec3::ZERO).all() && q.cmplt(n).all()) {
            return None;
        }
        let half = stencil.halves[0];
        Some([
            floor_i(q.y),
            floor_i(q.z),
            floor_i(q.x - half).max(0),
            floor_i(q.x + half).min(nx as i32 - 1),
        ])
    }
}

/// floor as an integer without a call into libm (x86-64 without SSE4.1 has no floor instruction);
/// saturates far outside the i32 range, which only widens a query's clamped span.
#[inline(always)]
pub(super) fn floor_i(x: f32) -> i32 {
    let i = x as i32;
    if (i as f32) > x {
        i - 1
    } else {
        i
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of a jittered cloud plus a far outlier (which coarsens nothing but stretches the box).
    fn cloud(n: usize, seed: u64) -> Vec<Vec3> {
        let mut s = seed;
        let mut u = || {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut p: Vec<Vec3> = (0..n)
            .map(|_| Vec3::new(u() * 1.3, u() * 0.7, u() * 0.9))
            .collect();
        p.push(Vec3::new(3.0, -1.0, 0.5));
        p
    }

    /// Ids within `radius` of `q` found through the stencil, and by brute force.
    fn both(g: &NeighbourGrid, pts: &[Vec3], st: &Stencil, q: Vec3, radius: f32) -> [Vec<u32>; 2] {
        let mut found = Vec::new();
        g.for_each_range_stencil(q, st, |s, e| {
            for &id in &g.sorted[s..e] {
                if (pts[id as usize] - q).length_squared() < radius * radius {
                    found.push(id);
                }
            }
        });
        found.sort_unstable();
        let brute = (0..pts.len() as u32)
            .filter(|&i| (pts[i as usize] - q).length_squared() < radius * radius)
            .collect();
        [found, brute]
    }

    #[test]
    fn stencil_finds_every_point_within_its_radius() {
        let pts = cloud(3000, 7);
        let mut g = NeighbourGrid::new();
        for (cell, radius) in [(0.05f32, 0.1f32), (0.1, 0.1), (0.04, 0.13), (0.1, 0.35)] {
            g.build(&pts, cell);
            let st = Stencil::new(radius, g.cell_m);
            let mut total = 0;
            // Queries at the points themselves and beyond the box on every side.
            let extra = [
                Vec3::new(-0.08, 0.3, 0.4),
                Vec3::new(1.35, 0.72, 0.95),
                Vec3::new(0.6, -0.05, 0.2),
                Vec3::new(40.0, 0.3, 0.3),
            ];
            for q in pts.iter().copied().chain(extra) {
                let [found, brute] = both(&g, &pts, &st, q, radius);
                assert_eq!(found, brute, "cell {cell}, radius {radius}, query {q}");
                total += found.len();
            }
            assert!(total > pts.len(), "the cloud must have neighbours to find");
        }
    }

    /// A grid of more cells than two prefix blocks takes the parallel clear and prefix sum: every
    /// point is still in its cell's range and found by a query.
    #[test]
    fn a_grid_of_many_cells_sorts_every_point_into_its_cell() {
        let pts = cloud(3000, 5);
        let mut g = NeighbourGrid::new();
        g.build(&pts, 0.01);
        let ncells = g.dims.iter().product::<usize>();
        assert!(ncells > 2 * PREFIX_BLOCK, "only {ncells} cells");
        assert!(g.cell_start.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(g.cell_start[ncells] as usize, pts.len());
        let mut seen = vec![false; pts.len()];
        for c in 0..ncells {
            for &id in &g.sorted[g.cell_start[c] as usize..g.cell_start[c + 1] as usize] {
                let q = (pts[id as usize] - g.origin) / g.cell_m;
                let [nx, ny, _] = g.dims;
                let own = (q.x as usize).min(nx - 1)
                    + nx * ((q.y as usize).min(ny - 1) + ny * (q.z as usize).min(g.dims[2] - 1));
                assert_eq!(own, c, "point {id} listed in cell {c}, lies in {own}");
                seen[id as usize] = true;
            }
        }
        assert!(seen.iter().all(|&s| s), "some point is in no cell");
        let st = Stencil::new(0.03, g.cell_m);
        for q in pts.iter().step_by(7).copied() {
            let [found, brute] = both(&g, &pts, &st, q, 0.03);
            assert_eq!(found, brute, "query {q}");
        }
    }

    #[test]
    fn for_each_range_finds_every_point_within_its_radius() {
        let pts = cloud(2000, 11);
        let mut g = NeighbourGrid::new();
        g.build(&pts, 0.06);
        for q in pts.iter().copied().chain([Vec3::new(-0.2, 0.1, 0.1)]) {
            let mut found = Vec::new();
            g.for_each_range(q, 0.12, |s, e| found.extend_from_slice(&g.sorted[s..e]));
            for (i, p) in pts.iter().enumerate() {
                if (*p - q).length_squared() < 0.12 * 0.12 {
                    assert!(found.contains(&(i as u32)), "missed point {i} near {q}");
                }
            }
        }
    }
}
