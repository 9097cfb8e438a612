//! Shared by the protocol tests: a seeded RNG (no dependency) and random world states.
#![allow(dead_code)]

use kitefest_protocol::quant::{KiteState, WorldState};

/// xorshift64*: deterministic, good enough for test inputs.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    /// Uniform in the box `lo..hi`, per axis, as f32 (a position on the wire).
    pub fn point(&mut self, lo: [f64; 3], hi: [f64; 3]) -> [f32; 3] {
        [0, 1, 2].map(|i| self.range(lo[i], hi[i]) as f32)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.u64() % n as u64) as usize
    }
    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.unit().max(1e-300);
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * self.unit()).cos()
    }
    /// Uniformly distributed unit quaternion.
    pub fn quat(&mut self) -> [f32; 4] {
        let q = [self.normal(), self.normal(), self.normal(), self.normal()];
        let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        q.map(|c| (c / n) as f32)
    }
}

/// A kite flying at `t` seconds: a figure-eight above its hand, a sagging line of `segments`
/// segments, `tails` tails trailing downwind with some flutter.
pub fn flying_kite(id: u32, t: f64, tails: usize, segments: usize) -> KiteState {
    let base_z = id as f64 * 12.0 - 100.0;
    let hand = [-30.0, 1.0, base_z];
    let phase = id as f64 * 0.7;
    let pos = [
        20.0 + 3.0 * (0.9 * t + phase).cos(),
        35.0 + 6.0 * (1.8 * t + phase).sin(),
        base_z + 10.0 * (0.9 * t + phase).sin(),
    ];
    let line = (0..=segments)
        .map(|i| {
            let s = i as f64 / segments as f64;
            let sag = 2.0 * 4.0 * s * (1.0 - s) * (1.0 + 0.1 * (2.0 * t).sin());
            [
                (hand[0] + (pos[0] - hand[0]) * s) as f32,
                (hand[1] + (pos[1] - hand[1]) * s - sag) as f32,
                (hand[2] + (pos[2] - hand[2]) * s) as f32,
            ]
        })
        .collect();
    let tails = (0..tails)
        .map(|j| {
            (0..12)
                .map(|i| {
                    let s = i as f64 * 0.25;
                    [
                        (pos[0] + s) as f32,
                        (pos[1] - 0.5 - 0.1 * s * s) as f32,
                        (pos[2] + (j as f64 - 0.5) * 0.4 + 0.1 * s * (6.0 * t + s).sin()) as f32,
                    ]
                })
                .collect()
        })
        .collect();
    let yaw = 0.3 * (0.9 * t + phase).sin();
    let pitch = 0.6 + 0.1 * (1.8 * t).cos();
    let (sy, cy) = ((yaw / 2.0).sin(), (yaw / 2.0).cos());
    let (sp, cp) = ((pitch / 2.0).sin(), (pitch / 2.0).cos());
    // yaw about y, then pitch about z
    let orientation = [
        (sy * sp) as f32,
        (sy * cp) as f32,
        (cy * sp) as f32,
        (cy * cp) as f32,
    ];
    KiteState {
        id,
        position: pos.map(|c| c as f32),
        orientation,
        line_length_m: (60.0 + 0.5 * t) as f32,
        tension_hand_n: (40.0 + 8.0 * (3.0 * t).sin()) as f32,
        hand: hand.map(|c| c as f32),
        line,
        tails,
    }
}

/// A festival sky at `t`: kites with the given ids.
pub fn festival(ids: &[u32], t: f64) -> WorldState {
    WorldState {
        kites: ids.iter().map(|&id| flying_kite(id, t, 2, 20)).collect(),
        wind_particles: vec![],
        wind_speeds_m_s: vec![],
        sensor_forces: vec![],
    }
}
