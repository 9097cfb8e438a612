//! `kitefest bench flight`: a scene's kite in a steady wind against the quasi-static prediction
//! (see `kitefest_server::experiments::flight_exp`), and its section of `kitefest chart`.
//!
//! `kitefest bench flight --scene server/scenes/thesis-single.toml --wind 8 --aero table --json`

use std::path::{Path, PathBuf};

use kitefest_server::experiments::flight_exp::{self, FlightResult, FlightSpec, Trim};
use kitefest_server::sim::kite::AeroModel;
use kitefest_server::sim::Scene;

use super::chart::ChartCtx;
use super::plot::{self, Marker, Series, XyChart, PALETTE};

#[derive(clap::Args)]
pub struct FlightArgs {
    #[arg(long, default_value = "thesis-single", help = crate::scene_arg::HELP)]
    pub scene: PathBuf,
    /// Wind speed at the reference height, m/s.
    #[arg(long, default_value_t = 8.0)]
    pub wind: f64,
    /// `okamoto` (or its older name `table`), `plate` or `sph`.
    #[arg(long, default_value = "okamoto")]
    pub aero: String,
    /// Line segments (default: the scene's).
    #[arg(long)]
    pub segments: Option<usize>,
    /// Line method: csm, xpbd or mass-spring (default: the scene's).
    #[arg(long)]
    pub method: Option<String>,
    /// Seconds to settle before measuring.
    #[arg(long, default_value_t = 20.0)]
    pub settle: f64,
    /// Seconds to average over.
    #[arg(long, default_value_t = 20.0)]
    pub average: f64,
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn parse_aero(s: &str) -> anyhow::Result<AeroModel> {
    match s {
        "okamoto" | "table" => Ok(AeroModel::Okamoto),
        "plate" => Ok(AeroModel::Plate),
        "vlm" => Ok(AeroModel::Vlm),
        "sph" => Ok(AeroModel::Sph),
        _ => anyhow::bail!("--aero: unknown model `{s}` (okamoto, plate, vlm, sph)"),
    }
}

pub fn run(a: FlightArgs) -> anyhow::Result<()> {
    let scene = crate::scene_arg::load(&a.scene)?;
    anyhow::ensure!(
        !scene.kites.is_empty(),
        "scene {} has no kite",
        a.scene.display()
    );
    anyhow::ensure!(
        a.wind > 0.0 && a.wind <= 40.0,
        "--wind: {} outside (0, 40] m/s",
        a.wind
    );
    anyhow::ensure!(
        a.settle >= 0.0 && a.average > 0.0 && a.settle + a.average <= 3600.0,
        "--settle/--average out of range"
    );
    if let Some(n) = a.segments {
        anyhow::ensure!((2..=2000).contains(&n), "--segments: {n} outside 2..=2000");
    }
    let method = a
        .method
        .as_deref()
        .map(super::line_exp::parse_method)
        .transpose()?;
    let r = flight_exp::run_flight(
        &scene,
        FlightSpec {
            wind_m_s: a.wind,
            aero: parse_aero(&a.aero)?,
            segments: a.segments,
            method,
            settle_s: a.settle,
            average_s: a.average,
        },
    );
    println!(
        "{}",
        if a.json {
            serde_json::to_string(&r)?
        } else {
            serde_json::to_string_pretty(&r)?
        }
    );
    Ok(())
}

fn aero_name(a: AeroModel) -> &'static str {
    a.name()
}

/// The SPH scene where it exists, else its table twin (the runs set each kite's aerodynamics).
fn flight_scene_path() -> &'static Path {
    [
        "server/scenes/thesis-single.toml",
        "server/scenes/thesis-single-table.toml",
    ]
    .iter()
    .map(Path::new)
    .find(|p| p.exists())
    .unwrap_or(Path::new("server/scenes/thesis-single.toml"))
}

/// What the section flies: the table at `table_winds` and, at 8 m/s, on `seg_counts` line
/// segments; SPH at `sph_winds`. Settling and averaging times, s.
struct FlightPlan {
    table_winds: Vec<f64>,
    sph_winds: Vec<f64>,
    seg_counts: Vec<usize>,
    t_settle: f64,
    t_avg: f64,
    s_settle: f64,
    s_avg: f64,
}

