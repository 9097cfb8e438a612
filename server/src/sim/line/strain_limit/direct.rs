//! The direct form of Chain Shape Matching's strain limiting (thesis section 4.3, Fig. 4.4):
//! every segment (of `0..last`) longer than `(1 + max_strain) l0` is brought back to its limit
//! by one projection of the whole line at once, the mass-weighted closest positions that keep
//! every segment within its limit:
//!
//! `min 1/2 sum_i (x_i - x~_i)^T M_i (x_i - x~_i)  subject to  |x_(s+1) - x_s| <= l_max,s`
//!
//! (`x~` the positions after eq. 4.9 / 4.10, `M_i` a line node's mass or a body's generalised
//! mass at its attachment point, the hand and a fixed end kinematic). A rope only pulls: the
//! constraints are one-sided.
//!
//! ## How it is solved
//! First by Newton's method on the projection's optimality conditions, positions and
//! multipliers together ([`kkt`], the fast path: 4 x 4 block tridiagonal, converging
//! quadratically), from the last step's projection move and multipliers and, while the line
//! has changed little, with the last step's factored matrix (chord steps). On
//! `bench-single-100` (100 segments of 0.3 m, table aerodynamics, 60 Hz) 1181 of 1200 steps
//! converge in one step and 18 in two (the first step falls back), and the projection fell
//! from about 290k to 57k instructions per world step (callgrind). Where it does not converge within a few steps (a slack line pulled
//! tight, the train's slack stretches between its kites, the first step) the augmented
//! Lagrangian solves the same problem from the same start, and the Newton steps polish its
//! result (its own stop can come some millimetres short). The problem is convex with one
//! minimiser, so which of them solved a step changes nothing but its cost (a test compares
//! the two).
//!
//! The augmented Lagrangian, and why the geometric stiffness of a tense segment has to couple
//! its two nodes (in both solvers), are described in [`augmented`].

use glam::{DMat3, DVec3};

use super::NodeKind;
use crate::sim::line::{BodyLink, Line};

mod augmented;
mod kkt;
mod sym3;

use sym3::Sym3;

pub use kkt::Factors;

/// The projection has converged when no segment exceeds its limit by more than this fraction
/// of a segment length (a strain of 1e-4, a hundredth of the 1 % allowed) and the last Newton
/// step moved no node further than `kkt::MOVE_FRACTION` (the augmented Lagrangian:
/// `augmented::MOVE_FRACTION`) times that.
pub(crate) const CONVERGED_FRACTION: f64 = 1e-4;

/// ... and no more than this fraction of `g dt^2`, the distance gravity moves a node in one
/// step. A fixed tolerance is a step-dependent error: whatever the projection leaves undone (up
/// to the tolerance) is a velocity error of `tol / dt` in the next step, while the motion a step
/// makes shrinks as `dt^2`. With 1e-4 of a 0.1 m segment (1e-5 m) against `g dt^2` = 4.3e-5 m
/// at 1/480 s, a line pinned at both ends started on its catenary gained energy step by step and
/// its segments walked slack (after 60 s its length 0.6 % short, its sag 2 % short); at 1 % of
/// `g dt^2` it was 0.21 % and 0.72 % short, at 0.1 % (4.3e-8 m there, 2.7e-6 m at 1/60 s) 0.04 %
/// and 0.15 % (`csm_converges_as_the_step_shrinks` in tests/lines.rs).
const FALL_FRACTION: f64 = 1e-3;

/// The projection's convergence tolerance for a step of `dt` s on segments of
/// `segment_length_m`, m (see [`CONVERGED_FRACTION`] and [`FALL_FRACTION`]).
pub(crate) fn tolerance_m(segment_length_m: f32, dt: f32) -> f64 {
    let fall = crate::sim::GRAVITY_M_S2 as f64 * (dt as f64) * (dt as f64);
    (CONVERGED_FRACTION * segment_length_m as f64).min(FALL_FRACTION * fall)
}

/// A slack segment within this fraction of its limit is stiff along itself in the Newton
/// step's matrix (not in the merit function): otherwise a stretched segment beside it is
/// brought back by stretching it, and the stretch walks along the line one Newton step per
/// segment.
const TAUT_FRACTION: f64 = 0.02;

