//! XPBD line (Macklin, Müller, Chentanez 2016, "XPBD: Position-Based Simulation of Compliant
//! Constrained Dynamics"): each segment is a unilateral distance constraint (a rope pulls, never
//! pushes), solved by Gauss-Seidel sweeps alternating hand-to-end and end-to-hand.
//!
//! An inextensible line (compliance 0) also bounds every node's distance from the hand by the
//! line's length up to it: the long-range attachments of Kim, Chentanez and Müller 2012
//! ("Long Range Attachments: A Method to Simulate Inextensible Clothing in Computer Games"),
//! see [`step`], "Under a kite's pull".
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
/// ## Under a kite's pull: the sweeps' stretch, and the attachments that take it out
/// A sweep satisfies each segment when it visits it, and the next segment's correction then
/// moves their shared node by `w lambda`, with `lambda = T h^2` per sub-step under a tension
/// `T`: after the sweeps each segment is left about `T h^2 / (m_node n_sweeps)` long, as if the
/// segments were springs of stiffness `n_sweeps m_node / h^2`. On a hanging line that is
/// nothing (its tensions are its own weight), but a kite pulls with thousands of times a node's
/// weight: the thesis kite on 4 m of 1.5 g/m line (`thesis-single-table`, 150 sub-steps of
/// 1/100 s) stretched its line 1.0, 5.1 and 19.6 % at 8, 20 and 40 m/s (35, 175 and 680 N), in
/// exact proportion to `T`, to `h^2` and to `1 / m_node` (measured at 75 and 300 sub-steps, 2,
/// 4 and 8 sweeps and twice the line mass). The body's coupling was not at fault: the hand held
/// the kite's pull within 0.1 % throughout. Nor is the remedy more of the same: at equal cost a
/// sweep buys what a sub-step does only linearly, and under 1 % at 40 m/s takes some 700
/// sub-steps. A direct solve of all the segments at once (Deul et al. 2018) left no stretch at
/// 150 sub-steps, but its linearisation is ill-conditioned on a taut line with a heavy end
/// (moving the light nodes across a nearly straight line costs less than moving the kite, and
/// is first-order ineffective): it diverged at 100 sub-steps in 40 m/s wind and at 20 in 8 m/s.
///
/// So after its sweeps each sub-step holds every node of an inextensible line within the
/// line's rest length up to it, `|x_i - x_hand| <= L_i` (long-range attachments): a bound no
/// inextensible line can break (a chord is never longer than its arc), idle wherever the line
/// is not stretched, and on a taut line exactly the constraint the sweeps converge to too
/// slowly. (On the pinned catenary it acts where the sweeps leave the far end long: its sag
/// errors fell a little, +0.9 to +0.8 % at 150 sub-steps, +205 to +147 % at 20 sweeps in one.)
/// The hand is kinematic, so each attachment moves its node alone, by its excess along the
/// direction to the hand: a kite's node is pulled back by what the line cannot give, whatever
/// the mass ratio, and the attachment's impulse is part of the pull it reports (the hand's
/// tension is the sum of the impulses the line puts on the hand, its first segment's and the
/// attachments'). A compliant line (compliance > 0) stretches by its physics, `alpha T` per
/// segment, and has no attachments.
///
/// A bound that shrinks at once (the reel takes in a length at the hand: every `L_i` is shorter
/// by it) would be met within the first sub-step, at `dt / h` times the reel's speed; so a node
/// found beyond its bound at the step's start is brought to it evenly over the sub-steps.
///
/// The sub-steps run in f64. A sub-step of 1/6000 s moves a node at rest by h^2 g = 2.7e-7 m,
/// below half an f32 ulp at 10 m (4.8e-7 m): in f32 the move rounds away, the velocity read back
/// from the positions is zero, and gravity is lost: on the 20 m catenary at 100 sub-steps of one
/// sweep the line rose above its chord when the sub-steps ran in f32; in f64 it hangs with a sag
/// error of +1.8 % (`xpbd_sag_error_over_sweeps_and_substeps` in tests/lines.rs).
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
    // long-range attachments (see the doc above): each node's rest length from the hand, and
    // how far beyond it the step found the node
    let attach = line.params.xpbd.compliance_m_per_n == 0.0;
    let reach: Vec<f64> = std::iter::once(0.0)
        .chain(rest.iter().scan(0.0, |l, r| {
            *l += r;
            Some(*l)
        }))
        .collect();
    let excess_start: Vec<f64> = x
        .iter()
        .zip(&reach)
        .map(|(p, l)| ((*p - hand_start).length() - l).max(0.0))
        .collect();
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
        // impulses the line puts on the hand and on its last node in this sub-step, kg m
        let (mut hand_imp, mut end_imp) = (DVec3::ZERO, DVec3::ZERO);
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
                if a == 0 {
                    hand_imp -= p;
                }
                if b == n - 1 {
                    end_imp += p;
                }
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
        if attach {
            let u = k as f64 / subs as f64;
            for i in 1..n {
                if fixed_end.is_some() && i == n - 1 {
                    continue;
                }
                let d = x[i] - x[0];
                let r = d.length();
                let bound = reach[i] + excess_start[i] * (1.0 - u);
                if r <= bound || r <= 1e-12 {
                    continue;
                }
                let nrm = d / r;
                let wi = inv_mass(i, nrm);
                if wi.is_nan() || wi <= 0.0 {
                    continue;
                }
                let dx = -(r - bound) * nrm;
                let p = dx / wi; // impulse on node i, towards the hand
                x[i] += dx;
                hand_imp -= p;
                if i == n - 1 {
                    end_imp += p;
                }
                if let Some(k) = link_of[i] {
                    body_impulse[k] += p;
                    body_shift[k] += dx;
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
        t_hand += hand_imp.length() / (h * h) / subs as f64;
        t_end += end_imp.length() / (h * h) / subs as f64;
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
