//! Containment (after rapier's quarantine): at the end of each step every kite and every line is
//! checked; one whose state is non-finite, or finite but physically impossible, is reset to its
//! launch pose by the world, which records a [`super::world::SimEvent`] naming the cause, the
//! kite (or the line, when it has no kite) and the figures. Nothing else in the world is touched,
//! so one blown-up kite never poisons the others. The checks only observe: a healthy world's
//! state is the same, bit for bit, with or without them.
//!
//! ## Non-finite state
//! Every step looks at every line node, so the check is one multiply-add per number and a single
//! test at the end ([`all_finite`]): `x * 0` is `+-0` for a finite `x` and NaN for an infinity or a
//! NaN, and a sum of zeros stays zero while one NaN makes it NaN. That catches exactly what
//! `f32::is_finite` does; the reason is looked for only once something is wrong.
//!
//! ## Finite nonsense: the physical invariants ([`Bounds`])
//! A solver that diverges stays finite for many steps (an explicit mass-spring line at twice its
//! stable step had a node 978 m from the hand after 60 s; a thesis kite at dt 0.05 s in 40 m/s
//! wind flew 19 m from the hand on its 4 m line), so three invariants are checked as well, each
//! O(nodes), with margins wide enough that healthy flight stays far inside them:
//! - [`ResetCause::Strain`]: no segment longer than `(1 + limit + STRAIN_MARGIN)` rest lengths,
//!   where `limit` is the line's own strain limit (CSM's `max_strain`; 0 for XPBD and mass-spring,
//!   which have none): a segment at twice the length its method allows. Real kite lines break
//!   below 30 % stretch, and healthy flight in the built-in scenes stays below 1e-4 of the
//!   margin (`tests/quarantine.rs`); the margin is this wide because XPBD with a kite in
//!   40 m/s wind stretched its first segment by 50 % while launching (issue 14 item 2: its
//!   sweeps' stretch under a kite's pull, since taken out by the long-range attachments of
//!   [`super::line::xpbd`]; measured with `method = "xpbd"` in `thesis-single-table` at 40 m/s,
//!   now 1.1 % at most, in the launch's third step).
//! - [`ResetCause::Reach`]: no kite's centre farther from the hand than the line up to its node,
//!   stretched by the same bound, plus the bridle's arm (bridle point to centre of gravity): a
//!   kite torn off its line's end, as the thesis kite at dt 0.05 s and 40 m/s was.
//! - [`ResetCause::Energy`]: no kite and no line node with more kinetic energy per mass,
//!   `|v|^2 / 2`, than [`ENERGY_MARGIN`] times what the air, the pilot and gravity can give it:
//!   `(KITE_SPEED_OVER_WIND u + v_pilot + sqrt(2 g h))^2 / 2`, where `u` is the ambient wind at the
//!   highest point the line can reach (gusts included; profiles grow with height),
//!   `KITE_SPEED_OVER_WIND` the fastest a kite flies crosswind in units of the wind (about its
//!   lift-to-drag ratio plus one, under 3 for these flat sails and box kites), `v_pilot` the
//!   fastest the hand and the reel move the line together (hand, reel and a tug's peak, from
//!   [`super::limits`]: 15.2 m/s) and `h` the height of that highest point with the line at the
//!   strain bound (what a fall from it gives). Healthy flight in the built-in scenes uses under
//!   a tenth of it (8 % on `line-flying`'s free end, under 0.2 % elsewhere).
//!   This is an absolute bound, not a ratio of one step's energy to the last: a kite launched
//!   from rest has no energy to compare with, and a gust's honest doubling of the energy is
//!   physics.

use glam::Vec3;

use super::kite::Kite;
use super::limits::{HAND_SPEED_MAX_M_S, REEL_RATE_MAX_M_S, TUG_DISTANCE_M, TUG_DURATION_S};
use super::line::{Line, LineMethod};
use super::GRAVITY_M_S2;

