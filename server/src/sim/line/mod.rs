//! The kite line (thesis ch. 4): nodes from the hand (node 0) to the far end, shared by the three
//! methods that can step it (Chain Shape Matching, XPBD, explicit mass-spring).
//!
//! ## How a line meets the bodies on it
//! A kite (or each sub-kite of a train, Fig. 7.7) sits on a line node. Each step the world hands the
//! line one [`BodyLink`] per attached kite, describing the kite's *predicted* attachment point and
//! its generalised inverse mass (translation and rotation). The line treats that node as a particle
//! with that direction-dependent inverse mass during its solve and reports back, per link, the
//! position-level impulse it applied (`positional_impulse`, kg m) and any explicit force (`force`, N,
//! for the thesis' end spring of eq. 4.11 and the explicit baseline). The world then moves the kite
//! by the impulse (translation `p / m`, rotation `I^-1 (r x p)`) and derives velocities from the
//! positions, so the coupling is implicit and stable for any kite-to-node mass ratio.
//!
//! The hand (node 0) is kinematic: the world sets where it is before each step.

use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

use super::wind::ambient::AmbientWind;

pub mod csm;
pub mod forces;
pub mod mass_spring;
pub mod strain_limit;
pub mod xpbd;

/// Which algorithm steps a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LineMethod {
    /// Chain Shape Matching with strain limiting (Rungjiratananon 2010; thesis ch. 4).
    Csm,
    /// XPBD distance constraints (Macklin 2016): a baseline.
    Xpbd,
    /// Explicit (symplectic Euler) mass-spring chain: the baseline that fails at large steps.
    MassSpring,
}

/// How the tension at the kite end is measured and applied.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum KiteEnd {
    /// The end segment is a constraint; tension is its multiplier (impulse / dt^2). Stable.
    Constraint,
    /// The thesis' eq. 4.11: an explicit spring of stiffness `k_n_per_m` between the last two
    /// nodes. Stable only for about dt < 2 sqrt(m_node / k).
    Spring { k_n_per_m: f32 },
}

/// Parameters of Chain Shape Matching (thesis table 7.2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CsmParams {
    /// w: chain region half-width, nodes (thesis: 3).
    pub half_width: usize,
    /// alpha: stiffness (thesis: 0.8), read as [`alpha_scaling`](Self::alpha_scaling) says.
    pub alpha: f32,
    /// beta: share of the linear transform in the goal (thesis: 0.9).
    pub beta: f32,
    /// Largest stretch a segment may keep after strain limiting (0.01 = 1 %).
    pub max_strain: f32,
    /// How strain limiting restores the segment lengths.
    pub strain_limiting: StrainLimiting,
    /// What `alpha` means at other steps and segment lengths than the reference's.
    pub alpha_scaling: AlphaScaling,
}

impl Default for CsmParams {
    fn default() -> Self {
        Self {
            half_width: 3,
            alpha: 0.8,
            beta: 0.9,
            max_strain: 0.0,
            strain_limiting: StrainLimiting::Direct,
            alpha_scaling: AlphaScaling::Bending,
        }
    }
}

/// Step of the reference at which `alpha` is the thesis' per-step constant, s: the server's
/// 60 Hz tick (the thesis names no step).
pub const CSM_REFERENCE_DT_S: f32 = 1.0 / 30.0;

/// Length of a chain region at the reference, m: the thesis' half-width w = 3 on its 0.1 m
/// segments (table 7.2).
pub const CSM_REFERENCE_REGION_M: f32 = 0.3;

/// How Chain Shape Matching's `alpha` depends on the step and the segment length (see the
/// [`csm`] module doc, "alpha and the step").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlphaScaling {
    /// The default: `alpha` is the thesis' constant at [`CSM_REFERENCE_DT_S`] on regions of
    /// [`CSM_REFERENCE_REGION_M`], and is scaled so that the line's bending stiffness per unit
    /// length (`alpha / dt^2` times the region length to the fourth) stays that of the
    /// reference: `alpha (dt / dt_ref)^2 (W_ref / (w l0))^4`, at most 1. The line then
    /// converges as the step shrinks and does not stiffen with coarser segments.
    Bending,
    /// The thesis' literal eq. 4.9: `alpha` per step whatever the step and the segment
    /// length, so the bending stiffness grows as `1 / dt^2` (kept to measure against).
    PerStep,
}

