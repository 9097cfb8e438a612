//! Which cells of a [`NeighbourGrid`] a stencil query can find points from: a particle in a
//! cell whose flag is clear has no sensor in any cell its query would visit, so it skips the
//! query (whose nine row lookups cost a tenth of `kitefest bench sph-block`'s step for the fluid
//! far from the walls).
//!
//! Built from a grid that stays (the static walls' sensor grid, kept bit for bit by
//! `NeighbourGrid::build_unless_same`), so it is paid once; its cost is the grid's cells plus
//! its occupied cells times the stencil's box of cells.

use glam::Vec3;

use super::grid::{floor_i, NeighbourGrid, Stencil};

/// A flag per cell of one grid build: set where a query of the stencil from a point in the cell
/// may visit a point.
#[derive(Debug, Default, Clone)]
pub struct ReachMask {
    origin: Vec3,
    inv_cell: f32,
    dims: [usize; 3],
    may_find: Vec<bool>,
}

impl ReachMask {
    /// The mask of `stencil`'s queries on `grid` as it is now built.
    pub fn new(grid: &NeighbourGrid, stencil: &Stencil) -> Self {
        let [nx, ny, nz] = grid.dims;
        let ncells = if grid.is_empty() { 0 } else { nx * ny * nz };
        let mut may_find = vec![false; ncells];
        let [ex, ey, ez] = stencil.cell_extent().map(|e| e.max(0) as usize);
        for c in 0..ncells {
            if grid.cell_start[c + 1] == grid.cell_start[c] {
                continue;
            }
            // The cells from which a query's box of cells holds this occupied one.
            let (x, y, z) = (c % nx, (c / nx) % ny, c / (nx * ny));
            for zz in z.saturating_sub(ez)..(z + ez + 1).min(nz) {
                for yy in y.saturating_sub(ey)..(y + ey + 1).min(ny) {
                    let row = nx * (yy + ny * zz);
                    may_find[row + x.saturating_sub(ex)..row + (x + ex + 1).min(nx)].fill(true);
                }
            }
        }
        Self {
            origin: grid.origin,
            inv_cell: 1.0 / grid.cell_m,
            dims: grid.dims,
            may_find,
        }
    }

    /// False only where a stencil query from `p` would visit no point. Points outside the grid
    /// (whose queries may still reach it) are true. The cell is found as
    /// `NeighbourGrid::stencil_key` finds it, bit for bit.
    #[inline]
    pub fn may_find(&self, p: Vec3) -> bool {
        if self.may_find.is_empty() {
            return false;
        }
        let [nx, ny, nz] = self.dims;
        let q = (p - self.origin) * self.inv_cell;
        let n = Vec3::new(nx as f32, ny as f32, nz as f32);
        if !(q.cmpge(Vec3::ZERO).all() && q.cmplt(n).all()) {
            return true;
        }
        let (x, y, z) = (
            floor_i(q.x) as usize,
            floor_i(q.y) as usize,
            floor_i(q.z) as usize,
        );
        self.may_find[x + nx * (y + ny * z)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cloud of sensors on two faces of a box and queries all through the box and beyond it:
    /// wherever the mask is clear, the stencil query visits no point.
    #[test]
    fn a_clear_cell_has_no_point_within_its_queries() {
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let (u, v) = (i as f32 * 0.05, j as f32 * 0.05);
                pts.push(Vec3::new(u, v, 0.0));
                pts.push(Vec3::new(2.0, u, v));
            }
        }
        for (cell, radius) in [(0.1f32, 0.1f32), (0.05, 0.1), (0.1, 0.07)] {
            let mut g = NeighbourGrid::new();
            g.build(&pts, cell);
            let st = Stencil::new(radius, g.cell_m);
            let mask = ReachMask::new(&g, &st);
            let (mut clear, mut set) = (0, 0);
            for i in -3..45 {
                for j in -3..45 {
                    for k in -3..45 {
                        let p =
                            Vec3::new(i as f32, j as f32, k as f32) * 0.0499 + Vec3::splat(0.003);
                        let mut visited = 0;
                        g.for_each_range_stencil(p, &st, |s, e| visited += e - s);
                        if mask.may_find(p) {
                            set += 1;
                        } else {
                            clear += 1;
                            assert_eq!(visited, 0, "cell {cell}, radius {radius}: {p} is clear");
                        }
                    }
                }
            }
            assert!(clear > set && set > 1000, "{clear} clear, {set} set");
        }
        let empty = NeighbourGrid::new();
        let st = Stencil::new(0.1, 0.1);
        assert!(!ReachMask::new(&empty, &st).may_find(Vec3::ZERO));
    }
}
