//! Kites in flight on per-panel aerodynamics: the thesis scenes' `-table` twins (on `plate`, the
//! flat-plate model; `tests/aero.rs` has the model itself), determinism across thread counts,
//! containment of non-finite state, and refused scenes.

use std::hash::{Hash, Hasher};
use std::path::Path;

use glam::Vec3;
use kitefest_server::experiments::flight_exp::trim_at;
use kitefest_server::sim::quarantine::ResetCause;
use kitefest_server::sim::{KiteView, PilotInput, Scene, SceneError, SimEvent, World};

fn scene(name: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("server/scenes")
        .join(format!("{name}.toml"));
    Scene::from_file(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn run(world: &mut World, seconds: f32) {
    for _ in 0..(seconds / world.dt()).round() as usize {
        world.step(&[]);
    }
}

/// Elevation of the line at its kite end (hand to bridle point), degrees.
fn elevation_deg(k: &KiteView) -> f32 {
    let d = *k.line_points.last().unwrap() - k.hand;
    d.y.atan2(d.x.hypot(d.z)).to_degrees()
}

fn all_finite(w: &World) -> bool {
    w.kite_views().iter().all(|k| {
        k.position.is_finite()
            && k.velocity.is_finite()
            && k.orientation.is_finite()
            && k.line_points.iter().all(|p| p.is_finite())
            && k.tails.iter().flatten().all(|p| p.is_finite())
    })
}

/// Pitch of the sail: angle of its chord above the horizontal, degrees (90 = upright).
fn sail_pitch_deg(k: &KiteView) -> f32 {
    let chord_up = k.orientation * Vec3::Y;
    chord_up.y.clamp(-1.0, 1.0).asin().to_degrees()
}

#[test]
fn thesis_single_flies_in_a_steady_band() {
    let mut w = World::from_scene(&scene("thesis-single-table"));
    run(&mut w, 30.0);
    let mut min_e = f32::MAX;
    let mut max_e = f32::MIN;
    let mut min_h = f32::MAX;
    for _ in 0..(30.0 / w.dt()) as usize {
        w.step(&[]);
        let k = &w.kite_views()[0];
        let e = elevation_deg(k);
        min_e = min_e.min(e);
        max_e = max_e.max(e);
        min_h = min_h.min(k.position.y);
        assert!(all_finite(&w), "non-finite state at t = {}", w.time_s());
    }
    assert!(w.drain_events().is_empty(), "no kite reset");
    // airborne: the kite stays well above the hand (1 m) on its 4 m line
    assert!(min_h > 3.0, "lowest height {min_h} m");
    assert!(
        min_e > 30.0 && max_e < 80.0,
        "elevation between {min_e} and {max_e} degrees"
    );
    // the line pulls as the quasi-static kite predicts: tension of the order of its lift
    let k = &w.kite_views()[0];
    assert!(
        k.tension_hand_n > 10.0 && k.tension_hand_n < 80.0,
        "hand tension {}",
        k.tension_hand_n
    );
}

#[test]
fn moving_the_bridle_aft_flies_more_upright_and_lower() {
    let mut a = World::from_scene(&scene("thesis-single-table"));
    let mut b = World::from_scene(&scene("thesis-bridle-table"));
    run(&mut a, 30.0);
    run(&mut b, 30.0);
    let (ka, kb) = (&a.kite_views()[0], &b.kite_views()[0]);
    assert!(all_finite(&a) && all_finite(&b));
    let (pa, pb) = (sail_pitch_deg(ka), sail_pitch_deg(kb));
    assert!(
        pb > pa + 10.0,
        "sail pitch: single {pa}, bridle moved {pb} degrees"
    );
    assert!(
        kb.position.y < ka.position.y - 0.5,
        "height: single {}, bridle moved {} m",
        ka.position.y,
        kb.position.y
    );
    assert!(elevation_deg(kb) < elevation_deg(ka) - 10.0);
}

#[test]
fn the_train_of_three_stays_airborne() {
    let mut w = World::from_scene(&scene("thesis-train-table"));
    run(&mut w, 20.0);
    for _ in 0..(40.0 / w.dt()) as usize {
        w.step(&[]);
        let views = w.kite_views();
        assert_eq!(views.len(), 3);
        // each sub-kite sits higher than the one below it on the line, all well off the ground
        for k in &views {
            assert!(
                k.position.y > 2.5,
                "{} at {} m, t = {}",
                k.name,
                k.position.y,
                w.time_s()
            );
        }
        assert!(
            views[0].position.y < views[1].position.y && views[1].position.y < views[2].position.y
        );
    }
    assert!(all_finite(&w));
    assert!(w.drain_events().is_empty());
}

#[test]
fn the_box_kite_runs_a_minute_without_blowing_up() {
    let mut w = World::from_scene(&scene("thesis-box-table"));
    for _ in 0..(60.0 / w.dt()) as usize {
        w.step(&[]);
        let k = &w.kite_views()[0];
        assert!(
            k.position.is_finite() && k.position.length() < 50.0,
            "box at {} (t = {})",
            k.position,
            w.time_s()
        );
        assert!(k.velocity.length() < 100.0);
    }
    assert!(all_finite(&w));
    assert!(w.drain_events().is_empty());
}

fn state_hash(w: &World) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    let mut put = |v: Vec3| {
        v.x.to_bits().hash(&mut h);
        v.y.to_bits().hash(&mut h);
        v.z.to_bits().hash(&mut h);
    };
    for k in w.kite_views() {
        put(k.position);
        put(k.velocity);
        put(Vec3::new(k.orientation.x, k.orientation.y, k.orientation.z));
        for p in k.line_points.iter().chain(k.tails.iter().flatten()) {
            put(*p);
        }
        put(Vec3::splat(k.tension_hand_n));
    }
    h.finish()
}

fn festival_run(threads: usize) -> u64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut w = World::from_scene(&scene("festival"));
        let pilot = w.add_pilot_kite("pilot", "#123456");
        let ids = w.kite_ids();
        for i in 0..(8.0 / w.dt()) as usize {
            let t = i as f32 * w.dt();
            let inputs = [
                (
                    ids[0],
                    PilotInput {
                        reel_rate_m_s: 0.5,
                        ..Default::default()
                    },
                ),
                (
                    ids[1],
                    PilotInput {
                        hand_target: Some(Vec3::new(-2.0, 1.2, 6.0 + t.sin())),
                        ..Default::default()
                    },
                ),
                (
                    pilot,
                    PilotInput {
                        tug: if i % 90 == 0 { 1.0 } else { 0.0 },
                        ..Default::default()
                    },
                ),
            ];
            w.step(&inputs);
        }
        state_hash(&w)
    })
}

