//! The projection's fall-back solver: an augmented Lagrangian (one multiplier `lambda_s` per
//! segment, kg m, the impulse the segment applies) with Newton steps on `1/2 |x - x~|_M^2 + sum_s psi_s`,
//! `psi_s = (max(lambda_s + k C_s, 0)^2 - lambda_s^2) / (2 k)`, `C_s = |x_(s+1) - x_s| - l_max`.
//! That function is convex (a convex, non-decreasing function of the convex `C_s`), and its
//! Hessian is the mass plus, for each pulling segment,
//! `k n n^T + (mu_s / len_s) (I - n n^T)` (`mu_s = lambda_s + k C_s`) coupling its two nodes:
//! block tridiagonal, 3 x 3 blocks, solved in O(n) by block elimination in f64.
//!
//! The transverse term `mu / len` is the geometric stiffness of a tense segment (Tournier et al.
//! 2015). It has to couple the two nodes of the segment: as extra mass on each node alone (the
//! diagonal of the Hessian, the form used before) it resists every sideways move of the line,
//! a rigid one too, where a tense string resists only changes of its direction. That made the
//! projection's result depend on the path of its iterations rather than on the masses, and
//! acted as a drag against straightening: on `thesis-single` (table aerodynamics, 8 m/s) with
//! 80 segments the line kept 63 degrees of total turning under a 38 N pull and the kite flew at
//! 43.8 degrees of elevation where the quasi-static prediction is 59.8 (XPBD: 59.7).
//!
//! Each iteration takes the Newton step of that matrix (with the changes below) and a
//! backtracking line search (Armijo) on the convex function, so a step can only make the
//! projection better; when the step has become small the multipliers take the segments' pulls
//! (`lambda = mu`, the augmented Lagrangian's update), which removes the constraint errors
//! that a finite `k` ([`PENALTY`] times the heaviest line node) leaves. The result does not
//! depend on where the iterations start, so they start from the last step's multipliers
//! (`Line::segment_impulses_kg_m`): only the number of iterations changes.
//!
//! Changes to the Newton matrix (it stays positive definite, so every step is a descent
//! direction and the line search keeps the iteration safe):
//! - the geometric stiffness takes the multiplier (the warm one, later the updated one), not
//!   `mu`: far from the solution `mu = lambda + k C` is hundreds of times the line's tension,
//!   and such a stiff line barely bends within the step; near it `mu` swings with the residue
//!   of `C` (measured on `bench-single-100`, instructions per world step: 0.78M with `mu`,
//!   0.62M and 0.45M with `mu` capped at 2 and 1 times the multiplier, 0.42M with the
//!   multiplier);
//! - a slack segment within [`TAUT_FRACTION`] of its limit is stiff along itself as if it
//!   pulled with its multiplier: otherwise the stretched last segment (the kite's move in one
//!   step) is brought back by stretching the one before it, one Newton step per segment.
//!
//! Without the two changes `bench-single-100` (100 segments of 0.3 m, 60 Hz) took about 9
//! Newton steps per step; with them 0.42M instructions per world step against 0.78M.
//! `kitefest bench flight --segments 10/20/40/80` (table aerodynamics, 8 m/s): 59.66, 59.65,
//! 59.65, 59.64 degrees of elevation (quasi-static prediction 59.8, XPBD 59.7; with the
//! diagonal form 59.2, 58.2, 55.1, 43.8).

use glam::DVec3;

use super::{sized, Problem, Sym3, TAUT_FRACTION};

/// Newton steps at most.
const MAX_ITERATIONS: usize = 60;

/// See [`CONVERGED_FRACTION`](super::CONVERGED_FRACTION): a step of 3e-4 m on 0.3 m segments, for the augmented
/// Lagrangian. (At one tolerance its Newton steps do not finish in the few the kite's line
/// needs: measured 1.69M instructions per world step on `bench-single-100` against 0.42M,
/// flight elevations within 0.02 degrees.)
const MOVE_FRACTION: f64 = 10.0;

/// `k` of the augmented Lagrangian over the heaviest line node's mass: large enough that a
/// multiplier update removes most of the constraint error on a 300-node line between a hand
/// and a heavy kite (`sigma_min(J M^-1 J^T)` about `(pi / n)^2 / m`), small enough that the
/// 3 x 3 blocks stay well conditioned in f64.
pub(super) const PENALTY: f64 = 1e6;

