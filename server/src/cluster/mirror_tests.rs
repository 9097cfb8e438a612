//! An edge's mirror against `kitefest serve`, without NATS: one room serving its own clients
//! and a twin room (same scene, same joins and inputs) publishing its stream as a room process
//! does, decoded as the edge decodes it and fed to mirrors opened at different times.

use std::sync::Arc;

use bytes::Bytes;
use kitefest_protocol::codec::decode_server;
use kitefest_protocol::msg::{Event, Input, Role, ServerMsg, View, Welcome};
use kitefest_protocol::{PlayerId, Tick, PROTOCOL_VERSION};
use tokio::sync::mpsc;

use super::mirror::{EdgeClient, JoinAt, MirrorCore, RoomOut};
use super::room_host::test_sink;
use super::{decode, EventsMsg, StateMsg};
use crate::config::Limits;
use crate::fanout::{send_queue, QueueReceiver};
use crate::metrics::RoomMetrics;
use crate::room::{JoinRequest, RoomCore};
use crate::room_runner::ChannelLink;

const EPOCH: u64 = 7;

fn festival_200() -> RoomCore<ChannelLink> {
    RoomCore::new(
        crate::interest_tests::festival_200_setup(),
        Arc::new(RoomMetrics::default()),
    )
}

/// A connection's queue the test reads: the link and its other end.
fn link() -> (ChannelLink, QueueReceiver) {
    let (tx, rx) = send_queue(Limits::default().send_queue_frames);
    (
        ChannelLink {
            frames: tx,
            kick: None,
        },
        rx,
    )
}

fn drain(rx: &mut QueueReceiver, into: &mut Vec<Bytes>) {
    while let Some(f) = rx.try_recv() {
        into.push(
            f.now()
                .expect("frames are filled in by the time the tick returns"),
        );
    }
}

fn join(room: &mut RoomCore<ChannelLink>, id: PlayerId, role: Role, link: ChannelLink) -> Welcome {
    room.join(JoinRequest {
        player_id: id,
        version: PROTOCOL_VERSION,
        name: format!("p{id}"),
        role,
        passcode: None,
        resume_token: None,
        color: None,
        link,
    })
    .expect("joined")
}

/// The twin room's stream as an edge gets it: (epoch, seq, message), decoded from the bytes.
fn published(rx: &mut mpsc::Receiver<(String, Bytes)>) -> Vec<(u64, u64, RoomOut)> {
    let mut out = Vec::new();
    while let Ok((subject, bytes)) = rx.try_recv() {
        if subject.ends_with(".state") {
            let s: StateMsg = decode(&bytes).expect("state decodes");
            out.push((s.epoch, s.seq, RoomOut::State(s, false)));
        } else {
            let e: EventsMsg = decode(&bytes).expect("events decode");
            out.push((e.epoch, e.seq, RoomOut::Events(e)));
        }
    }
    out
}

fn feed(mirror: &mut MirrorCore, msgs: &[(u64, u64, RoomOut)]) {
    for (epoch, seq, m) in msgs {
        let m = match m {
            RoomOut::State(s, old) => RoomOut::State(s.clone(), *old),
            RoomOut::Events(e) => RoomOut::Events(e.clone()),
        };
        assert!(
            mirror.room_out(*epoch, *seq, m).is_empty(),
            "no client lost"
        );
    }
}

fn snapshot_frames(frames: &[Bytes]) -> Vec<(Tick, bool, Bytes)> {
    frames
        .iter()
        .filter_map(|f| match decode_server(f).expect("frames decode") {
            ServerMsg::Snapshot(s) => Some((s.tick, s.keyframe, f.clone())),
            _ => None,
        })
        .collect()
}

