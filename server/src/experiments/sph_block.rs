//! A dense block of SPH fluid at rest density in a closed box of one-layer Akinci wall particles,
//! gravity on, fixed step: the SPH wind's solver on the scene other SPH codes are measured on, so
//! its speed compares on equal terms (`kitefest bench sph-block`). [`measure`] times the steps
//! (wall and CPU) and the shares of the grid build and permutation (`sort`), of the neighbour
//! search (which sums the density in the same pass over the candidates), of the forces and of the
//! integration.

use std::time::Instant;

use glam::{DVec3, Vec3};

use crate::sim::wind::ambient::{AmbientWind, WindParams};
use crate::sim::wind::sph::akinci::SensorSet;
use crate::sim::wind::sph::pairs::PairIsa;
use crate::sim::wind::sph::{Eos, SphParams, SphWind};

/// The block to build and how to step it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockSpec {
    /// Particle radius, m (spacing = 2 r).
    pub radius_m: f32,
    /// Kernel support radius, m.
    pub support_m: f32,
    /// Rest density, kg/m^3.
    pub rest_density: f32,
    /// B of the pressure law p = B ((rho / rho_0)^gamma - 1), Pa.
    pub stiffness: f32,
    /// gamma of the pressure law.
    pub exponent: f32,
    /// Fixed time step, s.
    pub dt_s: f32,
    pub steps: usize,
    /// Instruction set of the pair loops.
    pub isa: PairIsa,
}

/// Block dimensions (nx, ny, nz) with nx = nz about twice ny holding about `n` particles; 28 899
/// gives the reference's 39 x 19 x 39 (its 2 x 1 x 2 m block at a spacing of 0.05 m).
pub fn block_dims(n: usize) -> (usize, usize, usize) {
    if n == 28_899 {
        return (39, 19, 39);
    }
    let ny = ((n as f64 / 4.0).cbrt()).round().max(1.0) as usize;
    let nx = ((n as f64 / ny as f64).sqrt()).round().max(1.0) as usize;
    (nx, ny, nx)
}

/// The container of the reference scene, SPlisHSPlasH's `UnitBox.obj` (a unit cube of 12
/// triangles), vertices and triangles in the file's order (0-based), so its regular triangle
/// sampling visits the same edges and faces.
const UNIT_BOX_VERTICES: [[f64; 3]; 8] = [
    [-0.5, -0.5, 0.5],
    [0.5, -0.5, 0.5],
    [-0.5, 0.5, 0.5],
    [0.5, 0.5, 0.5],
    [-0.5, 0.5, -0.5],
    [0.5, 0.5, -0.5],
    [-0.5, -0.5, -0.5],
    [0.5, -0.5, -0.5],
];
const UNIT_BOX_FACES: [[usize; 3]; 12] = [
    [0, 1, 2],
    [2, 1, 3],
    [2, 3, 4],
    [4, 3, 5],
    [4, 5, 6],
    [6, 5, 7],
    [6, 7, 0],
    [0, 7, 1],
    [1, 7, 3],
    [3, 7, 5],
    [6, 0, 4],
    [4, 0, 2],
];

/// Regular triangle sampling of a triangle mesh at a largest spacing `d`, as SPlisHSPlasH samples
/// an Akinci boundary (`samplingMode` 1, at 1.5 particle radii): the vertices; each edge (once)
/// at ceil(l / d) + 1 points end to end, its end points skipped; each triangle in lines parallel
/// to its longest edge, ceil(height / d) + 1 lines from that edge to the opposite vertex, each at
/// ceil(length / d) + 1 points, the edge lines and end points skipped.
pub fn regular_triangle_sampling(
    vertices: &[[f64; 3]],
    faces: &[[usize; 3]],
    d: f64,
) -> Vec<[f64; 3]> {
    use glam::DVec3;
    let v: Vec<DVec3> = vertices.iter().map(|&p| DVec3::from(p)).collect();
    let mut out: Vec<DVec3> = v.clone();
    let mut edges: Vec<(usize, usize)> = faces
        .iter()
        .flat_map(|f| (0..3).map(move |c| (f[c].min(f[(c + 1) % 3]), f[c].max(f[(c + 1) % 3]))))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    for &(a, b) in &edges {
        let dir = v[b] - v[a];
        let n = (dir.length() / d).ceil() as usize + 1;
        if n == 1 {
            out.push(v[a]);
            continue;
        }
        out.extend((1..n - 1).map(|i| v[a] + dir * (i as f64 / (n - 1) as f64)));
    }
    for f in faces {
        // The longest edge is the base (the first of equal ones).
        let (mut l2, mut v0, mut base, mut to_top) = (0.0, DVec3::ZERO, DVec3::ZERO, DVec3::ZERO);
        for c in 0..3 {
            let e = v[f[(c + 1) % 3]] - v[f[c]];
            if e.length_squared() > l2 {
                (l2, v0, base, to_top) =
                    (e.length_squared(), v[f[c]], e, v[f[(c + 2) % 3]] - v[f[c]]);
            }
        }
        let l = l2.sqrt();
        let bn = base / l;
        let h = (to_top - bn * bn.dot(to_top)).length();
        let lines = (h / d).ceil() as usize + 1;
        for line in 1..lines.saturating_sub(1) {
            let alpha = line as f64 / (lines - 1) as f64;
            let start = v0 + to_top * alpha;
            let len = (1.0 - alpha) * l;
            let n = (len / d).ceil() as usize + 1;
            out.extend(
                (1..n.saturating_sub(1)).map(|i| start + bn * (i as f64 * len / (n - 1) as f64)),
            );
        }
    }
    out.into_iter().map(|p| p.to_array()).collect()
}