impl CsmParams {
    /// The alpha of eq. 4.9 for a step of `dt` s on segments of `segment_length_m`.
    pub fn alpha_at(&self, dt: f32, segment_length_m: f32) -> f32 {
        match self.alpha_scaling {
            AlphaScaling::PerStep => self.alpha,
            AlphaScaling::Bending => {
                let t = dt / CSM_REFERENCE_DT_S;
                let region = self.half_width.max(1) as f32 * segment_length_m;
                let r = CSM_REFERENCE_REGION_M / region;
                (self.alpha * t * t * (r * r) * (r * r)).min(1.0)
            }
        }
    }
}

/// The strain-limiting stage of Chain Shape Matching (see [`csm`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StrainLimiting {
    /// Projection of every stretched segment back to its limit at once, weighted by the nodes'
    /// (and bodies') inverse masses: a tridiagonal solve along the chain. The default: a kite's
    /// pull holds the whole line straight within the step, as a real line does.
    Direct,
    /// The thesis' Fig. 4.4: sweeps moving the far node of each stretched segment; kept to
    /// measure against (it cannot carry a kite's pull along a light line).
    Sweep,
}

/// Parameters of the XPBD line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct XpbdParams {
    /// Gauss-Seidel sweeps per sub-step.
    pub iterations: usize,
    /// Sub-steps per step.
    pub substeps: usize,
    /// Compliance of a segment, m/N (inverse stiffness per unit of strain times length); 0 rigid.
    pub compliance_m_per_n: f32,
}

impl Default for XpbdParams {
    fn default() -> Self {
        // One sweep per sub-step and many sub-steps (Macklin et al. 2019). Sag error (largest
        // strain) on the 20 m, 204-segment catenary at 60 Hz, asserted by
        // `xpbd_sag_error_over_sweeps_and_substeps` in tests/lines.rs: at 20 sweeps per step,
        // 20 in one step +147 % (20 %), 20 sub-steps of 1 +26 % (1.8 %); 25 sub-steps of 4 sweeps
        // +6.4 % (0.33 %: unconverged sweeps leave segments long), 100 of 1 +1.8 % (0.09 %),
        // 150 of 1 +0.8 % (0.04 %) for 1.5 times the constraint visits of 25 x 4. Under a kite
        // (`thesis-single-table`, 4 m of line, 1/100 s) 150 sub-steps leave the line 0.04, 0.11
        // and 0.32 % long at 8, 20 and 40 m/s, 50 sub-steps 0.16, 0.49 and 1.6 % (the sweeps'
        // stretch the long-range attachments take out is `T h^2 / m_node` per segment, see
        // `xpbd::step`; what stays is the line's zigzag across itself between the attachments).
        Self {
            iterations: 1,
            substeps: 150,
            compliance_m_per_n: 0.0,
        }
    }
}

/// Parameters of the explicit mass-spring line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MassSpringParams {
    /// Spring stiffness per segment, N/m.
    pub k_n_per_m: f32,
    /// Damping along the segment, N s/m.
    pub damping_n_s_per_m: f32,
}

impl Default for MassSpringParams {
    fn default() -> Self {
        Self {
            k_n_per_m: 250.0,
            damping_n_s_per_m: 0.05,
        }
    }
}

/// Everything that describes a line but its state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LineParams {
    pub method: LineMethod,
    /// Rest length of a segment, m (thesis: 0.1).
    pub segment_length_m: f32,
    /// Mass per metre, kg/m (real kite lines: 0.001 to 0.002).
    pub mass_per_length_kg_m: f32,
    /// Diameter for aerodynamic drag, m.
    pub diameter_m: f32,
    /// Drag coefficient of the line as a cylinder across the flow (about 1.1 to 1.2).
    pub drag_coefficient: f32,
    pub kite_end: KiteEnd,
    pub csm: CsmParams,
    pub xpbd: XpbdParams,
    pub mass_spring: MassSpringParams,
}

