//! Sessions over loopback: a pilot whose TCP connection is aborted resumes with its token
//! (same kite, line length and name), others see it `reconnecting` then `flying`; after the
//! grace period the kite leaves and a server kite takes its place; a spent or wrong token is a
//! new session; a goodbye is not held; names are unique in a room.

mod server_support;

use std::time::{Duration, Instant};

use kitefest_protocol::msg::{ClientMsg, Event, Input, PilotStatus, Role, ServerMsg};
use kitefest_protocol::{KiteId, Tick};
use server_support::*;

fn named_hello(name: &str, token: Option<String>) -> ClientMsg {
    match hello("festival", Role::Pilot, None) {
        ClientMsg::Hello {
            version,
            room,
            passcode,
            role,
            ..
        } => ClientMsg::Hello {
            version,
            name: name.into(),
            room,
            passcode,
            role,
            resume_token: token,
            color: None,
        },
        _ => unreachable!(),
    }
}

/// Aborts the client's TCP connection (a reset, no close frame), as a network failure would.
fn abort(c: Client) {
    #[allow(deprecated)]
    c.ws.get_ref()
        .set_linger(Some(Duration::ZERO))
        .expect("SO_LINGER");
    drop(c);
}

/// Reads `c`'s messages (acknowledging snapshots) until `f` returns a value for one of them.
async fn watch<T>(c: &mut Client, what: &str, mut f: impl FnMut(&ServerMsg) -> Option<T>) -> T {
    let deadline = Instant::now() + DEADLINE;
    loop {
        assert!(Instant::now() < deadline, "no {what} within {DEADLINE:?}");
        let msg = match next(&mut c.ws, Duration::from_secs(10)).await {
            Got::Msg(m) => m,
            other => panic!("waiting for {what}: {other:?}"),
        };
        match &msg {
            ServerMsg::Snapshot(s) => {
                c.decoder.apply(s).expect("snapshot decodes");
                send(&mut c.ws, &ClientMsg::Ack { tick: s.tick }).await;
            }
            ServerMsg::Events { events, .. } => c.decoder.on_events(events),
            _ => {}
        }
        if let Some(v) = f(&msg) {
            return v;
        }
    }
}

fn status_of(msg: &ServerMsg, kite: KiteId, want: PilotStatus) -> Option<Tick> {
    match msg {
        ServerMsg::Events { tick, events } => events
            .iter()
            .any(|e| {
                *e == Event::PilotStatus {
                    kite_id: kite,
                    status: want,
                }
            })
            .then_some(*tick),
        _ => None,
    }
}

