//! Interest management through the room core, on the 200-kite festival: version-1 and
//! version-2 clients side by side, counted by ticks and bytes, no clock.

use std::cell::RefCell;
use std::collections::HashMap;
use std::rc::Rc;
use std::sync::Arc;

use kitefest_protocol::codec::decode_server;
use kitefest_protocol::delta;
use kitefest_protocol::msg::{ErrorCode, Role, ServerMsg, View};
use kitefest_protocol::quant::{kite_word_count, word, QuantRanges, QuantState};
use kitefest_protocol::{KiteId, Tick};

use crate::config::Limits;
use crate::fanout::Frame;
use crate::metrics::RoomMetrics;
use crate::room::{ClientLink, JoinRequest, LinkError, PilotPolicy, RoomCore, RoomSetup};
use crate::sim::Scene;

#[derive(Clone, Default)]
struct Link(Rc<RefCell<Vec<Frame>>>);

impl ClientLink for Link {
    fn free_slots(&self) -> usize {
        1000 - self.0.borrow().len()
    }
    fn try_send(&mut self, frame: Frame) -> Result<(), LinkError> {
        self.0.borrow_mut().push(frame);
        Ok(())
    }
    fn kick(&mut self, code: ErrorCode, reason: String) {
        panic!("kicked: {code:?} {reason}");
    }
}

/// A client as the protocol asks: decodes each snapshot against the baseline it names.
#[derive(Default)]
struct Client {
    link: Link,
    baselines: HashMap<Tick, QuantState>,
    /// (tick, state) of every snapshot decoded.
    states: Vec<(Tick, QuantState)>,
    /// Bytes of each snapshot message that was not a keyframe.
    delta_bytes: Vec<usize>,
    keyframes: usize,
    /// Keep only the count and the last state (a thousand clients).
    light: bool,
    decoded: usize,
}

impl Client {
    fn read(&mut self) {
        for f in self.link.0.borrow_mut().drain(..) {
            let f = f.now().expect("the tick filled its frames in");
            let ServerMsg::Snapshot(s) = decode_server(&f).expect("frame decodes") else {
                continue;
            };
            let base = (!s.keyframe).then(|| &self.baselines[&s.baseline]);
            let q = delta::decode(&s.payload, base).expect("payload decodes");
            if s.keyframe {
                self.keyframes += 1;
            } else {
                self.delta_bytes.push(f.len());
            }
            self.decoded += 1;
            if self.light {
                assert_eq!(q.kites.len(), 200, "every kite in every decoded state");
                self.baselines.retain(|t, _| *t + 8 > s.tick);
                self.baselines.insert(s.tick, q);
                continue;
            }
            self.baselines.insert(s.tick, q.clone());
            self.states.push((s.tick, q));
        }
    }
}

/// The festival-200 room as the tests of the snapshot path run it (one physics thread).
pub(crate) fn festival_200_setup() -> RoomSetup {
    let scene = Scene::from_toml("festival-200", include_str!("../scenes/festival-200.toml"))
        .expect("festival-200 parses");
    RoomSetup {
        name: "festival-200".into(),
        scene,
        policy: PilotPolicy::NewKite,
        server_kites: None,
        passcode: None,
        tick_hz: 60.0,
        snapshot_hz: 30.0,
        limits: Limits::default(),
        rooms: vec!["festival-200".into()],
        room_list: Vec::new(),
        physics_threads: 1,
        close_when_idle: None,
    }
}

fn festival_200() -> (RoomCore<Link>, Arc<RoomMetrics>) {
    let m = Arc::new(RoomMetrics::default());
    (RoomCore::new(festival_200_setup(), m.clone()), m)
}

fn join(r: &mut RoomCore<Link>, id: u32, version: u16, role: Role) -> (Client, Option<KiteId>) {
    let c = Client::default();
    let w = r
        .join(JoinRequest {
            player_id: id,
            version,
            name: format!("c{id}"),
            role,
            passcode: None,
            resume_token: None,
            color: None,
            link: c.link.clone(),
        })
        .expect("joined");
    assert_eq!(
        w.version, version,
        "the welcome answers in the hello's version"
    );
    (c, w.kite_id)
}

/// Ticks since `kite`'s record in `client`'s state at snapshot `i` was the server's (the
/// version-1 client's state, which carries every kite every snapshot): 0 when refreshed.
fn age_ticks(client: &Client, truth: &Client, i: usize, kite: KiteId) -> Tick {
    let (tick, state) = &client.states[i];
    let shown = &state.kite(kite).expect("every kite is in the state").words;
    truth
        .states
        .iter()
        .rev()
        .filter(|(t, _)| t <= tick)
        .find(|(_, s)| {
            s.kite(kite)
                .is_some_and(|k| k.words[..word::LINE_INNER] == shown[..word::LINE_INNER])
        })
        .map_or(Tick::MAX, |(t, _)| tick - t)
}

const BUDGET_BYTES_PER_SNAPSHOT: usize = 256_000 / 8 / 30;