/// Air and gravity the line moves in.
pub struct LineEnv<'a> {
    pub gravity: Vec3,
    pub air_density_kg_m3: f32,
    pub wind: &'a AmbientWind,
    /// Simulated time, s (for gusts).
    pub time_s: f32,
    /// Height of the ground that line and tail nodes lie on (`sim::ground`), m; `None` for a
    /// rig hung in the air (the pinned and hanging lines of the line experiments, whose
    /// references are free catenaries and chains).
    pub ground_y_m: Option<f32>,
}

/// A rigid body attached at a line node, for one step (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyLink {
    /// Line node the body sits on.
    pub node: usize,
    /// Predicted world position of the attachment (bridle) point.
    pub position: Vec3,
    /// Velocity of that point.
    pub velocity: Vec3,
    /// 1 / body mass, 1/kg.
    pub inv_mass: f32,
    /// Inverse inertia tensor in world axes, about the centre of gravity.
    pub inv_inertia_world: Mat3,
    /// Attachment point minus centre of gravity, world axes, m.
    pub arm: Vec3,
    /// Output: sum of position-level impulses the line applied to the body this step, kg m.
    pub positional_impulse: Vec3,
    /// Output: explicit force on the body, N (end spring or explicit line), applied next step.
    pub force: Vec3,
    /// Output: magnitude of the line's pull on the body this step, N.
    pub tension_n: f32,
}

impl BodyLink {
    /// Generalised inverse mass of the body at its attachment point along unit direction `n`:
    /// `1/m + (r x n) . I^-1 (r x n)`.
    pub fn inv_mass_along(&self, n: Vec3) -> f32 {
        let rn = self.arm.cross(n);
        self.inv_mass + rn.dot(self.inv_inertia_world * rn)
    }
}

/// What holds the far end of a line when no kite sits there (line-only scenes and tests).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum LineEnd {
    /// Nothing: the last node is a line node like the others.
    Free,
    /// Pinned at a point.
    Fixed { position: [f32; 3] },
    /// A point mass hangs there, kg.
    Mass { mass_kg: f32 },
}

/// A line: state plus parameters. Node 0 is at the hand.
#[derive(Debug, Clone)]
pub struct Line {
    pub params: LineParams,
    pub positions: Vec<Vec3>,
    pub velocities: Vec<Vec3>,
    /// Node masses, kg (node 0, the hand, is kinematic whatever its mass).
    pub masses: Vec<f32>,
    /// Rest length of segment i (node i to i + 1), m. Segment 0 changes while reeling.
    pub rest_lengths: Vec<f32>,
    pub end: LineEnd,
    /// Tension at the hand, N (force the hand holds), filtered over about 0.1 s.
    pub tension_hand_n: f32,
    /// Tension at the far end, N (the kite end, or the fixed point).
    pub tension_end_n: f32,
    /// Tension of each segment at the last step, N, where the method estimates it (CSM: the
    /// least-squares string fit of the nodes' motion, `segment_tensions`, for a line with no
    /// body at its far end). Zero otherwise.
    pub segment_tensions_n: Vec<f32>,
    /// Impulse of each segment in the last step's strain limiting, kg m (CSM's direct
    /// projection: the warm start of the next step's multipliers; zero otherwise).
    pub segment_impulses_kg_m: Vec<f64>,
    /// How far the last step's strain limiting moved each node, m (CSM's direct projection: the
    /// next step's first guess; zero otherwise).
    pub projection_shift_m: Vec<Vec3>,
    /// CSM's direct projection: its last factored Newton matrix, reused by the next steps.
    pub projection_factors: strain_limit::direct::Factors,
}

