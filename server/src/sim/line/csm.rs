//! Chain Shape Matching line (Rungjiratananon, Kanamori, Nishita 2010, "Chain Shape Matching for
//! Simulating Complex Hairstyles"; thesis sections 4.1 to 4.3).
//!
//! One step:
//! 1. kinematic nodes (the hand, a fixed end, nodes carrying a body) move to where they are this
//!    step;
//! 2. [`chain_goals`]: every node is the centre of a chain region of half-width w (thesis: 3);
//!    each region's rest shape (the straight chain of the segments' rest lengths) is matched to
//!    the current positions (eq. 4.2 to 4.8) and each node's goal is the average of its regions'
//!    goals;
//! 3. eq. 4.9 and 4.10: `v += alpha (g - x) / dt + dt f / m`, `x += dt v` with the external
//!    forces `f` (gravity and line drag, [`external_forces`]);
//! 4. strain limiting: every segment longer than `(1 + max_strain) l0` is brought back, by
//!    [`StrainLimiting::Direct`] (default: the mass-weighted projection of the whole line onto
//!    its length limits, a body's generalised mass included, solved by Newton steps in
//!    [`strain_limit::direct`](super::strain_limit::direct)) or by the thesis' sweeps
//!    ([`StrainLimiting::Sweep`], Fig. 4.4: the far node of a stretched segment is pulled back
//!    along the segment, from the hand towards the far end);
//! 5. velocities from the positions, and the tensions.
//!
//! ## Why the default is not Fig. 4.4
//! A sweep from the hand moves only the far node of each segment, so nothing beyond the hand
//! pulls the line: with a kite on the end the line hangs from the hand as if free and the kite is
//! yanked about by its end (measured on `line-flying`: 2900 N reported for a 30 N pull, the line
//! collapsing). Alternating sweeps from both ends do not help: their corrections are limited to
//! the stretch that exists, so a 30 N pull straightens a 0.15 g node no more than a 3 mm
//! correction does. The direct projection carries the kite's pull along the whole line within
//! the step (measured: 0.002 % largest strain under a 30 N pull, body tension equal to the pull).
//!
//! ## Rank-one matching
//! The rest shape of a region is collinear, `q_i = s_i e`, so `A_qq = sum m s^2 e e^T` is rank one
//! and `A_pq = a e^T` with `a = sum m s_i p_i`. Its polar decomposition maps `e` onto `a / |a|`
//! (the rotation about `e` is undetermined and does not matter: every goal only needs `R e`). With
//! the pseudo-inverse of `A_qq` the linear transform maps `e` onto `a / sum m s^2`, the
//! least-squares stretch of the region. The goal of eq. 4.2 blended as in Müller 2005 is then
//! `x_cm + s_i (beta a / sum m s^2 + (1 - beta) a / |a|)`.
//!
//! ## Tensions
//! A body's pull is its strain-limiting impulse over dt^2 (the multiplier of the line's end
//! constraint: stable at any dt). The hand tension is the line's momentum balance (exact in
//! statics); with a fixed far end that balance is split along the two end segments. The thesis' explicit end spring (eq. 4.11) is kept as
//! [`KiteEnd::Spring`]; on a 1.5 g/m line at 60 Hz it is far beyond its stability limit
//! (`dt < 2 sqrt(m / k)` = 1.5 ms for a 0.15 g node and k = 250 N/m) and blows up.
//!
//! ## alpha and the step
//! Eq. 4.9 is a spring towards the goals: `v += alpha (g - x) / dt` is an acceleration of
//! `alpha / dt^2` times the distance to the goal, so with the thesis' alpha per step the line's
//! bending stiffness grows as `1 / dt^2`, and, since a region's straight fit misses a curve by
//! the fourth power of its length `w l0`, as `(w l0)^4` with coarser segments. Read literally,
//! the line does not converge as the step shrinks (measured on a 15 m line of 2 g/m pinned 12 m
//! apart: on 0.5 m segments its sag is 8.4 % short at 1/120 s and 23.7 % at 1/240 s, its
//! segments 3 and 8 % compressed; a 20-segment hanging chain's first mode +1.1, +2.1, +2.7,
//! +3.0 % at 1/60, 1/120, 1/240, 1/480 s on 0.1 m segments). The default,
//! [`AlphaScaling::Bending`](super::AlphaScaling::Bending), reads alpha as the thesis' value at
//! a reference step and region, [`CSM_REFERENCE_DT_S`](super::CSM_REFERENCE_DT_S) = 1/30 s
//! and [`CSM_REFERENCE_REGION_M`](super::CSM_REFERENCE_REGION_M) = 3 x 0.1 m, and scales it as
//! `alpha (dt / dt_ref)^2 (W_ref / (w l0))^4` (at most 1), a bending stiffness per unit length
//! that is a property of the line, not of the step. The reference step is the coarsest the
//! checks use: a real kite line is far less stiff in bending than even that, so the softest
//! reading of the thesis' constant is the most physical one (it puts the chain's first mode
//! within +0.3 to +0.6 % of the continuous chain at every step, against +1.1 % at a 1/60 s
//! reference). `csm_converges_as_the_step_shrinks` in `tests/lines.rs` asserts the sag and the
//! mode within 1 % and the length within 0.5 % from 1/30 to 1/480 s on 0.1 and 0.5 m segments
//! (worst: sag -0.15 %, length -0.04 %, on 0.1 m at 1/480 s). From 1/120 s down a pinned line
//! started at rest on its catenary used to gain energy and walk slack (its length 0.1 to 0.6 %
//! short; on 0.1 m at 1/480 s its sag 2 % short), with alpha 0 as well: the strain-limiting
//! projection's fixed tolerance left up to 1e-5 m undone per step, a velocity error of `tol / dt`
//! against a motion of `g dt^2` per step. Its tolerance now shrinks with `g dt^2`
//! ([`tolerance_m`](super::strain_limit::direct::tolerance_m)). The literal reading stays
//! selectable (`csm.alpha_scaling = "per_step"`), and the figures below are measured with it.
//!
//! ## Measured (per-step alpha): shape matching's bending stiffness, and where the projection fails
//! Shape matching pulls every node towards the best-fit straight lines of its regions with a
//! stiffness of `alpha m / dt^2`: at equilibrium a node hangs about `g dt^2 / alpha` below its
//! goal, a bending stiffness that grows as dt shrinks and that a real string lacks. For a
//! uniformly curved arc the averaged goals fall on the arc, so only changes of curvature are
//! resisted, and the error shows on tight curves. Sag error against the catenary at 1/30, 1/60,
//! 1/120, 1/240 s, 1.5 g/m, 0.1 m segments (asserted, each within one unit of its last digit,
//! by `csm_sag_error_over_span_and_time_step` in `tests/lines.rs`, as are the largest strain
//! and the end tensions below):
//! - span 1 m, length 1.2 m (bottom radius 0.5 m): -1.08, -9.50, -62.7, -90.5 %: the trap;
//! - span 5 m, 5.5 m (3.3 m): +0.01, +0.09, +0.39, +1.09 %;
//! - span 10 m, 10.5 m (9.2 m): +0.00, +0.02, +0.08, +0.29 %;
//! - span 20 m, 20.4 m (29 m, the `line-catenary` scene): +0.00, +0.00, +0.01, +0.04 %, and
//!   +0.00 % at 1/20 s;
//! - span 30 m, 30.15 m (87 m): +0.00, +0.00, +0.00, +0.01 %.
//!
//! The error goes with alpha / dt^2 (`csm_bending_stiffness_goes_with_alpha_over_dt_squared`):
//! on the 1 m span alpha 0.2 at 1/60 and 1/240 s sags -1.08 and -62.7 %, as alpha 0.8 does at
//! 1/30 and 1/120 s; with alpha 0 (no shape matching: the chain strain limiting holds) it sags
//! +0.36 % at both steps. On `line-catenary` at 1/60 s alpha 0, 0.2 and 0.8 all give +0.00 %.
//!
//! A kite line at flying tension has a radius of hundreds of metres, so the trap does not bite
//! there. The largest strain is below 0.003 % in every case of the table. (Earlier forms of the
//! projection did worse on this table: one stopped relative to its first move, so a small dt's
//! small moves were left undone; one, with the geometric stiffness as extra mass on each node
//! alone, ran away on long, nearly straight pinned lines and fell back to the sweeps.) The
//! sweeps remain the fallback of a step whose projection leaves a segment longer than 1.5 l0 or
//! a non-finite node.
//! The end tensions of a pinned line come from its momentum balance split along the two end
//! segments: -0.03 % at both ends on `line-catenary` at 60 Hz.