/// Working arrays of the augmented Lagrangian (scratch only).
#[derive(Default)]
pub(super) struct AugmentedScratch {
    /// Trial positions of the line search.
    xt: Vec<DVec3>,
    seg: Segments,
    /// The segments at the trial positions.
    seg_t: Segments,
    blocks: Vec<(f64, f64)>,
    /// Per node: the Newton step and the gradient.
    dx: Vec<DVec3>,
    g: Vec<DVec3>,
    /// Per node: the pivot's inverse and the eliminated right-hand side.
    pivot_inv: Vec<Sym3>,
    rhs: Vec<DVec3>,
}

/// The segments at the positions last evaluated.
#[derive(Default)]
struct Segments {
    /// Unit direction.
    nrm: Vec<DVec3>,
    /// `1 / len`, 1/m.
    inv_len: Vec<f64>,
    /// `mu = max(lambda + k C, 0)`, the segment's pull (its impulse), kg m.
    pull: Vec<f64>,
    /// `C`, m.
    c: Vec<f64>,
    /// Largest `C`, m.
    worst: f64,
}

/// Per-node arrays of a Newton step.
struct Work<'a> {
    /// Per segment: `a` and `b` of its Hessian block `a I + b n n^T`.
    blocks: &'a mut [(f64, f64)],
    dx: &'a mut [DVec3],
    g: &'a mut [DVec3],
    pivot_inv: &'a mut [Sym3],
    rhs: &'a mut [DVec3],
}

/// Solves the projection from `x` (the positions after eq. 4.10) and the warm multipliers
/// `lambda`, writing the solution into both. Returns the Newton steps taken.
pub(super) fn solve(
    prob: &Problem,
    x: &mut [DVec3],
    lambda: &mut [f64],
    w: &mut AugmentedScratch,
) -> usize {
    let (tol, step_limit) = (prob.tol, prob.step_limit);
    let n = x.len();
    let last = prob.l_max.len();
    for sg in [&mut w.seg, &mut w.seg_t] {
        sized(&mut sg.nrm, last);
        sized(&mut sg.inv_len, last);
        sized(&mut sg.pull, last);
        sized(&mut sg.c, last);
    }
    let mut work = Work {
        blocks: sized(&mut w.blocks, last),
        dx: sized(&mut w.dx, n),
        g: sized(&mut w.g, n),
        pivot_inv: sized(&mut w.pivot_inv, n),
        rhs: sized(&mut w.rhs, n),
    };
    let xt = sized(&mut w.xt, n);
    xt.copy_from_slice(x);
    let (seg, seg_t) = (&mut w.seg, &mut w.seg_t);
    let mut phi = prob.evaluate(x, lambda, seg);
    let mut steps = 0;
    while steps < MAX_ITERATIONS {
        steps += 1;
        prob.newton_step(x, lambda, seg, &mut work);
        let (mut moved, mut slope) = (0.0f64, 0.0f64);
        for i in 0..n {
            moved = moved.max(work.dx[i].length_squared());
            slope += work.g[i].dot(work.dx[i]);
        }
        let moved = moved.sqrt();
        // backtracking (Armijo) on the convex merit function; no node moves further than
        // STEP_LIMIT segments in one step
        let mut t = (step_limit / moved.max(1e-300)).min(1.0);
        let mut phi_t;
        loop {
            for i in 0..n {
                xt[i] = x[i] + t * work.dx[i];
            }
            phi_t = prob.evaluate(xt, lambda, seg_t);
            if phi_t <= phi + 1e-4 * t * slope || t < 1e-3 {
                break;
            }
            t *= 0.5;
        }
        x.swap_with_slice(xt);
        std::mem::swap(seg, seg_t);
        if t * moved <= MOVE_FRACTION * tol {
            if seg.worst <= tol {
                break;
            }
            // the augmented Lagrangian's multiplier update
            lambda.copy_from_slice(&seg.pull);
            phi = prob.evaluate(x, lambda, seg);
        } else {
            phi = phi_t;
        }
    }
    // the multipliers' estimate at the solution (what the next step starts from): without a
    // last update, lambda would still be the warm start, zero on a line the penalty alone
    // held within the tolerance
    lambda.copy_from_slice(&seg.pull);
    steps
}