impl Line {
    /// A straight line of `length_m` from `hand` towards `toward`, at rest.
    pub fn new(params: LineParams, hand: Vec3, toward: Vec3, length_m: f32, end: LineEnd) -> Self {
        assert!(length_m > 0.0, "line length must be positive");
        assert!(
            params.segment_length_m > 0.0,
            "segment length must be positive"
        );
        let dir = (toward - hand).try_normalize().unwrap_or(Vec3::X);
        let n_seg = (length_m / params.segment_length_m).round().max(1.0) as usize;
        let l0 = length_m / n_seg as f32;
        let positions: Vec<Vec3> = match end {
            LineEnd::Fixed { position } => {
                pinned_layout(hand, Vec3::from(position), length_m, n_seg)
            }
            _ => (0..=n_seg).map(|i| hand + dir * (l0 * i as f32)).collect(),
        };
        let mut line = Self {
            params,
            velocities: vec![Vec3::ZERO; positions.len()],
            masses: vec![0.0; positions.len()],
            positions,
            rest_lengths: vec![l0; n_seg],
            end,
            tension_hand_n: 0.0,
            tension_end_n: 0.0,
            segment_tensions_n: vec![0.0; n_seg],
            segment_impulses_kg_m: vec![0.0; n_seg],
            projection_shift_m: vec![Vec3::ZERO; n_seg + 1],
            projection_factors: Default::default(),
        };
        for i in 0..=n_seg {
            line.masses[i] = line.node_mass(i);
        }
        line
    }

    /// Rest length of the whole line, m.
    pub fn length_m(&self) -> f32 {
        self.rest_lengths.iter().sum()
    }

    /// Largest segment strain (|d| / l0 - 1) at present.
    pub fn max_strain(&self) -> f32 {
        self.positions
            .windows(2)
            .zip(&self.rest_lengths)
            .map(|(w, l0)| (w[1] - w[0]).length() / l0 - 1.0)
            .fold(f32::MIN, f32::max)
    }

    /// Steps the line by `dt` with the hand at `hand` and the given bodies attached.
    pub fn step(&mut self, dt: f32, env: &LineEnv, hand: Vec3, links: &mut [BodyLink]) {
        for l in links.iter_mut() {
            assert!(
                l.node < self.positions.len(),
                "body link on node {} of a {}-node line",
                l.node,
                self.positions.len()
            );
            l.positional_impulse = Vec3::ZERO;
            l.force = Vec3::ZERO;
            l.tension_n = 0.0;
        }
        match self.params.method {
            LineMethod::Xpbd => xpbd::step(self, dt, env, hand, links),
            LineMethod::Csm => csm::step(self, dt, env, hand, links),
            LineMethod::MassSpring => mass_spring::step_line(self, dt, env, hand, links),
        }
    }

    /// Reels the line out (`delta_m` > 0) or in (< 0) at the hand, adding or removing segments
    /// there so that segment 0 stays between half and one and a half segment lengths. Node
    /// masses follow the rest lengths (half of each adjacent segment's mass, plus a hanging end
    /// mass), so the line's mass stays `mass_per_length * length` plus the end mass.
    ///
    /// Returns how many nodes were inserted at the hand (negative: removed): a caller that keeps
    /// node indices (a [`BodyLink::node`]) must shift them by this amount.
    pub fn reel(&mut self, delta_m: f32) -> isize {
        self.reel_with_body(delta_m, None)
    }

    /// [`Line::reel`] for a line whose first body sits on node `first_body`: reeling in stops
    /// while that body has three nodes or fewer before it (the hand and two line nodes), so a
    /// kite is never reeled into the hand and no node carrying a body is merged away.
    ///
    /// The length is reeled in pieces of at most 0.4 rest lengths, each of which splits or
    /// merges at most one segment at the hand: with segments shorter than the reel's travel in
    /// one step (2 cm segments at 5 m/s and 60 Hz: 8 cm a step, four segments), the guard is
    /// checked before every merge, not once per step.
    pub fn reel_with_body(&mut self, delta_m: f32, first_body: Option<usize>) -> isize {
        assert!(delta_m.is_finite(), "reel by a non-finite length");
        let piece = 0.4 * self.params.segment_length_m;
        // reeling in beyond the shortest line changes nothing: bound the pieces' count
        let mut left = delta_m.max(0.5 * self.params.segment_length_m - self.length_m());
        let mut shift = 0isize;
        while left != 0.0 {
            let d = left.clamp(-piece, piece);
            if d < 0.0 && first_body.is_some_and(|b| b as isize + shift <= 3) {
                break;
            }
            shift += self.reel_piece(d);
            left -= d;
        }
        shift
    }

