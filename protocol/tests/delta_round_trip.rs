//! Decoding a delta against its baseline gives exactly the quantized target, through kites
//! joining, leaving and changing their tails; and deltas of a flying festival are small.

mod common;

use common::{festival, flying_kite, Rng};
use kitefest_protocol::delta::{self, DeltaError};
use kitefest_protocol::quant::{QuantRanges, QuantState, WorldState};

fn q(w: &WorldState) -> QuantState {
    QuantState::quantize(w, &QuantRanges::default())
}

fn assert_round_trip(target: &QuantState, baseline: Option<&QuantState>) -> usize {
    let bytes = delta::encode(target, baseline);
    let decoded = delta::decode(&bytes, baseline).expect("own payload decodes");
    assert_eq!(
        &decoded, target,
        "decoded state differs from the quantized target"
    );
    bytes.len()
}

#[test]
fn keyframe_and_delta_decode_exactly() {
    let ids: Vec<u32> = (1..=20).collect();
    let a = q(&festival(&ids, 0.0));
    let b = q(&festival(&ids, 1.0 / 30.0));
    assert_round_trip(&a, None);
    assert_round_trip(&b, Some(&a));
    // Identical states: every kite is "unchanged", two bytes of id and kind each.
    let n = assert_round_trip(&a, Some(&a));
    assert!(n <= 2 + 1 + 20 * 2 + 2, "unchanged delta is {n} bytes");
}

#[test]
fn kites_joining_and_leaving_between_baseline_and_target_decode_exactly() {
    let mut rng = Rng::new(7);
    let mut ids: Vec<u32> = (1..=8).collect();
    let mut next_id = 9;
    let mut history: Vec<QuantState> = vec![q(&festival(&ids, 0.0))];
    for step in 1..400 {
        // Leave or join at random, some steps both.
        if rng.below(3) == 0 && ids.len() > 1 {
            ids.remove(rng.below(ids.len()));
        }
        if rng.below(3) == 0 {
            ids.push(next_id);
            next_id += 1;
        }
        let mut w = festival(&ids, step as f64 / 30.0);
        // Some kites change their tail count (sent full then).
        if rng.below(5) == 0 {
            let k = rng.below(w.kites.len());
            w.kites[k].tails.truncate(rng.below(3));
        }
        // Shuffle the server's order: the quantizer sorts by id.
        let k = w.kites.len();
        w.kites.swap(rng.below(k), rng.below(k));
        let target = q(&w);
        // Baselines from 1 to 20 snapshots old, as after a slow ack.
        let age = 1 + rng.below(20.min(history.len()));
        let baseline = &history[history.len() - age];
        assert_round_trip(&target, Some(baseline));
        history.push(target);
    }
}

#[test]
fn a_kite_gone_from_the_target_is_gone_after_decoding() {
    let a = q(&festival(&[1, 2, 3], 0.0));
    let b = q(&festival(&[1, 3, 4], 0.1));
    let d = delta::decode(&delta::encode(&b, Some(&a)), Some(&a)).unwrap();
    assert_eq!(d.kites.iter().map(|k| k.id).collect::<Vec<_>>(), [1, 3, 4]);
}

#[test]
fn wind_particles_and_sensor_forces_survive_the_round_trip() {
    let mut rng = Rng::new(8);
    let mut w = festival(&[1], 0.0);
    for _ in 0..500 {
        w.wind_particles
            .push(rng.point([-30.0, 0.0, -30.0], [30.0, 30.0, 30.0]));
    }
    for _ in 0..64 {
        w.sensor_forces.push((
            [rng.range(-1.0, 1.0) as f32, 20.0, 0.0],
            [0.2, -0.3, rng.range(-1.0, 1.0) as f32],
        ));
    }
    let a = q(&w);
    assert_round_trip(&a, None);
    let mut w2 = w.clone();
    w2.wind_particles.truncate(300);
    assert_round_trip(&q(&w2), Some(&a));
}

#[test]
fn a_delta_needs_its_baseline() {
    let a = q(&festival(&[1, 2], 0.0));
    let b = q(&festival(&[1, 2], 0.1));
    let bytes = delta::encode(&b, Some(&a));
    assert_eq!(
        delta::decode(&bytes, None),
        Err(DeltaError::MissingBaseline)
    );
    // Against a baseline without the kite: a clear error, not a wrong state.
    let other = q(&festival(&[2], 0.0));
    assert_eq!(
        delta::decode(&bytes, Some(&other)),
        Err(DeltaError::NotInBaseline(1))
    );
    // A keyframe ignores any baseline given.
    let key = delta::encode(&b, None);
    assert_eq!(delta::decode(&key, Some(&other)).unwrap(), b);
}

/// The festival's bandwidth budget: 256 kbit/s at 30 snapshots/s is 1066 bytes per snapshot.
/// Twenty kites with two tails each, flying figure-eights, coded against the previous snapshot
/// and against one 3 snapshots old (an ack in flight).
#[test]
fn festival_deltas_fit_the_bandwidth_budget() {
    let ids: Vec<u32> = (1..=20).collect();
    let dt = 1.0 / 30.0;
    let mut key_max = 0;
    let (mut d1_sum, mut d3_sum, mut n) = (0usize, 0usize, 0usize);
    let states: Vec<QuantState> = (0..90)
        .map(|i| q(&festival(&ids, 5.0 + i as f64 * dt)))
        .collect();
    for i in 3..states.len() {
        key_max = key_max.max(delta::encode(&states[i], None).len());
        d1_sum += assert_round_trip(&states[i], Some(&states[i - 1]));
        d3_sum += assert_round_trip(&states[i], Some(&states[i - 3]));
        n += 1;
    }
    let (d1, d3) = (d1_sum / n, d3_sum / n);
    println!(
        "20 kites: keyframe {key_max} B, delta vs previous {d1} B ({:.0} kbit/s at 30 Hz), vs 3 back {d3} B",
        d1 as f64 * 30.0 * 8.0 / 1000.0
    );
    assert!(
        d1 * 2 < key_max,
        "delta {d1} B is not much smaller than a keyframe {key_max} B"
    );
    assert!(
        d3 <= 1066,
        "delta against an older baseline {d3} B exceeds the 256 kbit/s budget"
    );
}

#[test]
fn each_kite_record_is_independent_of_the_others() {
    // Changing one kite changes only its record: the others stay "unchanged" (2 bytes).
    let a = q(&festival(&[1, 2, 3], 0.0));
    let mut w = festival(&[1, 2, 3], 0.0);
    w.kites[1] = flying_kite(2, 0.5, 2, 20);
    let b = q(&w);
    let bytes = delta::encode(&b, Some(&a));
    assert_eq!(
        &bytes[3..5],
        &[1, delta::KIND_UNCHANGED],
        "kite 1 unchanged"
    );
    assert_eq!(
        &bytes[bytes.len() - 4..],
        &[3, delta::KIND_UNCHANGED, 0, 0],
        "kite 3 unchanged"
    );
}