fn flight_plan(quick: bool) -> FlightPlan {
    if quick {
        FlightPlan {
            table_winds: vec![6.0, 10.0],
            sph_winds: vec![8.0],
            seg_counts: vec![10, 40],
            t_settle: 8.0,
            t_avg: 6.0,
            s_settle: 3.0,
            s_avg: 3.0,
        }
    } else {
        FlightPlan {
            table_winds: vec![4.0, 6.0, 8.0, 10.0, 12.0],
            sph_winds: vec![6.0, 10.0],
            seg_counts: vec![10, 20, 40, 80],
            t_settle: 20.0,
            t_avg: 20.0,
            s_settle: 6.0,
            s_avg: 6.0,
        }
    }
}

/// The plan's flights, in order: table by wind, table by segments, SPH by wind.
fn flight_specs(p: &FlightPlan) -> Vec<FlightSpec> {
    let spec = |wind_m_s: f64, aero: AeroModel, segments: Option<usize>| {
        let (settle_s, average_s) = match aero {
            AeroModel::Okamoto | AeroModel::Plate | AeroModel::Vlm => (p.t_settle, p.t_avg),
            AeroModel::Sph => (p.s_settle, p.s_avg),
        };
        FlightSpec {
            wind_m_s,
            aero,
            segments,
            method: None,
            settle_s,
            average_s,
        }
    };
    let mut specs = Vec::new();
    for w in &p.table_winds {
        specs.push(spec(*w, AeroModel::Okamoto, None));
    }
    for n in &p.seg_counts {
        specs.push(spec(8.0, AeroModel::Okamoto, Some(*n)));
    }
    for w in &p.sph_winds {
        specs.push(spec(*w, AeroModel::Sph, None));
    }
    specs
}

/// Runs the plan's flights, writes their chart and CSV, returns the RESULTS.md section.
pub fn chart_section(ctx: &ChartCtx) -> anyhow::Result<String> {
    let path = flight_scene_path();
    let scene = match Scene::from_file(path) {
        Ok(s) => s,
        Err(e) => return Ok(format!("## 3. Flight\n\nNot run: {e}.\n\n")),
    };
    let plan = flight_plan(ctx.quick);
    let specs = flight_specs(&plan);
    ctx.pb.inc_length(specs.len() as u64);
    let mut res: Vec<FlightResult> = Vec::new();
    for s in specs {
        ctx.pb.set_message(format!(
            "flight: {} at {} m/s",
            aero_name(s.aero),
            s.wind_m_s
        ));
        res.push(flight_exp::run_flight(&scene, s));
        ctx.pb.inc(1);
    }
    write_flight_csv(ctx, &res)?;
    let charts = [
        elevation_chart(&res),
        flight_cost_chart(&res, scene_segments(&scene)),
    ];
    plot::save_panels(&ctx.dir, "flight", &charts, 900, 650)?;
    let mut md = flight_intro(path, &plan);
    md += &flight_table(&res);
    md += "\n";
    md += &flight_words(&res);
    flight_headline(ctx, &res);
    md += &ladder_section(ctx, &plan)?;
    md += &trim_section(ctx)?;
    Ok(md)
}

/// The steps of the trim sub-section, Hz: the scene's own (100 Hz) among them, and 480 Hz as
/// the dt -> 0 end.
const TRIM_HZ: [u32; 5] = [30, 60, 100, 240, 480];

