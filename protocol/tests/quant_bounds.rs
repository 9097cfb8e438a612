//! Every quantization error is bounded: positions within 1 cm in a 1 km field, orientations
//! within 0.1 degree (0.03 with the default scale), and the documented half-steps elsewhere.

mod common;

use common::{flying_kite, Rng};
use kitefest_protocol::quant::{KiteState, QuantRanges, QuantState, WorldState};

fn round_trip(k: KiteState, r: &QuantRanges) -> KiteState {
    let w = WorldState {
        kites: vec![k],
        ..Default::default()
    };
    QuantState::quantize(&w, r).dequantize(r).kites.remove(0)
}

fn max_axis_err(a: [f32; 3], b: [f32; 3]) -> f64 {
    (0..3)
        .map(|i| (a[i] as f64 - b[i] as f64).abs())
        .fold(0.0, f64::max)
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f64 {
    (0..3)
        .map(|i| (a[i] as f64 - b[i] as f64).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Angle between two rotations, degrees.
fn angle_deg(a: [f32; 4], b: [f32; 4]) -> f64 {
    let dot: f64 = (0..4)
        .map(|i| a[i] as f64 * b[i] as f64)
        .sum::<f64>()
        .abs()
        .min(1.0);
    2.0 * dot.acos().to_degrees()
}

/// f32 rounding of coordinates up to 500 m: a few ulps of 500 (3e-5 m each).
const F32_SLACK_M: f64 = 1e-4;

#[test]
fn positions_err_at_most_half_a_step_per_axis_and_1_cm_in_a_1_km_field() {
    let r = QuantRanges::default();
    let mut rng = Rng::new(1);
    let (mut worst_axis, mut worst_dist) = (0.0f64, 0.0f64);
    for i in 0..20_000 {
        let mut k = flying_kite(i, 0.0, 0, 4);
        k.position =
            [0, 1, 2].map(|a| rng.range(r.position_min[a] as f64, r.position_max[a] as f64) as f32);
        k.hand = [
            rng.range(-500.0, 500.0) as f32,
            rng.range(0.0, 2.0) as f32,
            3.0,
        ];
        let d = round_trip(k.clone(), &r);
        worst_axis = worst_axis.max(max_axis_err(d.position, k.position));
        worst_axis = worst_axis.max(max_axis_err(d.hand, k.hand));
        worst_dist = worst_dist.max(dist(d.position, k.position));
    }
    println!(
        "position error: {:.2} mm per axis, {:.2} mm in distance",
        worst_axis * 1e3,
        worst_dist * 1e3
    );
    assert!(
        worst_axis <= r.position_step_m as f64 / 2.0 + F32_SLACK_M,
        "axis error {worst_axis}"
    );
    assert!(
        worst_dist <= 0.01,
        "distance error {worst_dist} m over 1 cm"
    );
}

#[test]
fn positions_outside_the_field_clamp_to_its_edge() {
    let r = QuantRanges::default();
    let mut k = flying_kite(1, 0.0, 0, 4);
    k.position = [900.0, -50.0, -1e9];
    let d = round_trip(k, &r);
    assert_eq!(d.position, [500.0, -10.0, -500.0]);
}

#[test]
fn orientations_err_at_most_0_05_degree() {
    let r = QuantRanges::default();
    let mut rng = Rng::new(2);
    let mut worst = 0.0f64;
    for i in 0..50_000 {
        let mut k = flying_kite(i, 0.0, 0, 4);
        k.orientation = rng.quat();
        let d = round_trip(k.clone(), &r);
        let n: f64 = d.orientation.iter().map(|c| (*c as f64).powi(2)).sum();
        assert!(
            (n - 1.0).abs() < 1e-5,
            "decoded quaternion not unit: {:?}",
            d.orientation
        );
        worst = worst.max(angle_deg(d.orientation, k.orientation));
    }
    println!("orientation error: {worst:.4} degree");
    assert!(worst <= 0.05, "orientation error {worst} degree");
}

#[test]
fn orientation_near_the_component_ties_and_sign_flip_is_still_exact_enough() {
    let r = QuantRanges::default();
    let h = std::f32::consts::FRAC_1_SQRT_2;
    for q in [
        [h, h, 0.0, 0.0],
        [0.5, -0.5, 0.5, -0.5],
        [0.0, 0.0, 0.0, -1.0],
        [0.0; 4],
    ] {
        let mut k = flying_kite(1, 0.0, 0, 4);
        k.orientation = q;
        let d = round_trip(k, &r);
        let expect = if q == [0.0; 4] {
            [0.0, 0.0, 0.0, 1.0]
        } else {
            q
        };
        assert!(
            angle_deg(d.orientation, expect) < 0.03,
            "{q:?} -> {:?}",
            d.orientation
        );
    }
}

#[test]
fn line_length_and_tension_err_at_most_half_a_step() {
    let r = QuantRanges::default();
    let mut rng = Rng::new(3);
    for i in 0..5_000 {
        let mut k = flying_kite(i, 0.0, 0, 4);
        k.line_length_m = rng.range(0.0, 500.0) as f32;
        k.tension_hand_n = rng.range(0.0, 2000.0) as f32;
        let d = round_trip(k.clone(), &r);
        let el = (d.line_length_m - k.line_length_m).abs() as f64;
        let et = (d.tension_hand_n - k.tension_hand_n).abs() as f64;
        assert!(
            el <= r.length_step_m as f64 / 2.0 + F32_SLACK_M,
            "length error {el}"
        );
        assert!(
            et <= r.tension_step_n as f64 / 2.0 + 1e-3,
            "tension error {et}"
        );
    }
}

/// With exactly `line_points` evenly spaced points, resampling is the identity and only the
/// quantization of offsets remains: half a point step per axis, not growing along the line.
#[test]
fn line_and_tail_points_err_at_most_half_a_point_step_without_accumulating() {
    let r = QuantRanges::default();
    let mut rng = Rng::new(4);
    let n_line = r.line_points as usize;
    let n_tail = r.tail_points as usize;
    let mut worst = 0.0f64;
    for i in 0..2_000 {
        let mut k = flying_kite(i, 0.0, 0, 4);
        let hand = [rng.range(-50.0, 0.0), 1.0, 0.0];
        let end = [
            rng.range(0.0, 100.0),
            rng.range(20.0, 100.0),
            rng.range(-50.0, 50.0),
        ];
        k.hand = hand.map(|c| c as f32);
        k.line = (0..n_line)
            .map(|j| {
                let s = j as f64 / (n_line - 1) as f64;
                [0, 1, 2].map(|a| (hand[a] + (end[a] - hand[a]) * s) as f32)
            })
            .collect();
        k.position = k.line[n_line - 1];
        k.tails = vec![(0..n_tail)
            .map(|j| {
                [
                    k.position[0] + 0.4 * j as f32,
                    k.position[1] - 0.5,
                    k.position[2],
                ]
            })
            .collect()];
        let d = round_trip(k.clone(), &r);
        assert_eq!(d.line.len(), n_line);
        for (a, b) in d.line.iter().zip(&k.line) {
            worst = worst.max(max_axis_err(*a, *b));
        }
        for (a, b) in d.tails[0].iter().zip(&k.tails[0]) {
            worst = worst.max(max_axis_err(*a, *b));
        }
    }
    println!(
        "line and tail control point error: {:.2} mm per axis",
        worst * 1e3
    );
    assert!(
        worst <= r.point_step_m as f64 / 2.0 + F32_SLACK_M,
        "point error {worst}"
    );
}

/// Distance from `p` to the polyline `line`.
fn dist_to_polyline(p: [f32; 3], line: &[[f32; 3]]) -> f64 {
    let p = p.map(|c| c as f64);
    line.windows(2)
        .map(|w| {
            let a = w[0].map(|c| c as f64);
            let b = w[1].map(|c| c as f64);
            let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
            let l2 = ab.iter().map(|c| c * c).sum::<f64>();
            let t = if l2 > 0.0 {
                (ap.iter().zip(&ab).map(|(x, y)| x * y).sum::<f64>() / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (0..3)
                .map(|i| (a[i] + ab[i] * t - p[i]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The shape error of a real line: every server point lies near the decoded control polyline.
/// A 100 m line with 4 m of parabolic sag (curvature 8 sag / len^2) shortcut by chords of
/// len / 7 has a sagitta of about curvature * chord^2 / 8 = 6.5 cm; measured 7.7 cm.
#[test]
fn a_sagging_100_m_line_keeps_its_shape_within_8_cm() {
    let r = QuantRanges::default();
    let mut k = flying_kite(1, 0.0, 0, 4);
    k.hand = [0.0, 1.0, 0.0];
    let end = [70.0, 72.0, 0.0];
    let len = ((70.0f64).powi(2) + (71.0f64).powi(2)).sqrt();
    k.line = (0..=100)
        .map(|i| {
            let s = i as f64 / 100.0;
            let sag = 4.0 * 4.0 * s * (1.0 - s);
            [(70.0 * s) as f32, (1.0 + 71.0 * s - sag) as f32, 0.0]
        })
        .collect();
    k.position = end.map(|c| c as f32);
    let d = round_trip(k.clone(), &r);
    let worst = k
        .line
        .iter()
        .map(|p| dist_to_polyline(*p, &d.line))
        .fold(0.0, f64::max);
    println!(
        "line of {len:.0} m with 4 m sag: shape error {:.1} cm",
        worst * 100.0
    );
    assert!(worst < 0.08, "shape error {worst} m");
    // And the decoded points themselves lie on the server's curve.
    for p in &d.line {
        assert!(
            dist_to_polyline(*p, &k.line) < 0.01,
            "control point {p:?} off the curve"
        );
    }
}

#[test]
fn wind_particles_and_sensor_forces_err_at_most_half_a_step() {
    let r = QuantRanges::default();
    let mut rng = Rng::new(5);
    let mut w = WorldState::default();
    for _ in 0..3000 {
        w.wind_particles
            .push(rng.point([-50.0, 0.0, -20.0], [50.0, 40.0, 20.0]));
    }
    for _ in 0..300 {
        let p = rng.point([-5.0, 10.0, -5.0], [5.0, 30.0, 5.0]);
        let d = rng.point([-0.57, -0.57, -0.57], [0.57, 0.57, 0.57]);
        w.sensor_forces.push((p, d));
    }
    let d = QuantState::quantize(&w, &r).dequantize(&r);
    for (a, b) in d.wind_particles.iter().zip(&w.wind_particles) {
        assert!(max_axis_err(*a, *b) <= r.particle_step_m as f64 / 2.0 + F32_SLACK_M);
    }
    for ((pa, da), (pb, db)) in d.sensor_forces.iter().zip(&w.sensor_forces) {
        assert!(max_axis_err(*pa, *pb) <= r.particle_step_m as f64 / 2.0 + F32_SLACK_M);
        assert!(max_axis_err(*da, *db) <= 0.5 / r.force_scale as f64 + 1e-6);
    }
    assert_eq!(d.wind_particles.len(), 3000);
    assert_eq!(d.sensor_forces.len(), 300);
}

#[test]
fn non_finite_input_quantizes_to_finite_values_without_panicking() {
    let r = QuantRanges::default();
    let mut k = flying_kite(1, 0.0, 1, 4);
    k.position = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
    k.orientation = [f32::NAN; 4];
    k.line_length_m = f32::NAN;
    k.line[3] = [f32::NAN; 3];
    k.tails[0][2] = [f32::INFINITY; 3];
    let d = round_trip(k, &r);
    assert!(d
        .position
        .iter()
        .chain(&d.orientation)
        .all(|c| c.is_finite()));
    assert!(d
        .line
        .iter()
        .chain(d.tails.iter().flatten())
        .flatten()
        .all(|c| c.is_finite()));
    assert_eq!(d.orientation, [0.0, 0.0, 0.0, 1.0]);
}

/// A tail of 3 m drooping 0.6 m (a parabola) resampled to `tail_points` = 6: chords of 0.6 m
/// shortcut a curvature of 2 * 0.6 / 3^2 = 0.13 /m by 0.13 * 0.6^2 / 8 = 6 mm; with the 7.8 mm
/// quantization, the shape holds to 1.5 cm.
#[test]
fn a_drooping_3_m_tail_keeps_its_shape_within_1_5_cm() {
    let r = QuantRanges::default();
    let mut k = flying_kite(1, 0.0, 1, 4);
    let p = k.position;
    k.tails = vec![(0..=30)
        .map(|i| {
            let x = i as f32 * 0.1;
            [p[0] + x, p[1] - 0.6 * (x / 3.0).powi(2), p[2]]
        })
        .collect()];
    let d = round_trip(k.clone(), &r);
    let worst = k.tails[0]
        .iter()
        .map(|q| dist_to_polyline(*q, &d.tails[0]))
        .fold(0.0, f64::max);
    println!("3 m tail drooping 0.6 m: shape error {:.1} mm", worst * 1e3);
    assert!(worst < 0.015, "tail shape error {worst} m");
}
