//! Sessions in the room core: a dropped pilot is held for the grace period and resumed by its
//! token; names are unique in a room.

use std::sync::Arc;
use std::time::Duration;

use kitefest_protocol::client_state::SnapshotDecoder;
use kitefest_protocol::codec::decode_server;
use kitefest_protocol::msg::{Event, Input, PilotStatus, Role, ServerMsg, View, Welcome};
use kitefest_protocol::{OLDEST_PROTOCOL_VERSION, PROTOCOL_VERSION};

use crate::config::Limits;
use crate::metrics::RoomMetrics;
use crate::room::{JoinRequest, PilotPolicy, RoomCore, RoomSetup};
use crate::session_fuzz::MemLink;
use crate::sim::Scene;

const GRACE_TICKS: u64 = 30;

fn room(server_kites: usize) -> (RoomCore<MemLink>, Arc<RoomMetrics>) {
    let setup = RoomSetup {
        name: "festival".into(),
        scene: Scene::from_toml("test", include_str!("loopback_festival.toml")).expect("scene"),
        policy: PilotPolicy::NewKite,
        server_kites: Some(server_kites),
        passcode: None,
        tick_hz: 60.0,
        snapshot_hz: 30.0,
        limits: Limits {
            resume_grace: Duration::from_secs_f64(GRACE_TICKS as f64 / 60.0),
            ..Limits::default()
        },
        rooms: vec!["festival".into()],
        room_list: Vec::new(),
        physics_threads: 1,
        close_when_idle: None,
    };
    let m = Arc::new(RoomMetrics::default());
    (RoomCore::new(setup, m.clone()), m)
}

fn join(
    r: &mut RoomCore<MemLink>,
    conn: u32,
    name: &str,
    role: Role,
    token: Option<String>,
    link: &MemLink,
) -> Welcome {
    join_v(r, conn, PROTOCOL_VERSION, name, role, token, link)
}

fn join_v(
    r: &mut RoomCore<MemLink>,
    conn: u32,
    version: u16,
    name: &str,
    role: Role,
    token: Option<String>,
    link: &MemLink,
) -> Welcome {
    r.join(JoinRequest {
        player_id: conn,
        version,
        name: name.into(),
        role,
        passcode: None,
        resume_token: token,
        color: None,
        link: link.clone(),
    })
    .expect("joined")
}

fn events(link: &MemLink) -> Vec<Event> {
    link.take()
        .iter()
        .filter_map(|f| match decode_server(f).ok()? {
            ServerMsg::Events { events, .. } => Some(events),
            _ => None,
        })
        .flatten()
        .collect()
}

fn line_length(r: &RoomCore<MemLink>, kite: u32) -> Option<f32> {
    r.world()
        .kite_views()
        .iter()
        .find(|v| v.id == kite)
        .map(|v| v.line_length_m)
}

#[test]
fn a_dropped_pilot_is_held_on_its_last_input_and_resumed_by_its_token() {
    let (mut r, m) = room(0);
    let (ada, other) = (MemLink::new(1000), MemLink::new(1000));
    let w = join(&mut r, 1, "ada", Role::Pilot, None, &ada);
    join(&mut r, 2, "bob", Role::Spectator, None, &other);
    let kite = w.kite_id.expect("a kite");
    let token = w.resume_token.clone().expect("a pilot gets a token");
    assert_eq!(token.len(), 32);
    assert!(token.chars().all(|c| c.is_ascii_hexdigit()));
    assert_eq!(w.resume_grace_s, GRACE_TICKS as f32 / 60.0);
    // Reel out at 2 m/s, then the connection drops.
    r.input(
        1,
        Input {
            seq: 1,
            reel_rate_m_s: 2.0,
            ..Input::default()
        },
    );
    r.tick();
    r.disconnect(1);
    let at_drop = line_length(&r, kite).expect("the kite stays");
    for _ in 0..GRACE_TICKS / 2 {
        r.tick();
    }
    let held = line_length(&r, kite).expect("the kite is held");
    // 15 ticks at 2 m/s: the line went on reeling on the held input.
    assert!(
        (held - at_drop - 2.0 * 15.0 / 60.0).abs() < 0.05,
        "held {held}, at the drop {at_drop}"
    );
    assert!(events(&other).contains(&Event::PilotStatus {
        kite_id: kite,
        status: PilotStatus::Reconnecting
    }));
    assert_eq!((m.sessions_held.get(), m.clients.get()), (1, 1));
    // Resumed on a new connection: same player, kite, name; a fresh token.
    let again = MemLink::new(1000);
    let w2 = join(
        &mut r,
        3,
        "someone else",
        Role::Pilot,
        Some(token.clone()),
        &again,
    );
    assert_eq!(
        (w2.player_id, w2.kite_id, w2.name.as_str()),
        (1, Some(kite), "ada")
    );
    assert_ne!(w2.resume_token.as_deref(), Some(token.as_str()));
    r.tick();
    assert!(events(&other).contains(&Event::PilotStatus {
        kite_id: kite,
        status: PilotStatus::Flying
    }));
    assert_eq!(
        (
            m.sessions_held.get(),
            m.clients.get(),
            m.sessions_resumed.get()
        ),
        (0, 2, 1)
    );
    // The new connection steers; the old one's stale goodbye does nothing.
    r.leave(1);
    r.input(
        3,
        Input {
            seq: 2,
            ..Input::default()
        },
    );
    r.tick();
    let after = line_length(&r, kite).expect("still flying");
    r.tick();
    assert_eq!(
        line_length(&r, kite),
        Some(after),
        "reel stopped by the new input"
    );
    // The spent token opens a new session with a new kite.
    let late = MemLink::new(1000);
    let w3 = join(&mut r, 4, "ada", Role::Pilot, Some(token), &late);
    assert_ne!(w3.kite_id, Some(kite));
    assert_eq!(w3.name, "ada 2", "ada still flies: a unique name");
}