#[test]
fn interest_v1_and_v2_clients_see_every_kite_near_ones_every_snapshot_far_ones_at_5_hz() {
    let (mut r, m) = festival_200();
    let (mut v1, _) = join(&mut r, 1, 1, Role::Spectator);
    let (mut v2, _) = join(&mut r, 2, 2, Role::Spectator);
    let (mut pilot, own) = join(&mut r, 3, 2, Role::Pilot);
    let own = own.expect("a pilot kite");
    let (mut viewer, _) = join(&mut r, 4, 2, Role::Spectator);
    // The viewer looks from just beside one far corner kite of the grid.
    let corner = r
        .world()
        .kite_views()
        .into_iter()
        .map(|v| (v.id, v.position))
        .min_by(|a, b| (a.1.x + a.1.z).total_cmp(&(b.1.x + b.1.z)));
    let (corner, corner_pos) = corner.expect("kites");
    let eye = corner_pos + glam::Vec3::new(-3.0, 0.0, -3.0);
    r.view(
        4,
        View {
            eye: eye.to_array(),
            target: corner_pos.to_array(),
            fov_deg: 60.0,
        },
    );
    for _ in 0..360 {
        r.tick();
        for c in [&mut v1, &mut v2, &mut pilot, &mut viewer] {
            c.read();
        }
    }
    let ranges = QuantRanges::default();
    let kites = r.world().kite_ids();
    assert_eq!(kites.len(), 200, "the pilot took a server kite's place");
    for c in [&v1, &v2, &pilot, &viewer] {
        assert_eq!(c.states.len(), 180, "every snapshot arrives");
        assert_eq!(
            c.keyframes, 1,
            "one keyframe, then deltas on the last snapshot queued"
        );
        for (_, s) in &c.states {
            assert_eq!(s.kites.len(), 200, "every kite in every decoded state");
        }
    }
    // Version 1 gets every kite at full detail every snapshot.
    for (_, s) in &v1.states {
        for k in &s.kites {
            assert_eq!(k.words.len(), kite_word_count(&ranges, k.tails as usize));
        }
    }
    // Version 2: every kite at most 10 ticks (5 snapshots) old: at least 5 Hz of 60 Hz ticks;
    // the pilot's own kite and the viewer's corner kite fresh in every snapshot.
    let mut worst: Tick = 0;
    for (i, (tick, _)) in v2.states.iter().enumerate().skip(30) {
        assert_eq!(pilot.states[i].0, *tick);
        for &k in &kites {
            for c in [&v2, &pilot, &viewer] {
                worst = worst.max(age_ticks(c, &v1, i, k));
            }
        }
        assert_eq!(age_ticks(&pilot, &v1, i, own), 0, "own kite at tick {tick}");
        assert_eq!(
            age_ticks(&viewer, &v1, i, corner),
            0,
            "viewed kite at tick {tick}"
        );
        let own_words = &pilot.states[i].1.kite(own).unwrap().words;
        let full = kite_word_count(&ranges, pilot.states[i].1.kite(own).unwrap().tails as usize);
        assert_eq!(own_words.len(), full, "own kite with line shape and tails");
    }
    assert!(
        worst <= 10,
        "a kite was {worst} ticks old (5 Hz floor: at most 10)"
    );
    // Within 256 kbit/s at 30 snapshots/s, messages and all; version 1 is far above.
    for (what, c) in [
        ("v2", &v2),
        ("pilot", &pilot),
        ("viewer", &viewer),
        ("v1", &v1),
    ] {
        let mean = c.delta_bytes.iter().sum::<usize>() / c.delta_bytes.len();
        let max = *c.delta_bytes.iter().max().unwrap();
        eprintln!("{what}: mean {mean} B, max {max} B per snapshot (budget {BUDGET_BYTES_PER_SNAPSHOT} B)");
        if what == "v1" {
            assert!(mean > 2 * BUDGET_BYTES_PER_SNAPSHOT, "v1 {mean} B");
        } else {
            assert!(
                mean <= BUDGET_BYTES_PER_SNAPSHOT,
                "{what}: mean {mean} B per snapshot"
            );
        }
    }
    assert!(
        m.interest_groups.get() >= 4,
        "v1, centre, pilot and viewer groups"
    );
}

#[test]
fn interest_encodings_are_shared_per_group_at_a_thousand_clients() {
    let (mut r, m) = festival_200();
    let mut clients = Vec::new();
    for id in 1..=1000u32 {
        let role = if id <= 64 {
            Role::Pilot
        } else {
            Role::Spectator
        };
        let version = if id % 10 == 0 { 1 } else { 2 };
        let mut c = join(&mut r, id, version, role).0;
        c.light = true;
        clients.push(c);
        // Spectators look at one of eight places of the field.
        if role == Role::Spectator && version == 2 {
            let k = (id % 8) as f32;
            r.view(
                id,
                View {
                    eye: [-40.0 + 12.0 * k, 10.0, -60.0 + 15.0 * k],
                    target: [0.0, 15.0, 0.0],
                    fov_deg: 60.0,
                },
            );
        }
    }
    for _ in 0..60 {
        r.tick();
        clients.iter_mut().for_each(Client::read);
    }
    let before = m.snapshot_encodings.get();
    let mut snaps = 0;
    let mut cpu_ns = 0;
    for _ in 0..60 {
        let c0 = m.snapshot_send_cpu_ns.get();
        snaps += r.tick() as u64;
        cpu_ns += m.snapshot_send_cpu_ns.get() - c0;
        clients.iter_mut().for_each(Client::read);
    }
    let per_snapshot = (m.snapshot_encodings.get() - before) / snaps;
    let groups = m.interest_groups.get() as u64;
    let cpu_ms = cpu_ns as f64 / snaps as f64 / 1e6;
    eprintln!("1000 clients: {groups} groups, {per_snapshot} encodings and {cpu_ms:.2} ms CPU per snapshot");
    // One per group (64 pilots' own, 8 view cells, version 1 and the odd group change).
    assert!(groups <= 64 + 8 + 1 + 8, "{groups} groups");
    assert!(
        per_snapshot <= groups + 4,
        "{per_snapshot} encodings per snapshot for {groups} groups"
    );
    for c in &clients {
        assert_eq!(c.decoded, 60, "every client got every snapshot");
    }
}