/// Largest move of a node in one Newton step, in segment lengths.
const STEP_LIMIT: f64 = 0.5;

/// The generalised mass `(1/m I + [r]^T I^-1 [r])^-1` of a body at its attachment point.
fn body_mass(l: &BodyLink) -> Sym3 {
    let r = l.arm.as_dvec3();
    let cross = DMat3::from_cols(
        DVec3::new(0.0, r.z, -r.y),
        DVec3::new(-r.z, 0.0, r.x),
        DVec3::new(r.y, -r.x, 0.0),
    );
    let w = DMat3::from_diagonal(DVec3::splat(l.inv_mass as f64))
        + cross.transpose() * l.inv_inertia_world.as_dmat3() * cross;
    Sym3::from_mat(w).inverse()
}

/// Working arrays of the projection, kept per thread by the caller (scratch only: nothing in
/// them outlives a call).
#[derive(Default)]
pub(crate) struct ProjectionScratch {
    x0: Vec<DVec3>,
    x: Vec<DVec3>,
    /// Mass of each node (a body's generalised one), kg; unused for kinematic nodes.
    mass: Vec<Sym3>,
    kinematic: Vec<bool>,
    body: Vec<bool>,
    lambda: Vec<f64>,
    /// The warm multipliers, kept for a fall-back from the fast path (then the fall-back's
    /// multipliers, kept while its result is polished).
    lambda_warm: Vec<f64>,
    /// The fall-back's positions, kept while they are polished.
    x_fallback: Vec<DVec3>,
    kkt: kkt::KktScratch,
    augmented: augmented::AugmentedScratch,
}

/// `v` with `len` elements of unspecified value, keeping its allocation.
fn sized<T: Clone + Default>(v: &mut Vec<T>, len: usize) -> &mut [T] {
    if v.len() != len {
        v.clear();
        v.resize(len, T::default());
    }
    &mut v[..]
}

/// What a projection needs besides the positions.
struct Problem<'a> {
    x0: &'a [DVec3],
    mass: &'a [Sym3],
    kinematic: &'a [bool],
    /// Whether a node carries a body (its mass is then a full matrix).
    body: &'a [bool],
    l_max: &'a [f32],
    max_strain: f64,
    /// The augmented Lagrangian's penalty, kg.
    k: f64,
    /// The convergence tolerance ([`CONVERGED_FRACTION`] of a segment), m.
    tol: f64,
    /// The largest move of a node in one Newton step ([`STEP_LIMIT`] segments), m.
    step_limit: f64,
}

impl Problem<'_> {
    /// `M_i v` (a line node's mass is isotropic: its `xx`).
    #[inline(always)]
    fn mass_times(&self, i: usize, v: DVec3) -> DVec3 {
        if self.body[i] {
            self.mass[i].apply(v)
        } else {
            self.mass[i].xx * v
        }
    }
}

/// Projects segments `0..last` of `line` to their limits (see the module doc), adding each
/// body's share to its `positional_impulse`. Returns the Newton steps taken, or `None` when
/// the result is broken (a non-finite node, a segment longer than 1.5 rest lengths), and then
/// leaves the line and the bodies as they were.
pub(crate) fn project(
    line: &mut Line,
    kinds: &[NodeKind],
    links: &mut [BodyLink],
    last: usize,
    dt: f32,
    w: &mut ProjectionScratch,
) -> Option<usize> {
    project_by(line, kinds, links, last, dt, w, Solver::Auto)
}

/// Which solver a projection uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Solver {
    /// The fast path, the augmented Lagrangian where it does not converge.
    Auto,
    /// The fast path alone (a result that did not converge counts as broken).
    #[cfg_attr(not(test), allow(dead_code))]
    FastOnly,
    /// The augmented Lagrangian alone.
    #[cfg_attr(not(test), allow(dead_code))]
    Augmented,
}

