//! The projection's fast path: Newton's method on its optimality (KKT) conditions, with the
//! multipliers as unknowns beside the positions.
//!
//! For the pulling (active) segments `A` the projection's solution satisfies
//! `M (x - x~) + J^T lambda = 0` and `C_A(x) = 0` (`J` the segments' length gradients, rows
//! `-n_s` at node `s` and `n_s` at `s + 1`), with `lambda_A >= 0` and the other segments within
//! their limits. One Newton step solves
//!
//! `[M + G, J^T; J, 0] [dx; dlambda] = -[M (x - x~) + J^T lambda; C]`,
//!
//! `G = sum_s lambda_s / len_s (I - n_s n_s^T)` coupling the two nodes of each segment (the
//! Hessian of `lambda C`, the geometric stiffness). Ordering the unknowns
//! `(dlambda_(i-1), dx_i)` node by node makes the matrix block tridiagonal with 4 x 4 blocks,
//! solved in O(n) by block elimination from the hand. Every pivot is invertible: its 3 x 3 part
//! is positive definite and its multiplier part has a negative Schur complement (the matrix is
//! a saddle point one with a positive definite `M + G`).
//!
//! Near the solution the steps converge quadratically. They start from the last step's
//! multipliers and projection move ([`Start::Shifted`]) and, while the line has changed little,
//! with the last step's factored matrix ([`Factors`], chord steps: a forward and a backward
//! substitution, no factoring); on `bench-single-100` a kite line at 60 Hz then needs one step,
//! where the augmented Lagrangian needed about five Newton steps (its multiplier updates
//! converge only linearly). The solution is the same (the projection is a convex problem with
//! one minimiser), so this path only decides how fast it is found; when it does not converge
//! within [`MAX_STEPS`] (a slack segment pulled tight, a node moved far, a reel) the caller
//! falls back to the augmented Lagrangian and then polishes its result from [`Start::Here`].

use glam::{DVec3, Vec3};

use super::{sized, Problem, Sym3};

/// Newton steps (exact and chord) before the fast path gives up.
const MAX_STEPS: usize = 8;

/// A step that moved a node further than this fraction of the step limit (half a segment)
/// is followed by a fresh Newton step, not a chord step.
const CHORD_STEP_LIMIT: f64 = 0.02;

/// After one exact Newton step the next ones reuse its factors (chord steps, a third of the
/// cost) while each moves the nodes less than this fraction of the step before.
const CHORD_CONTRACTION: f64 = 0.1;

/// The stop: the last Newton step moved no node further than this many tolerances...
pub(super) const MOVE_FRACTION: f64 = 10.0;

/// ... nor further than this fraction of the projection's largest move...
const MOVE_RELATIVE: f64 = 0.01;

/// ... but this many tolerances will always do.
const MOVE_FLOOR: f64 = 0.1;

/// A segment, kept at its far node: `seg[i]` joins nodes `i - 1` and `i` (`seg[0]` and the
/// ones past the limited segments are inactive sentinels).
#[derive(Default, Clone, Copy)]
struct Seg {
    /// Unit direction from node `i - 1` to `i`, at the positions last evaluated.
    nrm: DVec3,
    inv_len: f64,
    /// `C = len - l_max`, m.
    c: f64,
    /// The multiplier, kg m (0 when inactive).
    lam: f64,
    /// Pulling: its constraint is an equation of the Newton step.
    active: bool,
    /// Whether it can be active at all (one of its nodes is not kinematic).
    movable: bool,
}

/// Per-node factors of one elimination: the pivot `S_i = [s, w^T; w, K']` of the unknowns
/// `(dlambda_(i-1), dx_i)` after the nodes before it are eliminated, and the segment before the
/// node as the matrix saw it.
#[derive(Debug, Default, Clone, Copy)]
struct Factor {
    /// `K'^-1`.
    kinv: Sym3,
    /// The position part of `S_i^-1`, `E_i = K'^-1 + z z^T / sigma`, `sigma` below.
    e: Sym3,
    /// `K'^-1 w` (zero without a multiplier unknown before the node).
    z: DVec3,
    /// `1 / (s - w^T K'^-1 w)`, the inverse of the multiplier's Schur complement (negative; 0
    /// without a multiplier).
    inv_sigma: f64,
    /// The direction and the geometric stiffness `a` (of `a (I - n n^T)`, kg) of the segment
    /// before the node.
    nrm: DVec3,
    stiff: f64,
    /// Whether the segment before was active, and the node kinematic, when factored.
    active: bool,
    kinematic: bool,
}