/// The same version-2 clients (a spectator with a view, a pilot steering) get byte-identical
/// snapshots from `kitefest serve`'s room and from edges fed the twin room's published states:
/// an edge that mirrored the room from its start with another client, and one opened later.
/// (The floor slots of the interest groups follow the room's snapshot number; counted by the
/// mirror, as they were, the later edge's far kites are refreshed on other snapshots.)
#[test]
fn an_edge_gives_a_version_2_client_the_bytes_serve_gives_it() {
    let mut serve = festival_200();
    let mut twin = festival_200();
    let (ptx, mut prx) = mpsc::channel(100_000);
    let (sink, join_at) = test_sink("festival-200", EPOCH, ptx);
    twin.set_remote(sink);
    let limits = Limits::default();
    let mut early = MirrorCore::new(limits.clone(), Arc::new(RoomMetrics::default()));
    let mut late = MirrorCore::new(limits.clone(), Arc::new(RoomMetrics::default()));
    let at = |id: PlayerId| -> JoinAt { join_at.lock().unwrap().remove(&id).expect("joined") };

    // An early spectator of the first edge (elsewhere in the room), in both rooms.
    let (l, mut serve_x) = link();
    join(&mut serve, 1, Role::Spectator, l);
    let (l, _twin_x) = link();
    let w = join(&mut twin, 1, Role::Spectator, l);
    let (l, mut early_rx) = link();
    assert!(early
        .admit(
            EdgeClient::new(1, 1, PROTOCOL_VERSION, None, l),
            w.room.ranges.clone(),
            at(1)
        )
        .is_empty());
    let far = View {
        eye: [-150.0, 40.0, 120.0],
        target: [0.0, 20.0, 0.0],
        fov_deg: 60.0,
    };
    serve.view(1, far);
    early.set_view(1, far);
    let mut early_frames = Vec::new();
    for t in 0..80 {
        serve.tick();
        twin.tick();
        let msgs = published(&mut prx);
        feed(&mut early, &msgs);
        if t >= 40 {
            feed(&mut late, &msgs);
        }
        drain(&mut early_rx, &mut early_frames);
        drain(&mut serve_x, &mut Vec::new());
    }
    assert!(!snapshot_frames(&early_frames).is_empty());

    // Now eve (a spectator looking at the near rows) and ada (a pilot) join: in serve, in the
    // twin, and on both edges (ada on the early one).
    let view = View {
        eye: [10.0, 12.0, -30.0],
        target: [0.0, 25.0, 40.0],
        fov_deg: 60.0,
    };
    let (l, mut serve_eve) = link();
    join(&mut serve, 2, Role::Spectator, l);
    let (l, mut serve_ada) = link();
    let ada_kite = join(&mut serve, 3, Role::Pilot, l).kite_id;
    let (l, _twin_eve) = link();
    let w = join(&mut twin, 2, Role::Spectator, l);
    let (l, _twin_ada) = link();
    let wa = join(&mut twin, 3, Role::Pilot, l);
    assert_eq!(wa.kite_id, ada_kite, "the twins give ada the same kite");
    let (at_eve, at_ada) = (at(2), at(3));
    let (l, mut early_eve) = link();
    early.admit(
        EdgeClient::new(12, 2, PROTOCOL_VERSION, None, l),
        w.room.ranges.clone(),
        at_eve,
    );
    let (l, mut late_eve) = link();
    late.admit(
        EdgeClient::new(22, 2, PROTOCOL_VERSION, None, l),
        w.room.ranges.clone(),
        at_eve,
    );
    let (l, mut early_ada) = link();
    early.admit(
        EdgeClient::new(13, 3, PROTOCOL_VERSION, wa.kite_id, l),
        w.room.ranges.clone(),
        at_ada,
    );
    serve.view(2, view);
    early.set_view(12, view);
    late.set_view(22, view);

    let mut got: [Vec<Bytes>; 5] = Default::default();
    for t in 0..240 {
        if t == 30 {
            let input = Input {
                seq: 1,
                hand_target: Some([3.0, 1.5, 2.0]),
                ..Input::default()
            };
            serve.input(3, input);
            twin.input(3, input);
        }
        serve.tick();
        twin.tick();
        let msgs = published(&mut prx);
        feed(&mut early, &msgs);
        feed(&mut late, &msgs);
        for (rx, into) in [
            &mut serve_eve,
            &mut early_eve,
            &mut late_eve,
            &mut serve_ada,
            &mut early_ada,
        ]
        .into_iter()
        .zip(got.iter_mut())
        {
            drain(rx, into);
        }
        drain(&mut early_rx, &mut early_frames);
        drain(&mut serve_x, &mut Vec::new());
    }
    let [s_eve, e_eve, l_eve, s_ada, e_ada] = got.map(|f| snapshot_frames(&f));
    assert!(
        s_eve.len() >= 115,
        "eve got {} snapshots from serve",
        s_eve.len()
    );
    let deltas = s_eve.iter().filter(|(_, key, _)| !key).count();
    assert!(deltas >= 100, "eve's snapshots are deltas: {deltas}");
    // The interest encoding is at work: eve's payloads are far below every kite's full record.
    let mean = s_eve.iter().map(|(_, _, b)| b.len()).sum::<usize>() / s_eve.len();
    assert!(mean < 1500, "eve's snapshots average {mean} bytes");
    let acks: Vec<u32> = s_ada
        .iter()
        .map(|(_, _, b)| match decode_server(b).expect("decodes") {
            ServerMsg::Snapshot(s) => s.ack_input,
            _ => unreachable!(),
        })
        .collect();
    assert!(acks.contains(&0) && acks.contains(&1), "ada's input echoed");
    for (what, a, b) in [
        ("eve: serve and the early edge", &s_eve, &e_eve),
        ("eve: serve and the late edge", &s_eve, &l_eve),
        ("ada: serve and the early edge", &s_ada, &e_ada),
    ] {
        assert_eq!(a.len(), b.len(), "{what}: snapshot counts");
        for ((ta, _, ba), (tb, _, bb)) in a.iter().zip(b) {
            assert_eq!(ta, tb, "{what}: ticks");
            assert!(ba == bb, "{what}: the snapshot of tick {ta} differs");
        }
    }
}

