//! `kitefest sim --scene FILE --seconds S [--input FILE] [--trace out.csv] [--json]`: runs a scene
//! headless, its pilots' input from a timeline file if one is given, and prints a summary (simulated and wall time, real-time factor, ms per step, and per kite its
//! height, line elevation and tension at the hand), or with `--json` the final state (its
//! wall-clock figures in a `timing` member that `--no-timing` leaves out) and the first resets
//! of the run (`events`: time, kite or line, cause and reason).

use std::io::{IsTerminal, Write};
use std::time::Instant;

use anyhow::Context;
use kitefest_server::sim::input_script::InputScript;
use kitefest_server::sim::{Scene, SimEvent, World};
use serde_json::json;

#[derive(clap::Args)]
pub struct SimArgs {
    #[arg(long, help = crate::scene_arg::HELP)]
    pub scene: std::path::PathBuf,
    /// Pilots' input timeline (TOML, see docs/scenes.md "Input timelines"), applied as a
    /// room applies its pilots' messages.
    #[arg(long)]
    pub input: Option<std::path::PathBuf>,
    /// Simulated seconds.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Write every kite's state every step to this CSV file.
    #[arg(long)]
    pub trace: Option<std::path::PathBuf>,
    /// Print the final state as one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// With `--json` and SPH wind: include up to N wind particle positions (`wind.sample`).
    #[arg(long, default_value_t = 0)]
    pub wind_sample: usize,
    /// With `--json`: leave out the `timing` member (wall-clock figures), so that the same
    /// scene and seconds print the same bytes.
    #[arg(long)]
    pub no_timing: bool,
}

/// SPH wind over a run: particles (last step), sub-steps per step (mean, max).
#[derive(Default)]
struct WindTally {
    steps: u64,
    substeps: u64,
    max_substeps: u32,
    crossings: u64,
    /// Wind-wind and wind-sensor pairs visited, and seconds in the SPH wind.
    pairs: u64,
    sph_s: f64,
}

/// Elevation of the line from the hand to its kite end (the bridle point), degrees above the
/// horizontal.
pub fn elevation_deg(hand: glam::Vec3, kite: glam::Vec3) -> f32 {
    let d = kite - hand;
    d.y.atan2((d.x * d.x + d.z * d.z).sqrt()).to_degrees()
}

/// Median and 99th percentile of step times, ms.
pub fn percentiles_ms(step_ns: &mut [u64]) -> (f64, f64) {
    if step_ns.is_empty() {
        return (0.0, 0.0);
    }
    step_ns.sort_unstable();
    let at = |q: f64| step_ns[((step_ns.len() - 1) as f64 * q).round() as usize] as f64 / 1e6;
    (at(0.5), at(0.99))
}

pub fn run(a: SimArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.seconds.is_finite() && a.seconds > 0.0,
        "--seconds must be positive"
    );
    let scene = crate::scene_arg::load(&a.scene)?;
    let mut world = World::from_scene(&scene);
    let mut player = match &a.input {
        Some(p) => Some(InputScript::from_file(p)?.player(&world)?),
        None => None,
    };
    let steps = (a.seconds / world.dt() as f64).round() as u64;
    let mut trace = open_trace(a.trace.as_deref())?;
    let bar = progress_bar(steps, a.json);
    let mut tally = RunTally {
        step_ns: Vec::with_capacity(steps as usize),
        ..RunTally::default()
    };
    let wall = Instant::now();
    for i in 0..steps {
        let t0 = Instant::now();
        let inputs = player.as_mut().map_or(&[][..], |p| p.inputs(world.tick()));
        world.step(inputs);
        tally.step_ns.push(t0.elapsed().as_nanos() as u64);
        tally.after_step(&mut world, a.json);
        if let Some(f) = trace.as_mut() {
            write_trace_rows(f, &world)?;
        }
        if let Some(b) = &bar {
            if i % 64 == 0 {
                b.set_position(i);
            }
        }
    }
    tally.wall_s = wall.elapsed().as_secs_f64();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let Some(mut f) = trace {
        f.flush()?;
    }
    if a.json {
        println!("{}", json_report(&scene, &world, &mut tally, &a));
    } else {
        print_summary(&scene, &world, &mut tally, steps);
    }
    Ok(())
}

/// The world's events a run keeps for its report (the first ones; all are counted).
const EVENTS_KEPT: usize = 100;