#[test]
fn same_scene_and_inputs_give_the_same_bits_on_one_and_two_threads() {
    let one = festival_run(1);
    let two = festival_run(2);
    assert_eq!(one, two, "state differs between 1 and 2 threads");
    assert_eq!(
        two,
        festival_run(2),
        "state differs between two runs on 2 threads"
    );
}

#[test]
fn a_nan_resets_only_its_own_kite() {
    let mut clean = World::from_scene(&scene("festival"));
    let mut hit = World::from_scene(&scene("festival"));
    run(&mut clean, 3.0);
    run(&mut hit, 3.0);
    let victim = hit.kite_ids()[3];
    hit.inject_nan(victim);
    clean.step(&[]);
    hit.step(&[]);
    let events = hit.drain_events();
    assert_eq!(events.len(), 1, "{events:?}");
    let SimEvent::KiteReset {
        kite,
        cause,
        reason,
        ..
    } = &events[0]
    else {
        panic!("a kite reset: {events:?}")
    };
    assert_eq!(*kite, victim);
    assert_eq!(*cause, ResetCause::NonFinite);
    assert!(reason.contains("non-finite"), "{reason}");
    assert!(clean.drain_events().is_empty());
    let (c, h) = (clean.kite_views(), hit.kite_views());
    for (a, b) in c.iter().zip(&h) {
        if a.id == victim {
            // back at its launch pose: on its line's straight launch geometry, at rest
            assert!(b.position.is_finite() && b.velocity == Vec3::ZERO);
            assert!(b.line_points.iter().all(|p| p.is_finite()));
            assert!((b.line_length_m - 22.0).abs() < 1e-3);
        } else {
            assert_eq!(a.position, b.position, "{} was touched", a.name);
            assert_eq!(a.line_points, b.line_points);
        }
    }
    // and it flies again
    run(&mut hit, 10.0);
    assert!(all_finite(&hit));
    let k = hit
        .kite_views()
        .into_iter()
        .find(|k| k.id == victim)
        .unwrap();
    assert!(k.position.y > 8.0, "reset kite at {} m", k.position.y);
}