/// `thesis-single-table`'s trim (hand tension, elevation) against the step, on the plate and on
/// Okamoto's table: the chart `flight_trim_dt` and a table, each step against 1/480 s.
fn trim_section(ctx: &ChartCtx) -> anyhow::Result<String> {
    let name = "thesis-single-table";
    let path = format!("server/scenes/{name}.toml");
    let scene =
        Scene::from_file(Path::new(&path)).map_err(|e| anyhow::anyhow!("flight trim: {e}"))?;
    let (seconds, average) = if ctx.quick { (15.0, 5.0) } else { (25.0, 5.0) };
    let rungs = [
        (AeroModel::Plate, Marker::Triangle),
        (AeroModel::Okamoto, Marker::Square),
    ];
    ctx.pb.inc_length((rungs.len() * TRIM_HZ.len()) as u64);
    let mut runs: Vec<(AeroModel, Vec<Trim>)> = Vec::new();
    for (aero, _) in rungs {
        let mut sc = scene.clone();
        for k in &mut sc.kites {
            k.aero = aero;
        }
        let mut trims = Vec::new();
        for hz in TRIM_HZ {
            ctx.pb
                .set_message(format!("flight trim: {} at 1/{hz} s", aero_name(aero)));
            trims.push(flight_exp::trim_at(&sc, 1.0 / hz as f32, seconds, average));
            ctx.pb.inc(1);
        }
        runs.push((aero, trims));
    }
    let panel = |title: &str, y_label: &str, value: fn(&Trim) -> f64| XyChart {
        title: title.into(),
        x_label: "time step dt, s".into(),
        y_label: y_label.into(),
        log_x: true,
        log_y: false,
        series: runs
            .iter()
            .zip(rungs)
            .enumerate()
            .map(|(i, ((aero, trims), (_, marker)))| Series {
                label: Some(aero_name(*aero).to_string()),
                color: PALETTE[i],
                points: trims.iter().map(|t| (t.dt_s, value(t))).collect(),
                line: true,
                marker,
                dashed: false,
                point_labels: Vec::new(),
            })
            .collect(),
        legend_left: false,
        x_range: None,
        y_range: None,
    };
    let charts = [
        panel(
            "thesis-single-table: hand tension vs time step",
            "hand tension, N",
            |t| t.tension_hand_n,
        ),
        panel(
            "thesis-single-table: elevation vs time step",
            "elevation of the kite from the hand, degrees",
            |t| t.elevation_deg,
        ),
    ];
    plot::save_panels(&ctx.dir, "flight_trim_dt", &charts, 700, 500)?;
    let mut csv = Vec::new();
    for (aero, trims) in &runs {
        for t in trims {
            csv.push(vec![
                aero_name(*aero).to_string(),
                format!("{:.6}", t.dt_s),
                format!("{:.4}", t.tension_hand_n),
                format!("{:.4}", t.elevation_deg),
                t.resets.to_string(),
            ]);
        }
    }
    plot::write_csv(
        &ctx.dir,
        "flight_trim_dt",
        &["aero", "dt_s", "hand_tension_n", "elevation_deg", "resets"],
        &csv,
    )?;
    let mut md = format!(
        "### The trim against the time step: `{name}`\n\n\
         The scene's kite at 8 m/s on the plate and on Okamoto's table, {seconds:.0} s flown at \
         each step and the last {average:.0} s averaged (the scene's own step is 1/100 s). A \
         steady kite's trim is a property of the kite, not of the step: each step is compared \
         with 1/480 s, the dt -> 0 end of the sequence (asserted within 1 % by \
         `the_trim_does_not_move_with_the_step` in `tests/flight.rs`). Before the line's pull \
         turned the kite in the pose its step started from, the trim moved with the step, first \
         order in dt: on the plate 29.0, 32.0, 33.3 and 34.2 N at 1/30, 1/60, 1/100 and 1/240 s, \
         on Okamoto's table 32.7 N and 61.1 degrees at 1/30 s against 40.2 N and 59.3 degrees at \
         1/240 s. Data: \
         `results/flight_trim_dt.csv`.\n\n\
         ![trim against dt](results/flight_trim_dt.png)\n\n\
         | aero | dt (s) | hand tension (N) | against 1/480 s | elevation (deg) | against 1/480 s | resets |\n\
         |---|---|---|---|---|---|---|\n"
    );
    let mut worst = 0.0f64;
    for (aero, trims) in &runs {
        let r = trims.last().expect("a trim per step");
        for t in trims {
            let dt_pct = 100.0 * (t.tension_hand_n / r.tension_hand_n - 1.0);
            let de_pct = 100.0 * (t.elevation_deg / r.elevation_deg - 1.0);
            worst = worst.max(dt_pct.abs()).max(de_pct.abs());
            md += &format!(
                "| {} | 1/{:.0} | {:.2} | {:+.2} % | {:.2} | {:+.2} % | {} |\n",
                aero_name(*aero),
                1.0 / t.dt_s,
                t.tension_hand_n,
                dt_pct,
                t.elevation_deg,
                de_pct,
                t.resets
            );
        }
    }
    md += &format!(
        "\nThe largest difference from the 1/480 s trim, tension or elevation, over every step and both rungs: {worst:.2} %.\n\n"
    );
    Ok(md)
}