/// A line's last factored Newton matrix, kept with the line: the next step's chord steps reuse
/// it while the line's directions and pulls are close to the ones it was made with, which in
/// steady flight saves the factoring (the larger half of a Newton step's cost). It decides only
/// how fast the projection converges, not to what.
#[derive(Debug, Default, Clone)]
pub struct Factors(Vec<Factor>);

/// The kept factors are reused while no active segment's geometric stiffness differs by more
/// than this fraction from the one they were made with...
const REUSE_STIFFNESS: f64 = 0.1;

/// ... and no segment has turned by more than this angle (its cosine), about 0.05 rad. (The
/// chord steps' contraction is of the order of the matrix's relative change.)
const REUSE_COS: f64 = 0.99875;

/// Working arrays of the fast path.
#[derive(Default)]
pub(super) struct KktScratch {
    seg: Vec<Seg>,
    /// The forward-eliminated solution, multiplier and position parts.
    y_lambda: Vec<f64>,
    y_x: Vec<DVec3>,
}

/// Where the Newton steps start.
#[derive(Clone, Copy)]
pub(super) enum Start<'a> {
    /// Every node moved by the last step's projection move (zero for a kinematic node): in
    /// steady flight the projection repeats itself (the kite's predicted move of some
    /// centimetres against its line, the line's weight and drag), so Newton starts near the
    /// solution; a bad guess costs a large first step, which sends the projection to the
    /// fall-back.
    Shifted(&'a [Vec3]),
    /// Where `x` is (a solution of the fall-back, to be polished).
    Here,
}

/// Solves the projection from `x` (the positions after eq. 4.10) and the warm multipliers
/// `lambda`, writing the solution into both. Returns the Newton steps taken, or `None` (with
/// `x` and `lambda` in an unspecified state) when it did not converge.
///
/// Converged: every active segment within the tolerance (`prob.tol`) of its limit, every other
/// one no longer than its limit plus the tolerance, no pulling multiplier negative, and the
/// last Newton step moved no node further than [`MOVE_FRACTION`] tolerances nor than
/// [`MOVE_RELATIVE`] of the projection's largest move (but [`MOVE_FLOOR`] tolerances will do).
/// What remains is of the order of that step squared over a segment length after an exact
/// step, and of that step times the matrix's relative change after a chord step.
pub(super) fn solve(
    prob: &Problem,
    x: &mut [DVec3],
    lambda: &mut [f64],
    start: Start,
    factors: &mut Factors,
    w: &mut KktScratch,
) -> Option<usize> {
    let (tol, step_limit) = (prob.tol, prob.step_limit);
    let move_tol = MOVE_FRACTION * tol;
    let n = x.len();
    let last = prob.l_max.len();
    assert!(last < n && prob.x0.len() == n && prob.kinematic.len() == n);
    let seg = sized(&mut w.seg, n + 1);
    let y_lambda = sized(&mut w.y_lambda, n);
    let y_x = sized(&mut w.y_x, n);
    if let Start::Shifted(shift) = start {
        for (xi, d) in x.iter_mut().zip(shift) {
            *xi += d.as_dvec3();
        }
    }
    // the segments at the first guess, the active set to start from, and whether the kept
    // factors fit them
    let factor = &mut factors.0;
    let mut reusable = factor.len() == n;
    for (i, sg) in seg.iter_mut().enumerate() {
        *sg = Seg::default();
        if i >= 1 && i <= last {
            sg.movable = !(prob.kinematic[i - 1] && prob.kinematic[i]);
            eval_seg(prob, x, sg, i);
            // a nearly taut segment starts active too: otherwise a stretched neighbour is
            // brought back by stretching it, one Newton step per segment
            let taut = sg.c > -super::TAUT_FRACTION * prob.l_max[i - 1] as f64;
            let lam = lambda[i - 1].max(0.0);
            sg.active = sg.movable && (lam > 0.0 || taut);
            sg.lam = if sg.active { lam } else { 0.0 };
        }
        if reusable && i < n {
            reusable = fits(&factor[i], sg, prob.kinematic[i]);
        }
    }
    let mut refactor = !reusable;
    if refactor {
        sized(factor, n);
    }
    let mut moved = f64::INFINITY;
    let mut changed = false;
    for steps in 1..=MAX_STEPS {
        if changed || refactor {
            factor_matrix(prob, seg, factor);
        }
        let before = moved;
        let out = step(prob, x, seg, factor, y_lambda, y_x, tol);
        moved = out.moved;
        if !moved.is_finite() || moved > step_limit {
            return None;
        }
        // A fresh matrix next time after a large step (the directions have turned: a chord
        // step would diverge) or after a chord step that did not contract well.
        let fresh = changed || refactor;
        refactor =
            moved > CHORD_STEP_LIMIT * step_limit || (!fresh && moved > CHORD_CONTRACTION * before);
        changed = out.changed;
        // the last step small against the tolerance and against the projection's whole move
        // (at small dt a line moves by less than the tolerance in a step, so an absolute stop
        // alone would end the projection before its work is done)
        let small = move_tol
            .min(MOVE_RELATIVE * out.shifted)
            .max(MOVE_FLOOR * tol);
        if !changed && out.worst <= tol && moved <= small {
            for (l, sg) in lambda.iter_mut().zip(&seg[1..]) {
                *l = sg.lam;
            }
            return Some(steps);
        }
    }
    None
}