/// The reference scene for a block of about `particles` (see [`block_dims`]) of radius `r`
/// (spacing d = 2 r), in SPlisHSPlasH's layout: a cube container of side 62 d for the 39 x 19 x 39
/// block (3.1 m at r = 0.025 m; for other blocks in proportion, 1.55 times the block's width),
/// its floor at y = -d, its walls sampled by [`regular_triangle_sampling`] at 1.5 r (one layer,
/// normals pointing in); the fluid as SPlisHSPlasH's `FluidBlocks` mode 0 fills the box from
/// (-L/2 + d, 0, -L/2 + d) to 2 m further (x, z) and 1 m up: a lattice of spacing d starting d
/// inside the box's corner, so two spacings from the walls. Returns the fluid positions and the
/// wall sensors (mass 1 each: only ratios enter their volumes).
pub fn reference_scene(radius_m: f32, particles: usize) -> (Vec<Vec3>, SensorSet) {
    let (nx, ny, nz) = block_dims(particles);
    let d = 2.0 * radius_m as f64;
    let side_d = ((62 * (nx.max(nz) + 1)) as f64 / 40.0)
        .round()
        .max((ny + 3) as f64);
    let side = side_d * d;
    let centre = DVec3::new(0.0, 0.5 * side - d, 0.0);
    let lo = centre - DVec3::splat(0.5 * side);
    let hi = centre + DVec3::splat(0.5 * side);
    let mesh: Vec<[f64; 3]> = UNIT_BOX_VERTICES
        .iter()
        .map(|&p| (DVec3::from(p) * side + centre).to_array())
        .collect();
    let mut walls = SensorSet::new();
    for p in regular_triangle_sampling(&mesh, &UNIT_BOX_FACES, 1.5 * radius_m as f64) {
        let p = DVec3::from(p);
        let eps = 1e-6 * side;
        let mut n = DVec3::ZERO;
        for a in 0..3 {
            if (p[a] - lo[a]).abs() < eps {
                n[a] += 1.0;
            }
            if (p[a] - hi[a]).abs() < eps {
                n[a] -= 1.0;
            }
        }
        walls.push(p.as_vec3(), Vec3::ZERO, 1.0, n.as_vec3(), 0);
    }
    let start = DVec3::new(lo.x + 2.0 * d, 0.0 + d, lo.z + 2.0 * d);
    let mut block = Vec::with_capacity(nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                block.push((start + DVec3::new(i as f64, j as f64, k as f64) * d).as_vec3());
            }
        }
    }
    (block, walls)
}

/// CPU time of this process (all threads), s, from /proc/self/stat (Linux; 100 ticks a second):
/// on a shared machine the wall time of a step says more about the neighbours than about the code.
pub fn cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// What one block run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    pub particles: usize,
    pub walls: usize,
    pub ms_per_step: f64,
    pub cpu_ms_per_step: Option<f64>,
    pub sort_share: f64,
    pub search_share: f64,
    pub forces_share: f64,
    pub integrate_share: f64,
    pub neighbours_per_particle: f64,
    pub interactions_per_s: f64,
    pub density_over_rest: f64,
    pub crossings: u64,
    pub wall_s: f64,
    /// [`SphWind::state_hash`] after the last step.
    pub state_hash: u64,
}