#[test]
fn a_pilot_kite_launches_flies_reels_and_leaves() {
    let mut w = World::from_scene(&scene("thesis-single-table"));
    let id = w.add_pilot_kite("pilot", "#00ff00");
    run(&mut w, 15.0);
    let k = w.kite_views().into_iter().find(|k| k.id == id).unwrap();
    assert!(
        k.position.y > 8.0,
        "pilot kite at {} m on its 20 m line",
        k.position.y
    );
    let l0 = k.line_length_m;
    for _ in 0..(2.0 / w.dt()).round() as usize {
        w.step(&[(
            id,
            PilotInput {
                reel_rate_m_s: 1.5,
                ..Default::default()
            },
        )]);
    }
    let k = w.kite_views().into_iter().find(|k| k.id == id).unwrap();
    assert!(
        (k.line_length_m - l0 - 3.0).abs() < 0.05,
        "reeled {} m",
        k.line_length_m - l0
    );
    assert!(
        (*k.line_points.last().unwrap() - k.position).length() < 1.0,
        "the kite stays on its line's end"
    );
    w.remove_kite(id);
    assert_eq!(w.kite_ids().len(), 1);
    assert_eq!(w.line_views().len(), 1);
    run(&mut w, 1.0);
    assert!(all_finite(&w));
}

fn refused(text: &str) -> String {
    match Scene::from_toml("bad.toml", text) {
        Ok(_) => panic!("scene accepted:\n{text}"),
        Err(e @ (SceneError::Parse { .. } | SceneError::Invalid { .. })) => e.to_string(),
        Err(e) => panic!("unexpected error {e}"),
    }
}

#[test]
fn a_bad_scene_is_refused_naming_its_field() {
    let good = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("server/scenes/thesis-single-table.toml"),
    )
    .unwrap();
    assert!(Scene::from_toml("good.toml", &good).is_ok());
    let e = refused(&good.replace(
        "areal_density_kg_m2 = 0.2",
        "areal_density_kg_m2 = 0.2\nwingspan = 3",
    ));
    assert!(e.contains("wingspan"), "{e}");
    let e = refused(&good.replace("chord_fraction = 0.3", "chord_fraction = 1.3"));
    assert!(
        e.contains("kites[0].bridle.chord_fraction") && e.contains("1.3"),
        "{e}"
    );
    let e = refused(&good.replace("aero = \"plate\"", "aero = \"magic\""));
    assert!(e.contains("aero") || e.contains("magic"), "{e}");
    // the older name of Okamoto's table still reads
    assert!(Scene::from_toml("good.toml", &good.replace("\"plate\"", "\"table\"")).is_ok());
    // the plate model refuses faces far outside its aspect ratios
    let e = refused(&good.replace("width_m = 0.8", "width_m = 8.0"));
    assert!(
        e.contains("kites[0].aero") && e.contains("aspect ratio"),
        "{e}"
    );
    let e = refused(&good.replace("line = \"main\"", "line = \"nowhere\""));
    assert!(e.contains("kites[0].line") && e.contains("nowhere"), "{e}");
    let e = refused(&good.replace("dt_s = 0.01", "dt_s = -1.0"));
    assert!(e.contains("dt_s"), "{e}");
    let e = refused(&good.replace("speed_m_s = 8.0", "speed_m_s = 80.0"));
    assert!(e.contains("wind.speed_m_s"), "{e}");
    let e = refused(&good.replace("sensors_per_side = 13", "sensors_per_side = 1"));
    assert!(e.contains("kites[0].sensors_per_side"), "{e}");
}

