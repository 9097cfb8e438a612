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
//! `bench-single-100` (100 segments of 0.3 m, table aerodynamics, 60 Hz) 1193 of 1200 steps
//! converge in one chord step, and the line's stage fell from 0.42M to about 0.1M instructions
//! per world step. Where it does not converge within a few steps (a slack line pulled tight,
//! the train's slack stretches between its kites, the first step) the augmented Lagrangian
//! below solves the same problem from the same start. Both stop at the same tolerances, and
//! the problem is convex with one minimiser, so which of them solved a step changes nothing
//! but its cost.
//!
//! The augmented Lagrangian (one multiplier `lambda_s` per segment, kg m, the impulse the segment
//! applies) with Newton steps on `1/2 |x - x~|_M^2 + sum_s psi_s`,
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

use glam::{DMat3, DVec3};

use super::line::{BodyLink, Line};
use super::string_csm::NodeKind;

mod kkt;

pub use kkt::Factors;

/// Newton steps at most.
const MAX_ITERATIONS: usize = 60;

/// The projection has converged when no segment exceeds its limit by more than this fraction
/// of a segment length (a strain of 1e-4, a hundredth of the 1 % allowed) and the last Newton
/// step moved no node further than [`MOVE_FRACTION`] times that.
pub(crate) const CONVERGED_FRACTION: f64 = 1e-4;

/// See [`CONVERGED_FRACTION`]: a step of 3e-4 m on 0.3 m segments, for the augmented
/// Lagrangian. (At one tolerance its Newton steps do not finish in the few the kite's line
/// needs: measured 1.69M instructions per world step on `bench-single-100` against 0.42M,
/// flight elevations within 0.02 degrees.)
const MOVE_FRACTION: f64 = 10.0;

/// The fast path's stop: its last Newton step moved no node further than this many tolerances,
/// nor further than a hundredth of the projection's largest move (see `kkt`).
const KKT_MOVE_FRACTION: f64 = 10.0;

/// `k` of the augmented Lagrangian over the heaviest line node's mass: large enough that a
/// multiplier update removes most of the constraint error on a 300-node line between a hand
/// and a heavy kite (`sigma_min(J M^-1 J^T)` about `(pi / n)^2 / m`), small enough that the
/// 3 x 3 blocks stay well conditioned in f64.
const PENALTY: f64 = 1e6;

/// A slack segment within this fraction of its limit is stiff along itself in the Newton
/// step's matrix (not in the merit function): otherwise a stretched segment beside it is
/// brought back by stretching it, and the stretch walks along the line one Newton step per
/// segment.
const TAUT_FRACTION: f64 = 0.02;

/// Largest move of a node in one Newton step, in segment lengths.
const STEP_LIMIT: f64 = 0.5;

/// A symmetric 3 x 3 matrix.
#[derive(Debug, Clone, Copy, Default)]
struct Sym3 {
    xx: f64,
    yy: f64,
    zz: f64,
    xy: f64,
    xz: f64,
    yz: f64,
}

impl Sym3 {
    fn iso(a: f64) -> Self {
        Self {
            xx: a,
            yy: a,
            zz: a,
            ..Default::default()
        }
    }

    fn from_mat(m: DMat3) -> Self {
        Self {
            xx: m.x_axis.x,
            yy: m.y_axis.y,
            zz: m.z_axis.z,
            xy: 0.5 * (m.y_axis.x + m.x_axis.y),
            xz: 0.5 * (m.z_axis.x + m.x_axis.z),
            yz: 0.5 * (m.z_axis.y + m.y_axis.z),
        }
    }

    /// `self += a I + b n n^T`.
    #[inline(always)]
    fn add_iso_rank1(&mut self, a: f64, b: f64, n: DVec3) {
        self.xx += a + b * n.x * n.x;
        self.yy += a + b * n.y * n.y;
        self.zz += a + b * n.z * n.z;
        self.xy += b * n.x * n.y;
        self.xz += b * n.x * n.z;
        self.yz += b * n.y * n.z;
    }

    #[inline(always)]
    fn sub(&mut self, o: &Sym3) {
        self.xx -= o.xx;
        self.yy -= o.yy;
        self.zz -= o.zz;
        self.xy -= o.xy;
        self.xz -= o.xz;
        self.yz -= o.yz;
    }

    #[inline(always)]
    fn apply(&self, p: DVec3) -> DVec3 {
        DVec3::new(
            self.xx * p.x + self.xy * p.y + self.xz * p.z,
            self.xy * p.x + self.yy * p.y + self.yz * p.z,
            self.xz * p.x + self.yz * p.y + self.zz * p.z,
        )
    }

    /// The inverse (adjugate over determinant) of a positive definite matrix.
    #[inline(always)]
    fn inverse(&self) -> Sym3 {
        let c_xx = self.yy * self.zz - self.yz * self.yz;
        let c_xy = self.xz * self.yz - self.xy * self.zz;
        let c_xz = self.xy * self.yz - self.xz * self.yy;
        let det = self.xx * c_xx + self.xy * c_xy + self.xz * c_xz;
        let inv = 1.0 / det;
        Sym3 {
            xx: c_xx * inv,
            yy: (self.xx * self.zz - self.xz * self.xz) * inv,
            zz: (self.xx * self.yy - self.xy * self.xy) * inv,
            xy: c_xy * inv,
            xz: c_xz * inv,
            yz: (self.xy * self.xz - self.xx * self.yz) * inv,
        }
    }

