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
use std::path::Path;
use std::process::Command;

use anyhow::Context;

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
    /// gamma of the pressure law (1: the reference's WCSPH, p = B (rho / rho_0 - 1)).
    #[arg(long, default_value_t = 1.0)]
    pub exponent: f32,
    /// Fixed time step, s.
    #[arg(long, default_value_t = 0.0005)]
    pub dt_s: f32,
    /// Steps to time, each of --dt-s seconds.
    #[arg(long, default_value_t = 100)]
    pub steps: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Instruction set of the pair loops: the widest this CPU runs, or one forced (to compare).
    #[arg(long, value_enum, default_value_t = Isa::Auto)]
    pub isa: Isa,
    /// A script that runs the reference SPH code on the same scene: called as `bash SCRIPT
    /// THREADS STEPS` (THREADS this run's rayon thread count), it must print
    /// `Average time: SimStep: X ms` (SPlisHSPlasH's own timer) and may print
    /// `WALL_MS_PER_STEP X` and `Number of boundary particles: N`; both codes are then run
    /// `--repeat` times, alternately, and both, their ratios and the medians are printed.
    #[arg(long, value_name = "SCRIPT")]
    pub reference: Option<std::path::PathBuf>,
    /// Runs of each code with --reference (alternating, so both see the same load).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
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
    if let Some(script) = &a.reference {
        return side_by_side(&a, &spec, threads, script);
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

/// What the reference script printed for one run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Reference {
    /// Its own mean time of a simulation step, ms (SPlisHSPlasH's `SimStep` timer).
    sim_step_ms: f64,
    /// Wall time of its whole run over the steps, ms per step (set-up included).
    wall_ms: Option<f64>,
    fluid: Option<usize>,
    boundary: Option<usize>,
}

/// Reads the reference's figures from its output: `Average time: SimStep: X ms` (required),
/// `WALL_MS_PER_STEP X`, `Number of fluid particles: N`, `Number of boundary particles: N`.
fn parse_reference(text: &str) -> anyhow::Result<Reference> {
    let mut r = Reference::default();
    let mut sim_step = None;
    let num = |s: &str| s.trim().trim_end_matches("ms").trim().to_string();
    for line in text.lines() {
        if let Some(v) = line.split("Average time: SimStep:").nth(1) {
            sim_step = Some(num(v).parse::<f64>()?);
        } else if let Some(v) = line.split("WALL_MS_PER_STEP").nth(1) {
            r.wall_ms = Some(num(v).parse::<f64>()?);
        } else if let Some(v) = line.split("Number of fluid particles:").nth(1) {
            r.fluid = Some(num(v).parse::<usize>()?);
        } else if let Some(v) = line.split("Number of boundary particles:").nth(1) {
            r.boundary = Some(num(v).parse::<usize>()?);
        }
    }
    r.sim_step_ms = sim_step.ok_or_else(|| {
        anyhow::anyhow!("no `Average time: SimStep: X ms` line in its output:\n{text}")
    })?;
    Ok(r)
}

