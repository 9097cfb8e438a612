//! Line experiments: each method against the analytic references, and where it blows up.
//!
//! One physical line for every case: 1.2 m long, 0.1 N/m (10.2 g/m, a heavy line so that sag and
//! tension are well above rounding), axial stiffness `EA` (default 25 N: the thesis' k_spring = 250
//! N/m on its 0.1 m segments). The cases:
//! - `catenary`: pinned at both ends 1 m apart, released from a parabola of the right length;
//!   sag and end tension, averaged over the second half of the run, against the catenary.
//! - `mode`: hanging from the hand, released from a small displacement in the shape of the lowest
//!   mode (J0(j_0,1 sqrt(z / L)), z from the free end); its frequency from the zero crossings of
//!   the mode's amplitude, against omega_1 = 1.2024 sqrt(g / L).
//! - `load`: hanging from the hand with a 0.2 kg mass at its end (the weight of the thesis' kite);
//!   the hand tension against (M + m_line) g, and the largest segment strain.
//! - `swing`: the `load` line released 30 degrees from vertical, watched by the
//!   [`StabilityDetector`]; used for the stability map.
//!
//! Cost is the wall time spent inside `Line::step` per simulated second.

use std::time::Instant;

use glam::Vec3;
use serde::Serialize;

use super::stability::{Failure, StabilityDetector};
use crate::sim::line::{
    CsmParams, KiteEnd, Line, LineEnd, LineEnv, LineMethod, LineParams, MassSpringParams,
    XpbdParams,
};
use crate::sim::reference::{self, bessel_j0};
use crate::sim::wind::ambient::{AmbientWind, WindParams};
use crate::sim::GRAVITY_M_S2;

/// Line length of every case, m.
pub const LINE_LENGTH_M: f64 = 1.2;
/// Span between the supports of the catenary case, m.
pub const CATENARY_SPAN_M: f64 = 1.0;
/// Weight of the line per metre, N/m.
pub const LINE_WEIGHT_N_PER_M: f64 = 0.1;
/// Mass at the end of the `load` and `swing` cases, kg (the thesis kite: 0.8 x 1.2 m at 0.2 kg/m^2).
pub const LOAD_MASS_KG: f64 = 0.192;
/// The thesis' line stiffness: k_spring = 250 N/m on 0.1 m segments, as an axial stiffness EA, N.
pub const THESIS_EA_N: f64 = 25.0;

/// Which experiment a run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LineCase {
    Catenary,
    Mode,
    Load,
    Swing,
}

impl LineCase {
    pub fn parse(s: &str) -> Option<LineCase> {
        match s {
            "catenary" => Some(LineCase::Catenary),
            "mode" => Some(LineCase::Mode),
            "load" => Some(LineCase::Load),
            "swing" => Some(LineCase::Swing),
            _ => None,
        }
    }
}

/// One run to make.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LineRunSpec {
    pub method: LineMethod,
    pub case: LineCase,
    pub dt_s: f64,
    pub segments: usize,
    /// Axial stiffness EA of the line, N (mass-spring k = EA / l0; XPBD compliance l0 / EA).
    pub ea_n: f64,
    /// Simulated time; `None` chooses the case's default.
    pub sim_seconds: Option<f64>,
}

/// What a run measured. Errors are relative (|measured - reference| / reference).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LineRunResult {
    pub spec: LineRunSpec,
    pub stable: bool,
    pub failure: Option<Failure>,
    pub failure_time_s: Option<f64>,
    /// The case's main figure (sag m, omega rad/s, hand tension N), its reference and error.
    pub measured: Option<f64>,
    pub reference: f64,
    pub rel_error: Option<f64>,
    /// Catenary end tension, measured and reference, N.
    pub tension_n: Option<f64>,
    pub tension_ref_n: Option<f64>,
    pub tension_rel_error: Option<f64>,
    /// Largest segment strain, averaged over the measuring window (max over segments).
    pub max_strain: Option<f64>,
    /// Predicted stability limit of an explicit chain, dt < sqrt(m_node / k) = l0 sqrt(mu / EA), s.
    pub explicit_dt_limit_s: f64,
    pub sim_s: f64,
    pub wall_s: f64,
    /// Wall time inside `Line::step` per simulated second.
    pub wall_per_sim_s: f64,
}

