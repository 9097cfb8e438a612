//! The server over loopback: welcome and snapshot rate, a pilot's input reaching its own kite
//! only, passcodes, refusals, HTTP routes and a graceful shutdown.

mod server_support;

use std::time::{Duration, Instant};

use kitefest_protocol::msg::{ErrorCode, Input, Role};
use server_support::*;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;

/// Snapshots received in `secs` seconds.
async fn count_snapshots(c: &mut Client, secs: f64) -> usize {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    let mut n = 0;
    while Instant::now() < end {
        c.snapshot().await;
        n += 1;
    }
    n
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_is_welcomed_and_gets_snapshots_at_the_configured_rate() {
    let default = TestServer::start(|_| {}).await;
    let custom = TestServer::start(|c| {
        c.tick_hz = 40.0;
        c.snapshot_hz = 20.0;
    })
    .await;
    let mut a = Client::join(&default, Role::Pilot).await;
    let mut b = Client::join(&custom, Role::Spectator).await;

    let w = a.welcome();
    assert_eq!((w.tick_hz, w.snapshot_hz), (60.0, 30.0));
    let own = w
        .room
        .kites
        .iter()
        .find(|k| Some(k.id) == w.kite_id)
        .expect("own kite in the welcome");
    assert_eq!(own.pilot, Some(w.player_id));
    assert!(!own.faces.is_empty() && own.color.starts_with('#'));
    assert!(w.room.rooms.contains(&"festival".to_string()));
    assert_eq!(w.room.name, "festival");
    assert_eq!(
        (
            b.welcome().tick_hz,
            b.welcome().snapshot_hz,
            b.welcome().kite_id
        ),
        (40.0, 20.0, None)
    );

    a.snapshot().await;
    b.snapshot().await;
    let (na, nb) = tokio::join!(count_snapshots(&mut a, 5.0), count_snapshots(&mut b, 5.0));
    assert!(
        (120..=180).contains(&na),
        "{na} snapshots in 5 s at 30 Hz (20 % bound)"
    );
    assert!(
        (80..=120).contains(&nb),
        "{nb} snapshots in 5 s at 20 Hz (20 % bound)"
    );
    let (s, state) = a.snapshot().await;
    assert!(!s.keyframe, "an acknowledging client gets deltas");
    assert!(state.kites.iter().any(|k| k.id == a.kite_id()));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reeling_in_shortens_the_pilots_line_in_later_snapshots() {
    let server = TestServer::start(|_| {}).await;
    let mut p = Client::join(&server, Role::Pilot).await;
    let id = p.kite_id();
    let (_, s0) = p.snapshot().await;
    let l0 = kite(&s0, id).line_length_m;
    let mut seq = 0;
    let end = Instant::now() + Duration::from_millis(1500);
    while Instant::now() < end {
        seq = p
            .input(Input {
                reel_rate_m_s: -2.0,
                ..Input::default()
            })
            .await;
        p.snapshot().await;
    }
    p.input(Input {
        reel_rate_m_s: 0.0,
        ..Input::default()
    })
    .await;
    let mut last = None;
    for _ in 0..10 {
        last = Some(p.snapshot().await);
    }
    let (snap, s1) = last.expect("snapshots");
    let l1 = kite(&s1, id).line_length_m;
    // 2 m/s for about 1.5 s: about 3 m shorter; the bound allows for scheduling on a busy machine.
    assert!(
        l1 < l0 - 1.5 && l1 > l0 - 4.5,
        "line {l0} m -> {l1} m after reeling in at 2 m/s for 1.5 s"
    );
    assert!(
        snap.ack_input > seq,
        "the snapshot echoes the applied input seq ({} > {seq})",
        snap.ack_input
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_client_cannot_steer_the_first_clients_kite() {
    let server = TestServer::start(|_| {}).await;
    let mut a = Client::join(&server, Role::Pilot).await;
    let mut b = Client::join(&server, Role::Pilot).await;
    let mut watcher = Client::join(&server, Role::Spectator).await;
    let (ka, kb) = (a.kite_id(), b.kite_id());
    assert_ne!(ka, kb);
    let (_, s0) = watcher.snapshot().await;
    let (a0, b0) = (kite(&s0, ka).line_length_m, kite(&s0, kb).line_length_m);
    let end = Instant::now() + Duration::from_millis(1500);
    while Instant::now() < end {
        // B reels out; a spectator's input is ignored; A does nothing.
        b.input(Input {
            reel_rate_m_s: 3.0,
            hand_velocity: Some([0.0, 0.0, 2.0]),
            ..Input::default()
        })
        .await;
        watcher
            .input(Input {
                reel_rate_m_s: -3.0,
                ..Input::default()
            })
            .await;
        watcher.snapshot().await;
        b.snapshot().await;
        a.snapshot().await;
    }
    let (_, s1) = watcher.snapshot().await;
    let (a1, b1) = (kite(&s1, ka).line_length_m, kite(&s1, kb).line_length_m);
    assert!(b1 > b0 + 2.0, "B's own line reeled out: {b0} -> {b1}");
    assert!(
        (a1 - a0).abs() < 0.05,
        "A's line did not change: {a0} -> {a1}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_passcode_is_refused_and_the_right_one_admitted() {
    let server = TestServer::start(|c| {
        c.passcodes.insert("festival".into(), "high-wind".into());
    })
    .await;
    for passcode in [Some("low-wind"), None] {
        let mut ws = connect(&server, None).await;
        send(&mut ws, &hello("festival", Role::Pilot, passcode)).await;
        let (code, close, reason) = expect_error_then_close(&mut ws).await;
        assert_eq!(code, ErrorCode::WrongPasscode, "passcode {passcode:?}");
        assert_eq!(close, CloseCode::Policy);
        assert!(reason.starts_with("wrong_passcode"), "reason: {reason}");
    }
    let mut ok =
        Client::join_with(&server, hello("festival", Role::Pilot, Some("high-wind"))).await;
    ok.snapshot().await;
    assert_eq!(
        server
            .metric("kitefest_joins_refused_total{room=\"festival\"}")
            .await,
        2.0
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_hellos_are_refused_with_a_reason() {
    // `thesis-single` is a room of this server whose scene file is not in the scene directory.
    let server =
        TestServer::start(|c| c.rooms = vec!["festival".into(), "thesis-single".into()]).await;
    let bad_version = kitefest_protocol::msg::ClientMsg::Hello {
        version: kitefest_protocol::PROTOCOL_VERSION + 1,
        name: "x".into(),
        room: "festival".into(),
        passcode: None,
        role: Role::Pilot,
    };
    let no_room = hello("no-such-room", Role::Pilot, None);
    let missing_scene = hello("thesis-single", Role::Spectator, None);
    let not_hello = kitefest_protocol::msg::ClientMsg::Ack { tick: 1 };
    for (msg, want, says) in [
        (bad_version, ErrorCode::VersionMismatch, "protocol"),
        (
            no_room,
            ErrorCode::NoSuchRoom,
            "no room named `no-such-room`",
        ),
        (
            missing_scene,
            ErrorCode::NoSuchRoom,
            "thesis-single.toml is missing",
        ),
        (not_hello, ErrorCode::Protocol, "hello"),
    ] {
        let mut ws = connect(&server, None).await;
        send(&mut ws, &msg).await;
        let (code, _, message, _) = expect_error_message_then_close(&mut ws).await;
        assert_eq!(code, want, "{message}");
        assert!(
            message.contains(says),
            "the message says `{says}`: {message}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn http_routes_answer() {
    let server = TestServer::start(|_| {}).await;
    let (status, body) = server.get("/healthz").await;
    assert!(status.contains("200"), "{status}");
    assert_eq!(body.trim(), "ok");
    let mut c = Client::join(&server, Role::Spectator).await;
    for _ in 0..10 {
        c.snapshot().await;
    }
    let (status, metrics) = server.get("/metrics").await;
    assert!(status.contains("200"), "{status}");
    for series in [
        "kitefest_tick_duration_seconds_bucket{room=\"festival\",le=\"0.008\"}",
        "kitefest_clients{room=\"festival\"} 1",
        "kitefest_bytes_sent_total{room=\"festival\"}",
        "kitefest_snapshots_dropped_total{room=\"festival\"} 0",
    ] {
        assert!(metrics.contains(series), "missing {series} in\n{metrics}");
    }
    assert!(
        server
            .metric("kitefest_bytes_sent_total{room=\"festival\"}")
            .await
            > 0.0
    );
    let (status, _) = server.get("/no-such-file.js").await;
    assert!(status.contains("404"), "{status}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_sends_close_frames_to_every_client() {
    let mut server = TestServer::start(|_| {}).await;
    let mut a = Client::join(&server, Role::Pilot).await;
    let mut b = Client::join(&server, Role::Spectator).await;
    a.snapshot().await;
    b.snapshot().await;
    server.shutdown().await.expect("run returns Ok");
    for c in [&mut a, &mut b] {
        let (code, close, reason) = expect_error_then_close(&mut c.ws).await;
        assert_eq!(code, ErrorCode::ShuttingDown);
        assert_eq!(close, CloseCode::Away);
        assert!(reason.starts_with("shutting_down"), "{reason}");
    }
    // And nothing listens any more.
    assert!(tokio::net::TcpStream::connect(server.addr).await.is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_thesis_room_lends_its_scene_kite_to_one_pilot() {
    let server = TestServer::start(|c| {
        let scene = FESTIVAL_SCENE.replace("name = \"festival\"", "name = \"thesis-single\"");
        std::fs::write(c.scene_dir.join("thesis-single.toml"), scene).expect("scene");
    })
    .await;
    let mut first = Client::join_with(&server, hello("thesis-single", Role::Pilot, None)).await;
    assert_eq!(first.welcome().room.name, "thesis-single");
    assert!(
        first
            .welcome()
            .room
            .rooms
            .contains(&"thesis-single".to_string()),
        "rooms are discovered from scene files"
    );
    let scene_kite = first.welcome().room.kites[0].id;
    assert_eq!(
        first.welcome().kite_id,
        Some(scene_kite),
        "the pilot flies the scene's kite"
    );
    let mut ws = connect(&server, None).await;
    send(&mut ws, &hello("thesis-single", Role::Pilot, None)).await;
    let (code, _, _) = expect_error_then_close(&mut ws).await;
    assert_eq!(code, ErrorCode::RoomFull, "a one-kite room has one pilot");
    let mut watcher =
        Client::join_with(&server, hello("thesis-single", Role::Spectator, None)).await;
    let (_, state) = watcher.snapshot().await;
    assert_eq!(state.kites.len(), 1);
    first.snapshot().await;
    // The festival is unaffected and still has its own kites.
    let festival = Client::join(&server, Role::Spectator).await;
    assert!(festival.welcome().room.kites.len() >= 3);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_web_client_is_served_at_the_root() {
    let web = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("web-{}", std::process::id()));
    std::fs::create_dir_all(&web).expect("dir");
    std::fs::write(
        web.join("index.html"),
        "<!doctype html><title>kitefest test page</title>",
    )
    .expect("index");
    let server = TestServer::start(|c| c.web_dir = web.clone()).await;
    let (status, body) = server.get("/").await;
    assert!(status.contains("200"), "{status}");
    assert!(body.contains("kitefest test page"), "{body}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_room_stops_and_reopens_on_the_next_hello() {
    let server = TestServer::start(|c| {
        c.limits.room_idle_close = Duration::from_millis(500);
        let scene = FESTIVAL_SCENE.replace("name = \"festival\"", "name = \"thesis-single\"");
        std::fs::write(c.scene_dir.join("thesis-single.toml"), scene).expect("scene");
    })
    .await;
    let ticks = "kitefest_ticks_total{room=\"thesis-single\"}";
    let mut c = Client::join_with(&server, hello("thesis-single", Role::Spectator, None)).await;
    c.snapshot().await;
    drop(c);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let t1 = server.metric(ticks).await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(
        server.metric(ticks).await,
        t1,
        "the room without clients stopped ticking"
    );
    let festival = "kitefest_ticks_total{room=\"festival\"}";
    let f1 = server.metric(festival).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert!(
        server.metric(festival).await > f1,
        "the festival runs without clients"
    );
    let mut again = Client::join_with(&server, hello("thesis-single", Role::Spectator, None)).await;
    again.snapshot().await;
    again.snapshot().await;
}
