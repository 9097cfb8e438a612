//! Quantized world state: what a snapshot carries, as integers in bounded ranges.
//!
//! [`QuantState::quantize`] turns the server's [`WorldState`] into a [`QuantState`]: per kite a
//! fixed-layout vector of integer *words* (see [`word`] and `docs/protocol.md`), plus optional
//! wind particles and sensor forces. [`QuantState::dequantize`] is the inverse up to the bounds
//! below, with the [`QuantRanges`] the welcome message carries.
//!
//! Error bounds with the default ranges (pinned by `protocol/tests/quant_bounds.rs`):
//! - kite position and hand: at most `position_step_m / 2` = 3.9 mm per axis (6.8 mm in
//!   distance) inside `position_min..position_max` (a 1 km field); outside it, clamped.
//! - orientation (smallest three, scale 4096): at most 0.05 degree.
//! - line length 0.5 mm, hand tension 0.05 N.
//! - line and tail control points: the resampled points to within `point_step_m / 2` = 7.8 mm
//!   per axis (each point is coded relative to already-decoded points, so errors never add up).
//!   Resampling the server's polyline to `line_points` / `tail_points` adds the chord error
//!   of the server's curve between control points: 7.7 cm for a 100 m line sagging 4 m, 1.3 cm
//!   for a 3 m tail drooping 0.6 m (`protocol/tests/quant_bounds.rs`).

use serde::{Deserialize, Serialize};

use crate::resample::resample;
use crate::smallest_three;
use crate::KiteId;

/// Unquantized state the server hands to [`QuantState::quantize`]. Units: metres, y up.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WorldState {
    pub kites: Vec<KiteState>,
    /// Optional sample of wind particles (SPH rooms only).
    pub wind_particles: Vec<[f32; 3]>,
    /// Speed of each of `wind_particles`, m/s, in the same order (empty: none sent).
    pub wind_speeds_m_s: Vec<f32>,
    /// Optional sensor force samples: (sensor position, force direction scaled to 0..1).
    pub sensor_forces: Vec<([f32; 3], [f32; 3])>,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct KiteState {
    pub id: KiteId,
    pub position: [f32; 3],
    /// Unit quaternion x, y, z, w.
    pub orientation: [f32; 4],
    pub line_length_m: f32,
    pub tension_hand_n: f32,
    /// Hand position (line start).
    pub hand: [f32; 3],
    /// Points along the line from hand to kite (any count; the quantizer resamples).
    pub line: Vec<[f32; 3]>,
    /// Each tail as points from its attachment to its end.
    pub tails: Vec<Vec<[f32; 3]>>,
}

/// Ranges and steps that bound quantization errors; sent once in the welcome
/// (`RoomInfo::ranges`), so a client decodes with the server's values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuantRanges {
    /// Kite positions, hands and wind particles are quantized in [min, max] per axis (m).
    pub position_min: [f32; 3],
    pub position_max: [f32; 3],
    /// Step of a kite position or hand unit, m: error at most half of it per axis.
    pub position_step_m: f32,
    /// Step of a line or tail control point offset, m.
    pub point_step_m: f32,
    /// Smallest-three components are `round(component * orientation_scale)`.
    pub orientation_scale: f32,
    /// Step of the line length, m.
    pub length_step_m: f32,
    /// Step of the hand tension, N.
    pub tension_step_n: f32,
    /// Control points per line, hand and kite end included.
    pub line_points: u8,
    /// Control points per tail, attachment and end included.
    pub tail_points: u8,
    /// Step of a wind particle or sensor position, m.
    pub particle_step_m: f32,
    /// Sensor force directions (length 0..1) are `round(component * force_scale)`.
    pub force_scale: f32,
}

impl Default for QuantRanges {
    fn default() -> Self {
        Self {
            // A 1 km square field, 500 m of sky.
            position_min: [-500.0, -10.0, -500.0],
            position_max: [500.0, 490.0, 500.0],
            position_step_m: 1.0 / 128.0,
            point_step_m: 1.0 / 64.0,
            orientation_scale: 4096.0,
            length_step_m: 0.001,
            tension_step_n: 0.1,
            // 8 points: a 100 m line with 4 m of sag keeps its shape to 7.7 cm (tested).
            line_points: 8,
            tail_points: 6,
            particle_step_m: 1.0 / 32.0,
            force_scale: 127.0,
        }
    }
}

