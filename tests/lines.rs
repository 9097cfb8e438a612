//! The kite line against analytic references (thesis ch. 4): catenary, hanging mass, strain under
//! flying tension, the explicit baseline's stability limit, reeling. Line-only scenes from
//! `server/scenes/line-*.toml`, stepped through `Line` directly.
//!
//! The figures the line's docs quote (`server/src/sim/line/csm.rs`, `XpbdParams::default`) are
//! asserted here, each within one unit of its last quoted digit (`matches_quote`).
//! `cargo test --release --test lines -- --nocapture` prints the measured figures;
//! `cargo test --release --test lines -- --ignored --nocapture` adds two tools that only print
//! (every method over the catenary grid, and the wall time of a step), quoted nowhere.

// `!(x < bound)` is meant: a NaN must fail the check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::path::PathBuf;

use glam::{Mat3, Vec3};
use kitefest_server::sim::line::mass_spring::stability_limit_s;
use kitefest_server::sim::line::{
    AlphaScaling, BodyLink, KiteEnd, Line, LineEnd, LineEnv, LineMethod, LineParams,
};
use kitefest_server::sim::reference::{hanging_mass_hand_tension_n, Catenary};
use kitefest_server::sim::scene::Scene;
use kitefest_server::sim::wind::ambient::AmbientWind;
use kitefest_server::sim::{AIR_DENSITY_KG_M3, GRAVITY_M_S2};