#[test]
fn every_built_in_scene_loads_and_steps() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("server/scenes");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let s = Scene::from_file(&path).unwrap_or_else(|e| panic!("{e}"));
        let mut w = World::from_scene(&s);
        run(&mut w, 0.5);
        assert!(all_finite(&w), "{}", path.display());
        n += 1;
    }
    assert!(n >= 10, "only {n} scenes");
}

/// In steady flight the line holds what the kite's other forces add up to, along their resultant
/// (the quasi-static kite), and the aerodynamic force is its face table's (the plate model's) at the
/// kite's angle of attack:
/// checks the coupling through the line's impulse (damped effective masses) and the per-panel table
/// sum. Averaged over 5 s: the line's solver leaves a small jitter on the kite.
#[test]
fn steady_flight_balances_the_line_against_aerodynamics_weight_and_tails() {
    use kitefest_server::sim::aero::plate::PlatePolar;
    let mut w = World::from_scene(&scene("thesis-single-table"));
    run(&mut w, 30.0);
    let table = PlatePolar::for_aspect_ratio(0.8 / 1.2).table();
    assert_eq!(
        w.kites()[0].faces[0].table,
        table,
        "the scene flies on plate"
    );
    let (mut others, mut tension, mut last_dir, mut velocity) =
        (Vec3::ZERO, 0.0f32, Vec3::ZERO, Vec3::ZERO);
    let (mut aero, mut aero_table) = (0.0f32, 0.0f32);
    let steps = (5.0 / w.dt()) as usize;
    for _ in 0..steps {
        w.step(&[]);
        let k = &w.kites()[0];
        let view = &w.kite_views()[0];
        let weight = Vec3::new(0.0, -9.81 * k.mass_kg, 0.0);
        others += k.aero_force + weight + k.tail_force.iter().copied().sum::<Vec3>();
        tension += k.tension_n;
        velocity += k.state.velocity;
        let n = view.line_points.len();
        last_dir += (view.line_points[n - 1] - view.line_points[n - 2]).normalize();
        let wind = w.wind_at(k.state.position);
        let rel = wind - k.state.velocity;
        let (cl, cd) = table.coefficients(k.angle_of_attack_deg(wind));
        aero += k.aero_force.length();
        aero_table += 0.5 * 1.21 * rel.length_squared() * 0.96 * cl.hypot(cd);
    }
    let f = 1.0 / steps as f32;
    let (others, tension, velocity) = (others * f, tension * f, velocity * f);
    assert!(
        velocity.length() < 0.05,
        "not steady: mean velocity {velocity}"
    );
    assert!(
        (tension - others.length()).abs() < 0.02 * tension,
        "line pull {tension} N, other forces {} N",
        others.length()
    );
    let angle = last_dir
        .normalize()
        .angle_between(others.normalize())
        .to_degrees();
    assert!(
        angle < 2.0,
        "last segment {angle} degrees off the kite's resultant"
    );
    assert!(
        (aero - aero_table).abs() < 0.02 * aero_table,
        "aero {aero} N, table {aero_table} N (sums over the window)"
    );
}

#[test]
fn a_tug_pulls_the_hand_back_and_the_line_harder_then_returns() {
    let mut w = World::from_scene(&scene("thesis-single-table"));
    run(&mut w, 20.0);
    let id = w.kite_ids()[0];
    let before = w.kite_views()[0].clone();
    w.step(&[(
        id,
        PilotInput {
            tug: 1.0,
            ..Default::default()
        },
    )]);
    let (mut max_back, mut max_t) = (0.0f32, 0.0f32);
    for _ in 0..30 {
        w.step(&[]);
        let k = &w.kite_views()[0];
        max_back = max_back.max(before.hand.x - k.hand.x);
        max_t = max_t.max(k.tension_hand_n);
    }
    assert!(
        max_back > 0.4 && max_back < 0.51,
        "hand pulled back {max_back} m (downwind is +x)"
    );
    assert!(
        max_t > 1.05 * before.tension_hand_n,
        "tension {max_t} N against {} N",
        before.tension_hand_n
    );
    run(&mut w, 2.0);
    assert!(
        (w.kite_views()[0].hand - before.hand).length() < 1e-4,
        "the hand returns"
    );
}