#[test]
fn after_the_grace_the_held_kite_leaves_and_a_server_kite_takes_its_place() {
    let (mut r, m) = room(2);
    let (ada, other) = (MemLink::new(1000), MemLink::new(1000));
    let w = join(&mut r, 1, "ada", Role::Pilot, None, &ada);
    join(&mut r, 2, "bob", Role::Spectator, None, &other);
    let kite = w.kite_id.expect("kite");
    assert_eq!(r.world().kite_ids().len(), 2, "ada and one server kite");
    r.disconnect(1);
    let dropped_at = r.tick_count();
    let mut gone_at = None;
    for _ in 0..2 * GRACE_TICKS {
        r.tick();
        if gone_at.is_none() && line_length(&r, kite).is_none() {
            gone_at = Some(r.tick_count());
        }
    }
    let gone_at = gone_at.expect("the held kite left");
    assert_eq!(
        gone_at - dropped_at,
        GRACE_TICKS + 1,
        "removed at the grace's end"
    );
    assert_eq!(r.world().kite_ids().len(), 2, "two server kites now");
    assert_eq!((m.sessions_expired.get(), m.sessions_held.get()), (1, 0));
    let ev = events(&other);
    assert!(ev
        .iter()
        .any(|e| matches!(e, Event::KiteRemoved { kite_id } if *kite_id == kite)));
    assert!(ev.iter().any(|e| matches!(e, Event::Left { player_id: 1 })));
    // The expired token opens a new session.
    let w2 = join(
        &mut r,
        5,
        "ada",
        Role::Pilot,
        w.resume_token.clone(),
        &MemLink::new(100),
    );
    assert_ne!((w2.player_id, w2.kite_id), (1, Some(kite)));
    assert_eq!(w2.name, "ada");
}

#[test]
fn a_goodbye_and_a_spectator_are_not_held() {
    let (mut r, m) = room(0);
    let w = join(&mut r, 1, "ada", Role::Pilot, None, &MemLink::new(100));
    let s = join(&mut r, 2, "eve", Role::Spectator, None, &MemLink::new(100));
    assert!(
        s.resume_token.is_none(),
        "spectators have nothing to resume"
    );
    r.leave(1);
    r.disconnect(2);
    assert_eq!(r.client_count(), 0);
    assert!(r.world().kite_ids().is_empty());
    assert_eq!(m.sessions_held.get(), 0);
    assert!(line_length(&r, w.kite_id.unwrap()).is_none());
}

#[test]
fn a_live_session_resumed_elsewhere_closes_its_old_connection() {
    let (mut r, _) = room(0);
    let old = MemLink::new(100);
    let w = join(&mut r, 1, "ada", Role::Pilot, None, &old);
    let w2 = join(
        &mut r,
        2,
        "ada",
        Role::Pilot,
        w.resume_token.clone(),
        &MemLink::new(100),
    );
    assert_eq!((w2.player_id, w2.kite_id), (w.player_id, w.kite_id));
    assert!(
        old.kicked().is_some(),
        "the half-open connection is told to go"
    );
    assert_eq!(r.client_count(), 1);
    // The old connection's end no longer names the session.
    r.disconnect(1);
    r.tick();
    assert_eq!(r.client_count(), 1);
}