use std::cell::RefCell;

use glam::{DVec3, Vec3};

use super::forces::{external_forces_into, spring_force};
use super::strain_limit::direct::{project, ProjectionScratch};
use super::strain_limit::sweep::sweep_strain_limit;
use super::strain_limit::{node_kinds_into, NodeKind};
use super::{
    segment_tensions_into, BodyLink, KiteEnd, Line, LineEnd, LineEnv, SegmentTensionScratch,
    StrainLimiting,
};

/// Working arrays of a step, kept per thread so that a step allocates little (scratch only:
/// nothing in them outlives a call, so the thread count cannot change a result).
#[derive(Default)]
struct StepScratch {
    /// The external forces on the nodes, N.
    forces: Vec<Vec3>,
    kinds: Vec<NodeKind>,
    x_old: Vec<Vec3>,
    v_old: Vec<Vec3>,
    goals: Vec<Vec3>,
    goal: GoalScratch,
    tensions: TensionScratch,
    projection: ProjectionScratch,
}

thread_local! {
    static STEP_SCRATCH: RefCell<StepScratch> = RefCell::new(StepScratch::default());
}

pub fn step(line: &mut Line, dt: f32, env: &LineEnv, hand: Vec3, links: &mut [BodyLink]) {
    STEP_SCRATCH.with(|s| step_in(line, dt, env, hand, links, &mut s.borrow_mut()));
}