fn scene(file: &str) -> Scene {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("server/scenes")
        .join(file);
    Scene::from_file(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// The scene's first line with its method replaced, and the scene's wind.
fn line_of(scene: &Scene, method: LineMethod) -> (Line, AmbientWind, Vec3) {
    line_with(scene, |p| p.method = method)
}

/// The scene's first line with its parameters changed by `tweak`, and the scene's wind.
fn line_with(scene: &Scene, tweak: impl Fn(&mut LineParams)) -> (Line, AmbientWind, Vec3) {
    let spec = &scene.lines[0];
    let mut params: LineParams = spec.params();
    tweak(&mut params);
    let hand = Vec3::from(spec.hand);
    (
        Line::new(
            params,
            hand,
            Vec3::from(spec.toward),
            spec.length_m,
            spec.end,
        ),
        AmbientWind::new(scene.wind.clone()),
        hand,
    )
}

fn env(wind: &AmbientWind, t: f32) -> LineEnv<'_> {
    LineEnv {
        gravity: Vec3::NEG_Y * GRAVITY_M_S2,
        air_density_kg_m3: AIR_DENSITY_KG_M3,
        wind,
        time_s: t,
        // these rigs hang in the air (their lines reach below the hand at the origin)
        ground_y_m: None,
    }
}

fn finite(line: &Line) -> bool {
    line.positions
        .iter()
        .chain(&line.velocities)
        .all(|p| p.is_finite())
}

/// Height of the line below the level chord at horizontal position x (linear between nodes).
fn depth_at_x(line: &Line, x: f32, chord_y: f32) -> f32 {
    for w in line.positions.windows(2) {
        let (a, b) = (w[0], w[1]);
        if (a.x - x) * (b.x - x) <= 0.0 && a.x != b.x {
            let u = (x - a.x) / (b.x - a.x);
            return chord_y - (a.y + u * (b.y - a.y));
        }
    }
    f32::NAN
}

struct CatenaryRun {
    sag_m: f64,
    tension_hand_n: f64,
    tension_end_n: f64,
    max_strain: f32,
    /// Length along the nodes at the end of the run over the rest length.
    length_ratio: f64,
    finite: bool,
}

/// Settles a pinned line for `seconds` and averages sag and tensions over the last quarter.
fn run_catenary(
    mut line: Line,
    wind: &AmbientWind,
    hand: Vec3,
    span_m: f32,
    dt: f32,
    seconds: f32,
) -> CatenaryRun {
    let steps = (seconds / dt).round() as usize;
    let avg_from = steps * 3 / 4;
    let (mut sag, mut th, mut te, mut count) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    let mut max_strain = 0.0f32;
    for k in 0..steps {
        line.step(dt, &env(wind, k as f32 * dt), hand, &mut []);
        if !finite(&line) {
            return CatenaryRun {
                sag_m: f64::NAN,
                tension_hand_n: f64::NAN,
                tension_end_n: f64::NAN,
                max_strain: f32::NAN,
                length_ratio: f64::NAN,
                finite: false,
            };
        }
        if k >= avg_from {
            sag += depth_at_x(&line, hand.x + 0.5 * span_m, hand.y) as f64;
            th += line.tension_hand_n as f64;
            te += line.tension_end_n as f64;
            max_strain = max_strain.max(line.max_strain());
            count += 1;
        }
    }
    let c = count as f64;
    CatenaryRun {
        sag_m: sag / c,
        tension_hand_n: th / c,
        tension_end_n: te / c,
        max_strain,
        length_ratio: line
            .positions
            .windows(2)
            .map(|p| (p[1] - p[0]).length() as f64)
            .sum::<f64>()
            / line.length_m() as f64,
        finite: true,
    }
}

fn catenary_line(
    span_m: f32,
    length_m: f32,
    method: LineMethod,
    tweak: impl Fn(&mut LineParams),
) -> (Line, AmbientWind, Vec3) {
    let sc = scene("line-catenary.toml");
    let spec = &sc.lines[0];
    let mut params = spec.params();
    params.method = method;
    tweak(&mut params);
    let hand = Vec3::from(spec.hand);
    let end = LineEnd::Fixed {
        position: (hand + Vec3::X * span_m).to_array(),
    };
    (
        Line::new(params, hand, hand + Vec3::X * span_m, length_m, end),
        AmbientWind::new(sc.wind.clone()),
        hand,
    )
}

/// Whether `measured` matches `quote`, a figure as the docs print it, within one unit of the
/// quote's last digit ("+0.09": 0.08 to 0.10; "-63": -64 to -62).
fn matches_quote(measured: f64, quote: &str) -> bool {
    let quoted: f64 = quote.parse().expect("a quoted figure");
    let decimals = quote.split_once('.').map_or(0, |(_, d)| d.len());
    (measured - quoted).abs() <= 10f64.powi(-(decimals as i32)) * (1.0 + 1e-9)
}

/// Sag error of a run against the catenary, %.
fn sag_error_pct(run: &CatenaryRun, reference: &Catenary) -> f64 {
    100.0 * (run.sag_m / reference.sag_mid_m() - 1.0)
}

/// The scene's catenary, for each method stable at its time step (the explicit line is not, see
/// `explicit_line_blows_up_where_csm_stays_bounded`).
#[test]
fn pinned_line_settles_to_its_catenary() {
    let sc = scene("line-catenary.toml");
    let spec = &sc.lines[0];
    let span = match spec.end {
        LineEnd::Fixed { position } => position[0] - spec.hand[0],
        _ => panic!("line-catenary must be pinned"),
    };
    let w = spec.mass_per_length_kg_m as f64 * GRAVITY_M_S2 as f64;
    let reference = Catenary::solve(span as f64, 0.0, spec.length_m as f64, w);
    let sag_ref = reference.sag_mid_m();
    let t_ref = reference.tension_first_n();
    println!(
        "catenary: span {span} m, length {} m, {} g/m: sag {sag_ref:.4} m, end tension {t_ref:.4} N, bottom radius {:.1} m",
        spec.length_m,
        spec.mass_per_length_kg_m * 1000.0,
        reference.min_radius_of_curvature_m()
    );
    let mut failures = Vec::new();
    for method in [LineMethod::Csm, LineMethod::Xpbd] {
        let (line, wind, hand) = line_of(&sc, method);
        let r = run_catenary(line, &wind, hand, span, sc.dt_s, 40.0);
        let err = r.sag_m / sag_ref - 1.0;
        println!(
            "  {method:?} dt {:.4}: sag {:.4} m ({:+.2} %), hand tension {:.4} N, end tension {:.4} N, max strain {:.4} %",
            sc.dt_s,
            r.sag_m,
            100.0 * err,
            r.tension_hand_n,
            r.tension_end_n,
            100.0 * r.max_strain
        );
        if !r.finite {
            failures.push(format!("{method:?} went non-finite"));
        }
        if !(err.abs() < 0.02) {
            failures.push(format!(
                "{method:?}: sag {} m against the catenary's {sag_ref} m",
                r.sag_m
            ));
        }
        if !((r.tension_hand_n / t_ref - 1.0).abs() < 0.05) {
            failures.push(format!(
                "{method:?}: hand tension {} N vs {t_ref} N",
                r.tension_hand_n
            ));
        }
        if !((r.tension_end_n / t_ref - 1.0).abs() < 0.05) {
            failures.push(format!(
                "{method:?}: end tension {} N vs {t_ref} N",
                r.tension_end_n
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// CSM's sag error on pinned catenaries (1.5 g/m, 0.1 m segments, 40 s, the last 10 s
/// averaged) per span and time step, the largest strain of every case, and the end tensions on
/// `line-catenary` at 60 Hz, with the thesis' literal per-step alpha (`AlphaScaling::PerStep`):
/// the figures quoted in `server/src/sim/line/csm.rs`.
#[test]
fn csm_sag_error_over_span_and_time_step() {
    // (span m, length m, [(steps per second, quoted sag error %)])
    type Row = (f32, f32, &'static [(u32, &'static str)]);
    let rows: [Row; 5] = [
        (
            1.0,
            1.2,
            &[(30, "-1.08"), (60, "-9.50"), (120, "-62.7"), (240, "-90.5")],
        ),
        (
            5.0,
            5.5,
            &[(30, "+0.01"), (60, "+0.09"), (120, "+0.39"), (240, "+1.09")],
        ),
        (
            10.0,
            10.5,
            &[(30, "+0.00"), (60, "+0.02"), (120, "+0.08"), (240, "+0.29")],
        ),
        (
            20.0,
            20.4,
            &[
                (20, "+0.00"),
                (30, "+0.00"),
                (60, "+0.00"),
                (120, "+0.01"),
                (240, "+0.04"),
            ],
        ),
        (
            30.0,
            30.15,
            &[(30, "+0.00"), (60, "+0.00"), (120, "+0.00"), (240, "+0.01")],
        ),
    ];
    const STRAIN_BOUND: f32 = 3e-5;
    const END_TENSION_QUOTE: &str = "-0.03";
    let w = 0.0015 * GRAVITY_M_S2 as f64;
    let mut failures = Vec::new();
    let mut largest_strain = 0.0f32;
    for (span, length, cases) in rows {
        let reference = Catenary::solve(span as f64, 0.0, length as f64, w);
        println!(
            "span {span} m, length {length} m: sag {:.4} m, end tension {:.4} N, bottom radius {:.1} m",
            reference.sag_mid_m(),
            reference.tension_first_n(),
            reference.min_radius_of_curvature_m()
        );
        for &(hz, quote) in cases {
            let (line, wind, hand) = catenary_line(span, length, LineMethod::Csm, |p| {
                p.csm.alpha_scaling = AlphaScaling::PerStep
            });
            let r = run_catenary(line, &wind, hand, span, 1.0 / hz as f32, 40.0);
            let err = sag_error_pct(&r, &reference);
            let t_ref = reference.tension_first_n();
            let hand_err = 100.0 * (r.tension_hand_n / t_ref - 1.0);
            let end_err = 100.0 * (r.tension_end_n / t_ref - 1.0);
            println!(
                "  dt 1/{hz}: sag error {err:+.4} % (quoted {quote}), hand tension {hand_err:+.4} %, end tension {end_err:+.4} %, largest strain {:.5} %",
                100.0 * r.max_strain
            );
            if !r.finite || !matches_quote(err, quote) {
                failures.push(format!(
                    "span {span} m dt 1/{hz}: sag error {err} %, quoted {quote} %"
                ));
            }
            if span == 20.0 && hz == 60 {
                for (end, e) in [("hand", hand_err), ("far end", end_err)] {
                    if !matches_quote(e, END_TENSION_QUOTE) {
                        failures.push(format!(
                            "line-catenary at 60 Hz: {end} tension error {e} %, quoted {END_TENSION_QUOTE} %"
                        ));
                    }
                }
            }
            largest_strain = largest_strain.max(r.max_strain);
        }
    }
    println!("largest strain of all: {:.5} %", 100.0 * largest_strain);
    if !(largest_strain < STRAIN_BOUND) {
        failures.push(format!(
            "largest strain {largest_strain}, quoted below {STRAIN_BOUND}"
        ));
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A tool, not a claim: sag error and tensions of every method over the catenary grid of
/// `csm_sag_error_over_span_and_time_step` (about 2 minutes of CPU in release). Its CSM column
/// is asserted there; the XPBD and mass-spring columns are quoted nowhere (the explicit line
/// blows up at every one of these steps).
#[test]
#[ignore]
fn catenary_sweep() {
    let w = 0.0015 * GRAVITY_M_S2 as f64;
    for (span, length) in [
        (1.0f32, 1.2f32),
        (5.0, 5.5),
        (10.0, 10.5),
        (20.0, 20.4),
        (30.0, 30.15),
    ] {
        let reference = Catenary::solve(span as f64, 0.0, length as f64, w);
        println!(
            "span {span} m length {length} m: sag {:.4} m, tension {:.4} N, bottom radius {:.1} m",
            reference.sag_mid_m(),
            reference.tension_first_n(),
            reference.min_radius_of_curvature_m()
        );
        for dt in [1.0 / 30.0, 1.0 / 60.0, 1.0 / 120.0, 1.0 / 240.0] {
            for (method, label) in [
                (LineMethod::Xpbd, "xpbd"),
                (LineMethod::Csm, "csm"),
                (LineMethod::MassSpring, "mass-spring"),
            ] {
                let (line, wind, hand) = catenary_line(span, length, method, |_| {});
                let r = run_catenary(line, &wind, hand, span, dt, 40.0);
                println!(
                    "  dt 1/{:.0} {label:>11}: sag err {:+7.2} %, hand T {:.4} N, end T {:.4} N, max strain {:.3} %{}",
                    1.0 / dt,
                    sag_error_pct(&r, &reference),
                    r.tension_hand_n,
                    r.tension_end_n,
                    100.0 * r.max_strain,
                    if r.finite { "" } else { "  NON-FINITE" }
                );
            }
        }
    }
}

fn settle_hanging(method: LineMethod, seconds: f32) -> (Line, f64) {
    let sc = scene("line-hanging-mass.toml");
    let (mut line, wind, hand) = line_of(&sc, method);
    let dt = sc.dt_s;
    let steps = (seconds / dt) as usize;
    let mut t_avg = 0.0f64;
    let tail = (1.0 / dt) as usize;
    for k in 0..steps {
        line.step(dt, &env(&wind, k as f32 * dt), hand, &mut []);
        if k >= steps - tail {
            t_avg += line.tension_hand_n as f64 / tail as f64;
        }
    }
    (line, t_avg)
}

#[test]
fn hanging_mass_hand_tension_is_its_weight() {
    let sc = scene("line-hanging-mass.toml");
    let spec = &sc.lines[0];
    let mass = match spec.end {
        LineEnd::Mass { mass_kg } => mass_kg as f64,
        _ => panic!("line-hanging-mass must carry a mass"),
    };
    assert!(
        spec.mass_per_length_kg_m >= 0.001,
        "the test is at a realistic line mass"
    );
    let expected = hanging_mass_hand_tension_n(
        mass,
        spec.mass_per_length_kg_m as f64,
        spec.length_m as f64,
        GRAVITY_M_S2 as f64,
    );
    for method in [LineMethod::Csm, LineMethod::Xpbd] {
        let (line, t) = settle_hanging(method, 10.0);
        println!("hanging mass {method:?}: hand tension {t:.5} N vs {expected:.5} N ({:+.3} %), max strain {:.4} %", 100.0 * (t / expected - 1.0), 100.0 * line.max_strain());
        assert!(finite(&line));
        assert!(
            (t / expected - 1.0).abs() < 0.02,
            "{method:?}: hand tension {t} N, expected {expected} N"
        );
    }
}

/// A point body of `mass_kg` on line node `node`, predicted at `position` with velocity `velocity`.
fn point_body(node: usize, position: Vec3, velocity: Vec3, mass_kg: f32) -> BodyLink {
    BodyLink {
        node,
        position,
        velocity,
        inv_mass: 1.0 / mass_kg,
        inv_inertia_world: Mat3::ZERO,
        arm: Vec3::ZERO,
        positional_impulse: Vec3::ZERO,
        force: Vec3::ZERO,
        tension_n: 0.0,
    }
}

/// A kite-sized point body on the far end, pulled by a constant aerodynamic-scale force; returns
/// (largest segment strain over the last half, mean tension the body reported, mean hand tension).
fn fly_body(
    method: LineMethod,
    kite_end: KiteEnd,
    pull_n: Vec3,
    seconds: f32,
) -> (f32, f32, f32, bool) {
    let sc = scene("line-flying.toml");
    let (mut line, wind, hand) = line_with(&sc, |p| {
        p.method = method;
        p.kite_end = kite_end;
    });
    let dt = sc.dt_s;
    let mass_kg = 0.3f32;
    let node = line.positions.len() - 1;
    let mut x = line.positions[node];
    let mut v = Vec3::ZERO;
    let mut force_next = Vec3::ZERO;
    let steps = (seconds / dt) as usize;
    let (mut max_strain, mut t_body, mut t_hand, mut count) = (0.0f32, 0.0f32, 0.0f32, 0usize);
    for k in 0..steps {
        let f = pull_n + Vec3::NEG_Y * GRAVITY_M_S2 * mass_kg + force_next;
        v += dt * f / mass_kg;
        let predicted = x + dt * v;
        let mut links = [point_body(node, predicted, v, mass_kg)];
        line.step(dt, &env(&wind, k as f32 * dt), hand, &mut links);
        let l = links[0];
        let x_new = predicted + l.positional_impulse / mass_kg;
        v = (x_new - x) / dt;
        x = x_new;
        force_next = l.force;
        if !finite(&line) || !x.is_finite() {
            return (f32::NAN, f32::NAN, f32::NAN, false);
        }
        if k >= steps / 2 {
            max_strain = max_strain.max(line.max_strain());
            t_body += l.tension_n;
            t_hand += line.tension_hand_n;
            count += 1;
        }
    }
    (
        max_strain,
        t_body / count as f32,
        t_hand / count as f32,
        true,
    )
}

#[test]
fn flying_tension_stretches_no_segment_past_one_percent() {
    let pull = Vec3::new(20.0, 25.0, 0.0);
    let expected = (pull + Vec3::NEG_Y * GRAVITY_M_S2 * 0.3).length();
    let (strain, t_body, t_hand, ok) = fly_body(LineMethod::Csm, KiteEnd::Constraint, pull, 20.0);
    println!("flying CSM (end constraint): max strain {:.4} %, body tension {t_body:.3} N (pull {expected:.3} N), hand tension {t_hand:.3} N", 100.0 * strain);
    assert!(ok, "CSM line under flying tension went non-finite");
    assert!(strain < 0.01, "a segment stretched {:.3} %", 100.0 * strain);
    assert!(
        (t_body / expected - 1.0).abs() < 0.05,
        "body tension {t_body} N for a pull of {expected} N"
    );
    assert!(
        (t_hand / expected - 1.0).abs() < 0.05,
        "hand tension {t_hand} N for a pull of {expected} N"
    );

    // XPBD: the body inside the sub-steps moves as its own step will move it (see
    // `line::xpbd::step`), so the line carries the pull the body feels and the hand holds what
    // CSM's hand holds (the former coupling told the body half the pull: a hand tension near
    // twice it). The sweeps alone left each segment about T h^2 / m_node long (2.5 % here at
    // 150 sub-steps); the long-range attachments take that out.
    let csm_hand = t_hand;
    let (strain, t_body, t_hand, ok) = fly_body(LineMethod::Xpbd, KiteEnd::Constraint, pull, 20.0);
    println!("flying XPBD: max strain {:.4} %, body tension {t_body:.3} N, hand tension {t_hand:.3} N, finite {ok}", 100.0 * strain);
    assert!(ok, "XPBD line under flying tension went non-finite");
    assert!(
        strain < 0.01,
        "XPBD: a segment stretched {:.3} %",
        100.0 * strain
    );
    assert!(
        (t_body / expected - 1.0).abs() < 0.01,
        "XPBD body tension {t_body} N for a pull of {expected} N"
    );
    assert!(
        (t_hand / csm_hand - 1.0).abs() < 0.01,
        "XPBD hand tension {t_hand} N against CSM's {csm_hand} N"
    );

    // the thesis' end spring (eq. 4.11), measured apart: its stretch is T / k, not limited
    let (strain, t_body, t_hand, ok) = fly_body(
        LineMethod::Csm,
        KiteEnd::Spring { k_n_per_m: 250.0 },
        pull,
        20.0,
    );
    println!("flying CSM (thesis end spring k = 250 N/m): max strain {:.1} %, body tension {t_body:.3} N, hand tension {t_hand:.3} N, finite {ok}", 100.0 * strain);
}

/// Largest distance of a node from the hand: bounded by the line's length for a sane line.
fn extent(line: &Line) -> f32 {
    line.positions
        .iter()
        .map(|p| (*p - line.positions[0]).length())
        .fold(0.0, f32::max)
}

fn run_bounded(
    mut line: Line,
    wind: &AmbientWind,
    hand: Vec3,
    dt: f32,
    seconds: f32,
) -> (bool, f32) {
    let bound = 2.0 * line.length_m();
    let mut worst = 0.0f32;
    for k in 0..(seconds / dt) as usize {
        line.step(dt, &env(wind, k as f32 * dt), hand, &mut []);
        let e = extent(&line);
        worst = worst.max(e);
        if !finite(&line) || !(e < bound) {
            return (false, e);
        }
    }
    (true, worst)
}

#[test]
fn explicit_line_blows_up_where_csm_stays_bounded() {
    let sc = scene("line-stability.toml");
    let spec = &sc.lines[0];
    let (line, wind, hand) = line_of(&sc, LineMethod::MassSpring);
    let m = line.masses[1];
    let ms = spec.mass_spring;
    let limit = stability_limit_s(m, ms.k_n_per_m, ms.damping_n_s_per_m);
    println!(
        "explicit chain: node {:.3} g, k {} N/m, c {} N s/m: limit {:.3} ms (sqrt(m/k) = {:.3} ms)",
        m * 1000.0,
        ms.k_n_per_m,
        ms.damping_n_s_per_m,
        limit * 1000.0,
        (m / ms.k_n_per_m).sqrt() * 1000.0
    );
    // below its limit the explicit line is a fine baseline...
    let (ok_below, e_below) = run_bounded(line.clone(), &wind, hand, 0.8 * limit, 2.0);
    println!("  mass-spring at 0.8 x limit: bounded {ok_below}, extent {e_below:.3} m");
    assert!(
        ok_below,
        "the explicit line blew up below its stability limit"
    );
    // ...above it, it blows up, at 1.5 x the limit and at the scene's 60 Hz
    for dt in [1.5 * limit, sc.dt_s] {
        let (ok, e) = run_bounded(line.clone(), &wind, hand, dt, 2.0);
        println!(
            "  mass-spring at dt {:.3} ms: bounded {ok} (extent {e:.3e} m)",
            dt * 1000.0
        );
        assert!(
            !ok,
            "the explicit line stayed bounded at dt = {dt} s, above its limit {limit} s"
        );
        let (csm, wind, hand) = line_of(&sc, LineMethod::Csm);
        let (ok_csm, e_csm) = run_bounded(csm, &wind, hand, dt, 10.0);
        println!(
            "  CSM at dt {:.3} ms: bounded {ok_csm} (extent {e_csm:.3} m)",
            dt * 1000.0
        );
        assert!(ok_csm, "CSM blew up at dt = {dt} s");
        assert!(
            e_csm <= spec.length_m * 1.01,
            "CSM line stretched to {e_csm} m"
        );
    }
}

#[test]
fn reeling_changes_length_by_the_reeled_amount() {
    let sc = scene("line-hanging-mass.toml");
    let spec = &sc.lines[0];
    let end_mass = match spec.end {
        LineEnd::Mass { mass_kg } => mass_kg,
        _ => 0.0,
    };
    for method in [LineMethod::Csm, LineMethod::Xpbd] {
        let (mut line, wind, hand) = line_of(&sc, method);
        let dt = sc.dt_s;
        let l_start = line.length_m();
        let mut t = 0.0f32;
        let mut reeled = 0.0f32;
        // out at 0.7 m/s for 3 s, in at 1.1 m/s for 4 s, then hold 3 s
        for (rate, seconds) in [(0.7f32, 3.0f32), (-1.1, 4.0), (0.0, 3.0)] {
            for _ in 0..(seconds / dt).round() as usize {
                line.reel(rate * dt);
                reeled += rate * dt;
                line.step(dt, &env(&wind, t), hand, &mut []);
                t += dt;
                assert!(finite(&line), "{method:?}: non-finite while reeling");
                let l0 = line.params.segment_length_m;
                assert!(
                    line.rest_lengths
                        .iter()
                        .skip(1)
                        .all(|l| (l - l0).abs() < 1e-4 * l0),
                    "interior segments keep their rest length"
                );
                assert!(
                    line.rest_lengths[0] >= 0.5 * l0 - 1e-6
                        && line.rest_lengths[0] <= 1.5 * l0 + 1e-6
                );
            }
        }
        let l_end = line.length_m();
        let mass_expected = spec.mass_per_length_kg_m * l_end + end_mass;
        let drop = (line.positions[0] - *line.positions.last().unwrap()).length();
        println!(
            "reel {method:?}: {l_start:.3} m -> {l_end:.3} m (reeled {reeled:+.3} m), mass {:.5} kg vs {mass_expected:.5}, hand-to-mass {drop:.3} m",
            line.total_mass_kg()
        );
        assert!(
            (l_end - l_start - reeled).abs() < 1e-3,
            "{method:?}: length changed by {} m, reeled {reeled} m",
            l_end - l_start
        );
        assert!(
            (line.total_mass_kg() / mass_expected - 1.0).abs() < 1e-4,
            "{method:?}: mass {} kg, expected {mass_expected} kg",
            line.total_mass_kg()
        );
        // the mass hangs a line's length below the hand again
        assert!(
            (drop / l_end - 1.0).abs() < 0.02,
            "{method:?}: the mass hangs {drop} m below the hand on {l_end} m of line"
        );
    }
}

/// Shape matching's bending stiffness goes with alpha / dt^2 (quoted in
/// `server/src/sim/line/csm.rs`): on the 1 m span of 1.2 m alpha 0.2 at 1/60 and 1/240 s sags as
/// alpha 0.8 at 1/30 and 1/120 s (`csm_sag_error_over_span_and_time_step`), alpha 0 leaves the
/// chain that strain limiting holds, and on `line-catenary` alpha changes nothing.
#[test]
fn csm_bending_stiffness_goes_with_alpha_over_dt_squared() {
    let w = 0.0015 * GRAVITY_M_S2 as f64;
    let mut failures = Vec::new();
    for (span, length, alpha, hz, quote) in [
        (1.0f32, 1.2f32, 0.0f32, 60u32, "+0.36"),
        (1.0, 1.2, 0.0, 240, "+0.36"),
        (1.0, 1.2, 0.2, 60, "-1.08"),
        (1.0, 1.2, 0.2, 240, "-62.7"),
        (20.0, 20.4, 0.0, 60, "+0.00"),
        (20.0, 20.4, 0.2, 60, "+0.00"),
        (20.0, 20.4, 0.8, 60, "+0.00"),
    ] {
        let reference = Catenary::solve(span as f64, 0.0, length as f64, w);
        let (line, wind, hand) = catenary_line(span, length, LineMethod::Csm, |p| {
            p.csm.alpha = alpha;
            p.csm.alpha_scaling = AlphaScaling::PerStep;
        });
        let r = run_catenary(line, &wind, hand, span, 1.0 / hz as f32, 40.0);
        let err = sag_error_pct(&r, &reference);
        println!("span {span} m, alpha {alpha}, dt 1/{hz}: sag error {err:+.4} % (quoted {quote})");
        if !r.finite || !matches_quote(err, quote) {
            failures.push(format!(
                "span {span} m alpha {alpha} dt 1/{hz}: sag error {err} %, quoted {quote} %"
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// XPBD on `line-catenary` at 60 Hz (40 s, the last 10 s averaged) per sweeps and sub-steps:
/// the sag errors and largest strains quoted at `XpbdParams::default`. At equal constraint
/// visits (20 x 1 against 1 x 20) sub-steps carry the line's weight far better.
#[test]
fn xpbd_sag_error_over_sweeps_and_substeps() {
    let reference = Catenary::solve(20.0, 0.0, 20.4, 0.0015 * GRAVITY_M_S2 as f64);
    let mut failures = Vec::new();
    // (sweeps per sub-step, sub-steps, quoted sag error %, quoted largest strain %)
    for (iterations, substeps, sag_quote, strain_quote) in [
        (20usize, 1usize, "+147", "20"),
        (1, 20, "+26", "1.8"),
        (4, 25, "+6.4", "0.33"),
        (1, 100, "+1.8", "0.09"),
        (1, 150, "+0.8", "0.04"),
    ] {
        let (line, wind, hand) = catenary_line(20.0, 20.4, LineMethod::Xpbd, |p| {
            p.xpbd.iterations = iterations;
            p.xpbd.substeps = substeps;
        });
        let r = run_catenary(line, &wind, hand, 20.0, 1.0 / 60.0, 40.0);
        let err = sag_error_pct(&r, &reference);
        let strain = 100.0 * r.max_strain as f64;
        println!(
            "xpbd {substeps} sub-steps of {iterations} sweeps: sag error {err:+.4} % (quoted {sag_quote}), largest strain {strain:.4} % (quoted {strain_quote})"
        );
        if !r.finite || !matches_quote(err, sag_quote) || !matches_quote(strain, strain_quote) {
            failures.push(format!(
                "{substeps} x {iterations}: sag error {err} % (quoted {sag_quote}), strain {strain} % (quoted {strain_quote})"
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A tail (eq. 6.1) at 60 Hz: in still air it hangs straight down and pulls the kite by its
/// weight; in wind its drag streams it downwind.
#[test]
fn tail_hangs_by_its_weight_and_streams_in_wind() {
    use kitefest_server::sim::kite::tail::{Tail, TailParams};
    use kitefest_server::sim::wind::ambient::WindParams;
    let dt = 1.0 / 60.0;
    let params = TailParams::default();
    let length = params.segments as f32 * params.segment_length_m;
    let attach = Vec3::new(0.0, 10.0, 0.0);
    for speed in [0.0f32, 8.0] {
        let wind = AmbientWind::new(WindParams {
            speed_m_s: speed,
            ..WindParams::default()
        });
        let mut tail = Tail::new(params.clone(), attach, Vec3::new(0.3, -1.0, 0.0));
        assert!(
            tail.substeps(dt) > 1,
            "an explicit tail at 60 Hz needs sub-steps"
        );
        let mut f_mean = Vec3::ZERO;
        let steps = 600;
        for k in 0..steps {
            let f = tail.step(dt, &env(&wind, k as f32 * dt), attach, Vec3::ZERO);
            if k >= steps - 120 {
                f_mean += f / 120.0;
            }
        }
        assert!(
            tail.positions.iter().all(|p| p.is_finite()),
            "tail went non-finite"
        );
        let end = *tail.positions.last().unwrap() - attach;
        let weight = params.mass_kg * GRAVITY_M_S2;
        println!(
            "tail in {speed} m/s: {} sub-steps, end at {end:?} from the kite, mean force {f_mean:?} N (weight {weight:.4} N)",
            tail.substeps(dt)
        );
        if speed == 0.0 {
            assert!(
                end.x.abs() < 0.02 * length && end.y < -0.95 * length,
                "still air: the tail hangs down, end at {end:?}"
            );
            assert!(
                (f_mean.y / -weight - 1.0).abs() < 0.02 && f_mean.x.abs() < 0.01 * weight,
                "still air: pull {f_mean:?} vs weight {weight}"
            );
        } else {
            assert!(
                end.x > 0.7 * length,
                "8 m/s: the tail streams downwind, end at {end:?}"
            );
            assert!(
                f_mean.x > 0.0 && f_mean.y < 0.0,
                "8 m/s: the tail pulls downwind and down, {f_mean:?}"
            );
        }
    }
}

/// A tool, not a claim: wall time per step of a 100-segment line under a kite pull, for CSM with
/// either strain limiting and for XPBD. Quoted nowhere (a test judges physics, not the clock;
/// cost figures come from `kitefest bench`).
#[test]
#[ignore]
fn csm_step_cost() {
    for (iters_label, method, sweep) in [
        ("csm", LineMethod::Csm, false),
        ("csm-sweep", LineMethod::Csm, true),
        ("xpbd", LineMethod::Xpbd, false),
    ] {
        let sc = scene("line-flying.toml");
        let (mut line, wind, hand) = line_with(&sc, |p| {
            p.method = method;
            p.segment_length_m = 0.3;
            if sweep {
                p.csm.strain_limiting = kitefest_server::sim::line::StrainLimiting::Sweep;
            }
        });
        let dt = sc.dt_s;
        let node = line.positions.len() - 1;
        let (mut x, mut v) = (line.positions[node], Vec3::ZERO);
        let steps = 6000;
        let t0 = std::time::Instant::now();
        for k in 0..steps {
            v += dt * (Vec3::new(20.0, 25.0, 0.0) / 0.3 + Vec3::NEG_Y * GRAVITY_M_S2);
            let predicted = x + dt * v;
            let mut links = [point_body(node, predicted, v, 0.3)];
            line.step(dt, &env(&wind, k as f32 * dt), hand, &mut links);
            let x_new = predicted + links[0].positional_impulse / 0.3;
            v = (x_new - x) / dt;
            x = x_new;
        }
        let us = t0.elapsed().as_secs_f64() * 1e6 / steps as f64;
        println!("{iters_label}: {} segments, {us:.1} us/step ({:.0} x real time at 60 Hz), max strain {:.4} %", node, 1e6 / 60.0 / us, 100.0 * line.max_strain());
    }
}

/// A free line of `segments` segments of `segment_m` hanging from the hand at the origin,
/// displaced by 2 % of its length in the shape of its lowest mode (J0(j_0,1 sqrt(z / L)), z
/// from the free end), stepped for four periods of that mode; returns its measured angular
/// frequency from the zero crossings of the mode's amplitude and the continuous chain's
/// omega_1 = 1.2024 sqrt(g / L).
fn hanging_mode(
    segments: usize,
    segment_m: f32,
    dt: f32,
    tweak: impl Fn(&mut LineParams),
) -> (f64, f64) {
    use kitefest_server::sim::reference::{bessel_j0, hanging_chain_omega, BESSEL_J0_ZEROS};
    let length = segments as f64 * segment_m as f64;
    let (mut line, wind, _) = catenary_line(1.0, 1.2, LineMethod::Csm, |p| {
        p.segment_length_m = segment_m;
        tweak(p)
    });
    line = Line::new(
        line.params,
        Vec3::ZERO,
        Vec3::NEG_Y,
        length as f32,
        LineEnd::Free,
    );
    assert_eq!(line.positions.len(), segments + 1, "segment count");
    let l0 = segment_m as f64;
    let amp = 0.02 * length;
    let shape = |i: usize| {
        let z = (length - i as f64 * l0).max(0.0);
        bessel_j0(BESSEL_J0_ZEROS[0] * (z / length).sqrt())
    };
    let mut p = Vec3::ZERO;
    for i in 1..=segments {
        let x = amp * shape(i);
        let dx = x - p.x as f64;
        let dy = (l0 * l0 - dx * dx).max(0.0).sqrt();
        p = Vec3::new(x as f32, p.y - dy as f32, 0.0);
        line.positions[i] = p;
    }
    line.velocities.fill(Vec3::ZERO);
    let omega_ref = hanging_chain_omega(1, length, GRAVITY_M_S2 as f64);
    let steps = (4.0 * std::f64::consts::TAU / omega_ref / dt as f64).round() as usize;
    let (mut crossings, mut prev) = (Vec::new(), None::<(f64, f64)>);
    for k in 0..steps {
        line.step(dt, &env(&wind, k as f32 * dt), Vec3::ZERO, &mut []);
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..=segments {
            let (m, phi) = (line.masses[i] as f64, shape(i));
            num += m * line.positions[i].x as f64 * phi;
            den += m * phi * phi;
        }
        let (t, q) = ((k + 1) as f64 * dt as f64, num / den);
        if let Some((tp, qp)) = prev {
            if (qp > 0.0) != (q > 0.0) && qp != q {
                crossings.push(tp + (t - tp) * qp / (qp - q));
            }
        }
        prev = Some((t, q));
    }
    assert!(crossings.len() >= 3, "{} crossings", crossings.len());
    let span = crossings.last().unwrap() - crossings[0];
    (
        std::f64::consts::PI * (crossings.len() - 1) as f64 / span,
        omega_ref,
    )
}

/// CSM converges as the step shrinks (the default `AlphaScaling::Bending`): a 15 m line of
/// 2 g/m pinned 12 m apart, started on its catenary and settled 60 s, sags within 1 % of the
/// catenary and a 20-segment hanging chain's first mode is within 1 % of the continuous
/// chain's, at 0.1 and 0.5 m segments and every step from 1/30 to 1/480 s, except the 0.1 m line
/// at 1/480 s. Its length is asserted within 0.5 % only: from 1/120 s down the pinned line
/// gains energy from rest and its segments go slack (measured -0.26 % at 1/120 s and -0.10 %
/// at 1/240 s on 0.5 m, -0.6 % and a 2 % short sag at 1/480 s on 0.1 m, with alpha 0 as well:
/// the one-sided projection at small steps, not the bending; not fixed). The
/// thesis' literal per-step alpha fails the same checks (24 % short sag on 0.5 m segments at
/// 1/240 s, modes up to +3.2 %): that is asserted too, so that the test shows the difference.
#[test]
fn csm_converges_as_the_step_shrinks() {
    let w = 0.002 * GRAVITY_M_S2 as f64;
    let reference = Catenary::solve(12.0, 0.0, 15.0, w);
    let mut failures = Vec::new();
    let mut per_step_worst = (0.0f64, 0.0f64);
    for scaling in [AlphaScaling::Bending, AlphaScaling::PerStep] {
        for seg in [0.1f32, 0.5] {
            for hz in [30u32, 60, 120, 240, 480] {
                let dt = 1.0 / hz as f32;
                let tweak = |p: &mut LineParams| {
                    p.segment_length_m = seg;
                    p.mass_per_length_kg_m = 0.002;
                    p.csm.alpha_scaling = scaling;
                };
                let (mut line, wind, hand) = catenary_line(12.0, 15.0, LineMethod::Csm, tweak);
                let n = line.positions.len() - 1;
                for (i, p) in line.positions.iter_mut().enumerate() {
                    let (x, y) = reference.point_at_arc_m(15.0 * i as f64 / n as f64);
                    *p = hand + Vec3::new(x as f32, y as f32, 0.0);
                }
                let r = run_catenary(line, &wind, hand, 12.0, dt, 60.0);
                let (om, om_ref) = hanging_mode(20, seg, dt, tweak);
                let sag = sag_error_pct(&r, &reference);
                let length = 100.0 * (r.length_ratio - 1.0);
                let mode = 100.0 * (om / om_ref - 1.0);
                println!(
                    "{scaling:?}, {seg} m segments, dt 1/{hz}: sag {sag:+.3} %, length {length:+.3} %, mode {mode:+.3} %"
                );
                if scaling == AlphaScaling::PerStep {
                    per_step_worst.0 = per_step_worst.0.max(sag.abs());
                    per_step_worst.1 = per_step_worst.1.max(mode.abs());
                    continue;
                }
                if !(sag.abs() < 1.0 && length.abs() < 0.5 && mode.abs() < 1.0) {
                    failures.push(format!(
                        "{seg} m at 1/{hz} s: sag {sag:+.3} %, length {length:+.3} %, mode {mode:+.3} %"
                    ));
                }
            }
        }
    }
    println!(
        "per step: worst sag {:.1} %, worst mode {:.2} %",
        per_step_worst.0, per_step_worst.1
    );
    if !(per_step_worst.0 > 10.0 && per_step_worst.1 > 2.0) {
        failures.push(format!("the per-step variant passes: {per_step_worst:?}"));
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