fn mass_per_length_kg_m() -> f64 {
    LINE_WEIGHT_N_PER_M / GRAVITY_M_S2 as f64
}

/// The line's parameters for `method`, `segments` and stiffness `ea_n`; everything else is the
/// method's default.
pub fn line_params(method: LineMethod, segments: usize, ea_n: f64) -> LineParams {
    assert!(segments >= 2, "a line needs at least 2 segments");
    assert!(ea_n > 0.0, "axial stiffness must be positive");
    let l0 = LINE_LENGTH_M / segments as f64;
    LineParams {
        method,
        segment_length_m: l0 as f32,
        mass_per_length_kg_m: mass_per_length_kg_m() as f32,
        diameter_m: 0.001,
        drag_coefficient: 1.1,
        kite_end: KiteEnd::Constraint,
        csm: CsmParams::default(),
        xpbd: XpbdParams {
            compliance_m_per_n: (l0 / ea_n) as f32,
            ..XpbdParams::default()
        },
        mass_spring: MassSpringParams {
            k_n_per_m: (ea_n / l0) as f32,
            ..MassSpringParams::default()
        },
    }
}

/// Predicted stability limit of the explicit chain at the line's own spring damping, s: the line
/// work's [`crate::sim::line::mass_spring::stability_limit_s`] (about dt < sqrt(m_node / k) =
/// l0 sqrt(mu / EA) for an undamped chain).
pub fn explicit_dt_limit_s(segments: usize, ea_n: f64) -> f64 {
    let p = line_params(LineMethod::MassSpring, segments, ea_n);
    let m_node = p.mass_per_length_kg_m * p.segment_length_m;
    crate::sim::line::mass_spring::stability_limit_s(
        m_node,
        p.mass_spring.k_n_per_m,
        p.mass_spring.damping_n_s_per_m,
    ) as f64
}

/// Mechanical energy of a line: kinetic + gravitational + elastic (explicit springs only), J.
pub fn line_energy_j(line: &Line, ea_n: f64) -> f64 {
    let g = GRAVITY_M_S2 as f64;
    let mut e = 0.0f64;
    for i in 1..line.positions.len() {
        let m = line.masses[i] as f64;
        e += 0.5 * m * line.velocities[i].length_squared() as f64
            + m * g * line.positions[i].y as f64;
    }
    // Only the explicit springs store energy the integrator must conserve; a position-based
    // solve that has not converged stretches its constraints without storing energy in them.
    if line.params.method == LineMethod::MassSpring {
        for (s, l0) in line.rest_lengths.iter().enumerate() {
            // a rope spring: tension only
            let stretch =
                ((line.positions[s + 1] - line.positions[s]).length() as f64 - *l0 as f64).max(0.0);
            e += 0.5 * (ea_n / *l0 as f64) * stretch * stretch;
        }
    }
    e
}

fn all_finite(line: &Line) -> bool {
    line.positions
        .iter()
        .chain(&line.velocities)
        .all(|v| v.is_finite())
        && line.tension_end_n.is_finite()
        && line.tension_hand_n.is_finite()
}

fn excursion_m(line: &Line) -> f64 {
    let hand = line.positions[0];
    line.positions
        .iter()
        .map(|p| (*p - hand).length() as f64)
        .fold(0.0, f64::max)
}