fn step_in(
    line: &mut Line,
    dt: f32,
    env: &LineEnv,
    hand: Vec3,
    links: &mut [BodyLink],
    scratch: &mut StepScratch,
) {
    assert!(dt > 0.0 && dt.is_finite(), "CSM step with dt = {dt}");
    let n = line.positions.len();
    let StepScratch {
        forces,
        kinds,
        x_old,
        v_old,
        goals,
        goal,
        tensions,
        projection,
    } = scratch;
    external_forces_into(line, env, forces);
    node_kinds_into(line, links, kinds);
    let kinds = &kinds[..];
    x_old.clone_from(&line.positions);
    v_old.clone_from(&line.velocities);

    // 1. kinematic nodes
    line.positions[0] = hand;
    if let LineEnd::Fixed { position } = line.end {
        line.positions[n - 1] = Vec3::from(position);
    }
    for l in links.iter() {
        line.positions[l.node] = l.position;
    }

    // the thesis' end spring (eq. 4.11) between the last two nodes, body on the last node
    let spring_end = match line.params.kite_end {
        KiteEnd::Spring { k_n_per_m } => links
            .iter()
            .position(|l| l.node == n - 1 && n >= 2)
            .map(|k| (k, k_n_per_m)),
        KiteEnd::Constraint => None,
    };
    if let Some((k, k_n_per_m)) = spring_end {
        let f = spring_force(
            line.positions[n - 2],
            line.positions[n - 1],
            line.velocities[n - 2],
            links[k].velocity,
            line.rest_lengths[n - 2],
            k_n_per_m,
            0.0,
        );
        // f pulls node n-2 towards the body; the body feels -f
        forces[n - 2] += f;
        links[k].force -= f;
        links[k].tension_n = f.length();
    }

    // 2. goals, 3. eq. 4.9 / 4.10
    chain_goals(
        &line.positions,
        &line.masses,
        &line.rest_lengths,
        line.params.csm.half_width,
        line.params.csm.beta,
        goal,
        goals,
    );
    let alpha = line.params.csm.alpha_at(dt, line.params.segment_length_m);
    let inv_dt = 1.0 / dt;
    for i in 0..n {
        if kinds[i] == NodeKind::Free {
            let v = v_old[i]
                + (alpha * inv_dt) * (goals[i] - x_old[i])
                + (dt / line.masses[i]) * forces[i];
            line.velocities[i] = v;
            line.positions[i] = x_old[i] + dt * v;
            // the ground, with friction, on the predicted move (sim::ground)
            crate::sim::ground::contact(&mut line.positions[i], x_old[i], env.ground_y_m);
        }
    }

    // 4. strain limiting
    let last_limited = if spring_end.is_some() {
        n.saturating_sub(2)
    } else {
        n - 1
    };
    match line.params.csm.strain_limiting {
        StrainLimiting::Direct => {
            // Should the projection leave a broken line (it did in its former, diagonal form on
            // long pinned lines), this step falls back to the thesis' sweeps.
            if project(line, kinds, links, last_limited, dt, projection).is_none() {
                // no warm start from a broken step
                line.segment_impulses_kg_m.fill(0.0);
                line.projection_shift_m.fill(Vec3::ZERO);
                line.projection_factors = Default::default();
                sweep_strain_limit(line, kinds, links, last_limited);
            }
        }
        StrainLimiting::Sweep => sweep_strain_limit(line, kinds, links, last_limited),
    }

    // the ground: a node the projection pulled below it is lifted back, without friction
    for (x, kind) in line.positions.iter_mut().zip(kinds) {
        if *kind == NodeKind::Free {
            crate::sim::ground::lift(x, env.ground_y_m);
        }
    }

    // 5. velocities and tensions
    for ((v, x), x0) in line
        .velocities
        .iter_mut()
        .zip(&line.positions)
        .zip(&x_old[..n])
    {
        *v = inv_dt * (*x - *x0);
    }
    for (k, l) in links.iter_mut().enumerate() {
        if spring_end.map(|(ks, _)| ks) != Some(k) {
            l.tension_n = l.positional_impulse.length() / (dt * dt);
        }
    }
    report_tensions(line, kinds, links, v_old, forces, dt, tensions);
}

