//! From a [`World`] to snapshot payload bytes, and back for tests and tools.
//!
//! [`world_state`] reads the world into the protocol's unquantized [`WorldState`]; the four
//! functions below it are the protocol's quantization and delta coding, named as the room
//! calls them.

use kitefest_protocol::delta;
use kitefest_protocol::quant::{KiteState, QuantRanges, QuantState, WorldState};

use crate::sim::World;

/// Reads the world's state for a snapshot. SPH rooms add at most `max_particles` wind particles
/// (every n-th) with their speeds, and `max_sensors` sensor forces, scaled to 0..1 by the largest.
pub fn world_state(world: &World, max_particles: usize, max_sensors: usize) -> WorldState {
    let mut kites = Vec::with_capacity(world.kite_count());
    world.for_each_kite_pose(|k| {
        kites.push(KiteState {
            id: k.id,
            position: k.position.to_array(),
            orientation: k.orientation.to_array(),
            line_length_m: k.line_length_m,
            tension_hand_n: k.tension_hand_n,
            hand: k.hand.to_array(),
            line: k.line_points.iter().map(|p| p.to_array()).collect(),
            tails: k
                .tails()
                .map(|t| t.iter().map(|p| p.to_array()).collect())
                .collect(),
        })
    });
    let mut state = WorldState {
        kites,
        ..WorldState::default()
    };
    if world.has_sph_wind() {
        let particles = world.wind_particles();
        let stride = particles.len().div_ceil(max_particles.max(1)).max(1);
        state.wind_particles = particles
            .iter()
            .step_by(stride)
            .map(|p| p.to_array())
            .collect();
        // The same sample's speeds: the client cannot pair particles between snapshots (the
        // neighbour search reorders the array every step), so it cannot difference positions.
        state.wind_speeds_m_s = world
            .wind_particle_velocities()
            .iter()
            .step_by(stride)
            .map(|v| v.length())
            .collect();
        let forces = world.sensor_forces(max_sensors);
        let largest = forces
            .iter()
            .map(|(_, f)| f.length())
            .fold(0.0f32, f32::max);
        let scale = if largest > 0.0 { 1.0 / largest } else { 0.0 };
        state.sensor_forces = forces
            .iter()
            .map(|(p, f)| (p.to_array(), (*f * scale).to_array()))
            .collect();
    }
    state
}

/// Quantizes a state ([`QuantState::quantize`]).
pub fn quantize(state: &WorldState, ranges: &QuantRanges) -> QuantState {
    QuantState::quantize(state, ranges)
}

/// Back to metres ([`QuantState::dequantize`]).
pub fn dequantize(q: &QuantState, ranges: &QuantRanges) -> WorldState {
    q.dequantize(ranges)
}

/// Payload bytes of `target` against `baseline` ([`delta::encode`]; a keyframe without one).
pub fn encode(target: &QuantState, baseline: Option<&QuantState>) -> Vec<u8> {
    delta::encode(target, baseline)
}

/// Inverse of [`encode`] ([`delta::decode`]).
pub fn decode(
    payload: &[u8],
    baseline: Option<&QuantState>,
) -> Result<QuantState, delta::DeltaError> {
    delta::decode(payload, baseline)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fanout::snapshot_message;
    use crate::sim::Scene;
    use glam::Vec3;
    use kitefest_protocol::codec::decode_server;
    use kitefest_protocol::msg::ServerMsg;
    use kitefest_protocol::quant::WIND_SPEED_STEP_M_S;

    /// The SPH room's snapshot message carries, beside the payload, the speed of each sampled
    /// particle: the world's particle at the sample's index (stride `len / max` rounded up)
    /// moves at that speed to within half a quantization step, and sits where the payload says.
    #[test]
    fn sampled_wind_speeds_are_the_sampled_particles_speeds_within_half_a_step() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/thesis-single.toml");
        let mut world = World::from_scene(&Scene::from_file(&path).expect("scene"));
        // A quarter of a second: the sail has slowed the air in front of it and sped it round.
        for _ in 0..(0.25 / world.dt()).round() as usize {
            world.step(&[]);
        }
        let max = 300;
        let ranges = QuantRanges::default();
        let q = quantize(&world_state(&world, max, 16), &ranges);
        let bytes = snapshot_message((7, None, 0), &encode(&q, None), &q.wind_speeds);
        let Ok(ServerMsg::Snapshot(snap)) = decode_server(&bytes) else {
            panic!("not a snapshot");
        };
        let decoded = dequantize(&decode(&snap.payload, None).expect("payload"), &ranges);
        let (all, velocities) = (world.wind_particles(), world.wind_particle_velocities());
        let stride = all.len().div_ceil(max);
        assert!(
            stride > 1,
            "{} particles: the sample must skip some",
            all.len()
        );
        assert_eq!(decoded.wind_particles.len(), all.len().div_ceil(stride));
        assert_eq!(snap.wind_speeds.len(), decoded.wind_particles.len());
        let (mut lo, mut hi) = (u8::MAX, 0u8);
        for (j, (p, &s)) in decoded
            .wind_particles
            .iter()
            .zip(&snap.wind_speeds)
            .enumerate()
        {
            let i = j * stride;
            let dp = (Vec3::from(*p) - all[i]).abs().max_element();
            assert!(
                dp <= ranges.particle_step_m / 2.0 + 1e-4,
                "particle {i} off by {dp} m"
            );
            let speed = velocities[i].length();
            let got = s as f32 * WIND_SPEED_STEP_M_S;
            assert!(
                (got - speed).abs() <= WIND_SPEED_STEP_M_S / 2.0 + 1e-4,
                "particle {i}: {got} m/s sent for {speed} m/s"
            );
            (lo, hi) = (lo.min(s), hi.max(s));
        }
        assert!(
            hi - lo >= 4,
            "the sail must spread the speeds: {lo}..{hi} steps"
        );
    }
}