    /// One piece of a reel (|delta_m| at most 0.4 rest lengths, or any length on a line without
    /// a body): split or merge segments at the hand.
    fn reel_piece(&mut self, delta_m: f32) -> isize {
        let l0 = self.params.segment_length_m;
        // the shortest line kept: one segment of half a rest length
        let min_total = 0.5 * l0;
        let total = self.length_m();
        let delta_m = delta_m.max(min_total - total);
        let mut shift = 0isize;
        self.rest_lengths[0] += delta_m;
        // split the first segment while it is too long: the new node sits on segment 0, l0 from
        // node 1, so the far part of the line keeps its rest shape
        while self.rest_lengths[0] > 1.5 * l0 {
            let a = self.positions[0];
            let b = self.positions[1];
            let total = self.rest_lengths[0];
            let frac = (total - l0) / total;
            let p = a + (b - a) * frac;
            let v = self.velocities[0] + (self.velocities[1] - self.velocities[0]) * frac;
            self.positions.insert(1, p);
            self.velocities.insert(1, v);
            self.masses.insert(1, 0.0);
            self.rest_lengths[0] = l0;
            self.rest_lengths.insert(0, total - l0);
            let t = self.segment_tensions_n[0];
            self.segment_tensions_n.insert(0, t);
            let p = self.segment_impulses_kg_m[0];
            self.segment_impulses_kg_m.insert(0, p);
            let d = self.projection_shift_m[1];
            self.projection_shift_m.insert(1, d);
            shift += 1;
        }
        // merge the first segment into the second while it is too short
        while self.rest_lengths[0] < 0.5 * l0 && self.rest_lengths.len() > 1 {
            let short = self.rest_lengths.remove(0);
            self.segment_tensions_n.remove(0);
            self.segment_impulses_kg_m.remove(0);
            self.projection_shift_m.remove(1);
            self.rest_lengths[0] += short;
            self.positions.remove(1);
            self.velocities.remove(1);
            self.masses.remove(1);
            shift -= 1;
        }
        let touched = (shift.unsigned_abs() + 2).min(self.positions.len() - 1);
        for i in 0..=touched {
            self.masses[i] = self.node_mass(i);
        }
        let last = self.positions.len() - 1;
        self.masses[last] = self.node_mass(last);
        shift
    }

    /// Mass of node `i` from the rest lengths: half of each adjacent segment, plus the hanging
    /// end mass on the last node, kg.
    pub fn node_mass(&self, i: usize) -> f32 {
        let n = self.positions.len();
        let left = if i > 0 { self.rest_lengths[i - 1] } else { 0.0 };
        let right = if i + 1 < n { self.rest_lengths[i] } else { 0.0 };
        let mut m = 0.5 * self.params.mass_per_length_kg_m * (left + right);
        if i == n - 1 {
            if let LineEnd::Mass { mass_kg } = self.end {
                m += mass_kg;
            }
        }
        m
    }

    /// Total mass of the line's nodes (with a hanging end mass), kg.
    pub fn total_mass_kg(&self) -> f32 {
        self.masses.iter().sum()
    }

    /// Blends a new hand tension sample into `tension_hand_n` with a 0.1 s time constant: the
    /// per-step estimate carries the line's node jitter, the filter keeps the physics.
    pub(crate) fn filter_hand_tension(&mut self, sample_n: f32, dt: f32) {
        let k = dt / (HAND_TENSION_FILTER_S + dt);
        self.tension_hand_n += k * (sample_n.max(0.0) - self.tension_hand_n);
    }
}

