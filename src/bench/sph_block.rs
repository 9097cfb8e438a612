//! `kitefest bench sph-block`: a dense block of fluid at rest density in a closed box of
//! one-layer Akinci wall particles, gravity on, fixed step: the SPH wind's solver on the scene
//! other SPH codes are measured on, so its speed compares on equal terms. Prints ms per step (wall
//! and CPU) and the shares of the grid build and permutation (`sort`) and of the neighbour search
//! (which sums the density in the same pass over the candidates). `--scaling` repeats the block
//! from 5 000 to 100 000 particles and prints the cost per step and per particle.

use std::time::Instant;

use glam::Vec3;
use kitefest_server::sim::wind::ambient::{AmbientWind, WindParams};
use kitefest_server::sim::wind::sph::akinci::SensorSet;
use kitefest_server::sim::wind::sph::pairs::{self, IsaUnavailable, PairIsa};
use kitefest_server::sim::wind::sph::{SphParams, SphWind};
use serde_json::json;

#[derive(clap::Args, Debug)]
pub struct SphBlockArgs {
    /// Fluid particles (a block of nx x nz x ny, ny about half of nx; default 39 x 39 x 19).
    #[arg(long, default_value_t = 28_899)]
    pub particles: usize,
    /// Particle radius, m (spacing = 2 r).
    #[arg(long, default_value_t = 0.025)]
    pub radius_m: f32,
    /// Kernel support radius, m.
    #[arg(long, default_value_t = 0.1)]
    pub support_m: f32,
    /// Rest density, kg/m^3.
    #[arg(long, default_value_t = 1000.0)]
    pub rest_density: f32,
    /// B of the pressure law p = B ((rho / rho_0)^gamma - 1), Pa.
    #[arg(long, default_value_t = 50_000.0)]
    pub stiffness: f32,
    /// gamma of the pressure law.
    #[arg(long, default_value_t = 7.0)]
    pub exponent: f32,
    /// Fixed time step, s.
    #[arg(long, default_value_t = 0.0005)]
    pub dt_s: f32,
    #[arg(long, default_value_t = 100)]
    pub steps: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Instruction set of the pair loops: the widest this CPU runs, or one forced (to compare).
    #[arg(long, value_enum, default_value_t = Isa::Auto)]
    pub isa: Isa,
    /// Repeat the block at 5 000, 10 000, 20 000, 30 000, 50 000 and 100 000 particles
    /// (`--steps` each) and print a table.
    #[arg(long)]
    pub scaling: bool,
}

/// `--isa`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    Auto,
    Scalar,
    Avx2,
    Avx512,
}

impl Isa {
    fn pair_isa(self) -> Result<PairIsa, IsaUnavailable> {
        match self {
            Isa::Auto => Ok(PairIsa::best()),
            Isa::Scalar => PairIsa::new(pairs::Isa::Scalar),
            Isa::Avx2 => PairIsa::new(pairs::Isa::Avx2),
            Isa::Avx512 => PairIsa::new(pairs::Isa::Avx512),
        }
    }
}

/// Block dimensions (nx, ny, nz) with nx = nz = 2 ny - 1 + k holding about `n` particles.
fn block_dims(n: usize) -> (usize, usize, usize) {
    if n == 28_899 {
        return (39, 19, 39);
    }
    let ny = ((n as f64 / 4.0).cbrt()).round().max(1.0) as usize;
    let nx = ((n as f64 / ny as f64).sqrt()).round().max(1.0) as usize;
    (nx, ny, nx)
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
struct Measured {
    particles: usize,
    walls: usize,
    ms_per_step: f64,
    cpu_ms_per_step: Option<f64>,
    sort_share: f64,
    search_share: f64,
    forces_share: f64,
    integrate_share: f64,
    neighbours_per_particle: f64,
    interactions_per_s: f64,
    density_over_rest: f64,
    crossings: u64,
    wall_s: f64,
}

fn measure(a: &SphBlockArgs, particles: usize) -> Measured {
    let d = 2.0 * a.radius_m;
    let (nx, ny, nz) = block_dims(particles);
    let params = SphParams {
        spacing_m: d,
        support_over_spacing: a.support_m / d,
        air_density_kg_m3: a.rest_density,
        // B = rho_0 c^2 / gamma.
        sound_speed_m_s: (a.stiffness * a.exponent / a.rest_density).sqrt(),
        exponent: a.exponent,
        ..SphParams::thesis()
    };
    let mut fluid = SphWind::new(params, 1);
    fluid.open = false;
    fluid.set_isa(a.isa.pair_isa().expect("--isa checked in run"));
    fluid.gravity = Vec3::new(0.0, -9.81, 0.0);
    fluid.fixed_substeps = Some(1);
    let mut block = Vec::with_capacity(nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                block.push(Vec3::new(i as f32, j as f32, k as f32) * d);
            }
        }
    }
    fluid.add_particles(&block, Vec3::ZERO);

    // A closed box: walls half a spacing outside the block, the lid at twice its height.
    let lo = Vec3::splat(-0.5 * d);
    let hi = Vec3::new(nx as f32 - 0.5, 2.0 * ny as f32 - 0.5, nz as f32 - 0.5) * d;
    let mut walls = SensorSet::new();
    let count = |l: f32, h: f32| ((h - l) / d).round() as usize + 1;
    let (cx, cy, cz) = (count(lo.x, hi.x), count(lo.y, hi.y), count(lo.z, hi.z));
    for k in 0..cz {
        for j in 0..cy {
            for i in 0..cx {
                let on = [
                    i == 0,
                    i == cx - 1,
                    j == 0,
                    j == cy - 1,
                    k == 0,
                    k == cz - 1,
                ];
                if !on.iter().any(|&b| b) {
                    continue;
                }
                let p = lo + Vec3::new(i as f32, j as f32, k as f32) * d;
                let n = Vec3::new(
                    on[0] as i32 as f32 - on[1] as i32 as f32,
                    on[2] as i32 as f32 - on[3] as i32 as f32,
                    on[4] as i32 as f32 - on[5] as i32 as f32,
                );
                walls.push(p, Vec3::ZERO, 1.0, n, 0);
            }
        }
    }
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
    }
}