/// The scenes flown on every rung of the ladder.
const LADDER_SCENES: [&str; 3] = ["thesis-single", "thesis-box", "thesis-train"];
/// The rungs, each with its marker.
const LADDER_RUNGS: [(AeroModel, Marker); 4] = [
    (AeroModel::Okamoto, Marker::Square),
    (AeroModel::Plate, Marker::Triangle),
    (AeroModel::Vlm, Marker::Diamond),
    (AeroModel::Sph, Marker::Circle),
];

/// Each ladder scene on each rung at 8 m/s against the quasi-static prediction: a table and the
/// chart `flight_ladder` (error against cost; marker: the rung, colour: the scene).
fn ladder_section(ctx: &ChartCtx, p: &FlightPlan) -> anyhow::Result<String> {
    let mut rows: Vec<(&str, FlightResult)> = Vec::new();
    ctx.pb
        .inc_length((LADDER_SCENES.len() * LADDER_RUNGS.len()) as u64);
    for name in LADDER_SCENES {
        let path = format!("server/scenes/{name}.toml");
        let scene = Scene::from_file(Path::new(&path))
            .map_err(|e| anyhow::anyhow!("flight ladder: {e}"))?;
        for (aero, _) in LADDER_RUNGS {
            ctx.pb
                .set_message(format!("flight ladder: {name} on {}", aero_name(aero)));
            let (settle_s, average_s) = match aero {
                AeroModel::Sph => (p.s_settle, p.s_avg),
                _ => (p.t_settle, p.t_avg),
            };
            let spec = FlightSpec {
                wind_m_s: 8.0,
                aero,
                segments: None,
                method: None,
                settle_s,
                average_s,
            };
            rows.push((name, flight_exp::run_flight(&scene, spec)));
            ctx.pb.inc(1);
        }
    }
    let mut series = Vec::new();
    for (si, name) in LADDER_SCENES.iter().enumerate() {
        for (aero, marker) in LADDER_RUNGS {
            let pts: Vec<&FlightResult> = rows
                .iter()
                .filter(|(n, r)| n == name && r.spec.aero == aero && r.finite)
                .map(|(_, r)| r)
                .collect();
            series.push(Series {
                label: Some(format!("{name} on {}", aero_name(aero))),
                color: PALETTE[[0, 1, 2][si]],
                points: pts
                    .iter()
                    .map(|r| (r.wall_per_sim_s, r.error_deg.max(1e-2)))
                    .collect(),
                line: false,
                marker,
                dashed: false,
                point_labels: pts.iter().map(|_| "dt 1/60".to_string()).collect(),
            });
        }
    }
    plot::save(
        &ctx.dir,
        "flight_ladder",
        &XyChart {
            title: "Flight on each rung at 8 m/s: elevation error vs cost".into(),
            x_label: "cost: wall seconds per simulated second".into(),
            y_label: "|measured - quasi-static| elevation, degrees".into(),
            log_x: true,
            log_y: true,
            series,
            legend_left: true,
            x_range: None,
            y_range: None,
        },
    )?;
    let mut md = format!(
        "### The ladder in flight: `thesis-single`, `thesis-box`, `thesis-train` on every rung\n\n\
         Each scene at 8 m/s on Okamoto's table, the plate, the vortex lattice ({} s to settle, {} s averaged) and the SPH \
         jet ({} s + {} s; the scene's own SPH settings); the SPH box formulation is not flown here (it is measured on the \
         held plate in section 2). For the train the force is its three kites' sum and the height its lower kite's. The \
         prediction is the heavy line with tails from the measured force. One run alone: `kitefest bench flight --scene \
         server/scenes/thesis-box.toml --wind 8 --aero vlm --json`.\n\n![flight ladder](results/flight_ladder.png)\n\n\
         | scene | aero | elevation (deg) | predicted (deg) | error (deg) | kite height (m) | L (N) | D (N) | cost (wall s per sim s) |\n\
         |---|---|---|---|---|---|---|---|---|\n",
        p.t_settle, p.t_avg, p.s_settle, p.s_avg
    );
    for (name, r) in &rows {
        md += &format!(
            "| {name} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.3} |\n",
            aero_name(r.spec.aero),
            if r.finite {
                format!("{:.2}", r.elevation_deg)
            } else {
                format!("non-finite ({} resets)", r.resets)
            },
            r.predicted_heavy_tails_deg,
            r.error_deg,
            r.kite_height_m,
            r.lift_n,
            r.drag_n,
            r.wall_per_sim_s
        );
    }
    md += "\nThe train's quasi-static error is the prediction's: it treats the train as one kite at the line's end.\n\n";
    Ok(md)
}

