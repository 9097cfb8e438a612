//! The bounds on a pilot's input and on a kite's build that every layer shares: the connection
//! clamps what arrives from the wire with these, the world enforces them in its step, and scene
//! validation refuses builds beyond them. One constant per limit, here alone.

/// Fastest a pilot's hand moves, m/s: towards a target, or at a requested velocity (faster
/// requests are clamped).
pub const HAND_SPEED_MAX_M_S: f32 = 5.0;

/// Fastest reel in or out, m/s (faster requests are clamped).
pub const REEL_RATE_MAX_M_S: f32 = 5.0;

/// How far and how long a full tug pulls the hand back, m and s.
pub const TUG_DISTANCE_M: f32 = 0.5;
pub const TUG_DURATION_S: f32 = 0.3;

/// Sensors per side of a kite face (a face has `n x n` sensors), inclusive bounds: the face's
/// per-sensor weights live in fixed arrays of `SENSORS_PER_SIDE_MAX` lanes.
pub const SENSORS_PER_SIDE_MIN: usize = 2;
pub const SENSORS_PER_SIDE_MAX: usize = 64;