/// Stretch beyond a line's own strain limit that no line survives (see the module doc).
pub const STRAIN_MARGIN: f32 = 1.0;

/// The fastest a kite flies in units of the wind's speed (crosswind, about L/D + 1).
pub const KITE_SPEED_OVER_WIND: f32 = 3.0;

/// Factor on the kinetic energy bound before a reset (4: twice the bounding speed).
pub const ENERGY_MARGIN: f32 = 4.0;

/// Why a kite or a line was reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResetCause {
    /// A NaN or an infinity in its state.
    NonFinite,
    /// A line segment stretched beyond its strain limit by more than [`STRAIN_MARGIN`].
    Strain,
    /// A kite farther from the hand than its line and bridle allow.
    Reach,
    /// Kinetic energy per mass beyond what the wind, the pilot and gravity can give.
    Energy,
}

impl ResetCause {
    /// A short name for reports (`non_finite`, `strain`, `reach`, `energy`).
    pub fn name(self) -> &'static str {
        match self {
            ResetCause::NonFinite => "non_finite",
            ResetCause::Strain => "strain",
            ResetCause::Reach => "reach",
            ResetCause::Energy => "energy",
        }
    }
}

/// A broken invariant: its cause and a sentence with the figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    pub cause: ResetCause,
    pub reason: String,
}

/// The bounds of one line and its kites at one step (see the module doc).
#[derive(Debug, Clone, Copy)]
pub struct Bounds {
    /// The line's own strain limit (CSM's `max_strain`, else 0).
    pub strain_limit: f32,
    /// Largest segment length over rest length: `1 + strain_limit + STRAIN_MARGIN`.
    pub stretch_max: f32,
    /// The speed whose kinetic energy the air, the pilot and gravity can give, m/s.
    pub speed_bound_m_s: f32,
    /// Its parts, for the message: wind at the line's highest reach, pilot, fall, m/s and m.
    pub wind_m_s: f32,
    pub fall_height_m: f32,
}

/// The fastest the hand and the reel move the line together: a hand walking at its limit, the
/// reel at its own and a full tug's peak speed (a sine of `TUG_DISTANCE_M` over `TUG_DURATION_S`).
pub fn pilot_speed_m_s() -> f32 {
    HAND_SPEED_MAX_M_S + REEL_RATE_MAX_M_S + std::f32::consts::PI * TUG_DISTANCE_M / TUG_DURATION_S
}

impl Bounds {
    /// Bounds of `line` whose highest reach (hand height, line length and the longest bridle arm
    /// on it) is `top_m` above the ground, in an ambient wind of `wind_m_s` there.
    pub fn new(line: &Line, top_m: f32, wind_m_s: f32) -> Bounds {
        let strain_limit = match line.params.method {
            LineMethod::Csm => line.params.csm.max_strain.max(0.0),
            LineMethod::Xpbd | LineMethod::MassSpring => 0.0,
        };
        let fall_height_m = top_m.max(0.0) * (1.0 + strain_limit + STRAIN_MARGIN);
        Bounds {
            strain_limit,
            stretch_max: 1.0 + strain_limit + STRAIN_MARGIN,
            speed_bound_m_s: KITE_SPEED_OVER_WIND * wind_m_s
                + pilot_speed_m_s()
                + (2.0 * GRAVITY_M_S2 * fall_height_m).sqrt(),
            wind_m_s,
            fall_height_m,
        }
    }

    /// Kinetic energy per mass allowed, J/kg.
    pub fn energy_max_j_kg(&self) -> f32 {
        ENERGY_MARGIN * 0.5 * self.speed_bound_m_s * self.speed_bound_m_s
    }