/// Positions of the words in a kite's word vector. Words after [`word::LINE_INNER`]:
/// `3 * (line_points - 2)` line words, then `3 * tail_points` words per tail.
pub mod word {
    /// Kite position x, y, z: `round((p - position_min) / position_step_m)`.
    pub const POSITION: usize = 0;
    /// Smallest-three: index of the largest quaternion component (0 x, 1 y, 2 z, 3 w).
    pub const ORIENTATION_INDEX: usize = 3;
    /// The three other components in x, y, z, w order, times `orientation_scale`.
    pub const ORIENTATION: usize = 4;
    /// `round(line_length_m / length_step_m)`.
    pub const LINE_LENGTH: usize = 7;
    /// `round(tension_hand_n / tension_step_n)`.
    pub const TENSION: usize = 8;
    /// Hand x, y, z, like [`POSITION`].
    pub const HAND: usize = 9;
    /// Kite end of the line minus the decoded kite position, in `point_step_m`.
    pub const LINE_END: usize = 12;
    /// Inner line points minus the straight chord from hand to line end, in `point_step_m`.
    pub const LINE_INNER: usize = 15;
}

/// Step of a wind particle's quantized speed, m/s: a byte covers 0 ..= 31.875 m/s (four times
/// the thesis' 8 m/s wind), faster is clamped; the error is at most half a step, 0.0625 m/s.
pub const WIND_SPEED_STEP_M_S: f32 = 0.125;

/// Speed in m/s to its byte ([`WIND_SPEED_STEP_M_S`] units, rounded, clamped; NaN gives 0).
pub fn quantize_wind_speed(speed_m_s: f32) -> u8 {
    (speed_m_s as f64 / WIND_SPEED_STEP_M_S as f64)
        .round()
        .clamp(0.0, 255.0) as u8
}

/// A speed byte back to m/s.
pub fn dequantize_wind_speed(q: u8) -> f32 {
    q as f32 * WIND_SPEED_STEP_M_S
}

/// Words are kept within +-2^29 so that differences of words fit in 31 bits in every language.
pub const WORD_LIMIT: i64 = 1 << 29;

/// Number of words of a kite with `tails` tails.
pub fn kite_word_count(ranges: &QuantRanges, tails: usize) -> usize {
    word::LINE_INNER
        + 3 * (ranges.line_points.max(2) as usize - 2)
        + 3 * ranges.tail_points.max(1) as usize * tails
}

/// One kite, quantized.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct QuantKite {
    pub id: KiteId,
    /// Number of tails (their words end the vector).
    pub tails: u32,
    /// [`kite_word_count`] words, or the coarse form of a far kite (protocol version 2): the
    /// first [`word::LINE_INNER`] only, which decodes to a straight line and no tail points.
    pub words: Vec<i32>,
}

impl QuantKite {
    /// The coarse form: kite pose, line length, tension, hand and line end; no inner line
    /// points and no tails (far kites, whose line shape and tails are a few pixels).
    pub fn coarse(&self) -> QuantKite {
        QuantKite {
            id: self.id,
            tails: self.tails,
            words: self.words[..self.words.len().min(word::LINE_INNER)].to_vec(),
        }
    }

    /// True for the coarse form of a kite whose full form has more words.
    pub fn is_coarse(&self, ranges: &QuantRanges) -> bool {
        self.words.len() == word::LINE_INNER
            && kite_word_count(ranges, self.tails as usize) != word::LINE_INNER
    }
}

/// Quantized state: kites in ascending id order, then wind particles and sensor forces.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct QuantState {
    pub kites: Vec<QuantKite>,
    /// Positions in `particle_step_m` units from `position_min`.
    pub wind_particles: Vec<[i32; 3]>,
    /// The speed of each wind particle in [`WIND_SPEED_STEP_M_S`] units (0..=255, clamped),
    /// in the order of `wind_particles`; empty when the server sends none. Not part of the
    /// delta payload: the snapshot message carries it ([`crate::msg::Snapshot::wind_speeds`]).
    #[serde(default, with = "serde_bytes")]
    pub wind_speeds: Vec<u8>,
    /// (sensor position like a particle, direction times `force_scale`).
    pub sensor_forces: Vec<([i32; 3], [i32; 3])>,
}

