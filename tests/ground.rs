//! The ground is a contact for every body and node (`sim::ground`): in a landing, a crash and a
//! line reeled out slack nothing goes below y = 0 by more than 1 mm (before the contact a
//! landing on a 20 m line left line and tail nodes 3.4 m under the grass), and a landed kite
//! flies again when its pilot walks back.

use std::path::Path;

use glam::Vec3;
use kitefest_server::sim::world::PilotInput;
use kitefest_server::sim::{Scene, World};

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

/// The lowest point of every line node, tail node and sail sensor, m.
fn lowest(world: &World) -> (f32, &'static str) {
    let mut low = (f32::INFINITY, "nothing");
    let mut see = |y: f32, what: &'static str| {
        if y < low.0 {
            low = (y, what);
        }
    };
    for l in world.line_views() {
        l.points.iter().for_each(|p| see(p.y, "line node"));
    }
    for k in world.kite_views() {
        k.tails.iter().flatten().for_each(|p| see(p.y, "tail node"));
    }
    for k in world.kites() {
        k.sensor_positions().for_each(|p| see(p.y, "sail sensor"));
    }
    low
}

/// Steps `seconds` with `input` held for the first kite; returns the lowest point seen.
fn run(world: &mut World, seconds: f32, input: PilotInput) -> (f32, &'static str) {
    let id = world.kite_ids()[0];
    let steps = (seconds / world.dt()).round() as usize;
    let mut low = (f32::INFINITY, "nothing");
    for _ in 0..steps {
        world.step(&[(id, input)]);
        let l = lowest(world);
        if l.0 < low.0 {
            low = l;
        }
    }
    low
}

const STILL_AIR: (&str, &str) = ("speed_m_s = 8.0", "speed_m_s = 0.0");

#[test]
fn a_kite_landing_in_still_air_lies_on_the_grass() {
    let sc = scene(
        "thesis-single-table.toml",
        &[STILL_AIR, ("length_m = 4.0", "length_m = 20.0")],
    );
    let mut w = World::from_scene(&sc);
    let (y, what) = run(&mut w, 15.0, PilotInput::default());
    println!("landing on a 20 m line: lowest {what} at {y} m");
    assert!(y > -1e-3, "{what} at {y} m");
    let k = &w.kite_views()[0];
    assert!(k.position.y < 1.0, "the kite is down: {} m", k.position.y);
}

#[test]
fn a_kite_crashing_at_20_m_s_stays_above_the_ground() {
    // without its tails the kite is unstable and dives (it does not fly without them)
    let sc = scene(
        "thesis-single-table.toml",
        &[
            ("speed_m_s = 8.0", "speed_m_s = 20.0"),
            ("tails = { count = 2,", "tails = { count = 0,"),
        ],
    );
    let mut w = World::from_scene(&sc);
    let (y, what) = run(&mut w, 10.0, PilotInput::default());
    let k = &w.kite_views()[0];
    println!(
        "crash at 20 m/s: lowest {what} at {y} m, kite at {} m",
        k.position.y
    );
    assert!(y > -1e-3, "{what} at {y} m");
    assert!(k.position.y < 1.0, "the kite crashed: {} m", k.position.y);
}

#[test]
fn a_line_reeled_out_slack_lies_on_the_grass() {
    let sc = scene("thesis-single-table.toml", &[STILL_AIR]);
    let mut w = World::from_scene(&sc);
    let reel = PilotInput {
        reel_rate_m_s: 5.0,
        ..PilotInput::default()
    };
    let (y, what) = run(&mut w, 6.0, reel);
    let length = w.line_views()[0].length_m;
    println!("reeled out to {length} m: lowest {what} at {y} m");
    assert!(length > 25.0, "reeled out to {length} m");
    assert!(y > -1e-3, "{what} at {y} m");
}

#[test]
fn a_landed_kite_flies_again_when_the_pilot_walks_back() {
    let sc = scene("thesis-single-table.toml", &[STILL_AIR]);
    let mut w = World::from_scene(&sc);
    run(&mut w, 10.0, PilotInput::default());
    let landed = w.kite_views()[0].position.y;
    assert!(landed < 1.0, "landed at {landed} m");
    // walking away from the kite at 4 m/s: an airspeed of 4 m/s over the sail
    let walk = PilotInput {
        hand_velocity: Some(Vec3::new(-4.0, 0.0, 0.0)),
        ..PilotInput::default()
    };
    let mut highest = landed;
    let id = w.kite_ids()[0];
    for _ in 0..(3.0 / w.dt()) as usize {
        w.step(&[(id, walk)]);
        highest = highest.max(w.kite_views()[0].position.y);
    }
    println!("landed at {landed} m, relaunched to {highest} m");
    assert!(
        highest > landed + 1.5,
        "relaunched only to {highest} m from {landed} m"
    );
}