/// What a run counts besides the world: step times, resets, the SPH wind.
#[derive(Default)]
struct RunTally {
    step_ns: Vec<u64>,
    wall_s: f64,
    /// Kite resets and resets of lines without a kite.
    resets: usize,
    line_resets: usize,
    /// The first `EVENTS_KEPT` events, as the `events` member of `--json`.
    events: Vec<serde_json::Value>,
    wind: WindTally,
}

impl RunTally {
    /// Adds the last step's SPH figures and takes the world's events (the first five printed,
    /// unless the output is JSON).
    fn after_step(&mut self, world: &mut World, quiet: bool) {
        if let Some(st) = world.sph_stats() {
            let w = &mut self.wind;
            w.steps += 1;
            w.substeps += st.substeps as u64;
            w.max_substeps = w.max_substeps.max(st.substeps);
            w.crossings += st.crossings;
            w.pairs += st.neighbour_pairs + st.sensor_pairs;
            w.sph_s += st.total_s;
        }
        for e in world.drain_events() {
            let (who, cause, reason) = match &e {
                SimEvent::KiteReset {
                    kite,
                    cause,
                    reason,
                } => {
                    self.resets += 1;
                    (json!({ "kite": kite }), cause, reason)
                }
                SimEvent::LineReset {
                    line,
                    cause,
                    reason,
                } => {
                    self.line_resets += 1;
                    (json!({ "line": line }), cause, reason)
                }
            };
            let n = self.resets + self.line_resets;
            if n <= 5 && !quiet {
                eprintln!("t = {:.2} s: {e:?}", world.time_s());
            }
            if self.events.len() < EVENTS_KEPT {
                let mut v = who;
                v["t_s"] = json!(world.time_s());
                v["cause"] = json!(cause.name());
                v["reason"] = json!(reason);
                self.events.push(v);
            }
        }
    }
}

/// The `--trace` file with its header, if one was asked for.
fn open_trace(
    path: Option<&std::path::Path>,
) -> anyhow::Result<Option<std::io::BufWriter<std::fs::File>>> {
    let Some(p) = path else {
        return Ok(None);
    };
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
    );
    writeln!(f, "t_s,kite,x_m,y_m,z_m,qx,qy,qz,qw,vx_m_s,vy_m_s,vz_m_s,elevation_deg,tension_hand_n,tension_kite_n")?;
    Ok(Some(f))
}

/// One trace row per kite at the world's time.
fn write_trace_rows(f: &mut impl Write, world: &World) -> std::io::Result<()> {
    let t = world.time_s();
    for k in world.kite_views() {
        let (p, q, v) = (k.position, k.orientation, k.velocity);
        writeln!(
            f,
            "{t:.4},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            k.name,
            p.x,
            p.y,
            p.z,
            q.x,
            q.y,
            q.z,
            q.w,
            v.x,
            v.y,
            v.z,
            elevation_deg(k.hand, *k.line_points.last().unwrap_or(&p)),
            k.tension_hand_n,
            k.tension_kite_n
        )?;
    }
    Ok(())
}

/// A progress bar on a terminal (never with `--json`, never into a pipe).
fn progress_bar(steps: u64, json: bool) -> Option<indicatif::ProgressBar> {
    if !std::io::stderr().is_terminal() || json {
        return None;
    }
    let b = indicatif::ProgressBar::new(steps);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} steps {elapsed} ({eta} left)",
        )
        .expect("template"),
    );
    Some(b)
}