fn q_scalar(v: f64, step: f64, lo: i64, hi: i64) -> i32 {
    // `as` maps NaN to 0, and clamping keeps every word inside the documented limits.
    ((v / step).round() as i64).clamp(lo, hi) as i32
}

fn q_offset(v: f64, step: f64) -> i32 {
    q_scalar(v, step, -WORD_LIMIT, WORD_LIMIT)
}

/// A position in bounded range: returns words and the decoded position.
fn q_position(p: [f64; 3], r: &QuantRanges, step: f64) -> ([i32; 3], [f64; 3]) {
    let mut w = [0i32; 3];
    for i in 0..3 {
        let min = r.position_min[i] as f64;
        let span = ((r.position_max[i] as f64 - min) / step).round() as i64;
        w[i] = q_scalar(p[i] - min, step, 0, span.clamp(0, WORD_LIMIT));
    }
    (w, dq_position(w, r, step))
}

fn dq_position(w: [i32; 3], r: &QuantRanges, step: f64) -> [f64; 3] {
    [0, 1, 2].map(|i| r.position_min[i] as f64 + w[i] as f64 * step)
}

fn f64s(p: [f32; 3]) -> [f64; 3] {
    p.map(|c| c as f64)
}

fn f32s(p: [f64; 3]) -> [f32; 3] {
    p.map(|c| c as f32)
}

/// Quantizes `p` relative to `origin`; returns the words and the decoded point.
fn q_relative(p: [f64; 3], origin: [f64; 3], step: f64, out: &mut Vec<i32>) -> [f64; 3] {
    let mut decoded = [0.0; 3];
    for i in 0..3 {
        let w = q_offset(p[i] - origin[i], step);
        out.push(w);
        decoded[i] = origin[i] + w as f64 * step;
    }
    decoded
}

fn dq_relative(w: &[i32], origin: [f64; 3], step: f64) -> [f64; 3] {
    [0, 1, 2].map(|i| origin[i] + w[i] as f64 * step)
}

fn lerp(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [0, 1, 2].map(|i| a[i] + (b[i] - a[i]) * t)
}

impl QuantState {
    /// Quantizes `state` with `ranges`. Kites are sorted by id; a repeated id keeps its first kite.
    pub fn quantize(state: &WorldState, ranges: &QuantRanges) -> QuantState {
        let mut kites: Vec<QuantKite> = state
            .kites
            .iter()
            .map(|k| quantize_kite(k, ranges))
            .collect();
        kites.sort_by_key(|k| k.id);
        kites.dedup_by_key(|k| k.id);
        let pstep = ranges.particle_step_m as f64;
        let wind_particles = state
            .wind_particles
            .iter()
            .map(|p| q_position(f64s(*p), ranges, pstep).0)
            .collect();
        let wind_speeds = state
            .wind_speeds_m_s
            .iter()
            .map(|&v| quantize_wind_speed(v))
            .collect();
        let fscale = ranges.force_scale as f64;
        let flimit = fscale.round() as i64;
        let sensor_forces = state
            .sensor_forces
            .iter()
            .map(|(p, d)| {
                let dir = d.map(|c| q_scalar(c as f64 * fscale, 1.0, -flimit, flimit));
                (q_position(f64s(*p), ranges, pstep).0, dir)
            })
            .collect();
        QuantState {
            kites,
            wind_particles,
            wind_speeds,
            sensor_forces,
        }
    }

    /// Decodes to metres with the `ranges` the state was quantized with. Lines come back with
    /// `line_points` points (the first is the hand), tails with `tail_points` each; a coarse
    /// kite with a straight line and no tails. A kite whose word count matches neither form
    /// is skipped.
    pub fn dequantize(&self, ranges: &QuantRanges) -> WorldState {
        let kites = self
            .kites
            .iter()
            .filter_map(|k| dequantize_kite(k, ranges))
            .collect();
        let pstep = ranges.particle_step_m as f64;
        let fscale = ranges.force_scale as f64;
        WorldState {
            kites,
            wind_particles: self
                .wind_particles
                .iter()
                .map(|w| f32s(dq_position(*w, ranges, pstep)))
                .collect(),
            wind_speeds_m_s: self
                .wind_speeds
                .iter()
                .map(|&q| dequantize_wind_speed(q))
                .collect(),
            sensor_forces: self
                .sensor_forces
                .iter()
                .map(|(p, d)| {
                    (
                        f32s(dq_position(*p, ranges, pstep)),
                        d.map(|c| (c as f64 / fscale) as f32),
                    )
                })
                .collect(),
        }
    }