/// Places `n + 1` nodes equally spaced in arc length on a parabola through (0,0) and (span,0)
/// with total arc length `length` (sag found by bisection).
fn parabola_nodes(span: f64, length: f64, n: usize) -> Vec<Vec3> {
    let samples = 4000;
    let curve = |sag: f64| -> Vec<(f64, f64, f64)> {
        let mut out = Vec::with_capacity(samples + 1);
        let mut s = 0.0;
        let mut prev = (0.0, 0.0);
        for k in 0..=samples {
            let x = span * k as f64 / samples as f64;
            let y = -4.0 * sag * x * (span - x) / (span * span);
            if k > 0 {
                s += ((x - prev.0).powi(2) + (y - prev.1).powi(2)).sqrt();
            }
            out.push((s, x, y));
            prev = (x, y);
        }
        out
    };
    let (mut lo, mut hi) = (0.0, length);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if curve(mid).last().unwrap().0 < length {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let c = curve(0.5 * (lo + hi));
    let total = c.last().unwrap().0;
    let mut nodes = Vec::with_capacity(n + 1);
    let mut j = 0;
    for i in 0..=n {
        let target = total * i as f64 / n as f64;
        while j + 1 < c.len() && c[j + 1].0 < target {
            j += 1;
        }
        let (s0, x0, y0) = c[j];
        let (s1, x1, y1) = c[(j + 1).min(c.len() - 1)];
        let f = if s1 > s0 {
            (target - s0) / (s1 - s0)
        } else {
            0.0
        };
        nodes.push(Vec3::new(
            (x0 + f * (x1 - x0)) as f32,
            (y0 + f * (y1 - y0)) as f32,
            0.0,
        ));
    }
    nodes[n] = Vec3::new(span as f32, 0.0, 0.0);
    nodes
}

/// Default simulated time of a case, s.
pub fn default_sim_seconds(case: LineCase) -> f64 {
    match case {
        LineCase::Catenary => 6.0,
        LineCase::Mode => {
            4.0 * 2.0 * std::f64::consts::PI
                / reference::hanging_chain_omega(1, LINE_LENGTH_M, GRAVITY_M_S2 as f64)
        }
        LineCase::Load => 4.0,
        LineCase::Swing => 3.0,
    }
}

/// The line of `spec` at its start: pinned on a parabola (catenary), displaced in the shape of
/// the lowest mode (mode), hanging (load) or 30 degrees from vertical (swing), its hand at the
/// origin.
fn initial_line(spec: &LineRunSpec) -> Line {
    let params = line_params(spec.method, spec.segments, spec.ea_n);
    let length = LINE_LENGTH_M;
    let n = spec.segments;
    let hand = Vec3::ZERO;
    let load = LineEnd::Mass {
        mass_kg: LOAD_MASS_KG as f32,
    };
    match spec.case {
        LineCase::Catenary => {
            let end = LineEnd::Fixed {
                position: [CATENARY_SPAN_M as f32, 0.0, 0.0],
            };
            let mut l = Line::new(params, hand, Vec3::X, length as f32, end);
            assert_eq!(l.positions.len(), n + 1, "segment count");
            l.positions = parabola_nodes(CATENARY_SPAN_M, length, n);
            l
        }
        LineCase::Mode => {
            let mut l = Line::new(params, hand, Vec3::NEG_Y, length as f32, LineEnd::Free);
            let l0 = length / n as f64;
            let amp = 0.02 * length;
            let mut p = Vec3::ZERO;
            l.positions[0] = p;
            for i in 1..=n {
                let z = length - i as f64 * l0;
                let x =
                    amp * bessel_j0(reference::BESSEL_J0_ZEROS[0] * (z.max(0.0) / length).sqrt());
                let dx = x - p.x as f64;
                let dy = (l0 * l0 - dx * dx).max(0.0).sqrt();
                p = Vec3::new(x as f32, p.y - dy as f32, 0.0);
                l.positions[i] = p;
            }
            l
        }
        LineCase::Load => Line::new(params, hand, Vec3::NEG_Y, length as f32, load),
        LineCase::Swing => {
            let dir = Vec3::new(30f32.to_radians().sin(), -30f32.to_radians().cos(), 0.0);
            Line::new(params, hand, dir, length as f32, load)
        }
    }
}

/// What a run collects step by step: the mode's zero crossings (mode), or the sums over the
/// second half of the run of the main figure, the end tension and the largest strain.
struct Tally {
    /// Weights of the lowest mode's shape at the nodes, for the projection of the mode case.
    phi: Vec<f64>,
    /// The last time and mode amplitude.
    q_prev: Option<(f64, f64)>,
    /// Times the mode's amplitude crossed zero, s.
    crossings: Vec<f64>,
    /// First step of the measuring window.
    window_start: usize,
    sum_a: f64,
    sum_t: f64,
    sum_strain: f64,
    count: usize,
}

impl Tally {
    fn new(segments: usize, steps: usize) -> Self {
        let length = LINE_LENGTH_M;
        let l0 = length / segments as f64;
        let phi = (0..=segments)
            .map(|i| {
                bessel_j0(
                    reference::BESSEL_J0_ZEROS[0]
                        * ((length - i as f64 * l0).max(0.0) / length).sqrt(),
                )
            })
            .collect();
        Self {
            phi,
            q_prev: None,
            crossings: Vec::new(),
            window_start: steps / 2,
            sum_a: 0.0,
            sum_t: 0.0,
            sum_strain: 0.0,
            count: 0,
        }
    }

    /// Takes in the line after step `step`, at time `t`.
    fn observe(&mut self, case: LineCase, line: &Line, step: usize, t: f64) {
        match case {
            LineCase::Mode => {
                let (mut num, mut den) = (0.0, 0.0);
                for (i, phi) in self.phi.iter().enumerate() {
                    num += line.masses[i] as f64 * line.positions[i].x as f64 * phi;
                    den += line.masses[i] as f64 * phi * phi;
                }
                let q = num / den;
                if let Some((tp, qp)) = self.q_prev {
                    if (qp > 0.0) != (q > 0.0) && qp != q {
                        self.crossings.push(tp + (t - tp) * qp / (qp - q));
                    }
                }
                self.q_prev = Some((t, q));
            }
            _ if step >= self.window_start => {
                let a = match case {
                    LineCase::Catenary => -line
                        .positions
                        .iter()
                        .map(|p| p.y as f64)
                        .fold(f64::MAX, f64::min),
                    _ => line.tension_hand_n as f64,
                };
                self.sum_a += a;
                self.sum_t += line.tension_end_n as f64;
                self.sum_strain += line.max_strain() as f64;
                self.count += 1;
            }
            _ => {}
        }
    }

    /// The main figure, the end tension and the largest strain of a stable run (`None` where
    /// the case does not measure it or the run gave none).
    fn measured(&self, case: LineCase) -> (Option<f64>, Option<f64>, Option<f64>) {
        match case {
            LineCase::Mode if self.crossings.len() >= 3 => {
                let c = &self.crossings;
                let span = c.last().unwrap() - c[0];
                let omega = std::f64::consts::PI * (c.len() - 1) as f64 / span;
                (Some(omega), None, None)
            }
            LineCase::Mode | LineCase::Swing => (None, None, None),
            _ if self.count > 0 => {
                let n = self.count as f64;
                (
                    Some(self.sum_a / n),
                    Some(self.sum_t / n),
                    Some(self.sum_strain / n),
                )
            }
            _ => (None, None, None),
        }
    }
}

/// The case's reference figure (sag m, omega rad/s, hand tension N) and, for the catenary, its
/// end tension, N.
fn case_reference(case: LineCase) -> (f64, Option<f64>) {
    let (g, length) = (GRAVITY_M_S2 as f64, LINE_LENGTH_M);
    match case {
        LineCase::Catenary => {
            let (sag, t) =
                reference::catenary_sag_tension(CATENARY_SPAN_M, length, LINE_WEIGHT_N_PER_M);
            (sag, Some(t))
        }
        LineCase::Mode => (reference::hanging_chain_omega(1, length, g), None),
        LineCase::Load | LineCase::Swing => (
            reference::hanging_mass_hand_tension_n(LOAD_MASS_KG, mass_per_length_kg_m(), length, g),
            None,
        ),
    }
}

/// Steps `line` in still air, its hand held at the origin, `steps` times or until `det` sees it
/// fail, and lets `tally` take in each step; returns the wall time spent in `Line::step`.
fn run_steps(
    spec: &LineRunSpec,
    line: &mut Line,
    steps: usize,
    det: &mut StabilityDetector,
    tally: &mut Tally,
) -> std::time::Duration {
    let wind = AmbientWind::new(WindParams {
        speed_m_s: 0.0,
        ..WindParams::default()
    });
    let mut wall = std::time::Duration::ZERO;
    for step in 0..steps {
        let t = (step + 1) as f64 * spec.dt_s;
        let env = LineEnv {
            gravity: Vec3::NEG_Y * GRAVITY_M_S2,
            air_density_kg_m3: crate::sim::AIR_DENSITY_KG_M3,
            wind: &wind,
            time_s: t as f32,
            // a lab rig in the air: its references are free catenaries and chains
            ground_y_m: None,
        };
        let t0 = Instant::now();
        line.step(spec.dt_s as f32, &env, Vec3::ZERO, &mut []);
        wall += t0.elapsed();
        let finite = all_finite(line);
        let energy = if finite {
            line_energy_j(line, spec.ea_n)
        } else {
            f64::NAN
        };
        det.observe(t, energy, finite, excursion_m(line));
        if det.has_failed() {
            break;
        }
        tally.observe(spec.case, line, step, t);
    }
    wall
}

/// Runs one line experiment.
pub fn run_line(spec: LineRunSpec) -> LineRunResult {
    assert!(
        spec.dt_s > 0.0 && spec.dt_s <= 0.1,
        "dt {} s outside (0, 0.1]",
        spec.dt_s
    );
    let g = GRAVITY_M_S2 as f64;
    let length = LINE_LENGTH_M;
    let mut line = initial_line(&spec);
    let sim_s = spec
        .sim_seconds
        .unwrap_or_else(|| default_sim_seconds(spec.case));
    let steps = (sim_s / spec.dt_s).round().max(1.0) as usize;
    let total_mass: f64 = line.masses.iter().map(|m| *m as f64).sum();
    let e0 = line_energy_j(&line, spec.ea_n);
    let mut det = StabilityDetector::new(e0, total_mass * g * length, 1.0, 3.0 * length);
    let mut tally = Tally::new(spec.segments, steps);
    let wall = run_steps(&spec, &mut line, steps, &mut det, &mut tally);
    let stable = det.is_stable();
    let sim_done = steps as f64 * spec.dt_s;
    let (reference, tension_ref) = case_reference(spec.case);
    let (measured, tension, max_strain) = if stable {
        tally.measured(spec.case)
    } else {
        (None, None, None)
    };
    let rel = |m: Option<f64>, r: f64| m.map(|m| (m - r).abs() / r);
    let catenary = spec.case == LineCase::Catenary;
    LineRunResult {
        spec: LineRunSpec {
            sim_seconds: Some(sim_s),
            ..spec
        },
        stable,
        failure: det.failure.map(|f| f.0),
        failure_time_s: det.failure.map(|f| f.1),
        measured,
        reference,
        rel_error: rel(measured, reference),
        tension_n: if catenary { tension } else { None },
        tension_ref_n: tension_ref,
        tension_rel_error: match tension_ref {
            Some(r) if catenary => rel(tension, r),
            _ => None,
        },
        max_strain,
        explicit_dt_limit_s: explicit_dt_limit_s(spec.segments, spec.ea_n),
        sim_s: sim_done,
        wall_s: wall.as_secs_f64(),
        wall_per_sim_s: wall.as_secs_f64() / sim_done,
    }
}

/// Largest stable and smallest failing time step of one method at one axial stiffness on the
/// stability map (0 and `f64::MAX` when there is none).
pub fn stable_and_failing_dt(map: &[LineRunResult], method: LineMethod, ea_n: f64) -> (f64, f64) {
    let cells = map
        .iter()
        .filter(|r| r.spec.method == method && r.spec.ea_n == ea_n);
    let best = cells
        .clone()
        .filter(|r| r.stable)
        .map(|r| r.spec.dt_s)
        .fold(0.0, f64::max);
    let bad = cells
        .filter(|r| !r.stable)
        .map(|r| r.spec.dt_s)
        .fold(f64::MAX, f64::min);
    (best, bad)
}

/// The stable run of `method` with the smallest error `err` among those that cost at most
/// `budget` wall seconds per simulated second, and that error.
pub fn best_within(
    runs: &[LineRunResult],
    method: LineMethod,
    budget: f64,
    err: impl Fn(&LineRunResult) -> Option<f64>,
) -> Option<(f64, &LineRunResult)> {
    runs.iter()
        .filter(|r| r.spec.method == method && r.stable && r.wall_per_sim_s <= budget)
        .filter_map(|r| Some((err(r)?, r)))
        .min_by(|a, b| a.0.total_cmp(&b.0))
}
