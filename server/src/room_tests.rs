//! The room core without sockets or clocks: messages in, ticks by hand, frames out.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;
use std::sync::Arc;
use std::time::Duration;

use bytes::Bytes;
use kitefest_protocol::codec::decode_server;
use kitefest_protocol::msg::{ErrorCode, Event, Input, Role, ServerMsg};
use kitefest_protocol::quant::QuantState;

use crate::config::Limits;
use crate::fanout::Frame;
use crate::metrics::RoomMetrics;
use crate::room::{ClientLink, JoinRequest, LinkError, PilotPolicy, RoomCore, RoomSetup};
use crate::room_runner::Pacer;
use crate::sim::Scene;
use crate::snapshot_codec;

/// A send queue in memory; the test plays the connection that reads it (or does not).
#[derive(Clone, Default)]
struct FakeLink(Rc<RefCell<FakeQueue>>);

#[derive(Default)]
struct FakeQueue {
    frames: VecDeque<Frame>,
    capacity: usize,
    kicked: Option<ErrorCode>,
}

impl FakeLink {
    fn new(capacity: usize) -> Self {
        FakeLink(Rc::new(RefCell::new(FakeQueue {
            capacity,
            ..FakeQueue::default()
        })))
    }
    fn take(&self) -> Vec<Bytes> {
        self.0
            .borrow_mut()
            .frames
            .drain(..)
            .map(|f| f.now().expect("the tick filled its frames in"))
            .collect()
    }
    fn kicked(&self) -> Option<ErrorCode> {
        self.0.borrow().kicked
    }
}

impl ClientLink for FakeLink {
    fn free_slots(&self) -> usize {
        let q = self.0.borrow();
        q.capacity - q.frames.len()
    }
    fn try_send(&mut self, frame: Frame) -> Result<(), LinkError> {
        let mut q = self.0.borrow_mut();
        if q.frames.len() >= q.capacity {
            return Err(LinkError::Full);
        }
        q.frames.push_back(frame);
        Ok(())
    }
    fn kick(&mut self, code: ErrorCode, _reason: String) {
        self.0.borrow_mut().kicked = Some(code);
    }
}

const SCENE: &str = include_str!("loopback_festival.toml");

pub(crate) fn setup(server_kites: usize, passcode: Option<&str>) -> RoomSetup {
    RoomSetup {
        name: "festival".into(),
        scene: Scene::from_toml("test", SCENE).expect("test scene"),
        policy: PilotPolicy::NewKite,
        server_kites: Some(server_kites),
        passcode: passcode.map(String::from),
        tick_hz: 60.0,
        snapshot_hz: 30.0,
        limits: Limits::default(),
        rooms: vec!["festival".into()],
        room_list: Vec::new(),
        physics_threads: 1,
        close_when_idle: None,
    }
}

fn room(server_kites: usize) -> (RoomCore<FakeLink>, Arc<RoomMetrics>) {
    let m = Arc::new(RoomMetrics::default());
    (RoomCore::new(setup(server_kites, None), m.clone()), m)
}

fn join(room: &mut RoomCore<FakeLink>, id: u32, role: Role, link: &FakeLink) -> Option<u32> {
    let req = JoinRequest {
        player_id: id,
        version: kitefest_protocol::PROTOCOL_VERSION,
        name: format!("p{id}"),
        role,
        passcode: None,
        resume_token: None,
        color: None,
        link: link.clone(),
    };
    room.join(req).expect("joined").kite_id
}

fn snapshots(frames: &[Bytes]) -> Vec<kitefest_protocol::msg::Snapshot> {
    frames
        .iter()
        .filter_map(|f| match decode_server(f).expect("server frames decode") {
            ServerMsg::Snapshot(s) => Some(s),
            _ => None,
        })
        .collect()
}

fn line_length(room: &RoomCore<FakeLink>, kite: u32) -> f32 {
    room.world()
        .kite_views()
        .iter()
        .find(|v| v.id == kite)
        .expect("kite")
        .line_length_m
}

