//! Flight experiment: a scene's kite flown in a steady wind, its line elevation against the
//! quasi-static prediction from the kite's own measured lift, drag and weight.
//!
//! Measured over the averaging window: the elevation of the kite seen from the hand (the line's
//! chord), and the kite's aerodynamic force (the sum of its sensor forces: table panels or SPH).
//! Predicted from those: [`quasi_static::light_line_elevation_deg`] (a weightless line) and
//! [`quasi_static::heavy_line`] (the line's own weight on a catenary). The kite's weight includes
//! its tails; the tails' drag is not in the sensor forces, so it is estimated from their ribbon
//! drag streaming downwind (`0.5 rho CD w l v^2` per tail) and reported apart.

use std::time::Instant;

use glam::{DVec3, Vec3};
use serde::Serialize;

use super::quasi_static;
use crate::sim::kite::{AeroModel, Kite, KiteMount};
use crate::sim::line::LineMethod;
use crate::sim::{Scene, World, AIR_DENSITY_KG_M3, GRAVITY_M_S2};

/// One flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FlightSpec {
    pub wind_m_s: f64,
    pub aero: AeroModel,
    /// Line segments (the line's length is the scene's); `None` keeps the scene's.
    pub segments: Option<usize>,
    pub method: Option<LineMethod>,
    pub settle_s: f64,
    pub average_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightResult {
    pub spec: FlightSpec,
    pub segments: usize,
    /// Whether the world ran an SPH wind (it does whenever a kite is on `sph`).
    pub sph_wind: bool,
    pub finite: bool,
    /// Kite events (resets) during the run.
    pub resets: usize,
    /// Mean elevation of the kite seen from the hand, degrees, and its standard deviation.
    pub elevation_deg: f64,
    pub elevation_std_deg: f64,
    pub kite_height_m: f64,
    /// Mean distance from the kite's centre of gravity to the line node it sits on, m: about the
    /// bridle's reach when the kite is on its line.
    pub kite_to_line_end_m: f64,
    /// Mean aerodynamic force on the kite: lift (vertical), drag (along the wind), N.
    pub lift_n: f64,
    pub drag_n: f64,
    /// Kite plus tails, N.
    pub weight_n: f64,
    /// Estimated steady drag of the tails, N.
    pub tail_drag_n: f64,
    pub line_weight_n_per_m: f64,
    pub line_length_m: f64,
    /// Predictions, degrees: weightless line; heavy line; heavy line with the tails' drag.
    pub predicted_light_deg: f64,
    pub predicted_heavy_deg: f64,
    pub predicted_heavy_tails_deg: f64,
    /// |measured - predicted_heavy_tails|, degrees.
    pub error_deg: f64,
    pub wall_per_sim_s: f64,
}