/// Mean hand tension (N) and elevation (degrees) of the first kite of `scene` at step `dt_s`
/// over the last `average_s` of `seconds`.
/// Issue 14 item 4: the steady trim must not move with the step. It did, first order in dt,
/// because the kite turned by the line's impulse as found in its predicted pose (a free turn
/// of `dt M / D` under strong aerodynamic damping): thesis-single-table on plate
/// aerodynamics trimmed at 29.0, 32.0, 33.3 and 34.2 N at 1/30, 1/60, 1/100 and 1/240 s.
/// Reference: the same scene at 1/480 s (the dt -> 0 end of the sequence).
#[test]
fn the_trim_does_not_move_with_the_step() {
    for aero in ["plate", "okamoto"] {
        let mut sc = scene("thesis-single-table");
        sc.kites[0].aero = match aero {
            "plate" => kitefest_server::sim::kite::AeroModel::Plate,
            _ => kitefest_server::sim::kite::AeroModel::Okamoto,
        };
        let trim = |dt: f32| {
            let r = trim_at(&sc, dt, 25.0, 5.0);
            assert_eq!(r.resets, 0, "resets at dt {dt}");
            (r.tension_hand_n, r.elevation_deg)
        };
        let (t_ref, e_ref) = trim(1.0 / 480.0);
        for hz in [30.0f32, 60.0, 100.0, 240.0] {
            let (t, e) = trim(1.0 / hz);
            println!(
                "{aero} dt 1/{hz}: hand {t:.3} N, elevation {e:.3} deg (1/480 s: {t_ref:.3} N, {e_ref:.3} deg)"
            );
            assert!(
                (t / t_ref - 1.0).abs() < 0.01,
                "{aero} at 1/{hz} s: hand tension {t:.3} N against {t_ref:.3} N at 1/480 s"
            );
            assert!(
                (e - e_ref).abs() < 0.01 * e_ref,
                "{aero} at 1/{hz} s: elevation {e:.3} deg against {e_ref:.3} deg at 1/480 s"
            );
        }
    }
}