/// Nodes of a line pinned at `hand` and `end`: two straight legs of half the length meeting below
/// the chord (in the vertical plane through it), or the straight chord when the line is too short
/// to sag, at equal arc-length spacing.
fn pinned_layout(hand: Vec3, end: Vec3, length_m: f32, n_seg: usize) -> Vec<Vec3> {
    let chord = end - hand;
    let c = chord.length();
    let half = 0.5 * length_m;
    let depth = (half * half - 0.25 * c * c).max(0.0).sqrt();
    // downward direction perpendicular to the chord, in the vertical plane through it
    let t = chord.try_normalize().unwrap_or(Vec3::X);
    let down = (Vec3::NEG_Y - t * Vec3::NEG_Y.dot(t))
        .try_normalize()
        .unwrap_or(Vec3::NEG_Z);
    let apex = hand + 0.5 * chord + depth * down;
    (0..=n_seg)
        .map(|i| {
            let u = i as f32 / n_seg as f32;
            if c >= length_m {
                hand + chord * u
            } else if u <= 0.5 {
                hand + (apex - hand) * (2.0 * u)
            } else {
                apex + (end - apex) * (2.0 * u - 1.0)
            }
        })
        .collect()
}

/// Time constant of the hand tension's low-pass filter, s.
const HAND_TENSION_FILTER_S: f32 = 0.1;

/// Segment tensions (N, segment `i` joins node `i` to `i + 1`) that best explain the motion of the
/// free nodes: least squares over the free nodes of `m_i a_i - f_i = T_i d_i - T_(i-1) d_(i-1)`
/// (Newton's law for a string node, `d` the unit segment directions). The normal equations are
/// tridiagonal and solved in O(n). Exact in statics for a string; for a method whose internal
/// forces are not pure tension (shape matching) it is the best string fit of its motion.
/// `residual[i]` is `m_i a_i - f_i`; `free[i]` says whether node `i` is a free line node
/// (not the hand, a fixed point or a body).
pub fn segment_tensions(positions: &[Vec3], residual: &[Vec3], free: &[bool]) -> Vec<f32> {
    let mut t = Vec::new();
    segment_tensions_into(
        positions,
        residual,
        free,
        &mut SegmentTensionScratch::default(),
        &mut t,
    );
    t
}

/// Working arrays of [`segment_tensions_into`].
#[derive(Debug, Default)]
pub struct SegmentTensionScratch {
    d: Vec<Vec3>,
    diag: Vec<f32>,
    upper: Vec<f32>,
    rhs: Vec<f32>,
}

/// [`segment_tensions`] into `t`, with working arrays that are kept from call to call.
pub fn segment_tensions_into(
    positions: &[Vec3],
    residual: &[Vec3],
    free: &[bool],
    scratch: &mut SegmentTensionScratch,
    t: &mut Vec<f32>,
) {
    let n = positions.len();
    assert!(
        residual.len() == n && free.len() == n,
        "segment_tensions: lengths differ"
    );
    let m = n - 1;
    let SegmentTensionScratch {
        d,
        diag,
        upper,
        rhs,
    } = scratch;
    for v in [&mut *diag, &mut *upper, &mut *rhs] {
        v.clear();
        v.resize(m, 0.0);
    }
    d.clear();
    d.resize(m, Vec3::ZERO);
    for (dj, w) in d.iter_mut().zip(positions.windows(2)) {
        *dj = (w[1] - w[0]).normalize_or_zero();
    }
    let fr = |i: usize| if free[i] { 1.0f32 } else { 0.0 };
    // rows j = 0..m: diag, upper (coefficient of T_(j+1), and of T_j in row j + 1: the normal
    // equations are symmetric), rhs
    for j in 0..m {
        // a tiny ridge keeps a segment with no free node beside it at zero tension
        diag[j] = fr(j) + fr(j + 1) + 1e-6;
        if j + 1 < m {
            upper[j] = -fr(j + 1) * d[j].dot(d[j + 1]);
        }
        rhs[j] = fr(j) * d[j].dot(residual[j]) - fr(j + 1) * d[j].dot(residual[j + 1]);
    }
    // Thomas algorithm
    for j in 1..m {
        let w = upper[j - 1] / diag[j - 1];
        diag[j] -= w * upper[j - 1];
        rhs[j] -= w * rhs[j - 1];
    }
    t.clear();
    t.resize(m, 0.0);
    t[m - 1] = rhs[m - 1] / diag[m - 1];
    for j in (0..m - 1).rev() {
        t[j] = (rhs[j] - upper[j] * t[j + 1]) / diag[j];
    }
}
