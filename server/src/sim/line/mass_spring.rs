//! Explicit mass-spring chains: the line baseline of the stability comparison, and the kite tails
//! (thesis eq. 6.1: `F = k_tail dl + k_d v`).
//!
//! Both integrate with symplectic Euler (`v += dt F / m`, then `x += dt v`). For a chain of node
//! mass `m`, spring stiffness `k` and damping `c` along the springs, the highest mode has
//! `omega^2 = 4 k / m` and damping rate `gamma = 4 c / m`; symplectic Euler keeps it bounded only
//! while `omega^2 dt^2 + 2 gamma dt < 4`, i.e. about `dt < sqrt(m / k)` for an undamped chain
//! (`2 sqrt(m / k)` for one spring on a fixed point) ([`stability_limit_s`]). A kite line of
//! 1.5 g/m in 0.1 m segments with k = 250 N/m gives 0.6 ms: the explicit line is the baseline
//! that fails at 60 Hz. A tail is sub-stepped below its limit ([`Tail::step`]).

use glam::Vec3;

use super::forces::{external_forces, spring_force};
use super::{BodyLink, Line, LineEnd, LineEnv};

/// Largest time step at which symplectic Euler keeps a chain of node mass `m_kg`, spring
/// stiffness `k_n_per_m` and damping `c_n_s_per_m` bounded (module doc), s.
pub fn stability_limit_s(m_kg: f32, k_n_per_m: f32, c_n_s_per_m: f32) -> f32 {
    let w2 = 4.0 * k_n_per_m / m_kg;
    let g = 4.0 * c_n_s_per_m / m_kg;
    if w2 <= 0.0 {
        return if g > 0.0 { 2.0 / g } else { f32::INFINITY };
    }
    (-g + (g * g + 4.0 * w2).sqrt()) / w2
}

/// Steps an explicit mass-spring line: one spring per segment (`mass_spring.k_n_per_m`,
/// `damping_n_s_per_m`), symplectic Euler, no sub-steps (it is the baseline that shows the
/// explicit limit). A body's node follows the body; the springs' pull on it goes to
/// [`BodyLink::force`] (applied by the world next step).
pub fn step_line(line: &mut Line, dt: f32, env: &LineEnv, hand: Vec3, links: &mut [BodyLink]) {
    let n = line.positions.len();
    let k = line.params.mass_spring.k_n_per_m;
    let c = line.params.mass_spring.damping_n_s_per_m;
    let mut forces = external_forces(line, env);
    let mut body_of = vec![None; n];
    for (i, l) in links.iter().enumerate() {
        body_of[l.node] = Some(i);
        line.positions[l.node] = l.position;
        line.velocities[l.node] = l.velocity;
    }
    let mut seg_t = vec![0.0f32; n - 1];
    for s in 0..n - 1 {
        let f = spring_force(
            line.positions[s],
            line.positions[s + 1],
            line.velocities[s],
            line.velocities[s + 1],
            line.rest_lengths[s],
            k,
            c,
        );
        seg_t[s] = f.length();
        forces[s] += f;
        forces[s + 1] -= f;
    }
    let fixed_end = matches!(line.end, LineEnd::Fixed { .. });
    for i in 1..n {
        if let Some(b) = body_of[i] {
            // the body's weight and aerodynamics are the world's: it gets the springs only
            links[b].force += forces[i] - env.gravity * line.masses[i];
            continue;
        }
        if fixed_end && i == n - 1 {
            continue;
        }
        line.velocities[i] += dt * forces[i] / line.masses[i];
        let before = line.positions[i];
        line.positions[i] += dt * line.velocities[i];
        if crate::sim::ground::contact(&mut line.positions[i], before, env.ground_y_m) {
            line.velocities[i] = (line.positions[i] - before) / dt;
        }
    }
    line.velocities[0] = (hand - line.positions[0]) / dt;
    line.positions[0] = hand;
    for l in links.iter_mut() {
        l.tension_n = l.force.length();
    }
    line.filter_hand_tension(seg_t[0], dt);
    line.tension_end_n = seg_t[n - 2];
}