fn line_length_in(c: &Client, kite: KiteId) -> Option<f32> {
    let (_, state) = c.decoder.latest()?;
    state
        .kites
        .iter()
        .find(|k| k.id == kite)
        .map(|k| k.line_length_m)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_aborted_pilot_resumes_its_kite_line_and_name() {
    let server = TestServer::start(|_| {}).await;
    let mut watcher = Client::join(&server, Role::Spectator).await;
    let mut ada = Client::join_with(&server, named_hello("ada", None)).await;
    let kite = ada.kite_id();
    let w = ada.welcome().clone();
    let token = w
        .resume_token
        .clone()
        .expect("a pilot's welcome has a token");
    assert_eq!(w.name, "ada");
    assert_eq!(w.resume_grace_s, 30.0, "the default grace");
    // Reel out 3 m/s until the line is 3 m longer than at launch, then hold it.
    let (_, s0) = ada.snapshot().await;
    let launch = kite_of(&s0, kite);
    ada.input(Input {
        reel_rate_m_s: 3.0,
        ..Input::default()
    })
    .await;
    ada.snapshot_until("with 3 m more line", |_, s| kite_of(s, kite) > launch + 3.0)
        .await;
    let seq = ada.input(Input::default()).await;
    let (_, before) = ada
        .snapshot_until("with the reel stopped", |s, _| s.ack_input >= seq)
        .await;
    let (_, before) = {
        let b = kite_of(&before, kite);
        ada.snapshot_until("a steady line", |_, s| (kite_of(s, kite) - b).abs() < 1e-3)
            .await
    };
    let held_length = kite_of(&before, kite);
    abort(ada);
    let dropped_at = watch(&mut watcher, "`reconnecting`", |m| {
        status_of(m, kite, PilotStatus::Reconnecting)
    })
    .await;
    // The kite is still in the sky, its line as it was.
    watch(&mut watcher, "a snapshot after the drop", |m| match m {
        ServerMsg::Snapshot(s) if s.tick > dropped_at => Some(()),
        _ => None,
    })
    .await;
    let while_held = line_length_in(&watcher, kite).expect("the held kite is still flying");
    assert!(
        (while_held - held_length).abs() < 0.05,
        "{while_held} vs {held_length}"
    );
    // A new connection with the token, asking for another name.
    let mut again =
        Client::join_with(&server, named_hello("someone else", Some(token.clone()))).await;
    let w2 = again.welcome().clone();
    assert_eq!(w2.kite_id, Some(kite), "the same kite");
    assert_eq!(w2.player_id, w.player_id, "the same player");
    assert_eq!(w2.name, "ada", "the same name");
    assert!(
        w2.resume_token.is_some() && w2.resume_token != Some(token.clone()),
        "a fresh token"
    );
    let (_, s) = again.snapshot().await;
    let resumed = kite_of(&s, kite);
    // Within one tick's reel at the fastest rate (5 m/s over 1/60 s) of the held line.
    assert!(
        (resumed - held_length).abs() <= 5.0 / 60.0 + 1e-3,
        "line {resumed} m after the resume, {held_length} m before"
    );
    let back_at = watch(&mut watcher, "`flying`", |m| {
        status_of(m, kite, PilotStatus::Flying)
    })
    .await;
    assert!(back_at >= dropped_at);
    // It steers the kite again.
    let seq = again
        .input(Input {
            reel_rate_m_s: -2.0,
            ..Input::default()
        })
        .await;
    again
        .snapshot_until("the new input applied", |s, _| s.ack_input >= seq)
        .await;
    again
        .snapshot_until("the line reeling in", |_, st| {
            kite_of(st, kite) < resumed - 0.2
        })
        .await;
    // The token it resumed with is spent: a hello with it is a new session.
    let fresh = Client::join_with(&server, named_hello("ada", Some(token))).await;
    assert_ne!(fresh.welcome().kite_id, Some(kite));
    assert_eq!(
        fresh.welcome().name,
        "ada 2",
        "ada flies on: the name is taken"
    );
    assert_eq!(
        server
            .metric("kitefest_sessions_resumed_total{room=\"festival\"}")
            .await,
        1.0
    );
}

fn kite_of(state: &kitefest_protocol::quant::WorldState, id: KiteId) -> f32 {
    kite(state, id).line_length_m
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn after_the_grace_the_kite_leaves_and_a_server_kite_takes_its_place() {
    // Half a second of grace: 30 ticks at 60 Hz.
    let server = TestServer::start(|c| c.limits.resume_grace = Duration::from_millis(500)).await;
    let mut watcher = Client::join(&server, Role::Spectator).await;
    let every = watcher.ticks_per_snapshot();
    let (_, s) = watcher.snapshot().await;
    assert_eq!(s.kites.len(), 3, "the scene kite and two server kites");
    let ada = Client::join_with(&server, named_hello("ada", None)).await;
    let kite = ada.kite_id();
    let token = ada.welcome().resume_token.clone().expect("token");
    assert_eq!(ada.welcome().resume_grace_s, 0.5);
    watcher
        .snapshot_until("with ada's kite", |_, s| {
            s.kites.iter().any(|k| k.id == kite)
        })
        .await;
    abort(ada);
    let dropped_at = watch(&mut watcher, "`reconnecting`", |m| {
        status_of(m, kite, PilotStatus::Reconnecting)
    })
    .await;
    let (gone, state) = watcher
        .snapshot_until("without ada's kite", |_, s| {
            s.kites.iter().all(|k| k.id != kite)
        })
        .await;
    let held_ticks = gone.tick - dropped_at;
    assert!(
        (30..=30 + every + 1).contains(&held_ticks),
        "held {held_ticks} ticks for a grace of 30"
    );
    assert_eq!(state.kites.len(), 3, "a server kite took its place");
    // The expired token opens a new session, as does a made-up one.
    let late = Client::join_with(&server, named_hello("ada", Some(token))).await;
    assert_ne!(late.welcome().kite_id, Some(kite));
    assert_eq!(late.welcome().name, "ada");
    let wrong = Client::join_with(&server, named_hello("bob", Some("00".repeat(16)))).await;
    assert!(wrong.welcome().kite_id.is_some_and(|k| k != kite));
    assert_eq!(
        server
            .metric("kitefest_sessions_expired_total{room=\"festival\"}")
            .await,
        1.0
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_goodbye_is_not_held_and_names_are_unique() {
    let server = TestServer::start(|_| {}).await;
    let mut watcher = Client::join(&server, Role::Spectator).await;
    let a1 = Client::join_with(&server, named_hello("ada", None)).await;
    let a2 = Client::join_with(&server, named_hello("ada", None)).await;
    assert_eq!(
        (a1.welcome().name.as_str(), a2.welcome().name.as_str()),
        ("ada", "ada 2")
    );
    let k2 = a2.kite_id();
    let name_seen = watch(&mut watcher, "ada 2's kite", |m| match m {
        ServerMsg::Events { events, .. } => events.iter().find_map(|e| match e {
            Event::KiteAdded { kite } if kite.id == k2 => Some(kite.name.clone()),
            _ => None,
        }),
        _ => None,
    })
    .await;
    assert_eq!(name_seen, "ada 2");
    // A close frame with code 1000: the kite leaves at once, never `reconnecting`.
    let mut ws = a2.ws;
    ws.close(None).await.expect("close");
    let mut held = false;
    watch(&mut watcher, "ada 2's kite removed", |m| match m {
        ServerMsg::Events { events, .. } => {
            held |= events
                .iter()
                .any(|e| matches!(e, Event::PilotStatus { kite_id, .. } if *kite_id == k2));
            events
                .contains(&Event::KiteRemoved { kite_id: k2 })
                .then_some(())
        }
        _ => None,
    })
    .await;
    assert!(!held, "a goodbye is not held for a resume");
    drop(a1);
}
