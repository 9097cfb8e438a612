//! XPBD line (Macklin, Müller, Chentanez 2016, "XPBD: Position-Based Simulation of Compliant
//! Constrained Dynamics"): each segment is a unilateral distance constraint (a rope pulls, never
//! pushes), solved by Gauss-Seidel sweeps alternating hand-to-end and end-to-hand.
//!
//! Attached bodies take part through their generalised inverse mass ([`BodyLink`]); the sum of
//! the impulses the constraints apply to a body is its `positional_impulse`, and its tension is
//! |impulse| / dt^2 (the constraint multiplier as a force).

use glam::{DVec3, Vec3};

use super::forces::external_forces;
use super::{BodyLink, Line, LineEnd, LineEnv};

/// Per-node inverse masses for this step: hand 0, fixed end 0, linked nodes from their body.
fn node_inv_masses(line: &Line, links: &[BodyLink]) -> Vec<f32> {
    let n = line.positions.len();
    let mut w: Vec<f32> = line.masses.iter().map(|m| 1.0 / m).collect();
    w[0] = 0.0;
    if let LineEnd::Fixed { .. } = line.end {
        w[n - 1] = 0.0;
    }
    for l in links {
        w[l.node] = f32::NAN; // marker: resolved per direction from the body
    }
    w
}