    /// `P self P` with `P = I - n n^T`, given `u = self n` and `nu = n . u`.
    #[inline(always)]
    fn project_out(&self, n: DVec3, u: DVec3, nu: f64) -> Sym3 {
        Sym3 {
            xx: self.xx - 2.0 * n.x * u.x + nu * n.x * n.x,
            yy: self.yy - 2.0 * n.y * u.y + nu * n.y * n.y,
            zz: self.zz - 2.0 * n.z * u.z + nu * n.z * n.z,
            xy: self.xy - n.x * u.y - u.x * n.y + nu * n.x * n.y,
            xz: self.xz - n.x * u.z - u.x * n.z + nu * n.x * n.z,
            yz: self.yz - n.y * u.z - u.y * n.z + nu * n.y * n.z,
        }
    }

    #[inline(always)]
    fn scaled(&self, f: f64) -> Sym3 {
        Sym3 {
            xx: f * self.xx,
            yy: f * self.yy,
            zz: f * self.zz,
            xy: f * self.xy,
            xz: f * self.xz,
            yz: f * self.yz,
        }
    }

    /// `self += f z z^T`.
    #[inline(always)]
    fn add_outer(&mut self, z: DVec3, f: f64) {
        self.add_iso_rank1(0.0, f, z);
    }

    /// `(a I + b n n^T) self (a I + b n n^T)`.
    #[inline(always)]
    fn sandwich(&self, a: f64, b: f64, n: DVec3) -> Sym3 {
        let u = self.apply(n);
        let nun = n.dot(u);
        let (aa, ab, bb) = (a * a, a * b, b * b * nun);
        Sym3 {
            xx: aa * self.xx + ab * 2.0 * n.x * u.x + bb * n.x * n.x,
            yy: aa * self.yy + ab * 2.0 * n.y * u.y + bb * n.y * n.y,
            zz: aa * self.zz + ab * 2.0 * n.z * u.z + bb * n.z * n.z,
            xy: aa * self.xy + ab * (n.x * u.y + u.x * n.y) + bb * n.x * n.y,
            xz: aa * self.xz + ab * (n.x * u.z + u.x * n.z) + bb * n.x * n.z,
            yz: aa * self.yz + ab * (n.y * u.z + u.y * n.z) + bb * n.y * n.z,
        }
    }
}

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
    /// Trial positions of the line search.
    xt: Vec<DVec3>,
    /// Mass of each node (a body's generalised one), kg; unused for kinematic nodes.
    mass: Vec<Sym3>,
    kinematic: Vec<bool>,
    body: Vec<bool>,
    lambda: Vec<f64>,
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
    /// The warm multipliers, kept for a fall-back from the fast path.
    lambda_warm: Vec<f64>,
    kkt: kkt::KktScratch,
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
    k: f64,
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

/// Per-node arrays of a Newton step.
struct Work<'a> {
    /// Per segment: `a` and `b` of its Hessian block `a I + b n n^T`.
    blocks: &'a mut [(f64, f64)],
    dx: &'a mut [DVec3],
    g: &'a mut [DVec3],
    pivot_inv: &'a mut [Sym3],
    rhs: &'a mut [DVec3],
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
    w: &mut ProjectionScratch,
) -> Option<usize> {
    let n = line.positions.len();
    if last == 0 || n < 2 {
        return Some(0);
    }
    let max_strain = line.params.csm.max_strain.max(0.0) as f64;
    let tol = CONVERGED_FRACTION * line.params.segment_length_m as f64;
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
    let k = PENALTY * heaviest;
    // warm start: the multipliers of the step before (same dt), where the line kept its nodes
    let lambda = sized(&mut w.lambda, last);
    if line.segment_impulses_kg_m.len() >= last {
        lambda.copy_from_slice(&line.segment_impulses_kg_m[..last]);
    } else {
        lambda.fill(0.0);
    }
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
    let (x, xt, lambda) = (&mut w.x, &mut w.xt, &mut w.lambda);
    let (seg, seg_t) = (&mut w.seg, &mut w.seg_t);
    let prob = Problem {
        x0: &w.x0,
        mass,
        kinematic,
        body,
        l_max,
        max_strain,
        k,
    };

    w.lambda_warm.clone_from(lambda);
    let shift = &line.projection_shift_m;
    let guess = (shift.len() == n).then_some(&shift[..]);
    let fast = kkt::solve(
        &prob,
        x,
        lambda,
        guess,
        &mut line.projection_factors,
        tol,
        KKT_MOVE_FRACTION * tol,
        step_limit,
        &mut w.kkt,
    );
    let mut steps = 0;
    let mut phi = 0.0;
    if fast.is_none() {
        xt.clone_from(&w.x0);
        x.copy_from_slice(&w.x0);
        lambda.copy_from_slice(&w.lambda_warm);
        phi = prob.evaluate(x, lambda, seg);
    }
    while fast.is_none() && steps < MAX_ITERATIONS {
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
        std::mem::swap(x, xt);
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
    if line.projection_shift_m.len() == n {
        for (d, (xi, x0)) in line.projection_shift_m.iter_mut().zip(x.iter().zip(&w.x0)) {
            *d = (*xi - *x0).as_vec3();
        }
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
    Some(fast.unwrap_or(steps))
}