#[test]
fn snapshots_go_out_at_the_snapshot_rate() {
    let (mut r, _) = room(1);
    let link = FakeLink::new(1000);
    join(&mut r, 1, Role::Spectator, &link);
    let sent = (0..600).filter(|_| r.tick()).count();
    assert_eq!(sent, 300, "60 Hz ticks, 30 Hz snapshots: 300 in 10 s");
    let snaps = snapshots(&link.take());
    assert_eq!(snaps.len(), 300);
    assert!(
        snaps.windows(2).all(|w| w[1].tick == w[0].tick + 2),
        "one snapshot every second tick"
    );
}

#[test]
fn one_encoding_per_distinct_baseline_shared_by_its_clients() {
    let (mut r, m) = room(1);
    let links: Vec<FakeLink> = (0..10).map(|_| FakeLink::new(100)).collect();
    // Five clients get the first snapshot; five join after it.
    for (i, l) in links[..5].iter().enumerate() {
        join(&mut r, i as u32 + 1, Role::Spectator, l);
    }
    while !r.tick() {}
    let first_snap = snapshots(&links[0].take())[0].clone();
    let first = first_snap.tick;
    for l in &links[1..5] {
        l.take();
    }
    for (i, l) in links[5..].iter().enumerate() {
        join(&mut r, i as u32 + 6, Role::Spectator, l);
    }
    let before = m.snapshot_encodings.get();
    while !r.tick() {}
    let after = m.snapshot_encodings.get();
    assert_eq!(
        after - before,
        2,
        "two baselines (the snapshot queued before, none): two encodings"
    );
    let frames: Vec<Bytes> = links
        .iter()
        .filter_map(|l| {
            l.take()
                .into_iter()
                .rev()
                .find(|f| !snapshots(std::slice::from_ref(f)).is_empty())
        })
        .collect();
    assert_eq!(frames.len(), 10);
    for group in [&frames[..5], &frames[5..]] {
        assert!(
            group.iter().all(|f| f.as_ptr() == group[0].as_ptr()),
            "same buffer for every client on a baseline"
        );
    }
    let older = &snapshots(&frames[..1])[0];
    let fresh = &snapshots(&frames[5..6])[0];
    assert_eq!((older.baseline, older.keyframe), (first, false));
    assert_eq!((fresh.baseline, fresh.keyframe), (fresh.tick, true));
    // The delta against the baseline decodes to exactly the state the keyframe carries.
    let base: QuantState =
        snapshot_codec::decode(&first_snap.payload, None).expect("first keyframe decodes");
    let key = snapshot_codec::decode(&fresh.payload, None).expect("keyframe decodes");
    let delta = snapshot_codec::decode(&older.payload, Some(&base)).expect("delta decodes");
    assert_eq!(delta, key);
    assert_ne!(key, base, "the world moved between the two snapshots");
}

#[test]
fn a_client_that_does_not_read_loses_snapshots_then_is_kicked() {
    let (mut r, m) = room(1);
    let slow = FakeLink::new(8);
    let good = FakeLink::new(8);
    join(&mut r, 1, Role::Spectator, &slow);
    join(&mut r, 2, Role::Spectator, &good);
    let limits = Limits::default();
    let mut good_got = 0;
    for _ in 0..400 {
        r.tick();
        good_got += snapshots(&good.take()).len();
    }
    assert_eq!(slow.kicked(), Some(ErrorCode::TooSlow));
    let dropped = m.snapshots_dropped.get();
    assert_eq!(
        dropped,
        limits.max_dropped_in_row as u64 + 1,
        "drops counted until the kick, none after"
    );
    assert!(
        slow.0.borrow().frames.len() <= 8,
        "the slow queue never grew past its bound"
    );
    assert_eq!(good_got, 200, "the reading client got every snapshot");
    assert_eq!(r.client_count(), 1);
    // The connection counts the client as dropped once, when it closes with `too_slow`.
    assert_eq!(m.clients_dropped_slow.get(), 0);
}