/// The final state as one JSON object. Everything but the `timing` member (wall-clock figures,
/// left out by `--no-timing`) is a function of the scene and the simulated time alone, so the
/// same run prints the same bytes.
fn json_report(
    scene: &Scene,
    world: &World,
    tally: &mut RunTally,
    a: &SimArgs,
) -> serde_json::Value {
    let kites: Vec<_> = world
        .kite_views()
        .iter()
        .map(|k| {
            let (p, q, v) = (k.position, k.orientation, k.velocity);
            json!({
                "id": k.id, "name": k.name,
                "position": [p.x, p.y, p.z],
                "orientation": [q.x, q.y, q.z, q.w],
                "velocity": [v.x, v.y, v.z],
                "height_m": p.y,
                "elevation_deg": elevation_deg(k.hand, *k.line_points.last().unwrap_or(&p)),
                "tension_hand_n": k.tension_hand_n,
                "tension_kite_n": k.tension_kite_n,
                "tails": k.tails.iter().map(|t| t.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>()).collect::<Vec<_>>(),
            })
        })
        .collect();
    let lines: Vec<_> = world
        .line_views()
        .iter()
        .map(|l| {
            json!({
                "name": l.name,
                "points": l.points.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
                "length_m": l.length_m,
                "tension_hand_n": l.tension_hand_n,
                "tension_kite_n": l.tension_kite_n,
                "kites": l.kites,
            })
        })
        .collect();
    let mut out = json!({
        "scene": scene.name,
        "simulated_s": world.time_s(),
        "kite_resets": tally.resets,
        "line_resets": tally.line_resets,
        "events": tally.events,
        "up": "y",
        "kites": kites,
        "lines": lines,
        "wind": wind_json(world, &tally.wind, a.wind_sample),
    });
    if let Some(p) = &a.input {
        out["input"] = json!(p.display().to_string());
    }
    if !a.no_timing {
        let (median_ms, p99_ms) = percentiles_ms(&mut tally.step_ns);
        let w = &tally.wind;
        out["timing"] = json!({
            "wall_s": tally.wall_s,
            "real_time_factor": world.time_s() / tally.wall_s,
            "ms_per_step_median": median_ms,
            "ms_per_step_p99": p99_ms,
            "sph_ms_per_step": 1e3 * w.sph_s / w.steps.max(1) as f64,
            "sph_interactions_per_s": w.pairs as f64 / w.sph_s.max(1e-9),
        });
    }
    out
}

/// The text summary: times, the SPH wind, and a row per kite.
fn print_summary(scene: &Scene, world: &World, tally: &mut RunTally, steps: u64) {
    let (sim_s, wall_s) = (world.time_s(), tally.wall_s);
    let (median_ms, p99_ms) = percentiles_ms(&mut tally.step_ns);
    println!(
        "scene {}: {:.2} s simulated in {:.3} s wall, {:.3} x real time",
        scene.name,
        sim_s,
        wall_s,
        sim_s / wall_s
    );
    println!(
        "ms per step: median {median_ms:.4}, p99 {p99_ms:.4} ({steps} steps of {} s)",
        world.dt()
    );
    if tally.resets + tally.line_resets > 0 {
        println!(
            "resets (non-finite or impossible state contained): {} of kites, {} of lines without one",
            tally.resets, tally.line_resets
        );
    }
    if let Some(st) = world.sph_stats() {
        let w = &tally.wind;
        println!(
            "SPH wind: {} particles ({} in SPH), sub-steps per step mean {:.2}, max {}; sheet crossings {}",
            st.particles,
            st.active,
            w.substeps as f64 / w.steps.max(1) as f64,
            w.max_substeps,
            w.crossings
        );
        println!(
            "SPH wind: {:.2} ms per step, {:.1} M neighbour interactions per second",
            1e3 * w.sph_s / w.steps.max(1) as f64,
            w.pairs as f64 / w.sph_s.max(1e-9) / 1e6
        );
    }
    println!(
        "{:<16} {:>9} {:>14} {:>16} {:>8}",
        "kite", "height_m", "elevation_deg", "tension_hand_n", "aoa_deg"
    );
    for (k, body) in world.kite_views().iter().zip(world.kites()) {
        let aoa = body.angle_of_attack_deg(world.wind_at(k.position));
        println!(
            "{:<16} {:>9.2} {:>14.1} {:>16.2} {:>8.1}",
            k.name,
            k.position.y,
            elevation_deg(k.hand, *k.line_points.last().unwrap_or(&k.position)),
            k.tension_hand_n,
            aoa
        );
    }
}

/// The `wind` member of `--json`: SPH particle count, sub-steps, and up to `sample` positions.
fn wind_json(world: &World, tally: &WindTally, sample: usize) -> serde_json::Value {
    let Some(st) = world.sph_stats() else {
        return json!({ "sph": false, "particles": 0 });
    };
    let ps = world.wind_particles();
    let stride = ps.len().div_ceil(sample.max(1)).max(1);
    let picked: Vec<_> = if sample == 0 {
        Vec::new()
    } else {
        ps.iter()
            .step_by(stride)
            .take(sample)
            .map(|p| [p.x, p.y, p.z])
            .collect()
    };
    json!({
        "sph": true,
        "particles": st.particles,
        "sph_particles": st.active,
        "substeps_last": st.substeps,
        "substeps_mean": tally.substeps as f64 / tally.steps.max(1) as f64,
        "substeps_max": tally.max_substeps,
        "crossings": tally.crossings,
        "sample": picked,
    })
}
