//! What a client keeps between snapshots: the baselines it decoded (the server codes each
//! snapshot against one the client acknowledged), the latest decoded state and the static
//! description of every kite. Sans-IO: feed it every snapshot and event in arrival order, and
//! acknowledge the tick of each snapshot it decoded.
//!
//! The terminal client, the bots and the server tests all decode through [`SnapshotDecoder`].

use std::cell::OnceCell;
use std::collections::{HashMap, VecDeque};
use std::sync::Arc;

use crate::delta::{self, DeltaError};
use crate::msg::{Event, KiteInfo, Snapshot, Welcome};
use crate::quant::{QuantState, WorldState};
use crate::{KiteId, Tick};

/// Decoded states kept as baselines: the server codes against a tick this client acknowledged,
/// which is at most a round trip old (64 snapshots at 30 Hz are two seconds). The server keeps
/// no more history than this (`docs/protocol.md`).
pub const BASELINES_KEPT: usize = 64;

/// Why a snapshot was not decoded. Neither changes the decoder's state.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SnapshotError {
    /// The snapshot's baseline is not among the kept states (dropped, not acknowledged).
    #[error("snapshot against unknown baseline {0}")]
    UnknownBaseline(Tick),
    /// The payload does not decode.
    #[error("bad snapshot payload: {0}")]
    Payload(DeltaError),
}

/// Baselines and the latest decoded state of a room, from a welcome on.
pub struct SnapshotDecoder {
    welcome: Welcome,
    /// (tick, state), oldest first; at most [`BASELINES_KEPT`].
    baselines: VecDeque<(Tick, Arc<QuantState>)>,
    /// The newest state decoded, turned into metres only when asked for ([`Self::latest`]):
    /// a load-test client that only counts snapshots never pays for it.
    latest: Option<(Tick, Arc<QuantState>, OnceCell<WorldState>)>,
    /// Static description of every kite known, from the welcome and `kite_added` events.
    kites: HashMap<KiteId, KiteInfo>,
}

impl SnapshotDecoder {
    pub fn new(welcome: Welcome) -> Self {
        let kites = welcome
            .room
            .kites
            .iter()
            .map(|k| (k.id, k.clone()))
            .collect();
        Self {
            welcome,
            baselines: VecDeque::new(),
            latest: None,
            kites,
        }
    }

    pub fn welcome(&self) -> &Welcome {
        &self.welcome
    }

    /// Decodes `snap` against the baseline it names; on success its state becomes a baseline
    /// and, when newer than the latest, the latest, which is returned. The caller acknowledges
    /// `snap.tick`. Over one connection snapshot ticks only grow, so the state returned is
    /// `snap`'s own.
    pub fn apply(&mut self, snap: &Snapshot) -> Result<&WorldState, SnapshotError> {
        self.accept(snap)?;
        Ok(self.latest().expect("just decoded").1)
    }

    /// [`Self::apply`] without turning the state into metres (done on [`Self::latest`]):
    /// returns the snapshot's tick.
    pub fn accept(&mut self, snap: &Snapshot) -> Result<Tick, SnapshotError> {
        let baseline = if snap.keyframe {
            None
        } else {
            let found = self
                .baselines
                .iter()
                .rev()
                .find(|(t, _)| *t == snap.baseline);
            Some(
                found
                    .ok_or(SnapshotError::UnknownBaseline(snap.baseline))?
                    .1
                    .as_ref(),
            )
        };
        let mut q = delta::decode(&snap.payload, baseline).map_err(SnapshotError::Payload)?;
        // The speeds travel beside the payload; a count that is not the particles' is ignored.
        if snap.wind_speeds.len() == q.wind_particles.len() {
            q.wind_speeds.clone_from(&snap.wind_speeds);
        }
        let q = Arc::new(q);
        if self.baselines.len() == BASELINES_KEPT {
            self.baselines.pop_front();
        }
        self.baselines.push_back((snap.tick, q.clone()));
        if self.latest.as_ref().is_none_or(|(t, _, _)| *t < snap.tick) {
            self.latest = Some((snap.tick, q, OnceCell::new()));
        }
        Ok(snap.tick)
    }

    /// Keeps the kite descriptions up to date (`kite_added`, `kite_removed`).
    pub fn on_events(&mut self, events: &[Event]) {
        for e in events {
            match e {
                Event::KiteAdded { kite } => {
                    self.kites.insert(kite.id, kite.clone());
                }
                Event::KiteRemoved { kite_id } => {
                    self.kites.remove(kite_id);
                }
                _ => {}
            }
        }
    }