impl Problem<'_> {
    /// The merit function at `x`, `1/2 |x - x0|_M^2 + sum mu^2 / (2 k)` (up to a constant),
    /// filling `seg`.
    fn evaluate(&self, x: &[DVec3], lambda: &[f64], seg: &mut Segments) -> f64 {
        let last = self.l_max.len();
        let mut phi = 0.0;
        for (i, xi) in x.iter().enumerate() {
            if !self.kinematic[i] {
                let d = *xi - self.x0[i];
                phi += 0.5 * self.mass_times(i, d).dot(d);
            }
        }
        let mut worst = f64::MIN;
        let inv_2k = 0.5 / self.k;
        for s in 0..last {
            let d = x[s + 1] - x[s];
            let len = d.length();
            let inv_len = 1.0 / len.max(1e-12);
            let c = len - (1.0 + self.max_strain) * self.l_max[s] as f64;
            worst = worst.max(c);
            let mu = (lambda[s] + self.k * c).max(0.0);
            phi += inv_2k * mu * mu;
            seg.nrm[s] = d * inv_len;
            seg.inv_len[s] = inv_len;
            seg.pull[s] = mu;
            seg.c[s] = c;
        }
        seg.worst = worst;
        phi
    }

    /// The Newton step `dx = -H^-1 g` at `x` (segments evaluated there) and the gradient `g`,
    /// by block elimination from the hand, node by node. `H` couples the two nodes of a pulling
    /// segment by `k n n^T + (mu / len) (I - n n^T)`.
    fn newton_step(&self, x: &[DVec3], lambda: &[f64], seg: &Segments, w: &mut Work) {
        let n = x.len();
        let last = self.l_max.len();
        // A slack segment (mu = 0) adds nothing. The geometric stiffness takes the multiplier
        // (the tension found so far) where there is one, mu = lambda + k C only where there is
        // none: far from the solution mu is hundreds of times the line's tension (the kite's
        // move stretches the last segment by some per cent) and such a stiff line barely bends
        // within the step; near it mu swings with C's residue. (Any positive stiffness keeps
        // the step a descent direction; the line search does the rest.)
        // several parallel arrays by segment index
        #[allow(clippy::needless_range_loop)]
        for s in 0..last {
            let mu = seg.pull[s];
            w.blocks[s] = if mu > 0.0 {
                let lam = lambda[s];
                let tension = if lam > 0.0 { lam } else { mu };
                let across = tension * seg.inv_len[s];
                (across, self.k - across)
            } else if seg.c[s] > -TAUT_FRACTION * self.l_max[s] as f64 {
                // nearly taut: as if pulling with its multiplier (see TAUT_FRACTION)
                let across = lambda[s].max(0.0) * seg.inv_len[s];
                (across, self.k - across)
            } else {
                (0.0, 0.0)
            };
        }
        let block = |s: usize| {
            let (a, b) = w.blocks[s];
            (a, b, seg.nrm[s])
        };
        let mut prev_inv = Sym3::default();
        let mut prev_rhs = DVec3::ZERO;
        let mut coupled_before = false;
        // several parallel arrays by node index, and the neighbour's block
        #[allow(clippy::needless_range_loop)]
        for i in 0..n {
            if self.kinematic[i] {
                w.pivot_inv[i] = Sym3::default();
                w.rhs[i] = DVec3::ZERO;
                w.g[i] = DVec3::ZERO;
                coupled_before = false;
                continue;
            }
            let mut d = self.mass[i];
            let mut g = self.mass_times(i, x[i] - self.x0[i]);
            let mut r_extra = DVec3::ZERO;
            if i > 0 && i - 1 < last {
                let s = i - 1;
                let (a, b, nr) = block(s);
                d.add_iso_rank1(a, b, nr);
                g += seg.pull[s] * nr;
                if coupled_before {
                    // D_i -= B X B, r_i -= B X r with B = -(a I + b n n^T)
                    d.sub(&prev_inv.sandwich(a, b, nr));
                    let xr = prev_inv.apply(prev_rhs);
                    r_extra = a * xr + (b * nr.dot(xr)) * nr;
                }
            }
            if i < last {
                let (a, b, nr) = block(i);
                d.add_iso_rank1(a, b, nr);
                g -= seg.pull[i] * nr;
            }
            let inv = d.inverse();
            let r = r_extra - g;
            w.g[i] = g;
            w.pivot_inv[i] = inv;
            w.rhs[i] = r;
            prev_inv = inv;
            prev_rhs = r;
            coupled_before = i < last && !self.kinematic[i + 1];
        }
        let mut next = DVec3::ZERO;
        for i in (0..n).rev() {
            if self.kinematic[i] {
                next = DVec3::ZERO;
                w.dx[i] = next;
                continue;
            }
            let mut r = w.rhs[i];
            if i < last && !self.kinematic[i + 1] {
                // r_i - B_i dx_(i+1), B_i = -(a I + b n n^T)
                let (a, b, nr) = block(i);
                r += a * next + (b * nr.dot(next)) * nr;
            }
            next = w.pivot_inv[i].apply(r);
            w.dx[i] = next;
        }
    }
}
