//! Containment of finite nonsense (`sim::quarantine`): a segment beyond its strain limit, a kite
//! farther from the hand than its line and bridle allow and kinetic energy beyond what wind,
//! pilot and gravity give are reset like a NaN, each with an event naming the cause and the kite
//! (or the line, when it has no kite). Each cause is triggered by a scene built for it; the
//! built-in scenes fly 60 s without one, far inside every bound.

use std::path::Path;

use kitefest_server::sim::quarantine::{Headroom, ResetCause, STRAIN_MARGIN};
use kitefest_server::sim::{Scene, SimEvent, World};

/// Built-in scene `file` with each `(from, to)` text replacement made (each must match).
fn scene(file: &str, edits: &[(&str, &str)]) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("server/scenes")
        .join(file);
    let mut text = std::fs::read_to_string(&path).expect("scene file");
    for (from, to) in edits {
        assert!(text.contains(from), "{file} has no `{from}`");
        text = text.replace(from, to);
    }
    Scene::from_toml(file, &text).unwrap_or_else(|e| panic!("{e}"))
}

/// Steps `world` for `seconds` of simulated time; returns every event with its time, the worst
/// headroom and the farthest any line node or kite came from its hand, m.
fn run(world: &mut World, seconds: f64) -> (Vec<(f64, SimEvent)>, Headroom, f32) {
    let steps = (seconds / world.dt() as f64).round() as u64;
    let (mut events, mut room, mut far) = (Vec::new(), Headroom::default(), 0.0f32);
    for _ in 0..steps {
        world.step(&[]);
        room = room.max(world.invariant_headroom());
        for l in world.line_views() {
            for p in &l.points {
                far = far.max((*p - l.points[0]).length());
            }
        }
        for k in world.kite_views() {
            far = far.max((k.position - k.hand).length());
        }
        let t = world.time_s();
        events.extend(world.drain_events().into_iter().map(|e| (t, e)));
    }
    (events, room, far)
}

fn cause(e: &SimEvent) -> ResetCause {
    match e {
        SimEvent::KiteReset { cause, .. } | SimEvent::LineReset { cause, .. } => *cause,
    }
}

/// The reach bound on its own: a kite put 30 m above where it flies (its line 4 m) is reset at
/// the end of the next step for its reach, the event naming the kite, and is back within it.
#[test]
fn a_kite_far_beyond_its_line_is_reset_for_its_reach() {
    let sc = scene("thesis-single-table.toml", &[]);
    let mut w = World::from_scene(&sc);
    let id = w.kite_ids()[0];
    let arm = w.kites()[0].bridle_b.length();
    let (events, _, _) = run(&mut w, 2.0);
    assert!(events.is_empty(), "a steady flight first: {events:?}");
    let k = w.kite_mut(id).expect("the kite");
    k.state.position += glam::Vec3::new(0.0, 30.0, 0.0);
    w.step(&[]);
    let events = w.drain_events();
    let Some(SimEvent::KiteReset {
        kite,
        cause,
        reason,
    }) = events.first()
    else {
        panic!("a kite reset: {events:?}")
    };
    assert_eq!((*kite, *cause), (id, ResetCause::Reach), "{reason}");
    assert!(
        reason.contains("kite `rectangle`") && reason.contains("from the hand"),
        "{reason}"
    );
    let far = w.kite_views()[0].position.distance(w.kite_views()[0].hand);
    assert!(
        far <= 4.0 * (1.0 + STRAIN_MARGIN) + arm,
        "{far} m after the reset"
    );
}