/// `flight.csv`: every flight.
fn write_flight_csv(ctx: &ChartCtx, res: &[FlightResult]) -> anyhow::Result<()> {
    let f = |v: f64| format!("{v:.4}");
    let rows: Vec<Vec<String>> = res
        .iter()
        .map(|r| {
            vec![
                aero_name(r.spec.aero).into(),
                format!("{}", r.spec.wind_m_s),
                r.segments.to_string(),
                r.finite.to_string(),
                r.resets.to_string(),
                f(r.elevation_deg),
                f(r.elevation_std_deg),
                f(r.kite_height_m),
                f(r.kite_to_line_end_m),
                f(r.lift_n),
                f(r.drag_n),
                f(r.weight_n),
                f(r.tail_drag_n),
                f(r.predicted_light_deg),
                f(r.predicted_heavy_deg),
                f(r.predicted_heavy_tails_deg),
                f(r.error_deg),
                format!("{:.4e}", r.wall_per_sim_s),
            ]
        })
        .collect();
    plot::write_csv(
        &ctx.dir,
        "flight",
        &[
            "aero",
            "wind_m_s",
            "segments",
            "finite",
            "resets",
            "elevation_deg",
            "elevation_std_deg",
            "kite_height_m",
            "kite_to_line_end_m",
            "lift_n",
            "drag_n",
            "weight_n",
            "tail_drag_n",
            "predicted_light_deg",
            "predicted_heavy_deg",
            "predicted_heavy_tails_deg",
            "error_deg",
            "wall_s_per_sim_s",
        ],
        &rows,
    )
}

/// Segments of the scene's first kite's line (0 without one).
fn scene_segments(scene: &Scene) -> usize {
    (scene
        .kites
        .first()
        .and_then(|k| scene.lines.iter().find(|l| l.name == k.line)))
    .map(|l| (l.length_m / l.segment_length_m).round() as usize)
    .unwrap_or(0)
}

/// The finite flights on `aero` with the scene's own segments, by wind speed.
fn by_wind(res: &[FlightResult], aero: AeroModel) -> Vec<&FlightResult> {
    let mut v: Vec<&FlightResult> = res
        .iter()
        .filter(|r| r.spec.aero == aero && r.spec.segments.is_none() && r.finite)
        .collect();
    v.sort_by(|x, y| x.spec.wind_m_s.total_cmp(&y.spec.wind_m_s));
    v
}

