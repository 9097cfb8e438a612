//! `kitefest bench step --scene FILE [--seconds S] [--warmup S] [--json]`: how fast a scene steps.
//! Runs `--warmup` simulated seconds to settle, then times every step of `--seconds` more: steps per second, ms per
//! step (median, p99), the real-time factor at the scene's step and each stage's share of the time;
//! with SPH wind also the particles (all and those in SPH), sub-steps per step and neighbour
//! interactions per second. CPU time is printed beside wall time: on a shared machine it is the
//! figure that speaks for the code.

use std::time::Instant;

use kitefest_server::experiments::sph_block::cpu_s;
use kitefest_server::sim::wind::sph::pairs::{Isa, PairIsa};
use kitefest_server::sim::world::STAGES;
use kitefest_server::sim::World;
use serde_json::json;

use crate::sim_cmd::percentiles_ms;

#[derive(clap::Args)]
pub struct StepArgs {
    #[arg(long, help = crate::scene_arg::HELP)]
    pub scene: std::path::PathBuf,
    /// Simulated seconds to time (after the warm-up).
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Simulated seconds of warm-up before timing (an SPH stream takes about 3.2 s to fill its
    /// region at 8 m/s).
    #[arg(long, default_value_t = 1.0)]
    pub warmup: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// SPH scenes: make every wind particle SPH (no ballistic far wake), to measure that cost.
    #[arg(long)]
    pub sph_all: bool,
    /// SPH scenes: `jet` or `box` in place of the scene's `[sph] formulation`.
    #[arg(long)]
    pub formulation: Option<String>,
    /// The instruction set of the SPH pair loops and of the `vlm` kites' lattice solve, `scalar`,
    /// `avx2` or `avx512` (default: the widest this CPU runs).
    #[arg(long)]
    pub isa: Option<String>,
}

/// SPH figures summed over the timed steps.
#[derive(Default)]
struct SphTally {
    steps: u64,
    substeps: u64,
    max_substeps: u32,
    particles: u64,
    active: u64,
    pairs: u64,
    sph_s: f64,
    /// Seconds in the sub-step passes: grid build and permutation, search with density, forces,
    /// integration; the rest of `sph_s` is the emitter, retirement, far wake and bookkeeping.
    phase_s: [f64; 4],
    crossings: u64,
}

pub fn run(a: StepArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.seconds.is_finite() && a.seconds > 0.0,
        "--seconds must be positive"
    );
    anyhow::ensure!(
        a.warmup.is_finite() && a.warmup >= 0.0,
        "--warmup must be zero or positive"
    );
    let mut scene = crate::scene_arg::load(&a.scene)?;
    if let Some(f) = &a.formulation {
        scene.sph.formulation = super::aero_exp::parse_formulation(f)?;
        scene.validate(&a.scene.display().to_string())?;
    }
    // after the validation: a scene file may not ask for an unbounded active region
    if a.sph_all {
        scene.sph.active_downstream_m = f32::INFINITY;
    }
    let mut world = World::from_scene(&scene);
    if let Some(isa) = &a.isa {
        let isa = match isa.as_str() {
            "scalar" => Isa::Scalar,
            "avx2" => Isa::Avx2,
            "avx512" => Isa::Avx512,
            other => anyhow::bail!("--isa: unknown `{other}` (scalar, avx2, avx512)"),
        };
        let isa = PairIsa::new(isa)?;
        world.set_sph_isa(isa);
        world.set_vlm_isa(isa);
    }
    let dt = world.dt() as f64;
    for _ in 0..(a.warmup / dt).round() as u64 {
        world.step(&[]);
    }
    let before = world.stage_timings().clone();
    let steps = (a.seconds / dt).round().max(1.0) as u64;
    let mut step_ns = Vec::with_capacity(steps as usize);
    // per-stage medians too: on a shared machine the means carry the other processes' preemptions
    let mut per_stage: Vec<Vec<u64>> = vec![Vec::with_capacity(steps as usize); STAGES.len()];
    let mut sph = SphTally::default();
    let wall = Instant::now();
    let cpu0 = cpu_s();
    for _ in 0..steps {
        let t0 = Instant::now();
        world.step(&[]);
        step_ns.push(t0.elapsed().as_nanos() as u64);
        if let Some(st) = world.sph_stats() {
            sph.steps += 1;
            sph.substeps += st.substeps as u64;
            sph.max_substeps = sph.max_substeps.max(st.substeps);
            sph.particles += st.particles as u64;
            sph.active += st.active as u64;
            sph.pairs += st.neighbour_pairs + st.sensor_pairs;
            sph.sph_s += st.total_s;
            for (a, t) in
                sph.phase_s
                    .iter_mut()
                    .zip([st.sort_s, st.search_s, st.forces_s, st.integrate_s])
            {
                *a += t;
            }
            sph.crossings += st.crossings;
        }
        for (v, t) in per_stage.iter_mut().zip(&world.stage_timings().last_ns) {
            v.push(*t);
        }
    }
    let stage_median_us: Vec<f64> = per_stage
        .iter_mut()
        .map(|v| percentiles_ms(v).0 * 1e3)
        .collect();
    let wall_s = wall.elapsed().as_secs_f64();
    let cpu_ms_per_step = cpu0
        .zip(cpu_s())
        .map(|(c0, c1)| 1e3 * (c1 - c0) / steps as f64);
    let after = world.stage_timings();
    let stage_ns: Vec<u64> = after
        .total_ns
        .iter()
        .zip(&before.total_ns)
        .map(|(a, b)| a - b)
        .collect();
    let stage_sum: u64 = stage_ns.iter().sum::<u64>().max(1);
    let (median_ms, p99_ms) = percentiles_ms(&mut step_ns);
    let steps_per_s = steps as f64 / wall_s;
    let rtf = steps_per_s * dt;
    let threads = rayon::current_num_threads();
    let line_nodes: Vec<usize> = world.line_views().iter().map(|l| l.points.len()).collect();
    let ns = sph.steps.max(1) as f64;
    let sph_json = (sph.steps > 0).then(|| {
        json!({
            "particles_mean": sph.particles as f64 / ns, "active_mean": sph.active as f64 / ns,
            "substeps_mean": sph.substeps as f64 / ns, "substeps_max": sph.max_substeps,
            "interactions_per_s": sph.pairs as f64 / sph.sph_s.max(1e-9),
            "interactions_per_step": sph.pairs as f64 / ns,
            "sph_ms_per_step": 1e3 * sph.sph_s / ns, "crossings": sph.crossings,
            "phase_ms_per_step": {
                "sort": 1e3 * sph.phase_s[0] / ns, "search": 1e3 * sph.phase_s[1] / ns,
                "forces": 1e3 * sph.phase_s[2] / ns, "integrate": 1e3 * sph.phase_s[3] / ns,
                "other": 1e3 * (sph.sph_s - sph.phase_s.iter().sum::<f64>()) / ns,
            },
        })
    });
    if a.json {
        let shares: serde_json::Map<String, serde_json::Value> = STAGES
            .iter()
            .zip(&stage_ns)
            .map(|(n, t)| (n.to_string(), json!(*t as f64 / stage_sum as f64)))
            .collect();
        println!(
            "{}",
            json!({
                "scene": scene.name, "dt_s": dt, "steps": steps, "kites": world.kite_ids().len(),
                "line_nodes": line_nodes, "rayon_threads": threads,
                "steps_per_s": steps_per_s, "real_time_factor": rtf,
                "ms_per_step_median": median_ms, "ms_per_step_p99": p99_ms, "stage_share": shares,
                "cpu_ms_per_step": cpu_ms_per_step, "sph": sph_json,
                "stage_median_us": STAGES.iter().zip(&stage_median_us).map(|(n, m)| (n.to_string(), json!(m))).collect::<serde_json::Map<_, _>>(),
            })
        );
        return Ok(());
    }
    println!(
        "scene {}: {} kites, line nodes {:?}, dt {:.4} s, {} rayon threads",
        scene.name,
        world.kite_ids().len(),
        line_nodes,
        dt,
        threads
    );
    println!(
        "{steps} steps in {wall_s:.3} s: {steps_per_s:.0} steps/s, {rtf:.3} x real time; ms per step median {median_ms:.4}, p99 {p99_ms:.4}"
    );
    if let Some(c) = cpu_ms_per_step {
        println!("CPU ms per step (all threads): {c:.3}");
    }
    if sph.steps > 0 {
        println!(
            "SPH wind: {:.0} particles ({:.0} in SPH) on average, sub-steps per step mean {:.2}, max {}; {:.1} M neighbour interactions per second ({:.0} per step); sheet crossings {}",
            sph.particles as f64 / ns,
            sph.active as f64 / ns,
            sph.substeps as f64 / ns,
            sph.max_substeps,
            sph.pairs as f64 / sph.sph_s.max(1e-9) / 1e6,
            sph.pairs as f64 / ns,
            sph.crossings
        );
        let ms = |t: f64| 1e3 * t / ns;
        println!(
            "  SPH ms per step {:.3}: grid and permutation {:.3}, search with density {:.3}, forces {:.3}, integration {:.3}, emitter, retirement, far wake and sums {:.3}",
            ms(sph.sph_s),
            ms(sph.phase_s[0]),
            ms(sph.phase_s[1]),
            ms(sph.phase_s[2]),
            ms(sph.phase_s[3]),
            ms(sph.sph_s - sph.phase_s.iter().sum::<f64>())
        );
    }
    println!(
        "  {:<14} {:>7} {:>12} {:>14}",
        "stage", "share", "mean us", "median us"
    );
    for ((n, t), med) in STAGES.iter().zip(&stage_ns).zip(&stage_median_us) {
        println!(
            "  {n:<14} {:>6.1}% {:>12.2} {:>14.2}",
            100.0 * *t as f64 / stage_sum as f64,
            *t as f64 / steps as f64 / 1e3,
            med
        );
    }
    Ok(())
}