/// Issue 14: the thesis kite at dt 0.05 s in 40 m/s wind flew 25.4 m from the hand on its 4 m
/// line between NaN resets. Now it is reset within the first 0.5 s, every event naming the kite
/// and a cause, and it never gets farther from the hand than its line and bridle allow. Which
/// bound trips first depends on the step: at 0.05 s its tails' mass-spring chains (k 100 N/m on
/// 3 g nodes, omega dt about 9) diverge on their own, and the kite's reach (or its line's strain)
/// is caught as well; the reach bound alone is `a_kite_far_beyond_its_line_is_reset_for_its_reach`.
#[test]
fn a_kite_torn_off_its_line_is_reset_and_kept_within_reach() {
    let sc = scene(
        "thesis-single-table.toml",
        &[
            ("dt_s = 0.01", "dt_s = 0.05"),
            ("speed_m_s = 8.0", "speed_m_s = 40.0"),
        ],
    );
    let mut w = World::from_scene(&sc);
    let id = w.kite_ids()[0];
    let arm = w.kites()[0].bridle_b.length();
    let (events, _, far) = run(&mut w, 20.0);
    let (t, _) = events.first().expect("a reset");
    assert!(*t < 0.5, "first reset at {t} s");
    for (t, e) in &events {
        let SimEvent::KiteReset { kite, reason, .. } = e else {
            panic!("a kite reset at {t} s: {e:?}")
        };
        assert_eq!(*kite, id, "{reason}");
        // the kite's own state, or its line's (a line reset takes its kites along)
        assert!(
            reason.contains("kite `rectangle`") || reason.contains("line `main`"),
            "{reason}"
        );
    }
    let bound = 4.0 * (1.0 + STRAIN_MARGIN) + arm;
    assert!(
        far <= bound + 1e-3,
        "the kite came {far} m from the hand (bound {bound} m)"
    );
}

/// Issue 14: an explicit mass-spring line without a kite, above its stable step, ended 60 s with
/// a node 795 916 m from the hand (at dt 0.02 s) and no event. Now each divergence is reset for
/// its strain with a line event, and no node gets farther than twice the line's length.
#[test]
fn a_diverging_line_without_a_kite_is_reset_for_its_strain_with_an_event() {
    let sc = scene(
        "line-stability.toml",
        &[("dt_s = 0.016666668", "dt_s = 0.02")],
    );
    let mut w = World::from_scene(&sc);
    let (events, _, far) = run(&mut w, 60.0);
    assert!(!events.is_empty());
    for (t, e) in &events {
        let SimEvent::LineReset {
            line,
            cause,
            reason,
        } = e
        else {
            panic!("a line reset at {t} s: {e:?}")
        };
        assert_eq!((line.as_str(), *cause), ("explicit", ResetCause::Strain));
        assert!(
            reason.contains("segment") && reason.contains("strain"),
            "{reason}"
        );
    }
    assert!(
        far <= 5.0 * (1.0 + STRAIN_MARGIN) + 1e-3,
        "a node {far} m from the hand"
    );
}

/// A stiffer explicit line (k = 1000 N/m, stable below 0.39 ms) at dt 0.4 ms diverges in its
/// fastest mode: its free end reaches 75 m/s in still air, beyond twice the 36 m/s that the pilot
/// and a fall could give, before any segment is 100 % over its length: reset for its energy.
#[test]
fn a_line_node_too_fast_for_wind_pilot_and_gravity_is_reset_for_its_energy() {
    let sc = scene(
        "line-stability.toml",
        &[
            ("dt_s = 0.016666668", "dt_s = 0.0004"),
            ("k_n_per_m = 250.0", "k_n_per_m = 1000.0"),
        ],
    );
    let mut w = World::from_scene(&sc);
    let (events, _, _) = run(&mut w, 0.5);
    let (t, first) = events.first().expect("a reset");
    assert_eq!(cause(first), ResetCause::Energy, "{first:?}");
    let SimEvent::LineReset { reason, .. } = first else {
        panic!("a line reset: {first:?}")
    };
    assert!(
        reason.contains("line `explicit` node") && reason.contains("kinetic energy"),
        "{reason}"
    );
    assert!(*t < 0.2, "reset at {t} s");
}

/// The thesis kite on an explicit mass-spring line at dt 0.01 s (25 times its stable step): the
/// line diverges at once; the kite on it is reset for the line's strain, the event naming it.
#[test]
fn a_kite_on_an_overstretched_line_is_reset_for_the_strain() {
    let sc = scene(
        "thesis-single-table.toml",
        &[("method = \"csm\"", "method = \"mass_spring\"")],
    );
    let mut w = World::from_scene(&sc);
    let id = w.kite_ids()[0];
    let (events, _, _) = run(&mut w, 1.0);
    let (_, first) = events.first().expect("a reset");
    let SimEvent::KiteReset {
        kite,
        cause,
        reason,
    } = first
    else {
        panic!("a kite reset: {first:?}")
    };
    assert_eq!((*kite, *cause), (id, ResetCause::Strain), "{reason}");
    assert!(reason.contains("line `main` segment"), "{reason}");
}