/// Steps the line by `dt` in `xpbd.substeps` sub-steps of `xpbd.iterations` sweeps each
/// (Macklin et al. 2019, "Small Steps in Physics Simulation": at equal cost, sub-steps carry a
/// pull along a long chain far better than iterations).
///
/// ## A body on the line
/// The body is stepped once per step (predicted before the line, moved by the line's positional
/// impulse after it), so inside the sub-steps its node must move as that one step will move
/// it: along the straight path from where the line left it to its prediction, plus the response
/// of the full step to the impulse the line has given so far. An impulse `J` in any sub-step
/// moves the body by `w dt J` at the end of the step (`w` its generalised inverse mass along the
/// segment), so the node carries no velocity of its own between sub-steps and its inverse mass in
/// a sub-step's constraint is `w dt / h` (h the sub-step). The body's `positional_impulse` is
/// `dt` times the impulse the line gave it, and the node ends exactly where the body's step
/// puts it. (The former form moved the node as a free particle that kept the velocity its
/// corrections gave it, so an impulse early in the step moved it up to `dt / h` times further
/// than the body later moved: the body was told half the pull the line carried, measured as a
/// hand tension twice the kite end's, 76.2 against 38.8 N at 8 m/s, and 2.1 to 36 % stretch.)
///
/// The sub-steps run in f64. A sub-step of 1/6000 s moves a node at rest by h^2 g = 2.7e-7 m,
/// below half an f32 ulp at 10 m (4.8e-7 m): in f32 the move rounds away, the velocity read back
/// from the positions is zero, and gravity is lost: on the 20 m catenary at 100 sub-steps of one
/// sweep the line rose above its chord when the sub-steps ran in f32; in f64 it hangs with a sag
/// error of +2.0 % (`xpbd_sag_error_over_sweeps_and_substeps` in tests/lines.rs).
pub fn step(line: &mut Line, dt: f32, env: &LineEnv, hand: Vec3, links: &mut [BodyLink]) {
    let n = line.positions.len();
    let forces = external_forces(line, env);
    let w = node_inv_masses(line, links);
    let subs = line.params.xpbd.substeps.max(1);
    let h = dt as f64 / subs as f64;
    let hand_start = line.positions[0].as_dvec3();
    let hand = hand.as_dvec3();
    let link_of: Vec<Option<usize>> = {
        let mut v = vec![None; n];
        for (k, l) in links.iter().enumerate() {
            v[l.node] = Some(k);
        }
        v
    };
    // each body node's straight path over the step and the sum of the impulses on it
    let body_start: Vec<DVec3> = links
        .iter()
        .map(|l| line.positions[l.node].as_dvec3())
        .collect();
    let mut body_impulse = vec![DVec3::ZERO; links.len()];
    let mut body_shift = vec![DVec3::ZERO; links.len()];
    let mut x: Vec<DVec3> = line.positions.iter().map(|p| p.as_dvec3()).collect();
    let mut v: Vec<DVec3> = line.velocities.iter().map(|p| p.as_dvec3()).collect();
    let mut prev = x.clone();
    let accel: Vec<DVec3> = forces
        .iter()
        .zip(&w)
        .map(|(f, w)| f.as_dvec3() * *w as f64)
        .collect();
    let fixed_end = match line.end {
        LineEnd::Fixed { position } => Some(Vec3::from(position).as_dvec3()),
        _ => None,
    };
    let alpha = line.params.xpbd.compliance_m_per_n as f64 / (h * h);
    let iters = line.params.xpbd.iterations.max(1);
    let rest: Vec<f64> = line.rest_lengths.iter().map(|r| *r as f64).collect();
    let mut lambda = vec![0.0f64; n - 1];
    // A node's inverse mass along a segment's direction in a sub-step's constraint: a body
    // responds to a sub-step's impulse as its whole step will, dt / h times further than a
    // particle of its mass would within the sub-step (see the doc above).
    let inv_mass = |i: usize, nrm: DVec3| -> f64 {
        match link_of[i] {
            Some(k) => links[k].inv_mass_along(nrm.as_vec3()) as f64 * subs as f64,
            None => w[i] as f64,
        }
    };
    let (mut t_hand, mut t_end) = (0.0f64, 0.0f64);
    for k in 1..=subs {
        prev.copy_from_slice(&x);
        // predict
        for i in 0..n {
            if let Some(b) = link_of[i] {
                let u = k as f64 / subs as f64;
                x[i] = body_start[b]
                    + (links[b].position.as_dvec3() - body_start[b]) * u
                    + body_shift[b];
            } else if w[i] > 0.0 {
                v[i] += h * accel[i];
                x[i] += h * v[i];
                // the ground, with friction, on the predicted move (sim::ground)
                if let Some(ground) = env.ground_y_m.filter(|g| x[i].y < *g as f64) {
                    let mut p = x[i].as_vec3();
                    crate::sim::ground::contact(&mut p, prev[i].as_vec3(), Some(ground));
                    x[i] = p.as_dvec3();
                }
            }
        }
        x[0] = hand_start + (hand - hand_start) * (k as f64 / subs as f64);
        if let Some(p) = fixed_end {
            x[n - 1] = p;
        }
        lambda.iter_mut().for_each(|l| *l = 0.0);
        for it in 0..iters {
            let forward = it % 2 == 0;
            for s in 0..n - 1 {
                let s = if forward { s } else { n - 2 - s };
                let (a, b) = (s, s + 1);
                let d = x[b] - x[a];
                let len = d.length();
                if len <= 1e-12 {
                    continue;
                }
                let c = len - rest[s];
                if c <= 0.0 && lambda[s] >= 0.0 {
                    // slack: a rope does not push
                    continue;
                }
                let nrm = d / len;
                let (wa, wb) = (inv_mass(a, nrm), inv_mass(b, nrm));
                let denom = wa + wb + alpha;
                if denom <= 0.0 {
                    continue;
                }
                let mut dl = (-c - alpha * lambda[s]) / denom;
                // keep the accumulated multiplier on the pulling side
                if lambda[s] + dl > 0.0 {
                    dl = -lambda[s];
                }
                lambda[s] += dl;
                let p = dl * nrm; // impulse on b is +p, on a is -p
                x[a] -= wa * p;
                x[b] += wb * p;
                if let Some(k) = link_of[a] {
                    body_impulse[k] -= p;
                    body_shift[k] -= wa * p;
                }
                if let Some(k) = link_of[b] {
                    body_impulse[k] += p;
                    body_shift[k] += wb * p;
                }
            }
        }
        for i in 0..n {
            // a node the solve pulled below the ground is lifted back, without friction
            if let Some(ground) = env.ground_y_m {
                if w[i] > 0.0 && link_of[i].is_none() && x[i].y < ground as f64 {
                    x[i].y = ground as f64;
                }
            }
            v[i] = (x[i] - prev[i]) / h;
        }
        t_hand += -lambda[0] / (h * h) / subs as f64;
        t_end += -lambda[n - 2] / (h * h) / subs as f64;
    }
    for i in 0..n {
        line.positions[i] = x[i].as_vec3();
        line.velocities[i] = v[i].as_vec3();
    }
    for (l, j) in links.iter_mut().zip(&body_impulse) {
        // the impulse in sub-step units (kg m per sub-step) as the step's positional impulse:
        // momentum j / h, times dt
        let p = (*j * subs as f64).as_vec3();
        l.positional_impulse = p;
        l.tension_n = p.length() / (dt * dt);
    }
    line.filter_hand_tension(t_hand as f32, dt);
    line.tension_end_n = t_end.max(0.0) as f32;
}