/// Hand and end tensions from the motion of the line. The hand holds everything the line's
/// momentum balance needs: `H = sum(m dv / dt - f) + sum(p_body) / dt^2` over the free nodes and
/// the bodies' impulses (exact in statics: a hanging mass gives its weight plus the line's, a
/// kite its pull). With a fixed end the same balance is split between pulls along the two end
/// segments (-0.03 % on `line-catenary` at 60 Hz, `csm_sag_error_over_span_and_time_step`).
/// The per-segment tensions (`Line::segment_tensions_n`) are the least-squares string fit of
/// the motion ([`segment_tensions`](super::segment_tensions)), which node jitter biases low (7
/// to 28 % on pinned catenaries); they are fitted only for a line without a body at its far end
/// (zero otherwise), whose end tension is that body's pull.
fn report_tensions(
    line: &mut Line,
    kinds: &[NodeKind],
    links: &[BodyLink],
    v_old: &[Vec3],
    forces: &[Vec3],
    dt: f32,
    scratch: &mut TensionScratch,
) {
    let n = line.positions.len();
    let inv_dt = 1.0 / dt;
    // A body on the last node feels the line only through its strain-limiting impulse (or the
    // end spring), so its pull is the tension at that end, exactly: the string fit is needed
    // only for a fixed or free far end. (The projection's summed multipliers are no tension:
    // between two fixed points the line's uniform pull was nearly free under the former
    // diagonal geometric stiffness, measured at 150 N on a 0.45 N catenary.)
    let residual_at =
        |i: usize| (line.masses[i] * inv_dt) * (line.velocities[i] - v_old[i]) - forces[i];
    let mut h: Vec3 = (0..n)
        .filter(|i| kinds[*i] == NodeKind::Free)
        .map(residual_at)
        .sum();
    // the end spring's reaction is already among the forces on the line
    h += links.iter().map(|l| l.positional_impulse).sum::<Vec3>() / (dt * dt);
    if let Some(body) = links.iter().find(|l| l.node == n - 1) {
        line.segment_tensions_n.fill(0.0);
        line.filter_hand_tension(h.length(), dt);
        line.tension_end_n = body.tension_n.max(0.0);
        return;
    }
    let TensionScratch {
        free,
        residual,
        fit,
    } = scratch;
    free.clear();
    free.extend(kinds.iter().map(|k| *k == NodeKind::Free));
    residual.clear();
    residual.extend((0..n).map(residual_at));
    segment_tensions_into(
        &line.positions,
        residual,
        free,
        fit,
        &mut line.segment_tensions_n,
    );
    let t = &line.segment_tensions_n;
    let fixed_end = kinds.contains(&NodeKind::Fixed);
    let (hand, end) = if fixed_end {
        // The line's momentum balance with two unknown pulls along its end segments,
        // h = -T_hand d_0 + T_end d_last (least squares, 3 equations): global, so the nodes'
        // jitter does not bias it as it does the segment-by-segment fit.
        let d0 = (line.positions[1] - line.positions[0]).normalize_or_zero();
        let de = (line.positions[n - 1] - line.positions[n - 2]).normalize_or_zero();
        let (a, b) = (-d0, de);
        let (aa, ab, bb) = (a.dot(a), a.dot(b), b.dot(b));
        let det = aa * bb - ab * ab;
        if det > 1e-4 {
            let (ha, hb) = (a.dot(h), b.dot(h));
            ((bb * ha - ab * hb) / det, (aa * hb - ab * ha) / det)
        } else {
            (t[0], t[n - 2]) // a straight line between the pins: the split is undetermined
        }
    } else {
        (h.length(), t[n - 2])
    };
    line.filter_hand_tension(hand, dt);
    line.tension_end_n = end.max(0.0);
}