/// A line without a kite that goes non-finite was reset silently; now it records an event.
#[test]
fn a_non_finite_line_without_a_kite_records_an_event() {
    let mut w = World::from_scene(&scene("line-catenary.toml", &[]));
    run(&mut w, 1.0);
    w.inject_line_nan(0);
    let (events, _, _) = run(&mut w, 0.1);
    assert_eq!(events.len(), 1, "{events:?}");
    let SimEvent::LineReset { line, cause, .. } = &events[0].1 else {
        panic!("{events:?}")
    };
    assert_eq!((line.as_str(), *cause), ("catenary", ResetCause::NonFinite));
}

/// Every built-in scene on per-panel aerodynamics (plate or Okamoto's table; and the line-only
/// ones) flies 60 s without a
/// reset, using a small share of each bound; `line-stability.toml`, the explicit line at 60 Hz
/// (the failing baseline of `tests/lines.rs`), is reset for its strain.
#[test]
fn built_in_scenes_fly_60_s_far_inside_the_bounds() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("server/scenes");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| {
            let name = e.unwrap().file_name().into_string().unwrap();
            name.ends_with(".toml").then_some(name)
        })
        // SPH wind: minutes per simulated minute; `kitefest sim --seconds 60` checks those
        .filter(|n| {
            let s = scene(n, &[]);
            s.kites.iter().all(|k| k.aero.is_per_panel())
        })
        .collect();
    names.sort();
    assert!(names.len() >= 10, "{names:?}");
    let mut worst = Headroom::default();
    for n in &names {
        let mut w = World::from_scene(&scene(n, &[]));
        let (events, room, _) = run(&mut w, 60.0);
        println!(
            "{n}: {} resets; headroom strain {:.2e}, reach {:.3}, energy {:.2e}",
            events.len(),
            room.strain,
            room.reach,
            room.energy
        );
        if n == "line-stability.toml" {
            assert!(
                !events.is_empty() && events.iter().all(|(_, e)| cause(e) == ResetCause::Strain),
                "{events:?}"
            );
            continue;
        }
        assert!(
            events.is_empty(),
            "{n}: {:?}",
            &events[..events.len().min(3)]
        );
        worst = worst.max(room);
    }
    assert!(
        worst.strain < 0.05 && worst.reach < 0.8 && worst.energy < 0.1,
        "healthy flight came close to a bound: {worst:?}"
    );
}

/// `kitefest sim --json` lists the resets: time, kite, cause and reason.
#[test]
fn sim_json_lists_the_resets_with_cause_and_kite() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("server/scenes/thesis-single-table.toml");
    let text = std::fs::read_to_string(path)
        .unwrap()
        .replace("dt_s = 0.01", "dt_s = 0.05")
        .replace("speed_m_s = 8.0", "speed_m_s = 40.0");
    let file = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("torn-off-{}.toml", std::process::id()));
    std::fs::write(&file, text).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_kitefest"))
        .args(["sim", "--seconds", "1", "--json", "--no-timing", "--scene"])
        .arg(&file)
        .output()
        .expect("runs kitefest sim");
    std::fs::remove_file(&file).ok();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let events = v["events"].as_array().expect("events");
    assert!(!events.is_empty() && v["kite_resets"].as_u64() == Some(events.len() as u64));
    let e = &events[0];
    assert_eq!(e["kite"].as_u64(), Some(1), "{e}");
    let causes = ["non_finite", "strain", "reach", "energy"];
    assert!(
        causes.contains(&e["cause"].as_str().unwrap_or_default()),
        "{e}"
    );
    assert!(
        e["reason"].as_str().unwrap().contains("kite `rectangle`"),
        "{e}"
    );
    assert!(e["t_s"].as_f64().unwrap() < 0.5, "{e}");
}