/// Builds the block of `particles` (see [`block_dims`]) in its box and times `a.steps` steps.
pub fn measure(a: &BlockSpec, particles: usize) -> Measured {
    let d = 2.0 * a.radius_m;
    let params = SphParams {
        spacing_m: d,
        support_over_spacing: a.support_m / d,
        air_density_kg_m3: a.rest_density,
        sound_speed_m_s: Eos::sound_speed_m_s(a.stiffness, a.rest_density, a.exponent),
        exponent: a.exponent,
        ..SphParams::thesis()
    };
    let mut fluid = SphWind::new(params, 1);
    fluid.open = false;
    fluid.set_isa(a.isa);
    fluid.gravity = Vec3::new(0.0, -9.81, 0.0);
    fluid.fixed_substeps = Some(1);
    let (block, mut walls) = reference_scene(a.radius_m, particles);
    fluid.add_particles(&block, Vec3::ZERO);
    let ambient = AmbientWind::new(WindParams::default());
    let (mut total_s, mut sort_s, mut search_s, mut forces_s, mut integrate_s, mut pairs) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0u64);
    let wall = Instant::now();
    let cpu0 = cpu_s();
    for s in 0..a.steps {
        let st = fluid.step(a.dt_s, &ambient, s as f32 * a.dt_s, &mut walls);
        total_s += st.total_s;
        sort_s += st.sort_s;
        search_s += st.search_s;
        forces_s += st.forces_s;
        integrate_s += st.integrate_s;
        pairs += st.neighbour_pairs + st.sensor_pairs;
    }
    let wall_s = wall.elapsed().as_secs_f64();
    let cpu_ms_per_step = cpu0
        .zip(cpu_s())
        .map(|(a0, a1)| 1e3 * (a1 - a0) / a.steps as f64);
    let rho_mean = fluid.densities().iter().map(|&r| r as f64).sum::<f64>() / fluid.len() as f64;
    Measured {
        particles: fluid.len(),
        walls: walls.len(),
        ms_per_step: 1e3 * total_s / a.steps as f64,
        cpu_ms_per_step,
        sort_share: sort_s / total_s,
        search_share: search_s / total_s,
        forces_share: forces_s / total_s,
        integrate_share: integrate_s / total_s,
        neighbours_per_particle: pairs as f64 / a.steps as f64 / fluid.len() as f64,
        interactions_per_s: pairs as f64 / total_s,
        density_over_rest: rho_mean / fluid.rest_density() as f64,
        crossings: fluid.total_crossings,
        wall_s,
        state_hash: fluid.state_hash(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference scene has SPlisHSPlasH's counts (its log: 28 899 fluid and 42 008 boundary
    /// particles for this block), every wall particle on the container's surface with an inward
    /// normal, none twice, and no point of a face farther than the sampling spacing (1.5 r) from a
    /// wall particle; the fluid lies two spacings inside the walls.
    #[test]
    fn the_reference_scene_has_the_reference_counts_and_covers_the_walls() {
        let r = 0.025f32;
        let (fluid, walls) = reference_scene(r, 28_899);
        assert_eq!(fluid.len(), 28_899);
        assert_eq!(walls.len(), 42_008);
        let (lo, hi) = (Vec3::new(-1.55, -0.05, -1.55), Vec3::new(1.55, 3.05, 1.55));
        let mut seen = std::collections::HashSet::new();
        for (p, n) in walls.positions.iter().zip(&walls.normals) {
            let on = (0..3).any(|a| (p[a] - lo[a]).abs() < 1e-5 || (p[a] - hi[a]).abs() < 1e-5);
            let inside = p.cmpge(lo - 1e-5).all() && p.cmple(hi + 1e-5).all();
            assert!(on && inside, "wall particle {p} off the container");
            assert!(
                (*p + *n * 0.1 - Vec3::new(0.0, 1.5, 0.0)).length()
                    < (*p - Vec3::new(0.0, 1.5, 0.0)).length(),
                "normal {n} at {p} points out"
            );
            assert!(seen.insert([p.x, p.y, p.z].map(f32::to_bits)), "{p} twice");
        }
        // The floor, probed on a fine grid.
        let mut grid = crate::sim::wind::sph::grid::NeighbourGrid::new();
        grid.build(&walls.positions, 0.1);
        let mut worst = 0.0f32;
        for i in 0..=100 {
            for k in 0..=100 {
                let q = Vec3::new(-1.55 + 0.031 * i as f32, -0.05, -1.55 + 0.031 * k as f32);
                let mut best = f32::INFINITY;
                grid.for_each_range(q, 0.1, |s, e| {
                    for &j in &grid.sorted[s..e] {
                        best = best.min((walls.positions[j as usize] - q).length());
                    }
                });
                worst = worst.max(best);
            }
        }
        assert!(
            worst <= 1.5 * r,
            "a floor point {worst} m from the nearest wall particle"
        );
        let gap = fluid
            .iter()
            .map(|p| (p.y + 0.05).min(p.x + 1.55).min(p.z + 1.55))
            .fold(f32::INFINITY, f32::min);
        assert!((gap - 4.0 * r).abs() < 1e-5, "fluid {gap} m from the walls");
    }

    /// A smaller block of the same layout, 1 and 2 threads: the same state bit for bit (the
    /// cached wall volumes and grid included), no crossing, the density near rest.
    #[test]
    fn the_block_is_the_same_on_1_and_2_threads() {
        let spec = BlockSpec {
            radius_m: 0.025,
            support_m: 0.1,
            rest_density: 1000.0,
            stiffness: 50_000.0,
            exponent: 1.0,
            dt_s: 0.0005,
            steps: 40,
            isa: PairIsa::best(),
        };
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("thread pool")
                .install(|| measure(&spec, 4_000))
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a.state_hash, b.state_hash, "1 and 2 threads differ");
        assert_eq!(a.crossings, 0);
        assert!(
            (a.density_over_rest - 1.0).abs() < 0.1,
            "mean density / rest {}",
            a.density_over_rest
        );
    }
}