    fn energy_reason(&self, what: &str, speed: f32) -> Violation {
        Violation {
            cause: ResetCause::Energy,
            reason: format!(
                "{what} at {speed:.1} m/s: kinetic energy {:.3e} J/kg beyond {ENERGY_MARGIN} x \
                 the {:.3e} J/kg that wind, pilot and gravity give ({KITE_SPEED_OVER_WIND} x \
                 wind {:.1} m/s + pilot {:.1} m/s + a fall of {:.1} m = {:.1} m/s)",
                0.5 * speed * speed,
                0.5 * self.speed_bound_m_s * self.speed_bound_m_s,
                self.wind_m_s,
                pilot_speed_m_s(),
                self.fall_height_m,
                self.speed_bound_m_s
            ),
        }
    }
}

/// How close a line and its kites came to their bounds at one step (1 = a reset): the largest
/// share of each bound used, for tests and tools.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Headroom {
    /// Largest `(segment length / rest length - 1) / (strain_limit + STRAIN_MARGIN)`.
    pub strain: f32,
    /// Largest kite distance from the hand over the distance allowed.
    pub reach: f32,
    /// Largest kinetic energy per mass over the energy allowed.
    pub energy: f32,
}

impl Headroom {
    /// The larger share of each bound.
    pub fn max(self, o: Headroom) -> Headroom {
        Headroom {
            strain: self.strain.max(o.strain),
            reach: self.reach.max(o.reach),
            energy: self.energy.max(o.energy),
        }
    }
}

/// The invariants of a line's own state: every segment's stretch, every node's kinetic energy.
/// Returns the first violation (segments first) and the headroom; `name` is the line's.
pub fn line_invariants(line: &Line, name: &str, b: &Bounds) -> (Option<Violation>, Headroom) {
    // squared quantities: one division per segment and no square root until something is wrong
    let mut worst_stretch2 = 0.0f32;
    let mut worst_seg = 0;
    for (i, (w, l0)) in line
        .positions
        .windows(2)
        .zip(&line.rest_lengths)
        .enumerate()
    {
        let s2 = (w[1] - w[0]).length_squared() / (l0 * l0);
        if s2 > worst_stretch2 {
            worst_stretch2 = s2;
            worst_seg = i;
        }
    }
    let mut worst_v2 = 0.0f32;
    let mut worst_node = 0;
    for (i, v) in line.velocities.iter().enumerate() {
        let v2 = v.length_squared();
        if v2 > worst_v2 {
            worst_v2 = v2;
            worst_node = i;
        }
    }
    let stretch = worst_stretch2.sqrt();
    let e_max = b.energy_max_j_kg();
    let room = Headroom {
        strain: (stretch - 1.0).max(0.0) / (b.stretch_max - 1.0),
        reach: 0.0,
        energy: 0.5 * worst_v2 / e_max,
    };
    let v = if stretch > b.stretch_max {
        Some(Violation {
            cause: ResetCause::Strain,
            reason: format!(
                "line `{name}` segment {worst_seg} at strain {:.3}, beyond its limit {} + \
                 margin {STRAIN_MARGIN}",
                stretch - 1.0,
                b.strain_limit
            ),
        })
    } else if 0.5 * worst_v2 > e_max {
        Some(b.energy_reason(&format!("line `{name}` node {worst_node}"), worst_v2.sqrt()))
    } else {
        None
    };
    (v, room)
}

/// The invariants of a kite on `line`: its centre's distance from the hand and its kinetic
/// energy per mass.
pub fn kite_invariants(kite: &Kite, line: &Line, b: &Bounds) -> (Option<Violation>, Headroom) {
    let s = &kite.state;
    let node = kite.node.min(line.rest_lengths.len());
    let line_m: f32 = line.rest_lengths[..node].iter().sum();
    let arm_m = kite.bridle_b.length();
    let allowed = line_m * b.stretch_max + arm_m;
    let reach = (s.position - line.positions[0]).length();
    let v2 = s.velocity.length_squared();
    let e_max = b.energy_max_j_kg();
    let room = Headroom {
        strain: 0.0,
        reach: reach / allowed,
        energy: 0.5 * v2 / e_max,
    };
    let v = if reach > allowed {
        Some(Violation {
            cause: ResetCause::Reach,
            reason: format!(
                "kite `{}` {reach:.2} m from the hand, beyond the {allowed:.2} m that its \
                 {line_m:.2} m of line (strain limit {} + margin {STRAIN_MARGIN}) and its \
                 {arm_m:.2} m bridle arm allow",
                kite.name, b.strain_limit
            ),
        })
    } else if 0.5 * v2 > e_max {
        Some(b.energy_reason(&format!("kite `{}`", kite.name), v2.sqrt()))
    } else {
        None
    };
    (v, room)
}