/// Working arrays of [`report_tensions`].
#[derive(Default)]
struct TensionScratch {
    free: Vec<bool>,
    residual: Vec<Vec3>,
    fit: SegmentTensionScratch,
}

/// Goal position of every node: the average of the goals of the chain regions (half-width `w`)
/// it belongs to (thesis eq. 4.2, rank-one matching as in the module doc), written into `goals`.
/// Kinematic nodes get goals too; the caller ignores them.
///
/// O(n) whatever `w`: a region's matching needs only its sums `sum m`, `sum m s`, `sum m s^2`,
/// `sum m x` and `sum m s x` (`a = sum m s x - sum m s sum m x / sum m`,
/// `A_qq = sum m s^2 - (sum m s)^2 / sum m`), which are differences of running sums along the
/// line, and a node's averaged goal `sum_c (b_c + s_i axis_c) / count` with
/// `b_c = x_cm - s_cm axis_c` is again a window sum over the regions `c` around it. In f64: the
/// running sums of a 30 m line are ten thousand times the region's covariance.
pub fn chain_goals(
    positions: &[Vec3],
    masses: &[f32],
    rest_lengths: &[f32],
    half_width: usize,
    beta: f32,
    scratch: &mut GoalScratch,
    goals: &mut Vec<Vec3>,
) {
    let n = positions.len();
    assert!(
        half_width >= 1,
        "chain region half-width must be at least 1"
    );
    goals.clear();
    if n < 2 {
        goals.extend_from_slice(positions);
        return;
    }
    let w = half_width;
    let beta = beta as f64;
    let o = positions[0].as_dvec3();
    // running sums over nodes 0..k (index k), positions relative to node 0
    let sums = &mut scratch.sums;
    sums.resize(n + 1, Moments::default());
    let sums = &mut sums[..n + 1];
    let mut acc = Moments::default();
    sums[0] = acc;
    let mut s = 0.0f64;
    for (i, ((p, m), out)) in positions
        .iter()
        .zip(masses)
        .zip(sums[1..].iter_mut())
        .enumerate()
    {
        if i > 0 {
            s += rest_lengths[i - 1] as f64;
        }
        let m = m.max(f32::MIN_POSITIVE) as f64;
        let x = p.as_dvec3() - o;
        let ms = m * s;
        acc.m += m;
        acc.ms += ms;
        acc.mss += ms * s;
        acc.mx += m * x;
        acc.msx += ms * x;
        *out = acc;
    }
    let sums = &sums[..];
    // running sums over regions 0..c of b_c and axis_c
    let regions = &mut scratch.regions;
    regions.resize(n + 1, (DVec3::ZERO, DVec3::ZERO));
    let regions = &mut regions[..n + 1];
    let (mut sum_b, mut sum_axis) = (DVec3::ZERO, DVec3::ZERO);
    regions[0] = (sum_b, sum_axis);
    for (c, out) in regions[1..].iter_mut().enumerate() {
        let lo = c.saturating_sub(w);
        let hi = (c + w).min(n - 1);
        let (a0, a1) = (&sums[lo], &sums[hi + 1]);
        let m = a1.m - a0.m;
        let ms = a1.ms - a0.ms;
        let mx = a1.mx - a0.mx;
        let inv_m = 1.0 / m;
        let s_cm = ms * inv_m;
        let x_cm = mx * inv_m;
        let a = (a1.msx - a0.msx) - ms * x_cm; // A_pq e
        let qq = (a1.mss - a0.mss) - ms * s_cm; // A_qq along e
        let r_e = match a.try_normalize() {
            Some(e) => e,
            // a region folded onto its centroid: keep the chord direction
            None => (positions[hi] - positions[lo])
                .as_dvec3()
                .normalize_or_zero(),
        };
        let axis = (beta / qq) * a + (1.0 - beta) * r_e;
        sum_b += x_cm - s_cm * axis;
        sum_axis += axis;
        *out = (sum_b, sum_axis);
    }
    let regions = &regions[..];
    goals.resize(n, Vec3::ZERO);
    let mut s = 0.0f64;
    for (i, g) in goals.iter_mut().enumerate() {
        if i > 0 {
            s += rest_lengths[i - 1] as f64;
        }
        let lo = i.saturating_sub(w);
        let hi = (i + w).min(n - 1);
        let inv_count = 1.0 / (hi + 1 - lo) as f64;
        let (r0, r1) = (&regions[lo], &regions[hi + 1]);
        let b = r1.0 - r0.0;
        let axis = r1.1 - r0.1;
        *g = (o + (b + s * axis) * inv_count).as_vec3();
    }
}