/// What a step left: its largest move of a node (m), the largest constraint error of an active
/// segment at the new positions (m), and whether the active set changed there.
struct StepOutcome {
    moved: f64,
    /// The largest distance of a node from its position before the projection, m.
    shifted: f64,
    worst: f64,
    changed: bool,
}

#[inline(always)]
fn eval_seg(prob: &Problem, x: &[DVec3], sg: &mut Seg, i: usize) {
    if !sg.movable {
        return;
    }
    let d = x[i] - x[i - 1];
    let len = d.length();
    let inv_len = 1.0 / len.max(1e-12);
    sg.nrm = d * inv_len;
    sg.inv_len = inv_len;
    sg.c = len - (1.0 + prob.max_strain) * prob.l_max[i - 1] as f64;
}

/// Whether the kept factor of a node fits the segment before it and the node's kind: the same
/// activity, and for an active segment a geometric stiffness and a direction close to the
/// present ones.
#[inline(always)]
fn fits(f: &Factor, sb: &Seg, kinematic: bool) -> bool {
    f.kinematic == kinematic
        && f.active == sb.active
        && (!sb.active
            || ((sb.lam * sb.inv_len - f.stiff).abs() <= REUSE_STIFFNESS * f.stiff
                && sb.nrm.dot(f.nrm) >= REUSE_COS))
}

/// Factors the KKT matrix at the segments last evaluated (module doc): the pivots' inverses,
/// node by node from the hand.
fn factor_matrix(prob: &Problem, seg: &[Seg], factor: &mut [Factor]) {
    let mut prev_e = Sym3::default();
    for (i, f) in factor.iter_mut().enumerate() {
        let (sb, sa) = (&seg[i], &seg[i + 1]);
        *f = Factor::default();
        // geometric stiffness: a pull only (a push would make M + G indefinite; the active set
        // drops such a segment next step)
        let a = if sb.active {
            sb.lam.max(0.0) * sb.inv_len
        } else {
            0.0
        };
        f.nrm = sb.nrm;
        f.stiff = a;
        f.active = sb.active;
        f.kinematic = prob.kinematic[i];
        if prob.kinematic[i] {
            if sb.active {
                // the multiplier alone: its pivot is -n^T E n
                f.inv_sigma = -1.0 / sb.nrm.dot(prev_e.apply(sb.nrm));
            }
            prev_e = Sym3::default();
            continue;
        }
        // K = M + G of both segments
        let mut k = prob.mass[i];
        if sa.active {
            let a_after = sa.lam.max(0.0) * sa.inv_len;
            k.add_iso_rank1(a_after, -a_after, sa.nrm);
        }
        if sb.active {
            let nr = sb.nrm;
            k.add_iso_rank1(a, -a, nr);
            let u = prev_e.apply(nr);
            let nu = nr.dot(u);
            // K' = K - a^2 P E P, w = n - a P u (P = I - n n^T)
            k.sub(&prev_e.project_out(nr, u, nu).scaled(a * a));
            let wv = nr - a * (u - nu * nr);
            let kinv = k.inverse();
            let z = kinv.apply(wv);
            let sigma = -nu - wv.dot(z);
            f.kinv = kinv;
            f.z = z;
            f.inv_sigma = 1.0 / sigma;
            f.e = kinv;
            f.e.add_outer(z, f.inv_sigma);
        } else {
            f.kinv = k.inverse();
            f.e = f.kinv;
        }
        prev_e = f.e;
    }
}