/// [`project`] by the given solver.
pub(crate) fn project_by(
    line: &mut Line,
    kinds: &[NodeKind],
    links: &mut [BodyLink],
    last: usize,
    dt: f32,
    w: &mut ProjectionScratch,
    solver: Solver,
) -> Option<usize> {
    let n = line.positions.len();
    if last == 0 || n < 2 {
        return Some(0);
    }
    let max_strain = line.params.csm.max_strain.max(0.0) as f64;
    let tol = tolerance_m(line.params.segment_length_m, dt);
    let step_limit = STEP_LIMIT * line.params.segment_length_m as f64;
    let l_max: &[f32] = &line.rest_lengths[..last];

    // nothing stretched: nothing to do
    let stretched = line.positions[..last + 1]
        .windows(2)
        .zip(l_max)
        .any(|(p, l0)| {
            let limit = (1.0 + max_strain) * *l0 as f64 + tol;
            ((p[1] - p[0]).length_squared() as f64) > limit * limit
        });
    if !stretched {
        line.segment_impulses_kg_m.fill(0.0);
        line.projection_shift_m.fill(glam::Vec3::ZERO);
        return Some(0);
    }

    w.x0.clear();
    w.x0.extend(line.positions.iter().map(|p| p.as_dvec3()));
    w.x.clone_from(&w.x0);
    let mass = sized(&mut w.mass, n);
    let kinematic = sized(&mut w.kinematic, n);
    let body = sized(&mut w.body, n);
    let mut heaviest = 0.0f64;
    for (i, kind) in kinds.iter().enumerate() {
        kinematic[i] = false;
        body[i] = matches!(*kind, NodeKind::Body(_));
        match *kind {
            NodeKind::Free => {
                let m = line.masses[i] as f64;
                mass[i] = Sym3::iso(m);
                heaviest = heaviest.max(m);
            }
            NodeKind::Body(k) => mass[i] = body_mass(&links[k]),
            NodeKind::Hand | NodeKind::Fixed => kinematic[i] = true,
        }
    }
    if heaviest == 0.0 {
        // no line node between kinematic points and bodies: scale by the bodies
        heaviest = links
            .iter()
            .map(|l| 1.0 / (l.inv_mass as f64).max(1e-12))
            .fold(1e-6, f64::max);
    }
    let k = augmented::PENALTY * heaviest;
    // warm start: the multipliers of the step before (same dt), where the line kept its nodes
    let lambda = sized(&mut w.lambda, last);
    if line.segment_impulses_kg_m.len() >= last {
        lambda.copy_from_slice(&line.segment_impulses_kg_m[..last]);
    } else {
        lambda.fill(0.0);
    }
    let (x, lambda) = (&mut w.x, &mut w.lambda);
    let prob = Problem {
        x0: &w.x0,
        mass,
        kinematic,
        body,
        l_max,
        max_strain,
        k,
        tol,
        step_limit,
    };

    w.lambda_warm.clone_from(lambda);
    assert_eq!(
        line.projection_shift_m.len(),
        n,
        "a line keeps one projection move per node"
    );
    let start = kkt::Start::Shifted(&line.projection_shift_m);
    let fast = match solver {
        Solver::Augmented => None,
        Solver::Auto | Solver::FastOnly => kkt::solve(
            &prob,
            x,
            lambda,
            start,
            &mut line.projection_factors,
            &mut w.kkt,
        ),
    };
    let steps = match fast {
        Some(steps) => steps,
        None if solver == Solver::FastOnly => return None,
        None => {
            x.copy_from_slice(&w.x0);
            lambda.copy_from_slice(&w.lambda_warm);
            let steps = augmented::solve(&prob, x, lambda, &mut w.augmented);
            // The augmented Lagrangian's stop (a small step, every segment within the
            // tolerance) can come while its linear convergence is still under way, some
            // millimetres from the solution on a 30 m line: Newton's method on the KKT
            // conditions polishes its result (quadratically, from so near), and is kept
            // when it converges.
            w.x_fallback.clone_from(x);
            w.lambda_warm.clone_from(lambda);
            let polished = kkt::solve(
                &prob,
                x,
                lambda,
                kkt::Start::Here,
                &mut line.projection_factors,
                &mut w.kkt,
            );
            match polished {
                Some(more) => steps + more,
                None => {
                    x.copy_from_slice(&w.x_fallback);
                    lambda.copy_from_slice(&w.lambda_warm);
                    steps
                }
            }
        }
    };

    // A broken result (the projection in its earlier, diagonal form left such on long pinned
    // lines) is not written: the caller falls back to the thesis' sweeps. The fast path leaves
    // every segment within its limit, so only its finiteness is in doubt.
    let broken = if fast.is_some() {
        !x.iter().map(|p| p.x + p.y + p.z).sum::<f64>().is_finite()
    } else {
        x.windows(2).zip(&line.rest_lengths).any(|(p, l0)| {
            let d = (p[1] - p[0]).length();
            !d.is_finite() || d > 1.5 * *l0 as f64
        })
    };
    if broken {
        return None;
    }
    if line.segment_impulses_kg_m.len() >= last {
        line.segment_impulses_kg_m[..last].copy_from_slice(lambda);
    }
    for (d, (xi, x0)) in line.projection_shift_m.iter_mut().zip(x.iter().zip(&w.x0)) {
        *d = (*xi - *x0).as_vec3();
    }
    for (i, kind) in kinds.iter().enumerate() {
        match *kind {
            NodeKind::Free => line.positions[i] = x[i].as_vec3(),
            NodeKind::Body(b) => {
                // the impulse that moves the body's point where the projection put it
                let dx = x[i] - w.x0[i];
                links[b].positional_impulse += prob.mass[i].apply(dx).as_vec3();
                line.positions[i] = x[i].as_vec3();
            }
            NodeKind::Hand | NodeKind::Fixed => {}
        }
    }
    Some(steps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::line::LineEnd;
    use glam::Vec3;

    /// The step the projections of these tests are made for, s.
    const TEST_DT: f32 = 1.0 / 60.0;

    /// A 30 m line of 100 segments from the hand to a 0.3 kg body with an arm (a kite's
    /// bridle point off its centre of mass), bowed by its weight and stretched by the body's
    /// move away from the hand, as after eq. 4.10 in flight; `kinds` and `links` to match.
    fn flying_case() -> (Line, Vec<NodeKind>, Vec<BodyLink>) {
        let text = "name = \"t\"\n[[lines]]\nname = \"l\"\ntoward = [15.0, 26.0, 0.0]\n\
                    length_m = 30.0\nsegment_length_m = 0.3\nmass_per_length_kg_m = 0.0015\n";
        let params = crate::sim::scene::Scene::from_toml("t", text)
            .unwrap()
            .lines[0]
            .params();
        let hand = Vec3::new(0.0, 1.0, 0.0);
        let mut line = Line::new(
            params,
            hand,
            Vec3::new(15.0, 26.0, 0.0),
            30.0,
            LineEnd::Free,
        );
        let n = line.positions.len();
        for (i, p) in line.positions.iter_mut().enumerate().skip(1) {
            let u = i as f32 / (n - 1) as f32;
            p.y -= 0.2 * u * (1.0 - u);
        }
        let dir = (line.positions[n - 1] - hand).normalize();
        let body_at = line.positions[n - 1] + 0.02 * dir + Vec3::new(0.0, 0.005, 0.002);
        line.positions[n - 1] = body_at;
        let links = vec![BodyLink {
            node: n - 1,
            position: body_at,
            velocity: Vec3::ZERO,
            inv_mass: 1.0 / 0.3,
            inv_inertia_world: glam::Mat3::from_diagonal(Vec3::new(60.0, 40.0, 25.0)),
            arm: Vec3::new(0.05, -0.12, 0.02),
            positional_impulse: Vec3::ZERO,
            force: Vec3::ZERO,
            tension_n: 0.0,
        }];
        let mut kinds = vec![NodeKind::Free; n];
        kinds[0] = NodeKind::Hand;
        kinds[n - 1] = NodeKind::Body(0);
        // warm multipliers as in flight: near the last step's (here a cold augmented
        // Lagrangian solve's), off by 5 %
        let (mut cold, mut cold_links) = (line.clone(), links.clone());
        project_by(
            &mut cold,
            &kinds,
            &mut cold_links,
            n - 1,
            TEST_DT,
            &mut ProjectionScratch::default(),
            Solver::Augmented,
        )
        .expect("cold projection");
        line.segment_impulses_kg_m = cold
            .segment_impulses_kg_m
            .iter()
            .map(|l| 0.95 * l)
            .collect();
        (line, kinds, links)
    }

    #[test]
    fn fast_path_and_polished_augmented_lagrangian_find_the_same_projection() {
        let (line0, kinds, links0) = flying_case();
        let last = line0.positions.len() - 1;
        let solve = |solver: Solver| {
            let (mut line, mut links) = (line0.clone(), links0.clone());
            let steps = project_by(
                &mut line,
                &kinds,
                &mut links,
                last,
                TEST_DT,
                &mut ProjectionScratch::default(),
                solver,
            );
            (steps, line, links)
        };
        let (fast_steps, fast, fast_links) = solve(Solver::FastOnly);
        let (al_steps, al, al_links) = solve(Solver::Augmented);
        assert!(fast_steps.is_some(), "the fast path did not converge");
        assert!(
            al_steps.is_some(),
            "the augmented Lagrangian broke the line"
        );
        let tol = CONVERGED_FRACTION as f32 * 0.3;
        for (l, name) in [(&fast, "fast"), (&al, "augmented")] {
            assert!(
                l.max_strain() <= 0.01 + 2.0 * CONVERGED_FRACTION as f32,
                "{name}: strain {}",
                l.max_strain()
            );
        }
        // both satisfy the projection's optimality condition at every line node,
        // m_i (x_i - x~_i) + lambda_(i-1) n_(i-1) - lambda_i n_i = 0
        for (l, name) in [(&fast, "fast"), (&al, "augmented")] {
            let lam = &l.segment_impulses_kg_m;
            let scale = lam.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            let residual = (1..l.positions.len() - 1)
                .map(|i| {
                    let p = |k: usize| l.positions[k].as_dvec3();
                    let (d0, d1) = ((p(i) - p(i - 1)).normalize(), (p(i + 1) - p(i)).normalize());
                    let m = l.masses[i] as f64;
                    (m * (p(i) - line0.positions[i].as_dvec3()) + lam[i - 1] * d0 - lam[i] * d1)
                        .length()
                })
                .fold(0.0f64, f64::max);
            assert!(scale > 0.0, "{name}: no pull");
            assert!(
                residual <= 1e-3 * scale,
                "{name}: optimality residual {residual} kg m against multipliers of {scale}"
            );
        }
        let apart = fast
            .positions
            .iter()
            .zip(&al.positions)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0f32, f32::max);
        assert!(
            apart <= 10.0 * tol,
            "solutions {apart} m apart (tolerance {tol} m)"
        );
        let (pf, pa) = (
            fast_links[0].positional_impulse,
            al_links[0].positional_impulse,
        );
        assert!(pa.length() > 0.0, "no pull on the body");
        assert!(
            (pf - pa).length() <= 0.01 * pa.length(),
            "body impulses {pf} and {pa}"
        );
        // the multipliers too: the next step's warm start and the segments' pulls
        let worst = fast
            .segment_impulses_kg_m
            .iter()
            .zip(&al.segment_impulses_kg_m)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f64, f64::max);
        let scale = al
            .segment_impulses_kg_m
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(
            worst <= 0.01 * scale,
            "multipliers differ by {worst} of {scale}"
        );
    }

    #[test]
    fn kept_factors_and_shift_reach_the_same_projection_as_a_fresh_start() {
        // the same case projected twice from the same positions: the second projection starts
        // from the first's move and factors, and must land where the first did
        let (line0, kinds, links0) = flying_case();
        let last = line0.positions.len() - 1;
        let mut w = ProjectionScratch::default();
        let (mut first, mut l1) = (line0.clone(), links0.clone());
        project_by(
            &mut first,
            &kinds,
            &mut l1,
            last,
            TEST_DT,
            &mut w,
            Solver::FastOnly,
        )
        .expect("first projection");
        let mut again = line0.clone();
        again.segment_impulses_kg_m = first.segment_impulses_kg_m.clone();
        again.projection_shift_m = first.projection_shift_m.clone();
        again.projection_factors = first.projection_factors.clone();
        let mut l2 = links0.clone();
        let steps = project_by(
            &mut again,
            &kinds,
            &mut l2,
            last,
            TEST_DT,
            &mut w,
            Solver::FastOnly,
        )
        .expect("second projection");
        assert!(steps <= 2, "{steps} steps from the solution itself");
        let apart = first
            .positions
            .iter()
            .zip(&again.positions)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0f32, f32::max);
        assert!(apart <= 3e-4, "{apart} m apart");
    }
}