/// Runs `bash script threads steps` and reads its figures.
fn run_reference(script: &Path, threads: usize, steps: usize) -> anyhow::Result<Reference> {
    let out = Command::new("bash")
        .arg(script)
        .arg(threads.to_string())
        .arg(steps.to_string())
        .output()
        .with_context(|| format!("--reference: running {}", script.display()))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    anyhow::ensure!(
        out.status.success(),
        "--reference: {} exited with {}: {}{}",
        script.display(),
        out.status,
        stdout,
        String::from_utf8_lossy(&out.stderr)
    );
    parse_reference(&stdout).with_context(|| format!("--reference: {}", script.display()))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// `--reference`: this block and the reference, `--repeat` times alternately, with the ratio of
/// the reference's ms per step to ours per pair of runs and of the medians.
fn side_by_side(
    a: &SphBlockArgs,
    spec: &BlockSpec,
    threads: usize,
    script: &Path,
) -> anyhow::Result<()> {
    anyhow::ensure!(a.repeat > 0, "--repeat must be positive");
    let isa = spec.isa;
    let mut rows = Vec::new();
    for _ in 0..a.repeat {
        let m = measure(spec, a.particles);
        let r = run_reference(script, threads, a.steps)?;
        rows.push((m, r));
    }
    let ours = median(rows.iter().map(|(m, _)| m.ms_per_step).collect());
    let theirs = median(rows.iter().map(|(_, r)| r.sim_step_ms).collect());
    let theirs_wall = rows
        .iter()
        .map(|(_, r)| r.wall_ms)
        .collect::<Option<Vec<f64>>>()
        .map(median);
    let (m0, r0) = (&rows[0].0, rows[0].1);
    let same =
        r0.fluid.is_none_or(|n| n == m0.particles) && r0.boundary.is_none_or(|n| n == m0.walls);
    if a.json {
        let runs: Vec<_> = rows
            .iter()
            .map(|(m, r)| {
                json!({
                    "kitefest_ms_per_step": m.ms_per_step, "kitefest_cpu_ms_per_step": m.cpu_ms_per_step,
                    "search_share": m.search_share, "neighbours_per_particle": m.neighbours_per_particle,
                    "mean_density_over_rest": m.density_over_rest, "wall_crossings": m.crossings,
                    "reference_sim_step_ms": r.sim_step_ms, "reference_wall_ms_per_step": r.wall_ms,
                    "ratio": r.sim_step_ms / m.ms_per_step,
                })
            })
            .collect();
        println!(
            "{}",
            json!({
                "particles": m0.particles, "walls": m0.walls,
                "reference_particles": r0.fluid, "reference_walls": r0.boundary, "same_counts": same,
                "steps": a.steps, "dt_s": a.dt_s, "stiffness": a.stiffness, "exponent": a.exponent,
                "threads": threads, "isa": format!("{isa:?}"), "runs": runs,
                "median_kitefest_ms_per_step": ours, "median_reference_sim_step_ms": theirs,
                "median_reference_wall_ms_per_step": theirs_wall, "median_ratio": theirs / ours,
            })
        );
        return Ok(());
    }
    let count = |c: Option<usize>| c.map_or("?".to_string(), |n| n.to_string());
    println!(
        "sph-block against {}: {} steps of {} s, {threads} threads, pair loops {isa:?}",
        script.display(),
        a.steps,
        a.dt_s
    );
    println!(
        "kitefest: {} fluid and {} wall particles; reference: {} fluid and {} boundary particles{}",
        m0.particles,
        m0.walls,
        count(r0.fluid),
        count(r0.boundary),
        if same {
            " (the same)"
        } else {
            " (THE SCENES DIFFER)"
        }
    );
    println!(
        "{:>4} {:>14} {:>17} {:>18} {:>7}",
        "run", "kitefest ms", "reference ms", "reference wall ms", "ratio"
    );
    for (i, (m, r)) in rows.iter().enumerate() {
        println!(
            "{:>4} {:>14.2} {:>17.2} {:>18} {:>7.2}",
            i + 1,
            m.ms_per_step,
            r.sim_step_ms,
            r.wall_ms.map_or("-".to_string(), |w| format!("{w:.2}")),
            r.sim_step_ms / m.ms_per_step
        );
    }
    println!(
        "median: kitefest {ours:.2} ms per step, reference {theirs:.2} ms (wall {}): ratio {:.2}",
        theirs_wall.map_or("-".to_string(), |w| format!("{w:.2}")),
        theirs / ours
    );
    println!(
        "kitefest: neighbours per particle {:.1}, search {:.0} %, mean density / rest {:.3}, wall crossings {}",
        m0.neighbours_per_particle,
        100.0 * m0.search_share,
        m0.density_over_rest,
        m0.crossings
    );
    Ok(())
}

/// The file under the charts' directory that `kitefest chart` reads the side-by-side runs from:
/// a JSON array of `kitefest bench sph-block --reference SCRIPT --json` outputs (one per thread
/// count). The reference code is not part of the project, so the chart does not run it; it
/// renders the recorded runs.
pub const REFERENCE_RUNS: &str = "sph_block_reference.json";

/// The RESULTS.md section of the side-by-side runs recorded in [`REFERENCE_RUNS`].
pub fn chart_section(ctx: &super::chart::ChartCtx) -> anyhow::Result<String> {
    let path = ctx.dir.join(REFERENCE_RUNS);
    let mut md = String::from("## 5. The SPH solver against SPlisHSPlasH\n\n");
    md += "`kitefest bench sph-block` steps the reference's scene: SPlisHSPlasH's (2.19.0) WCSPH block \
           with Akinci boundaries, a 2 x 1 x 2 m block of 28 899 fluid particles (radius 0.025 m, \
           support 0.1 m, Poly6 density, Spiky pressure gradient) two spacings inside a 3.1 m cube whose \
           whole surface is one layer of 42 008 wall particles (regular triangle sampling at 1.5 \
           radii), gravity on, p = 50 000 (rho / rho_0 - 1) Pa, dt = 0.0005 s, 100 steps. \
           `--reference SCRIPT` runs a script that runs the reference on the same scene with the same \
           thread count, alternately with ours, and prints both, their ratio and the medians; the \
           reference's figure is its own `SimStep` timer. Both clamp the pressure at zero. What differs: the \
           reference's particle mass is 0.8 d^3 rho_0 and it has no viscosity here; ours takes rho_0 \
           from the lattice and has the thesis' viscosity and Monaghan's artificial viscosity (the SPH \
           wind's solver as it is). Runs recorded in `results/sph_block_reference.json`; \
           re-record with `RAYON_NUM_THREADS=t kitefest bench sph-block --isa avx2 --reference SCRIPT \
           --json` for t = 1 and 2 (and `--isa avx512`) and paste the outputs as a JSON array.\n\n";
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(_) => {
            md += "No runs recorded.\n\n";
            return Ok(md);
        }
    };
    let runs: Vec<serde_json::Value> =
        serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    md += "| threads | pair loops | fluid | walls (reference) | kitefest ms per step | SPlisHSPlasH ms per step | ratio | runs | neighbours per particle | mean density / rest | crossings |\n";
    md += "|---|---|---|---|---|---|---|---|---|---|---|\n";
    let mut ratios = Vec::new();
    for r in &runs {
        let f = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
        let first = &r["runs"][0];
        let ratio = f("median_ratio");
        ratios.push((
            r["threads"].as_u64().unwrap_or(0),
            r["isa"].as_str().unwrap_or("?").to_string(),
            ratio,
        ));
        md += &format!(
            "| {} | {} | {} | {} ({}) | {:.1} | {:.1} | {:.2} | {} | {:.1} | {:.3} | {} |\n",
            r["threads"],
            r["isa"].as_str().unwrap_or("?"),
            r["particles"],
            r["walls"],
            r["reference_walls"],
            f("median_kitefest_ms_per_step"),
            f("median_reference_sim_step_ms"),
            ratio,
            r["runs"].as_array().map_or(0, |v| v.len()),
            first["neighbours_per_particle"]
                .as_f64()
                .unwrap_or(f64::NAN),
            first["mean_density_over_rest"].as_f64().unwrap_or(f64::NAN),
            first["wall_crossings"],
        );
    }
    md += "\nMedians of alternating runs on the shared 2-core machine (the ratio is of the medians).\n\n";
    let words: Vec<String> = ratios
        .iter()
        .map(|(t, isa, x)| {
            format!(
                "{x:.2}x on {t} thread{} ({isa})",
                if *t == 1 { "" } else { "s" }
            )
        })
        .collect();
    ctx.headline(format!(
        "SPH solver against SPlisHSPlasH on its WCSPH block (28 899 fluid, 42 008 wall particles): {}.",
        words.join(", ")
    ));
    Ok(md)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_output_is_read_and_a_missing_step_time_is_an_error() {
        let text = "Number of fluid particles: 28899\nNumber of boundary particles: 42008\n\
                    Average time: SimStep: 87.812 ms\nAverage time: neighborhood_search: 30.1 ms\n\
                    WALL_MS_PER_STEP 90.61\n";
        let r = parse_reference(text).expect("parsed");
        assert_eq!(r.fluid, Some(28_899));
        assert_eq!(r.boundary, Some(42_008));
        assert!((r.sim_step_ms - 87.812).abs() < 1e-9 && r.wall_ms == Some(90.61));
        let e = parse_reference("Number of fluid particles: 10\n").expect_err("no SimStep");
        assert!(e.to_string().contains("SimStep"), "{e}");
    }
}