#[test]
fn names_are_unique_in_a_room() {
    let (mut r, _) = room(0);
    let l = MemLink::new(100);
    let names: Vec<String> = ["ada", "ada", "ADA", "ada", "", ""]
        .iter()
        .enumerate()
        .map(|(i, n)| join(&mut r, i as u32 + 1, n, Role::Spectator, None, &l).name)
        .collect();
    assert_eq!(
        names,
        ["ada", "ada 2", "ADA 3", "ada 4", "pilot 5", "pilot 6"]
    );
    let long = "k".repeat(40);
    let a = join(&mut r, 10, &long, Role::Pilot, None, &l).name;
    let b = join(&mut r, 11, &long, Role::Pilot, None, &l).name;
    assert_eq!(a, "k".repeat(32));
    assert_eq!(b, format!("{} 2", "k".repeat(30)));
    // Events carry the room's name for the client.
    r.tick();
    assert!(events(&l)
        .iter()
        .any(|e| matches!(e, Event::Joined { player_id: 2, name } if name == "ada 2")));
}

/// The snapshots of `link`, in order.
fn snapshots(link: &MemLink) -> Vec<kitefest_protocol::msg::Snapshot> {
    link.take()
        .iter()
        .filter_map(|f| match decode_server(f).ok()? {
            ServerMsg::Snapshot(s) => Some(s),
            _ => None,
        })
        .collect()
}

#[test]
fn a_resumed_session_keeps_its_view_and_speaks_the_version_of_its_new_hello() {
    let (mut r, _) = room(3);
    let ada = MemLink::new(1000);
    let w = join(&mut r, 1, "ada", Role::Pilot, None, &ada);
    assert_eq!(w.version, PROTOCOL_VERSION);
    let view = View {
        eye: [-40.0, 12.0, 30.0],
        target: [0.0, 15.0, 0.0],
        fov_deg: 60.0,
    };
    r.view(1, view);
    for _ in 0..4 {
        r.tick();
    }
    assert!(!snapshots(&ada).is_empty(), "snapshots before the drop");
    r.disconnect(1);
    // A view from the dropped connection is no longer its session's.
    r.view(
        1,
        View {
            fov_deg: 10.0,
            ..view
        },
    );
    r.tick();
    r.tick();
    assert!(
        snapshots(&ada).is_empty(),
        "a held session is sent no snapshot"
    );
    // Resumed in version 2: the view is kept, the stream starts again from a keyframe that a
    // fresh decoder (the new connection's) decodes.
    let again = MemLink::new(1000);
    let w2 = join(
        &mut r,
        2,
        "ada",
        Role::Pilot,
        w.resume_token.clone(),
        &again,
    );
    assert_eq!((w2.version, w2.kite_id), (PROTOCOL_VERSION, w.kite_id));
    assert_eq!(r.session_view(2), Some((PROTOCOL_VERSION, Some(view))));
    let mut decoder = SnapshotDecoder::new(w2.clone());
    for _ in 0..6 {
        r.tick();
    }
    let snaps = snapshots(&again);
    assert!(snaps.len() >= 2, "snapshots after the resume");
    assert!(
        snaps[0].keyframe,
        "the new connection starts from a keyframe"
    );
    for s in &snaps {
        decoder
            .accept(s)
            .expect("every snapshot decodes on the new connection");
    }
    // Resumed again by a version-1 hello: the stream is in version 1, without the view
    // (a version-1 client has none).
    r.disconnect(2);
    let v1 = MemLink::new(1000);
    let w3 = join_v(
        &mut r,
        3,
        OLDEST_PROTOCOL_VERSION,
        "ada",
        Role::Pilot,
        w2.resume_token.clone(),
        &v1,
    );
    assert_eq!(
        (w3.version, w3.kite_id),
        (OLDEST_PROTOCOL_VERSION, w.kite_id)
    );
    assert_eq!(r.session_view(3), Some((OLDEST_PROTOCOL_VERSION, None)));
    let mut decoder = SnapshotDecoder::new(w3);
    r.tick();
    r.tick();
    let snaps = snapshots(&v1);
    assert!(!snaps.is_empty() && snaps[0].keyframe);
    for s in &snaps {
        decoder.accept(s).expect("version-1 snapshots decode");
        assert_eq!(s.payload[0], 1, "payload version 1");
    }
}
