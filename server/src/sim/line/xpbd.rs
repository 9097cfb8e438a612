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
/// pull along a long chain far better than iterations). A body's node moves inside the sub-steps
/// as a particle of the body's generalised inverse mass, starting from where the line left it
/// towards the body's predicted position; its `positional_impulse` is the one that moves the
/// predicted position to where the sub-steps left it.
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
    for l in links.iter() {
        line.velocities[l.node] = (l.position - line.positions[l.node]) / dt;
    }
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
    let (mut t_hand, mut t_end) = (0.0f64, 0.0f64);
    for k in 1..=subs {
        prev.copy_from_slice(&x);
        // predict
        for i in 0..n {
            if w[i] > 0.0 {
                v[i] += h * accel[i];
                x[i] += h * v[i];
            } else if link_of[i].is_some() {
                x[i] += h * v[i];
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
                let wa = match link_of[a] {
                    Some(k) => links[k].inv_mass_along(nrm.as_vec3()) as f64,
                    None => w[a] as f64,
                };
                let wb = match link_of[b] {
                    Some(k) => links[k].inv_mass_along(nrm.as_vec3()) as f64,
                    None => w[b] as f64,
                };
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
            }
        }
        for i in 0..n {
            v[i] = (x[i] - prev[i]) / h;
        }
        t_hand += -lambda[0] / (h * h) / subs as f64;
        t_end += -lambda[n - 2] / (h * h) / subs as f64;
    }
    for i in 0..n {
        line.positions[i] = x[i].as_vec3();
        line.velocities[i] = v[i].as_vec3();
    }
    for l in links.iter_mut() {
        let delta = line.positions[l.node] - l.position;
        let p = match delta.try_normalize() {
            Some(dir) => delta / l.inv_mass_along(dir),
            None => Vec3::ZERO,
        };
        l.positional_impulse = p;
        l.tension_n = p.length() / (dt * dt);
    }
    line.filter_hand_tension(t_hand as f32, dt);
    line.tension_end_n = t_end.max(0.0) as f32;
}