/// The 200-kite festival steps at 1/30 s (its scene's `dt_s`), which a room of 60 ticks a second
/// places between its snapshot ticks, on coarse lines (3 m segments); the choices hold only if
/// the festival flies at that step as at half of it, and on its lines as on lines of half their
/// segments: over its last 10 of 30 s (gusty wind), every kite's mean hand tension within 1 % and
/// mean line elevation within 0.2 degrees of the finer run's, and none reset.
#[test]
fn festival_200_flies_at_its_step_as_at_half_of_it() {
    let base = scene("festival-200");
    assert!(
        (base.dt_s - 1.0 / 30.0).abs() < 1e-6,
        "the scene's step is 1/30 s"
    );
    let fly = |dt: f32, segment_scale: f32| {
        let mut s = base.clone();
        s.dt_s = dt;
        for l in &mut s.lines {
            l.segment_length_m *= segment_scale;
        }
        let mut w = World::from_scene(&s);
        run(&mut w, 20.0);
        let n = w.kite_views().len();
        let (mut tension, mut elevation) = (vec![0.0f64; n], vec![0.0f64; n]);
        let steps = (10.0 / dt).round() as usize;
        for _ in 0..steps {
            w.step(&[]);
            for (i, k) in w.kite_views().iter().enumerate() {
                tension[i] += k.tension_hand_n as f64 / steps as f64;
                elevation[i] += elevation_deg(k) as f64 / steps as f64;
            }
        }
        let resets = w
            .drain_events()
            .iter()
            .filter(|e| matches!(e, SimEvent::KiteReset { .. }))
            .count();
        (tension, elevation, resets)
    };
    let (t30, e30, r30) = fly(1.0 / 30.0, 1.0);
    let (t60, e60, r60) = fly(1.0 / 60.0, 1.0);
    // the coarse lines against lines of half their segments, at the scene's step
    let (tf, ef, rf) = fly(1.0 / 30.0, 0.5);
    assert_eq!((r30, r60, rf), (0, 0, 0), "no kite reset in any run");
    let worst = |t: &[f64], e: &[f64]| {
        let dt = t30
            .iter()
            .zip(t)
            .map(|(a, b)| ((a - b) / b).abs())
            .fold(0.0, f64::max);
        let de = e30
            .iter()
            .zip(e)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        (dt, de)
    };
    for (what, (worst_t, worst_e)) in [
        ("1/30 against 1/60 s", worst(&t60, &e60)),
        ("its segments against half of them", worst(&tf, &ef)),
    ] {
        println!(
            "festival-200, {what}: worst kite mean tension {:.3} %, elevation {worst_e:.3} deg",
            100.0 * worst_t
        );
        assert!(
            worst_t < 0.01,
            "{what}: a kite's mean tension differs by {:.2} %",
            100.0 * worst_t
        );
        assert!(
            worst_e < 0.2,
            "{what}: a kite's mean elevation differs by {worst_e:.3} deg"
        );
    }
}

/// What a kite's flight on one line gives, averaged over a window: the line's stretch, the
/// tensions at the hand and the kite, and what the hand should hold by the line's statics.
struct LinePull {
    /// Largest stretch of the whole line (arc length over rest length, minus 1) in the window.
    stretch: f32,
    /// Largest strain of one segment in the window.
    segment_strain: f32,
    hand_n: f64,
    kite_n: f64,
    /// `|T_kite d_last + sum f_i|`: the kite's pull along the last segment plus the gravity and
    /// drag on the line's free nodes (`line::forces::external_forces`, with the nodes'
    /// velocities from their last step), which a line in steady flight carries to the hand.
    statics_n: f64,
    resets: usize,
}