    /// Latest decoded state and its tick.
    pub fn latest(&self) -> Option<(Tick, &WorldState)> {
        let ranges = &self.welcome.room.ranges;
        self.latest
            .as_ref()
            .map(|(t, q, w)| (*t, w.get_or_init(|| q.dequantize(ranges))))
    }

    /// Number of kites in the latest state, without turning it into metres.
    pub fn latest_kite_count(&self) -> Option<usize> {
        self.latest.as_ref().map(|(_, q, _)| q.kites.len())
    }

    pub fn kite_info(&self, id: KiteId) -> Option<&KiteInfo> {
        self.kites.get(&id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::RoomInfo;
    use crate::quant::{KiteState, QuantRanges};
    use crate::PROTOCOL_VERSION;

    fn kite_info(id: KiteId) -> KiteInfo {
        KiteInfo {
            id,
            name: format!("kite {id}"),
            color: "#ff006e".into(),
            faces: vec![],
            tails: 0,
            pilot: None,
        }
    }

    fn welcome() -> Welcome {
        Welcome {
            version: PROTOCOL_VERSION,
            player_id: 1,
            kite_id: Some(1),
            tick_hz: 60.0,
            snapshot_hz: 30.0,
            room: RoomInfo {
                name: "festival".into(),
                description: String::new(),
                kites: vec![kite_info(1)],
                wind_m_s: [5.0, 0.0, 0.0],
                sph_wind: false,
                ranges: QuantRanges::default(),
                rooms: vec![],
                room_list: vec![],
            },
            resume_token: None,
            resume_grace_s: 30.0,
            name: "ada".into(),
        }
    }

    fn world(x: f32, ids: &[u32]) -> WorldState {
        WorldState {
            kites: ids
                .iter()
                .map(|&id| KiteState {
                    id,
                    position: [x, 20.0, id as f32],
                    orientation: [0.0, 0.0, 0.0, 1.0],
                    line_length_m: 30.0,
                    hand: [0.0, 1.0, id as f32],
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        }
    }

    /// The server side of the exchange, in memory: states quantized and coded like a room does.
    fn snapshot(tick: Tick, state: &WorldState, baseline: Option<(Tick, &WorldState)>) -> Snapshot {
        let r = QuantRanges::default();
        let q = QuantState::quantize(state, &r);
        let payload = match baseline {
            Some((_, b)) => delta::encode(&q, Some(&QuantState::quantize(b, &r))),
            None => delta::encode(&q, None),
        };
        Snapshot {
            tick,
            baseline: baseline.map_or(tick, |(t, _)| t),
            keyframe: baseline.is_none(),
            ack_input: 0,
            payload,
            wind_speeds: q.wind_speeds,
        }
    }

    #[test]
    fn wind_speeds_beside_the_payload_decode_within_half_a_step_and_a_wrong_count_is_dropped() {
        let mut w = world(1.0, &[1]);
        w.wind_particles = (0..40).map(|i| [i as f32, 5.0, 0.0]).collect();
        // 0 .. 39 m/s: the top ones beyond the byte's range are clamped to 31.875 m/s.
        w.wind_speeds_m_s = (0..40).map(|i| i as f32 * 0.977).collect();
        let mut d = SnapshotDecoder::new(welcome());
        let got = d.apply(&snapshot(3, &w, None)).unwrap().clone();
        assert_eq!(got.wind_speeds_m_s.len(), 40);
        let top = 255.0 * crate::quant::WIND_SPEED_STEP_M_S;
        for (a, b) in got.wind_speeds_m_s.iter().zip(&w.wind_speeds_m_s) {
            let want = b.min(top);
            assert!(
                (a - want).abs() <= crate::quant::WIND_SPEED_STEP_M_S / 2.0,
                "{a} for {b}"
            );
        }
        let mut short = snapshot(5, &w, None);
        short.wind_speeds.pop();
        assert!(d.apply(&short).unwrap().wind_speeds_m_s.is_empty());
    }

    #[test]
    fn deltas_decode_against_the_baseline_they_name_among_those_kept() {
        let mut d = SnapshotDecoder::new(welcome());
        let w0 = world(1.0, &[1, 2]);
        let w1 = world(2.0, &[1, 2, 3]);
        let w2 = world(3.0, &[2, 3]);
        d.apply(&snapshot(10, &w0, None)).unwrap();
        d.apply(&snapshot(12, &w1, Some((10, &w0)))).unwrap();
        // Coded against the older tick 10, not the latest 12 (an ack still in flight).
        let s = d
            .apply(&snapshot(14, &w2, Some((10, &w0))))
            .unwrap()
            .clone();
        assert_eq!(s.kites.iter().map(|k| k.id).collect::<Vec<_>>(), [2, 3]);
        assert!((s.kites[0].position[0] - 3.0).abs() < 0.01);
        assert_eq!(d.latest().unwrap().0, 14);
    }

    #[test]
    fn a_delta_decodes_to_what_a_keyframe_of_the_same_state_gives() {
        let (w0, w1) = (world(1.0, &[1, 2]), world(4.5, &[1, 2]));
        let mut by_delta = SnapshotDecoder::new(welcome());
        by_delta.apply(&snapshot(2, &w0, None)).unwrap();
        let delta = snapshot(4, &w1, Some((2, &w0)));
        let key = snapshot(4, &w1, None);
        assert!(delta.payload.len() < key.payload.len());
        let from_delta = by_delta.apply(&delta).unwrap().clone();
        let mut by_key = SnapshotDecoder::new(welcome());
        assert_eq!(by_key.apply(&key).unwrap(), &from_delta);
    }

    #[test]
    fn a_delta_against_an_unknown_baseline_is_refused_and_changes_nothing() {
        let mut d = SnapshotDecoder::new(welcome());
        let w0 = world(1.0, &[1]);
        d.apply(&snapshot(10, &w0, None)).unwrap();
        let err = d
            .apply(&snapshot(12, &world(2.0, &[1]), Some((11, &w0))))
            .unwrap_err();
        assert_eq!(err, SnapshotError::UnknownBaseline(11));
        assert_eq!(d.latest().unwrap().0, 10);
        assert_eq!(d.baselines.len(), 1);
    }

    #[test]
    fn a_payload_that_does_not_decode_is_refused_and_changes_nothing() {
        let mut d = SnapshotDecoder::new(welcome());
        let w0 = world(1.0, &[1]);
        d.apply(&snapshot(10, &w0, None)).unwrap();
        let mut cut = snapshot(12, &world(2.0, &[1]), Some((10, &w0)));
        cut.payload.truncate(cut.payload.len() - 1);
        assert!(matches!(d.apply(&cut), Err(SnapshotError::Payload(_))));
        assert_eq!(d.latest().unwrap().0, 10);
        assert_eq!(d.baselines.len(), 1);
    }

    #[test]
    fn an_older_snapshot_arriving_late_does_not_replace_the_latest() {
        let mut d = SnapshotDecoder::new(welcome());
        let (w18, w20, w22) = (world(4.0, &[1]), world(5.0, &[1]), world(6.0, &[1]));
        d.apply(&snapshot(20, &w20, None)).unwrap();
        d.apply(&snapshot(18, &w18, None)).unwrap();
        assert_eq!(d.latest().unwrap().0, 20);
        // It is a baseline all the same.
        d.apply(&snapshot(22, &w22, Some((18, &w18)))).unwrap();
        assert_eq!(d.latest().unwrap().0, 22);
    }

    #[test]
    fn only_the_last_baselines_are_kept() {
        let mut d = SnapshotDecoder::new(welcome());
        let w = world(1.0, &[1]);
        for t in 0..(BASELINES_KEPT as u64 + 10) {
            d.apply(&snapshot(t, &w, None)).unwrap();
        }
        assert_eq!(d.baselines.len(), BASELINES_KEPT);
        assert!(d.apply(&snapshot(100, &w, Some((5, &w)))).is_err());
        assert!(d.apply(&snapshot(101, &w, Some((70, &w)))).is_ok());
    }

    #[test]
    fn kite_descriptions_follow_the_welcome_and_the_events() {
        let mut d = SnapshotDecoder::new(welcome());
        assert_eq!(d.kite_info(1).unwrap().name, "kite 1");
        assert!(d.kite_info(2).is_none());
        d.on_events(&[
            Event::KiteAdded { kite: kite_info(2) },
            Event::KiteRemoved { kite_id: 1 },
            Event::Left { player_id: 7 },
        ]);
        assert!(d.kite_info(1).is_none());
        assert_eq!(d.kite_info(2).unwrap().name, "kite 2");
    }
}