/// Runs `scene` (its first kite and line) with the spec's changes.
pub fn run_flight(scene: &Scene, spec: FlightSpec) -> FlightResult {
    assert!(
        !scene.kites.is_empty(),
        "flight experiment needs a kite in scene {}",
        scene.name
    );
    let mut scene = scene.clone();
    scene.wind.speed_m_s = spec.wind_m_s as f32;
    for k in &mut scene.kites {
        k.aero = spec.aero;
    }
    let line_name = scene.kites[0].line.clone();
    let li = scene
        .lines
        .iter()
        .position(|l| l.name == line_name)
        .expect("scene validated");
    if let Some(n) = spec.segments {
        assert!(n >= 2, "at least 2 segments");
        scene.lines[li].segment_length_m = scene.lines[li].length_m / n as f32;
    }
    if let Some(m) = spec.method {
        scene.lines[li].method = m;
    }
    let segments = (scene.lines[li].length_m / scene.lines[li].segment_length_m).round() as usize;
    let kspec = &scene.kites[0];
    let body = Kite::new(0, "w", "#000", kspec.build(), KiteMount::at_origin());
    let t = kspec.tails;
    let tail_mass = t.count as f64
        * t.segments as f64
        * t.segment_length_m as f64
        * t.mass_per_length_kg_m as f64;
    let g = GRAVITY_M_S2 as f64;
    let weight_n = (body.mass_kg as f64 + tail_mass) * g;
    let line_w = scene.lines[li].mass_per_length_kg_m as f64 * g;
    let tail_cd_area = t.count as f64
        * t.drag_coefficient as f64
        * t.width_m as f64
        * t.segments as f64
        * t.segment_length_m as f64;

    let mut world = World::from_scene(&scene);
    let dt = world.dt() as f64;
    let settle = (spec.settle_s / dt).round() as usize;
    let avg = (spec.average_s / dt).round().max(1.0) as usize;
    let id = world.kite_ids()[0];
    let mut wall = 0.0;
    let (mut e_sum, mut e2_sum, mut n, mut f_sum, mut h_sum, mut wind_sum) =
        (0.0, 0.0, 0usize, DVec3::ZERO, 0.0, 0.0);
    let mut reach_sum = 0.0;
    let mut resets = 0;
    let mut finite = true;
    let mut len_m = 0.0;
    for s in 0..settle + avg {
        let t0 = Instant::now();
        world.step(&[]);
        wall += t0.elapsed().as_secs_f64();
        resets += world.drain_events().len();
        if s < settle {
            continue;
        }
        let views = world.kite_views();
        let Some(v) = views.iter().find(|v| v.id == id) else {
            finite = false;
            break;
        };
        let kite_end = *v.line_points.last().unwrap_or(&v.position);
        let d = kite_end - v.hand;
        let horiz = (d.x * d.x + d.z * d.z).sqrt();
        let e = (d.y as f64).atan2(horiz as f64).to_degrees();
        let f: Vec3 = world
            .sensor_forces(usize::MAX)
            .iter()
            .map(|(_, f)| *f)
            .sum();
        if !e.is_finite() || !f.is_finite() {
            finite = false;
            break;
        }
        e_sum += e;
        e2_sum += e * e;
        f_sum += f.as_dvec3();
        h_sum += v.position.y as f64;
        reach_sum += (v.position - kite_end).length() as f64;
        wind_sum += world.wind_at_10m().length() as f64;
        len_m = v.line_length_m as f64;
        n += 1;
    }
    let nf = n.max(1) as f64;
    let mean_e = e_sum / nf;
    let f = f_sum / nf;
    // the wind's direction: the ambient wind blows along +x rotated by the scene's direction
    let dir = {
        let a = (scene.wind.direction_deg as f64).to_radians();
        DVec3::new(a.cos(), 0.0, a.sin())
    };
    let (lift, drag) = (f.y, f.dot(dir));
    // the tails stream downwind at about the kite's height: use the reference wind as a bound
    let v_ref = wind_sum / nf;
    let tail_drag = 0.5 * AIR_DENSITY_KG_M3 as f64 * tail_cd_area * v_ref * v_ref;
    let ok = finite && n > 0 && drag > 0.0;
    let light = if ok {
        quasi_static::light_line_elevation_deg(lift, drag, weight_n)
    } else {
        f64::NAN
    };
    let heavy = if ok {
        quasi_static::heavy_line(lift, drag, weight_n, line_w, len_m).chord_elevation_deg
    } else {
        f64::NAN
    };
    let heavy_t = if ok {
        quasi_static::heavy_line(lift, drag + tail_drag, weight_n, line_w, len_m)
            .chord_elevation_deg
    } else {
        f64::NAN
    };
    FlightResult {
        spec,
        segments,
        sph_wind: world.has_sph_wind(),
        finite,
        resets,
        elevation_deg: mean_e,
        elevation_std_deg: (e2_sum / nf - mean_e * mean_e).max(0.0).sqrt(),
        kite_height_m: h_sum / nf,
        kite_to_line_end_m: reach_sum / nf,
        lift_n: lift,
        drag_n: drag,
        weight_n,
        tail_drag_n: tail_drag,
        line_weight_n_per_m: line_w,
        line_length_m: len_m,
        predicted_light_deg: light,
        predicted_heavy_deg: heavy,
        predicted_heavy_tails_deg: heavy_t,
        error_deg: (mean_e - heavy_t).abs(),
        wall_per_sim_s: wall / ((settle + avg) as f64 * dt),
    }
}

/// A kite's steady trim at one step (`trim_at`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Trim {
    pub dt_s: f64,
    /// Mean hand tension over the averaging window, N.
    pub tension_hand_n: f64,
    /// Mean elevation of the line's kite end seen from the hand, degrees.
    pub elevation_deg: f64,
    /// Kite events (resets) during the run: a trim means nothing with any.
    pub resets: usize,
}

/// `scene`'s first kite flown at step `dt_s` for `seconds`, its hand tension and elevation
/// averaged over the last `average_s` (the trim, when the kite is steady).
pub fn trim_at(scene: &Scene, dt_s: f32, seconds: f32, average_s: f32) -> Trim {
    let mut scene = scene.clone();
    scene.dt_s = dt_s;
    let mut world = World::from_scene(&scene);
    let steps = (seconds / dt_s).round() as usize;
    let from = steps.saturating_sub((average_s / dt_s).round().max(1.0) as usize);
    let (mut t, mut e, mut n, mut resets) = (0.0f64, 0.0f64, 0usize, 0usize);
    for s in 0..steps {
        world.step(&[]);
        resets += world.drain_events().len();
        if s >= from {
            let views = world.kite_views();
            let k = &views[0];
            let d = *k.line_points.last().unwrap_or(&k.position) - k.hand;
            t += k.tension_hand_n as f64;
            e += (d.y as f64).atan2(d.x.hypot(d.z) as f64).to_degrees();
            n += 1;
        }
    }
    let nf = n.max(1) as f64;
    Trim {
        dt_s: dt_s as f64,
        tension_hand_n: t / nf,
        elevation_deg: e / nf,
        resets,
    }
}