pub fn run(a: SphBlockArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.particles > 0 && a.steps > 0,
        "--particles and --steps must be positive"
    );
    anyhow::ensure!(
        a.radius_m > 0.0 && a.support_m > 2.0 * a.radius_m,
        "--support-m must exceed the particle diameter"
    );
    anyhow::ensure!(
        a.stiffness > 0.0 && a.exponent >= 1.0 && a.dt_s > 0.0,
        "--stiffness > 0, --exponent >= 1, --dt-s > 0"
    );
    let isa = a
        .isa
        .pair_isa()
        .map_err(|e| anyhow::anyhow!("--isa: {e}"))?;
    let threads = rayon::current_num_threads();
    if a.scaling {
        let rows: Vec<Measured> = [5_000, 10_000, 20_000, 30_000, 50_000, 100_000]
            .iter()
            .map(|&n| measure(&a, n))
            .collect();
        if a.json {
            let v: Vec<_> = rows
                .iter()
                .map(|m| {
                    json!({
                        "particles": m.particles, "walls": m.walls, "ms_per_step": m.ms_per_step,
                        "cpu_ms_per_step": m.cpu_ms_per_step,
                        "cpu_us_per_particle": m.cpu_ms_per_step.map(|c| 1e3 * c / m.particles as f64),
                        "search_share": m.search_share, "sort_share": m.sort_share,
                    })
                })
                .collect();
            println!(
                "{}",
                json!({ "threads": threads, "steps": a.steps, "rows": v })
            );
            return Ok(());
        }
        println!(
            "sph-block scaling: {} steps of {} s each, {threads} threads, pair loops {isa:?}",
            a.steps, a.dt_s
        );
        println!(
            "{:>9} {:>7} {:>11} {:>11} {:>14} {:>8} {:>8}",
            "particles", "walls", "ms/step", "CPU ms/step", "CPU us/particle", "sort %", "search %"
        );
        for m in &rows {
            let cpu = m.cpu_ms_per_step.unwrap_or(f64::NAN);
            println!(
                "{:>9} {:>7} {:>11.2} {:>11.2} {:>14.3} {:>8.1} {:>8.1}",
                m.particles,
                m.walls,
                m.ms_per_step,
                cpu,
                1e3 * cpu / m.particles as f64,
                100.0 * m.sort_share,
                100.0 * m.search_share
            );
        }
        return Ok(());
    }
    let m = measure(&a, a.particles);
    if a.json {
        println!(
            "{}",
            json!({
                "particles": m.particles, "walls": m.walls, "steps": a.steps, "dt_s": a.dt_s,
                "stiffness": a.stiffness, "exponent": a.exponent, "threads": threads,
                "isa": format!("{isa:?}"),
                "ms_per_step": m.ms_per_step, "cpu_ms_per_step": m.cpu_ms_per_step,
                "sort_share": m.sort_share, "search_share": m.search_share,
                "forces_share": m.forces_share, "integrate_share": m.integrate_share,
                "neighbours_per_particle": m.neighbours_per_particle,
                "mean_density_over_rest": m.density_over_rest,
                "interactions_per_s": m.interactions_per_s,
                "wall_crossings": m.crossings, "wall_s": m.wall_s,
            })
        );
    } else {
        println!(
            "sph-block: {} particles in a box of {} wall particles, {} steps of {} s, {threads} threads, pair loops {isa:?}",
            m.particles, m.walls, a.steps, a.dt_s
        );
        println!(
            "ms per step: {:.2} (grid build and permutation {:.0} %, neighbour search with the density {:.0} %, forces {:.0} %, integration {:.0} %)",
            m.ms_per_step,
            100.0 * m.sort_share,
            100.0 * m.search_share,
            100.0 * m.forces_share,
            100.0 * m.integrate_share
        );
        if let Some(c) = m.cpu_ms_per_step {
            println!("CPU ms per step (all threads): {c:.2}");
        }
        println!(
            "neighbours per particle {:.1}, {:.1} M interactions per second, mean density / rest {:.3}, wall crossings {}",
            m.neighbours_per_particle,
            m.interactions_per_s / 1e6,
            m.density_over_rest,
            m.crossings
        );
    }
    Ok(())
}
