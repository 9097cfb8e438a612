//! Reeling with segments shorter than the reel's travel in one step: at 5 m/s and 60 Hz the hand
//! reels 8.3 cm a step, four segments of 2 cm. Regression: the reel-in guard assumed one merge a
//! step, so the first kite's node index underflowed and the line's assert panicked the room.

use glam::Vec3;
use kitefest_server::sim::line::{Line, LineEnd, LineParams};
use kitefest_server::sim::{PilotInput, Scene, World};

/// A rectangle kite with table aerodynamics on a 4 m CSM line of `segment_m` segments, 60 Hz.
fn scene(segment_m: f32) -> Scene {
    let text = format!(
        r#"
name = "reel-short-segments"
dt_s = 0.016666668
[wind]
speed_m_s = 8.0
[[lines]]
name = "main"
method = "csm"
hand = [0.0, 1.0, 0.0]
toward = [2.57, 4.06, 0.0]
length_m = 4.0
segment_length_m = {segment_m}
mass_per_length_kg_m = 0.0015
diameter_m = 0.001
kite_end = {{ kind = "constraint" }}
[[kites]]
name = "k"
line = "main"
shape = "rectangle"
width_m = 0.8
height_m = 1.2
areal_density_kg_m2 = 0.2
sensors_per_side = 5
aero = "table"
bridle = {{ chord_fraction = 0.3, standoff_m = 0.3 }}
"#
    );
    Scene::from_toml("reel-short-segments", &text).expect("scene")
}

/// Reels kite 0's line at `rate` (m/s, the world clamps it) for `seconds`; asserts after every
/// step that the kite keeps two line nodes before it and that the state stays finite. Returns
/// the line lengths at the start and the end.
fn reel(world: &mut World, rate: f32, seconds: f32) -> (f32, f32) {
    let id = world.kite_ids()[0];
    let start = world.kite_views()[0].line_length_m;
    let steps = (seconds / world.dt()).round() as usize;
    let input = PilotInput {
        reel_rate_m_s: rate,
        ..PilotInput::default()
    };
    for s in 0..steps {
        world.step(&[(id, input)]);
        let k = &world.kites()[0];
        assert!(
            k.node >= 3,
            "step {s}: the kite sits on node {}: reeled into the hand",
            k.node
        );
        let v = &world.kite_views()[0];
        assert!(
            v.position.is_finite() && v.line_points.iter().all(|p| p.is_finite()),
            "step {s}: non-finite state"
        );
    }
    assert!(world.drain_events().is_empty(), "no kite was reset");
    (start, world.kite_views()[0].line_length_m)
}

#[test]
fn reeling_in_two_centimetre_segments_at_full_rate_stops_short_of_the_hand() {
    let mut world = World::from_scene(&scene(0.02));
    // far more than the world's 5 m/s: clamped; 2 s would take 10 m off a 4 m line
    let (start, end) = reel(&mut world, -50.0, 2.0);
    assert!(end < 0.2 * start, "the line came in: {start} -> {end} m");
    // three nodes before the kite: the hand, two line nodes, at most 1.5 segments each
    let nodes_before = world.kites()[0].node;
    assert!(
        nodes_before <= 4,
        "reeling stops at the guard, not earlier: the kite is on node {nodes_before}"
    );
}

#[test]
fn reeling_in_then_out_with_short_segments_keeps_the_line_whole() {
    let mut world = World::from_scene(&scene(0.02));
    let (start, mid) = reel(&mut world, -5.0, 0.5);
    // 5 m/s for 0.5 s: 2.5 m in (within a segment of the rest-length bookkeeping)
    assert!(
        ((start - mid) - 2.5).abs() < 0.05,
        "reeled in {:.3} m, expected 2.5",
        start - mid
    );
    let (_, end) = reel(&mut world, 5.0, 0.5);
    assert!(
        ((end - mid) - 2.5).abs() < 0.05,
        "reeled out {:.3} m, expected 2.5",
        end - mid
    );
}

#[test]
fn reeling_a_line_without_a_body_merges_as_far_as_asked() {
    // the shortest line kept is half a segment: a bare line comes in to it in one call
    let params: LineParams = scene(0.02).lines[0].params();
    let mut line = Line::new(params, Vec3::ZERO, Vec3::X, 4.0, LineEnd::Free);
    let shift = line.reel(-10.0);
    assert!(shift < -100, "many segments merged in one call: {shift}");
    assert!(
        (line.length_m() - 0.01).abs() < 1e-4,
        "the line keeps half a segment: {} m",
        line.length_m()
    );
    assert_eq!(line.positions.len(), 2, "one segment left");
}