#[test]
fn a_pilot_steers_its_own_kite_only() {
    let (mut r, _) = room(1);
    let (la, lb, lc) = (
        FakeLink::new(1000),
        FakeLink::new(1000),
        FakeLink::new(1000),
    );
    let ka = join(&mut r, 1, Role::Pilot, &la).expect("pilot kite");
    let kb = join(&mut r, 2, Role::Pilot, &lb).expect("pilot kite");
    assert_eq!(join(&mut r, 3, Role::Spectator, &lc), None);
    for _ in 0..30 {
        r.tick();
    }
    let (a0, b0) = (line_length(&r, ka), line_length(&r, kb));
    let reel_out = Input {
        seq: 1,
        reel_rate_m_s: 2.0,
        ..Input::default()
    };
    r.input(2, reel_out);
    r.input(
        3,
        Input {
            seq: 1,
            reel_rate_m_s: -2.0,
            ..Input::default()
        },
    );
    for _ in 0..60 {
        r.tick();
    }
    let (a1, b1) = (line_length(&r, ka), line_length(&r, kb));
    assert!(
        (b1 - b0 - 2.0).abs() < 0.2,
        "B reeled out 2 m/s for 1 s: {b0} -> {b1}"
    );
    assert!(
        (a1 - a0).abs() < 0.05,
        "A's line is untouched by B and the spectator: {a0} -> {a1}"
    );
    let last = snapshots(&lb.take()).pop().expect("snapshot");
    assert_eq!(last.ack_input, 1, "the snapshot echoes the applied input");
}

/// The built-in festival: eight scene kites.
const FESTIVAL: &str = include_str!("../scenes/festival.toml");

#[test]
fn server_kites_keeps_that_many_kites_in_the_sky_pilots_taking_their_places() {
    let kites = |n: Option<usize>, pilots: u32| {
        let mut setup = setup(0, None);
        setup.scene = Scene::from_toml("festival", FESTIVAL).expect("festival scene");
        setup.server_kites = n;
        let mut r = RoomCore::new(setup, Arc::new(RoomMetrics::default()));
        let links: Vec<FakeLink> = (0..pilots).map(|_| FakeLink::new(1000)).collect();
        for (i, l) in links.iter().enumerate() {
            join(&mut r, i as u32 + 1, Role::Pilot, l);
        }
        r.tick();
        r.world().kite_ids().len()
    };
    // Regression: 0 and 3 gave the scene's 8 kites at 0 pilots, and 20 gave 20.
    assert_eq!(kites(None, 0), 8, "by default the scene's kites");
    assert_eq!(kites(Some(0), 0), 0);
    assert_eq!(kites(Some(3), 0), 3);
    assert_eq!(kites(Some(20), 0), 20);
    assert_eq!(kites(Some(3), 2), 3, "two pilots and one server kite");
    assert_eq!(kites(Some(3), 5), 5, "five pilots, no server kite");
    assert_eq!(kites(Some(0), 2), 2);
    assert_eq!(kites(None, 10), 10);
}

#[test]
fn server_kites_retire_as_pilots_come_and_return_as_they_leave() {
    let (mut r, _) = room(3);
    assert_eq!(
        r.world().kite_ids().len(),
        3,
        "the scene's kite topped up to three"
    );
    let links: Vec<FakeLink> = (0..4).map(|_| FakeLink::new(1000)).collect();
    for (i, l) in links.iter().enumerate() {
        join(&mut r, i as u32 + 1, Role::Pilot, l);
    }
    r.tick();
    assert_eq!(
        r.world().kite_ids().len(),
        4,
        "four pilots, no server kite left"
    );
    r.leave(1);
    r.leave(2);
    r.tick();
    assert_eq!(
        r.world().kite_ids().len(),
        3,
        "two pilots and one server kite"
    );
    let events: Vec<Event> = links[3]
        .take()
        .iter()
        .filter_map(|f| match decode_server(f).ok()? {
            ServerMsg::Events { events, .. } => Some(events),
            _ => None,
        })
        .flatten()
        .collect();
    assert!(events
        .iter()
        .any(|e| matches!(e, Event::Left { player_id: 1 })));
    assert!(
        events
            .iter()
            .filter(|e| matches!(e, Event::KiteRemoved { .. }))
            .count()
            >= 3
    );
    assert!(events
        .iter()
        .any(|e| matches!(e, Event::KiteAdded { kite } if kite.name.starts_with("skybot"))));
}