/// Running mass moments of the nodes along the line for [`chain_goals`].
#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    m: f64,
    ms: f64,
    mss: f64,
    mx: DVec3,
    msx: DVec3,
}

/// Working arrays of [`chain_goals`].
#[derive(Default)]
pub struct GoalScratch {
    sums: Vec<Moments>,
    regions: Vec<(DVec3, DVec3)>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::line::strain_limit::node_kinds;
    use crate::sim::scene::Scene;

    fn line(n_seg: usize, end: LineEnd) -> Line {
        line_of_length(n_seg, 1.0, end)
    }

    fn line_of_length(n_seg: usize, length_m: f32, end: LineEnd) -> Line {
        let text =
            "name = \"t\"\n[[lines]]\nname = \"l\"\ntoward = [1.0, 1.0, 0.0]\nlength_m = 1.0\n";
        let sc = Scene::from_toml("t", text).unwrap();
        let mut p = sc.lines[0].params();
        p.segment_length_m = length_m / n_seg as f32;
        Line::new(
            p,
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            length_m,
            end,
        )
    }

    #[test]
    fn direct_projection_restores_lengths() {
        for end in [
            LineEnd::Free,
            LineEnd::Fixed {
                position: [0.9, 1.0, 0.0],
            },
        ] {
            let mut l = line(10, end);
            let kinds = node_kinds(&l, &[]);
            // stretch and kink it
            for (i, p) in l.positions.iter_mut().enumerate().skip(1) {
                if kinds[i] == NodeKind::Free {
                    p.x *= 1.05;
                    p.y -= 0.02 * (i % 3) as f32;
                }
            }
            project(
                &mut l,
                &kinds,
                &mut [],
                10,
                1.0 / 60.0,
                &mut ProjectionScratch::default(),
            );
            assert!(
                l.max_strain() < 1e-4,
                "{end:?}: strain {} positions {:?}",
                l.max_strain(),
                l.positions
            );
        }
    }

    #[test]
    fn direct_projection_pulls_a_heavy_body_back() {
        let mut l = line_of_length(300, 30.0, LineEnd::Free);
        let n = l.positions.len();
        let mut links = [BodyLink {
            node: n - 1,
            position: l.positions[n - 1] + Vec3::new(0.02, 0.02, 0.0),
            velocity: Vec3::ZERO,
            inv_mass: 1.0 / 0.3,
            inv_inertia_world: glam::Mat3::ZERO,
            arm: Vec3::ZERO,
            positional_impulse: Vec3::ZERO,
            force: Vec3::ZERO,
            tension_n: 0.0,
        }];
        l.positions[n - 1] = links[0].position;
        for p in l.positions.iter_mut().skip(1).take(n - 2) {
            p.y -= 0.0027;
        }
        let kinds = node_kinds(&l, &links);
        project(
            &mut l,
            &kinds,
            &mut links,
            n - 1,
            1.0 / 60.0,
            &mut ProjectionScratch::default(),
        );
        assert!(
            l.max_strain()
                < 2.0 * crate::sim::line::strain_limit::direct::CONVERGED_FRACTION as f32,
            "strain {}",
            l.max_strain()
        );
    }
}