/// A pilot's join answered after the room has already published the events that follow its
/// welcome (its own `joined` and `kite_added` among them): the edge replays them to it, once,
/// and not the events from before the welcome; the next events come as usual.
#[test]
fn events_published_while_a_join_reply_is_in_flight_reach_the_new_client() {
    let mut room = festival_200();
    let (ptx, mut prx) = mpsc::channel(100_000);
    let (sink, join_at) = test_sink("festival-200", EPOCH, ptx);
    room.set_remote(sink);
    let mut edge = MirrorCore::new(Limits::default(), Arc::new(RoomMetrics::default()));
    // A spectator already on the edge.
    let (l, _) = link();
    let w = join(&mut room, 1, Role::Spectator, l);
    let at1 = join_at.lock().unwrap().remove(&1).expect("joined");
    let (l, mut old_rx) = link();
    edge.admit(
        EdgeClient::new(1, 1, 2, None, l),
        w.room.ranges.clone(),
        at1,
    );
    for _ in 0..4 {
        room.tick();
    }
    feed(&mut edge, &published(&mut prx));
    // The pilot joins; the room ticks on (its join's events go out) before the reply arrives.
    let (l, _) = link();
    let w = join(&mut room, 2, Role::Pilot, l);
    let kite = w.kite_id.expect("a pilot's kite");
    let at2 = join_at.lock().unwrap().remove(&2).expect("joined");
    for _ in 0..4 {
        room.tick();
    }
    feed(&mut edge, &published(&mut prx));
    let (l, mut new_rx) = link();
    edge.admit(
        EdgeClient::new(2, 2, 2, Some(kite), l),
        w.room.ranges.clone(),
        at2,
    );
    // Later events come as usual: a third client's join.
    let (l, _) = link();
    join(&mut room, 3, Role::Spectator, l);
    room.tick();
    feed(&mut edge, &published(&mut prx));
    let events = |rx: &mut QueueReceiver| -> Vec<Event> {
        let mut frames = Vec::new();
        drain(rx, &mut frames);
        frames
            .iter()
            .filter_map(|f| match decode_server(f).expect("decodes") {
                ServerMsg::Events { events, .. } => Some(events),
                _ => None,
            })
            .flatten()
            .collect()
    };
    let got = events(&mut new_rx);
    let added = |evs: &[Event]| {
        evs.iter()
            .filter(|e| matches!(e, Event::KiteAdded { kite: k } if k.id == kite))
            .count()
    };
    assert_eq!(added(&got), 1, "its kite_added, once: {got:?}");
    assert_eq!(
        got.iter()
            .filter(|e| matches!(e, Event::Joined { player_id: 2, .. }))
            .count(),
        1,
        "its own joined, once: {got:?}"
    );
    assert!(
        got.iter()
            .any(|e| matches!(e, Event::Joined { player_id: 3, .. })),
        "later events as usual: {got:?}"
    );
    assert!(
        !got.iter()
            .any(|e| matches!(e, Event::Joined { player_id: 1, .. })),
        "nothing from before its welcome: {got:?}"
    );
    // The client that was there all along saw the pilot's kite come once too.
    assert_eq!(added(&events(&mut old_rx)), 1);
}