#[test]
fn a_wrong_or_missing_passcode_is_refused() {
    let m = Arc::new(RoomMetrics::default());
    let mut r: RoomCore<FakeLink> = RoomCore::new(setup(1, Some("kites")), m);
    let try_join = |r: &mut RoomCore<FakeLink>, code: Option<&str>| {
        let link = FakeLink::new(10);
        let req = JoinRequest {
            player_id: 1,
            version: 2,
            name: "x".into(),
            role: Role::Pilot,
            passcode: code.map(String::from),
            resume_token: None,
            color: None,
            link,
        };
        r.join(req).map(|_| ()).map_err(|e| e.code)
    };
    assert_eq!(
        try_join(&mut r, Some("kite")),
        Err(ErrorCode::WrongPasscode)
    );
    assert_eq!(try_join(&mut r, None), Err(ErrorCode::WrongPasscode));
    assert_eq!(
        r.world().kite_ids().len(),
        1,
        "a refused pilot gets no kite"
    );
    assert_eq!(try_join(&mut r, Some("kites")), Ok(()));
}

#[test]
fn pacer_keeps_the_rate_and_resyncs_after_a_stall() {
    let period = Duration::from_micros(16_667);
    let mut p = Pacer::new(period);
    let mut ticks = 0;
    for ms in 0..=10_000u64 {
        ticks += p.due(Duration::from_millis(ms)).0;
    }
    assert!(
        (600..=601).contains(&ticks),
        "{ticks} ticks in 10 s at 60 Hz"
    );
    let (n, late) = p.due(Duration::from_millis(12_000));
    assert_eq!(
        (n, late),
        (30, true),
        "a 2 s stall runs half a second of catch-up ticks, then resyncs"
    );
    assert_eq!(p.due(Duration::from_millis(12_001)).0, 0);
    // A short stall (0.3 s) is caught up in full: no simulated time is lost.
    let mut ticks = 0;
    for ms in (12_300..=19_800u64).step_by(300) {
        ticks += p.due(Duration::from_millis(ms)).0;
    }
    // From the resync at 12.0 s to 19.8 s: 7.8 s x 60 Hz.
    assert!(
        (467..=469).contains(&ticks),
        "{ticks} ticks in 7.8 s polled every 0.3 s"
    );
    assert!(p.until_next(Duration::from_millis(19_801)) <= period);
}

/// Regression: a pilot's kite once wore the same colour as a scene kite of the festival
/// (`#f2a900`, the second colour of the old palette, given to player 1).
#[test]
fn every_kite_in_the_room_wears_its_own_colour() {
    let scene = SCENE.replace("name = \"red\"", "name = \"red\"\ncolor = \"#f2a900\"");
    let mut s = setup(3, None);
    s.scene = Scene::from_toml("festival", &scene).expect("scene parses");
    let mut r: RoomCore<FakeLink> = RoomCore::new(s, Arc::new(RoomMetrics::default()));
    let links: Vec<FakeLink> = (0..6).map(|_| FakeLink::new(1000)).collect();
    for (i, l) in links.iter().enumerate() {
        join(&mut r, i as u32 + 1, Role::Pilot, l);
        r.tick();
        let colors: Vec<String> = r
            .world()
            .kite_views()
            .iter()
            .map(|v| v.color.to_lowercase())
            .collect();
        for (k, c) in colors.iter().enumerate() {
            assert!(
                !colors[k + 1..].contains(c),
                "after {} pilots, colour {c} worn twice in {colors:?}",
                i + 1
            );
        }
    }
}