/// The first kite of `scene` on its line with `method`, `length_m` of `mass_per_length_kg_m`
/// line, in a steady `wind_m_s`: `settle_s`, then `average_s` averaged.
fn line_pull(
    scene_name: &str,
    method: kitefest_server::sim::line::LineMethod,
    length_m: f32,
    mass_per_length_kg_m: f32,
    wind_m_s: f32,
    settle_s: f32,
    average_s: f32,
) -> LinePull {
    use kitefest_server::sim::line::forces::external_forces;
    use kitefest_server::sim::line::{Line, LineEnd, LineEnv};
    use kitefest_server::sim::wind::ambient::AmbientWind;
    use kitefest_server::sim::{AIR_DENSITY_KG_M3, GRAVITY_M_S2};
    let mut sc = scene(scene_name);
    sc.wind.speed_m_s = wind_m_s;
    sc.lines[0].method = method;
    sc.lines[0].length_m = length_m;
    sc.lines[0].mass_per_length_kg_m = mass_per_length_kg_m;
    let wind = AmbientWind::new(sc.wind.clone());
    let spec = &sc.lines[0];
    let mut w = World::from_scene(&sc);
    let dt = w.dt();
    let mut line = Line::new(
        w.line_params(0).expect("the scene's line").clone(),
        Vec3::from(spec.hand),
        Vec3::from(spec.toward),
        spec.length_m,
        LineEnd::Free,
    );
    let mut resets = 0;
    for _ in 0..(settle_s / dt).round() as usize {
        w.step(&[]);
        resets += w.drain_events().len();
    }
    let mut prev = w.kite_views()[0].line_points.clone();
    let (mut stretch, mut segment_strain) = (0.0f32, 0.0f32);
    let (mut hand_n, mut kite_n, mut statics_n) = (0.0f64, 0.0f64, 0.0f64);
    let steps = (average_s / dt).round() as usize;
    for _ in 0..steps {
        w.step(&[]);
        resets += w.drain_events().len();
        let k = &w.kite_views()[0];
        let p = &k.line_points;
        assert_eq!(
            p.len(),
            line.positions.len(),
            "the kite sits on the last node"
        );
        let arc: f32 = p.windows(2).map(|s| (s[1] - s[0]).length()).sum();
        stretch = stretch.max(arc / k.line_length_m - 1.0);
        segment_strain = segment_strain.max(
            p.windows(2)
                .zip(&line.rest_lengths)
                .map(|(s, l0)| (s[1] - s[0]).length() / l0 - 1.0)
                .fold(f32::MIN, f32::max),
        );
        line.positions.copy_from_slice(p);
        for ((v, x), x0) in line.velocities.iter_mut().zip(p).zip(&prev) {
            *v = (*x - *x0) / dt;
        }
        prev.copy_from_slice(p);
        let env = LineEnv {
            gravity: Vec3::NEG_Y * GRAVITY_M_S2,
            air_density_kg_m3: AIR_DENSITY_KG_M3,
            wind: &wind,
            time_s: w.time_s() as f32,
            ground_y_m: Some(0.0),
        };
        let n = p.len();
        // the free nodes: not the hand (it holds its own share), not the kite's node
        let f: Vec3 = external_forces(&line, &env)[1..n - 1].iter().sum();
        let d_last = (p[n - 1] - p[n - 2]).normalize();
        statics_n += (k.tension_kite_n * d_last + f).length() as f64;
        hand_n += k.tension_hand_n as f64;
        kite_n += k.tension_kite_n as f64;
    }
    let m = steps as f64;
    LinePull {
        stretch,
        segment_strain,
        hand_n: hand_n / m,
        kite_n: kite_n / m,
        statics_n: statics_n / m,
        resets,
    }
}

/// Issue 14 item 2: a kite on an XPBD line. The sweeps left each segment `T h^2 / m_node` long
/// under the kite's pull (`line::xpbd::step`): the thesis kite on its 4 m line stretched it 1.0,
/// 5.1 and 19.6 % at 8, 20 and 40 m/s. The line must hold its length (under 1 %) and carry
/// the kite's pull to the hand as its statics say (within 2 %: the kite's pull along the last
/// segment plus the line's own weight and drag), on the scene's line and on a longer, heavier
/// one (15 m of 5 g/m, whose weight and drag take 1.7 % off the pull at 8 m/s), as the CSM line
/// does in the same flights.
#[test]
fn a_kite_on_an_xpbd_line_keeps_it_unstretched_and_the_hand_holds_its_pull() {
    use kitefest_server::sim::line::LineMethod;
    let mut failures = Vec::new();
    for (length_m, mass_per_length) in [(4.0, 0.0015), (15.0, 0.005)] {
        for wind in [8.0, 20.0, 40.0] {
            for method in [LineMethod::Csm, LineMethod::Xpbd] {
                let r = line_pull(
                    "thesis-single-table",
                    method,
                    length_m,
                    mass_per_length,
                    wind,
                    10.0,
                    5.0,
                );
                let balance = r.hand_n / r.statics_n - 1.0;
                let line = format!(
                    "{method:?} {length_m} m of {} g/m at {wind} m/s: stretch {:.3} % (segment {:.3} %), hand {:.2} N, kite {:.2} N, statics {:.2} N (hand {:+.2} %), {} resets",
                    1000.0 * mass_per_length,
                    100.0 * r.stretch,
                    100.0 * r.segment_strain,
                    r.hand_n,
                    r.kite_n,
                    r.statics_n,
                    100.0 * balance,
                    r.resets
                );
                println!("{line}");
                // NaN must fail too: the bounds are met only by finite figures within them
                let within = r.stretch < 0.01 && balance.abs() < 0.02;
                if !within || r.resets > 0 {
                    failures.push(line);
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