    pub fn kite(&self, id: KiteId) -> Option<&QuantKite> {
        self.kites
            .binary_search_by_key(&id, |k| k.id)
            .ok()
            .map(|i| &self.kites[i])
    }
}

fn quantize_kite(k: &KiteState, r: &QuantRanges) -> QuantKite {
    let mut words = Vec::with_capacity(kite_word_count(r, k.tails.len()));
    let step = r.position_step_m as f64;
    let pstep = r.point_step_m as f64;
    let (pos_w, pos) = q_position(f64s(k.position), r, step);
    words.extend(pos_w);
    let (index, small) = smallest_three::encode(k.orientation, r.orientation_scale as f64);
    words.push(index);
    words.extend(small);
    words.push(q_scalar(
        k.line_length_m as f64,
        r.length_step_m as f64,
        0,
        WORD_LIMIT,
    ));
    let tension_step = r.tension_step_n as f64;
    words.push(q_scalar(
        k.tension_hand_n as f64,
        tension_step,
        -WORD_LIMIT,
        WORD_LIMIT,
    ));
    let (hand_w, hand) = q_position(f64s(k.hand), r, step);
    words.extend(hand_w);

    let n_line = r.line_points.max(2) as usize;
    let line = resample(&k.line, n_line, k.position);
    let end = q_relative(line[n_line - 1], pos, pstep, &mut words);
    for (j, p) in line.iter().enumerate().take(n_line - 1).skip(1) {
        let chord = lerp(hand, end, j as f64 / (n_line - 1) as f64);
        q_relative(*p, chord, pstep, &mut words);
    }

    let n_tail = r.tail_points.max(1) as usize;
    for tail in &k.tails {
        let mut prev = pos;
        for p in resample(tail, n_tail, k.position) {
            prev = q_relative(p, prev, pstep, &mut words);
        }
    }
    QuantKite {
        id: k.id,
        tails: k.tails.len() as u32,
        words,
    }
}

fn dequantize_kite(k: &QuantKite, r: &QuantRanges) -> Option<KiteState> {
    let w = &k.words;
    let coarse = k.is_coarse(r);
    if !coarse && w.len() != kite_word_count(r, k.tails as usize) {
        return None;
    }
    let step = r.position_step_m as f64;
    let pstep = r.point_step_m as f64;
    let pos = dq_position([w[0], w[1], w[2]], r, step);
    let orientation = smallest_three::decode(
        w[word::ORIENTATION_INDEX],
        [w[4], w[5], w[6]],
        r.orientation_scale as f64,
    );
    let hand = dq_position([w[9], w[10], w[11]], r, step);
    let end = dq_relative(&w[word::LINE_END..], pos, pstep);
    let n_line = r.line_points.max(2) as usize;
    let mut line = Vec::with_capacity(n_line);
    line.push(f32s(hand));
    for j in 1..n_line - 1 {
        let chord = lerp(hand, end, j as f64 / (n_line - 1) as f64);
        line.push(f32s(if coarse {
            chord
        } else {
            dq_relative(&w[word::LINE_INNER + 3 * (j - 1)..], chord, pstep)
        }));
    }
    line.push(f32s(end));
    let n_tail = r.tail_points.max(1) as usize;
    let mut at = word::LINE_INNER + 3 * (n_line - 2);
    let mut tails = Vec::with_capacity(k.tails as usize);
    for _ in 0..if coarse { 0 } else { k.tails } {
        let mut prev = pos;
        let mut tail = Vec::with_capacity(n_tail);
        for _ in 0..n_tail {
            prev = dq_relative(&w[at..], prev, pstep);
            tail.push(f32s(prev));
            at += 3;
        }
        tails.push(tail);
    }
    Some(KiteState {
        id: k.id,
        position: f32s(pos),
        orientation,
        line_length_m: (w[word::LINE_LENGTH] as f64 * r.length_step_m as f64) as f32,
        tension_hand_n: (w[word::TENSION] as f64 * r.tension_step_n as f64) as f32,
        hand: f32s(hand),
        line,
        tails,
    })
}
