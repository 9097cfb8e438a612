//! `kitefest bench sph-block`: a dense block of fluid at rest density in a closed box of
//! one-layer Akinci wall particles, gravity on, fixed step (see
//! `kitefest_server::experiments::sph_block`): the SPH wind's solver on the scene other SPH codes
//! are measured on, so its speed compares on equal terms. Prints ms per step (wall
//! and CPU) and the shares of the grid build and permutation (`sort`) and of the neighbour search
//! (which sums the density in the same pass over the candidates). `--scaling` repeats the block
//! from 5 000 to 100 000 particles and prints the cost per step and per particle.

use kitefest_server::experiments::sph_block::{measure, BlockSpec, Measured};
use kitefest_server::sim::wind::sph::pairs::{self, IsaUnavailable, PairIsa};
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
    /// Steps to time (after one untimed step), each of --dt-s seconds.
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
    let spec = BlockSpec {
        radius_m: a.radius_m,
        support_m: a.support_m,
        rest_density: a.rest_density,
        stiffness: a.stiffness,
        exponent: a.exponent,
        dt_s: a.dt_s,
        steps: a.steps,
        isa,
    };
    if a.scaling {
        print_scaling(&a, &spec, threads);
        return Ok(());
    }
    let m = measure(&spec, a.particles);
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

/// `--scaling`: the block at 5 000 to 100 000 particles, a table (or JSON rows).
fn print_scaling(a: &SphBlockArgs, spec: &BlockSpec, threads: usize) {
    let isa = spec.isa;
    let rows: Vec<Measured> = [5_000, 10_000, 20_000, 30_000, 50_000, 100_000]
        .iter()
        .map(|&n| measure(spec, n))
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
        return;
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
}