/// One step with the matrix last factored, for the residuals at `x` (the segments last
/// evaluated there): the exact Newton step right after [`factor_matrix`], a chord step (the
/// older matrix, the new residuals) otherwise. Moves `x` and the multipliers, evaluates the
/// segments at the new positions and updates the active set there: a pulling segment that
/// pushes leaves it, a slack one stretched past `tol` joins it.
fn step(
    prob: &Problem,
    x: &mut [DVec3],
    seg: &mut [Seg],
    factor: &[Factor],
    y_lambda: &mut [f64],
    y_x: &mut [DVec3],
    tol: f64,
) -> StepOutcome {
    let n = x.len();
    let mut prev_y = DVec3::ZERO;
    for i in 0..n {
        let (sb, sa) = (&seg[i], &seg[i + 1]);
        let f = &factor[i];
        // the constraint's row: -C, less what the elimination carried from node i - 1
        let beta = -sb.c + f.nrm.dot(prev_y);
        if prob.kinematic[i] {
            y_lambda[i] = if sb.active { beta * f.inv_sigma } else { 0.0 };
            y_x[i] = DVec3::ZERO;
            prev_y = DVec3::ZERO;
            continue;
        }
        // the node's row: -r, r = M (x - x~) + J^T lambda at the current directions
        let r = prob.mass_times(i, x[i] - prob.x0[i]) + sb.lam * sb.nrm - sa.lam * sa.nrm;
        let y = if sb.active {
            let nr = f.nrm;
            let c = f.stiff * (prev_y - nr.dot(prev_y) * nr) - r;
            let yl = (beta - f.z.dot(c)) * f.inv_sigma;
            y_lambda[i] = yl;
            f.kinv.apply(c) - yl * f.z
        } else {
            f.kinv.apply(-r)
        };
        y_x[i] = y;
        prev_y = y;
    }
    // back substitution, u_i = y_i + S_i^-1 [0; q] with q = n_i dlambda_i + a_i P_i dx_(i+1);
    // once node i has moved, segment i + 1 (nodes i and i + 1) is at its new positions
    let mut q = DVec3::ZERO;
    let mut out = StepOutcome {
        moved: 0.0,
        shifted: 0.0,
        worst: 0.0,
        changed: false,
    };
    for i in (0..n).rev() {
        let f = &factor[i];
        let (dx, dl) = if prob.kinematic[i] {
            (DVec3::ZERO, y_lambda[i])
        } else {
            (
                y_x[i] + f.e.apply(q),
                y_lambda[i] - f.z.dot(q) * f.inv_sigma,
            )
        };
        x[i] += dx;
        out.moved = out.moved.max(dx.length_squared());
        out.shifted = out.shifted.max((x[i] - prob.x0[i]).length_squared());
        let sb = &mut seg[i];
        q = if sb.active {
            sb.lam += dl;
            dl * f.nrm + f.stiff * (dx - f.nrm.dot(dx) * f.nrm)
        } else {
            DVec3::ZERO
        };
        let sa = &mut seg[i + 1];
        if sa.movable {
            eval_seg(prob, x, sa, i + 1);
            if sa.active {
                out.worst = out.worst.max(sa.c.abs());
                if sa.lam < 0.0 {
                    sa.active = false;
                    sa.lam = 0.0;
                    out.changed = true;
                }
            } else if sa.c > tol {
                sa.active = true;
                out.changed = true;
            }
        }
    }
    out.moved = out.moved.sqrt();
    out.shifted = out.shifted.sqrt();
    out
}