#[test]
fn a_pilot_reeling_in_two_centimetre_segments_at_full_rate_keeps_the_room_running() {
    // regression: several merges in one step underflowed the kite's node and panicked the room.
    // On both line methods: XPBD's line of 1500 segments of 2 cm was reset (non-finite) as it
    // came in past about 6 m, its sweeps' stretch under the kite (issue 14 item 2, fixed by the
    // long-range attachments of `line::xpbd`).
    for method in ["csm", "xpbd"] {
        reel_in_two_centimetre_segments(method);
    }
}

fn reel_in_two_centimetre_segments(method: &str) {
    let scene = SCENE
        .replace("segment_length_m = 2.0", "segment_length_m = 0.02")
        .replace("method = \"xpbd\"", &format!("method = \"{method}\""));
    assert!(
        scene.contains("segment_length_m = 0.02")
            && scene.contains(&format!("method = \"{method}\"")),
        "the test scene's segment length and method are where this test expects them"
    );
    let mut s = setup(0, None);
    s.scene = Scene::from_toml("short-segments", &scene).expect("test scene");
    s.policy = PilotPolicy::SceneKite;
    let mut r = RoomCore::new(s, Arc::new(RoomMetrics::default()));
    let link = FakeLink::new(10_000);
    let kite = join(&mut r, 1, Role::Pilot, &link).expect("pilot kite");
    let start = line_length(&r, kite);
    let mut last = start;
    let node = |r: &RoomCore<FakeLink>| {
        let k = r.world().kites().iter().find(|k| k.id == kite);
        k.expect("the pilot's kite stays").node
    };
    assert!(
        node(&r) > 500,
        "the pilot's kite sits beyond 500 nodes of 2 cm: node {}",
        node(&r)
    );
    r.input(
        1,
        Input {
            seq: 1,
            reel_rate_m_s: -100.0,
            ..Input::default()
        },
    );
    for _ in 0..(8 * 60) {
        r.tick();
        link.take();
        assert!(node(&r) >= 3, "kite on node {}", node(&r));
        // a reset (non-finite state contained) would bring the line back to its launch length
        let now = line_length(&r, kite);
        assert!(
            now <= last + 1e-4,
            "the line grew while reeling in: {last} -> {now} m"
        );
        last = now;
    }
    let end = line_length(&r, kite);
    // the room keeps its shortest line (a few metres); the kite never reaches the hand
    assert!(end < 0.25 * start, "reeled in: {start} -> {end} m");
    assert_eq!(link.kicked(), None, "the pilot is still connected");
}

#[test]
fn a_pilot_gets_the_colour_it_asks_for_when_it_is_rrggbb() {
    let (mut r, _) = room(1);
    let mut join_with = |id: u32, color: &str| {
        let req = JoinRequest {
            player_id: id,
            version: kitefest_protocol::PROTOCOL_VERSION,
            name: format!("p{id}"),
            role: Role::Pilot,
            passcode: None,
            resume_token: None,
            color: Some(color.into()),
            link: FakeLink::new(10),
        };
        let welcome = r.join(req).expect("joined");
        let kite = welcome.kite_id.expect("a pilot's kite");
        welcome
            .room
            .kites
            .iter()
            .find(|k| k.id == kite)
            .expect("own kite in the welcome")
            .color
            .clone()
    };
    assert_eq!(join_with(2, "#123abc"), "#123abc");
    // Not `#rrggbb`: a palette colour, as without a request.
    let assigned = join_with(3, "blue");
    assert_ne!(assigned, "blue");
    assert!(
        kitefest_protocol::strict::valid_color(&assigned),
        "{assigned}"
    );
}