/// Lanes of the check's sum: enough independent sums for the compiler to use vector registers.
const LANES: usize = 8;

/// True when every component of every vector is finite (neither NaN nor infinite).
#[inline]
pub fn all_finite(v: &[Vec3]) -> bool {
    let flat = flatten(v);
    let mut acc = [0f32; LANES];
    let mut chunks = flat.chunks_exact(LANES);
    for c in &mut chunks {
        for k in 0..LANES {
            acc[k] += c[k] * 0.0;
        }
    }
    for (a, x) in acc.iter_mut().zip(chunks.remainder()) {
        *a += x * 0.0;
    }
    acc.iter().sum::<f32>() == 0.0
}

/// The components of `v` as one slice.
fn flatten(v: &[Vec3]) -> &[f32] {
    const _: () = assert!(
        std::mem::size_of::<Vec3>() == 3 * std::mem::size_of::<f32>()
            && std::mem::align_of::<Vec3>() == std::mem::align_of::<f32>()
    );
    // SAFETY: glam's `Vec3` is `#[repr(C)] { x: f32, y: f32, z: f32 }` without padding (asserted
    // above), so `v.len()` vectors are `3 v.len()` contiguous, initialised `f32`s borrowed as `v` is.
    unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<f32>(), 3 * v.len()) }
}

/// Why a kite (with its tails) must be reset, or `None`.
pub fn kite_non_finite(kite: &Kite) -> Option<String> {
    if kite.is_finite() {
        return None;
    }
    let s = &kite.state;
    let what = if !s.position.is_finite() {
        "position"
    } else if !s.velocity.is_finite() {
        "velocity"
    } else if !s.orientation.is_finite() {
        "orientation"
    } else if !s.omega.is_finite() {
        "angular velocity"
    } else if !kite.tails.iter().all(|t| t.is_finite()) {
        "tail"
    } else {
        "force"
    };
    Some(format!("non-finite kite {what}"))
}

/// Why a line must be reset, or `None`.
pub fn line_non_finite(line: &Line) -> Option<String> {
    if all_finite(&line.positions)
        && all_finite(&line.velocities)
        && (line.tension_hand_n * 0.0 + line.tension_end_n * 0.0) == 0.0
    {
        return None;
    }
    if !line.positions.iter().all(|p| p.is_finite()) {
        return Some("non-finite line position".into());
    }
    if !line.velocities.iter().all(|v| v.is_finite()) {
        return Some("non-finite line velocity".into());
    }
    Some("non-finite line tension".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_finite_catches_every_nan_and_infinity_at_every_place() {
        for n in [0usize, 1, 2, 3, 5, 8, 33, 101] {
            let v: Vec<Vec3> = (0..n)
                .map(|i| Vec3::new(i as f32, -1e38, f32::MAX))
                .collect();
            assert!(all_finite(&v), "n {n}");
            for i in 0..3 * n {
                for bad in [f32::NAN, -f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                    let mut w = v.clone();
                    let mut c = w[i / 3].to_array();
                    c[i % 3] = bad;
                    w[i / 3] = Vec3::from_array(c);
                    assert!(!all_finite(&w), "n {n}, component {i}, {bad}");
                }
            }
        }
    }
}