/// The elevation measured and predicted against the wind, per aerodynamic model.
fn elevation_chart(res: &[FlightResult]) -> XyChart {
    let mut series = Vec::new();
    for (i, a) in [AeroModel::Okamoto, AeroModel::Sph].into_iter().enumerate() {
        let rs = by_wind(res, a);
        let c = PALETTE[if i == 0 { 0 } else { 3 }];
        series.push(Series {
            label: Some(format!("{} measured", aero_name(a))),
            color: c,
            points: rs
                .iter()
                .map(|r| (r.spec.wind_m_s, r.elevation_deg))
                .collect(),
            line: true,
            marker: Marker::Circle,
            dashed: false,
            point_labels: Vec::new(),
        });
        series.push(Series::reference(
            format!("{}: quasi-static, heavy line + tails", aero_name(a)),
            c,
            rs.iter()
                .map(|r| (r.spec.wind_m_s, r.predicted_heavy_tails_deg))
                .collect(),
        ));
        series.push(Series {
            label: Some(format!("{}: quasi-static, light line", aero_name(a))),
            color: c,
            points: rs
                .iter()
                .map(|r| (r.spec.wind_m_s, r.predicted_light_deg))
                .collect(),
            line: false,
            marker: Marker::Cross,
            dashed: false,
            point_labels: Vec::new(),
        });
    }
    XyChart {
        title: "thesis-single: line elevation vs wind".into(),
        x_label: "wind speed at 10 m, m/s".into(),
        y_label: "elevation of the kite from the hand, degrees".into(),
        log_x: false,
        log_y: false,
        series,
        legend_left: false,
        x_range: None,
        y_range: Some((0.0, 90.0)),
    }
}

/// The elevation error against the cost: by line segments (table, 8 m/s) and by wind speed.
fn flight_cost_chart(res: &[FlightResult], default_segments: usize) -> XyChart {
    let mut segs: Vec<&FlightResult> = res
        .iter()
        .filter(|r| r.spec.segments.is_some() && r.finite)
        .collect();
    segs.sort_by_key(|r| r.segments);
    let point = |r: &&FlightResult| (r.wall_per_sim_s, r.error_deg.max(1e-3));
    let mut ec = vec![Series {
        label: Some("table, 8 m/s, by line segments (written beside, dt 1/60 s)".into()),
        color: PALETTE[0],
        points: segs.iter().map(point).collect(),
        line: true,
        marker: Marker::Circle,
        dashed: false,
        point_labels: segs.iter().map(|r| format!("{} seg", r.segments)).collect(),
    }];
    for (i, a) in [AeroModel::Okamoto, AeroModel::Sph].into_iter().enumerate() {
        ec.push(Series {
            label: Some(format!(
                "{}, by wind speed ({default_segments} segments)",
                aero_name(a)
            )),
            color: PALETTE[if i == 0 { 2 } else { 3 }],
            points: by_wind(res, a).iter().map(point).collect(),
            line: false,
            marker: if i == 0 {
                Marker::Triangle
            } else {
                Marker::Square
            },
            dashed: false,
            point_labels: Vec::new(),
        });
    }
    XyChart {
        title: "Elevation error vs cost".into(),
        x_label: "cost: wall seconds per simulated second".into(),
        y_label: "|measured - quasi-static| elevation, degrees".into(),
        log_x: true,
        log_y: true,
        series: ec,
        legend_left: false,
        x_range: None,
        y_range: None,
    }
}

/// The section's heading and what was measured.
fn flight_intro(path: &Path, p: &FlightPlan) -> String {
    let mut md = String::from("## 3. Flight: `thesis-single` against the quasi-static kite\n\n");
    md += &format!(
        "The scene `{}` at several wind speeds, table aerodynamics ({} s to settle, then \
         {} s averaged) and SPH ({} s + {} s). Measured: the elevation of the kite seen from the hand, and the \
         kite's own aerodynamic force (the sum of its sensor forces) split into lift (vertical) and drag (along the wind). \
         Predicted from those: tan(theta) = (L - W) / D for a light line (crosses), and the catenary of the scene's line \
         under the kite's pull (dashed), with the tails' weight in W and their ribbon drag estimated at the reference wind \
         (not in the sensor forces). One run alone: `kitefest bench flight --scene server/scenes/thesis-single.toml --wind 8 \
         --aero table --json`. Data: `results/flight.csv`.\n\n![flight](results/flight.png)\n\n",
        path.display(),
        p.t_settle,
        p.t_avg,
        p.s_settle,
        p.s_avg
    );
    md
}

/// One row per flight.
fn flight_table(res: &[FlightResult]) -> String {
    let mut md = String::from("| aero | wind (m/s) | segments | elevation (deg) | +- | predicted heavy+tails | light line | L (N) | D (N) | W (N) | kite to line end (m) | error (deg) | cost |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in res {
        md += &format!(
            "| {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} | {:.1} | {:.2e} |\n",
            aero_name(r.spec.aero),
            r.spec.wind_m_s,
            r.segments,
            if r.finite { format!("{:.1}", r.elevation_deg) } else { format!("non-finite ({} resets)", r.resets) },
            r.elevation_std_deg,
            r.predicted_heavy_tails_deg,
            r.predicted_light_deg,
            r.lift_n,
            r.drag_n,
            r.weight_n,
            r.kite_to_line_end_m,
            r.error_deg,
            r.wall_per_sim_s
        );
    }
    md
}

/// The summary line: how close the table flights came to the prediction.
fn flight_headline(ctx: &ChartCtx, res: &[FlightResult]) {
    let t: Vec<&FlightResult> = res
        .iter()
        .filter(|r| r.spec.aero == AeroModel::Okamoto && r.finite && r.error_deg.is_finite())
        .collect();
    if t.is_empty() {
        return;
    }
    let worst = t.iter().map(|r| r.error_deg).fold(0.0, f64::max);
    let mean = t.iter().map(|r| r.error_deg).sum::<f64>() / t.len() as f64;
    ctx.headline(format!(
        "Flight (thesis-single, table): line elevation within {worst:.1} degrees of the quasi-static catenary \
         prediction from the kite's own forces (mean {mean:.1}) over {} runs; {} runs reset or went non-finite.",
        t.len(),
        res.iter().filter(|r| !r.finite || r.resets > 0).count()
    ));
}

fn flight_words(res: &[FlightResult]) -> String {
    let mut s = String::new();
    let mean_err = |a: AeroModel| -> Option<(f64, f64)> {
        let v: Vec<&FlightResult> = res
            .iter()
            .filter(|r| r.spec.aero == a && r.finite && r.error_deg.is_finite())
            .collect();
        (!v.is_empty()).then(|| {
            (
                v.iter().map(|r| r.error_deg).sum::<f64>() / v.len() as f64,
                v.iter().map(|r| r.wall_per_sim_s).sum::<f64>() / v.len() as f64,
            )
        })
    };
    if let Some((e, c)) = mean_err(AeroModel::Okamoto) {
        s += &format!(
            "Table aerodynamics: mean |error| {e:.1} degrees at {c:.2e} wall s per simulated s.\n"
        );
    }
    match mean_err(AeroModel::Sph) {
        Some((e, c)) => {
            s += &format!(
                "SPH aerodynamics: mean |error| {e:.1} degrees at {c:.2e} wall s per simulated s.\n"
            )
        }
        None => s += "SPH aerodynamics: no finite run.\n",
    }
    for w in res
        .iter()
        .filter(|r| r.spec.aero == AeroModel::Sph && r.finite)
        .map(|r| r.spec.wind_m_s)
    {
        let sph = res
            .iter()
            .find(|r| r.spec.aero == AeroModel::Sph && r.spec.wind_m_s == w && r.finite);
        let tab = res.iter().find(|r| {
            r.spec.aero == AeroModel::Okamoto
                && r.spec.wind_m_s == w
                && r.spec.segments.is_none()
                && r.finite
        });
        if let (Some(p), Some(t)) = (sph, tab) {
            s += &format!(
                "At {w} m/s the kite flies at {:.1} degrees on SPH (L/D = {:.2}) against {:.1} degrees on the table (L/D = {:.2}).\n",
                p.elevation_deg,
                p.lift_n / p.drag_n,
                t.elevation_deg,
                t.lift_n / t.drag_n
            );
        }
    }
    let bad: Vec<String> = res
        .iter()
        .filter(|r| !r.finite || r.resets > 0)
        .map(|r| {
            format!(
                "{} at {} m/s ({} segments): {} resets",
                aero_name(r.spec.aero),
                r.spec.wind_m_s,
                r.segments,
                r.resets
            )
        })
        .collect();
    if !bad.is_empty() {
        s += &format!(
            "\nRuns where the kite was reset or went non-finite: {}.\n",
            bad.join("; ")
        );
    }
    s + "\n"
}
