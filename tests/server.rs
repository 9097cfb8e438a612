//! The server over loopback: welcome and snapshot rate, a pilot's input reaching its own kite
//! only, passcodes, refusals, HTTP routes and a graceful shutdown.

mod server_support;

use std::time::{Duration, Instant};

use kitefest_protocol::msg::{ErrorCode, Input, Role};
use kitefest_protocol::quant::WorldState;
use server_support::*;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;

/// The most room ticks back to back after the room thread waited for a core
/// (`room_runner::MAX_CATCH_UP_TICKS`), plus one.
const CATCH_UP_TICKS: u64 = 31;

/// Reads `n` snapshots and judges them by their ticks: one every `ticks_per_snapshot` ticks, a
/// gap only where the server counts a dropped snapshot, and never more ticks than the room's
/// clock allows since `since` (before the client joined). A loaded machine only slows the
/// room, so that bound holds however slow the machine is; no lower bound on the rate is judged.
async fn judge_snapshot_ticks(c: &mut Client, server: &TestServer, n: usize, since: Instant) {
    let every = c.ticks_per_snapshot();
    let ticks = c.snapshot_ticks(n).await;
    let elapsed = since.elapsed().as_secs_f64();
    let dropped = server
        .metric("kitefest_snapshots_dropped_total{room=\"festival\"}")
        .await;
    let missed = missed_snapshots(&ticks, every);
    assert!(
        missed as f64 <= dropped,
        "{missed} snapshots missing from ticks {ticks:?}, the server dropped {dropped}"
    );
    let span = ticks[n - 1] - ticks[0];
    let tick_hz = c.welcome().tick_hz as f64;
    assert!(
        span as f64 <= elapsed * tick_hz + CATCH_UP_TICKS as f64,
        "{span} ticks in {elapsed:.2} s: faster than {tick_hz} ticks/s"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_is_welcomed_and_gets_snapshots_at_the_configured_rate() {
    let default = TestServer::start(|_| {}).await;
    let custom = TestServer::start(|c| {
        c.tick_hz = 40.0;
        c.snapshot_hz = 10.0;
    })
    .await;
    let since = Instant::now();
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
        (40.0, 10.0, None)
    );
    assert_eq!((a.ticks_per_snapshot(), b.ticks_per_snapshot()), (2, 4));

    // Two seconds of snapshots at 30 Hz and four at 10 Hz, however long they take.
    tokio::join!(
        judge_snapshot_ticks(&mut a, &default, 60, since),
        judge_snapshot_ticks(&mut b, &custom, 40, since)
    );
    let (s, state) = a.snapshot().await;
    assert!(!s.keyframe, "an acknowledging client gets deltas");
    assert!(state.kites.iter().any(|k| k.id == a.kite_id()));
}

/// The first snapshot that shows input `seq` applied: from its tick on, the input holds.
async fn applied(c: &mut Client, seq: u32) -> (kitefest_protocol::msg::Snapshot, WorldState) {
    c.snapshot_until(&format!("applying input {seq}"), |s, _| s.ack_input >= seq)
        .await
}

/// Tolerance of a line length: the 1 mm quantization step of both ends and f32 sums.
const LENGTH_TOLERANCE_M: f32 = 0.005;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reeling_in_shortens_the_pilots_line_in_later_snapshots() {
    let server = TestServer::start(|_| {}).await;
    let mut p = Client::join(&server, Role::Pilot).await;
    let id = p.kite_id();
    let tick_hz = p.welcome().tick_hz;
    let l_start = kite(&p.snapshot().await.1, id).line_length_m;
    let seq = p
        .input(Input {
            reel_rate_m_s: -2.0,
            ..Input::default()
        })
        .await;
    let (s0, w0) = applied(&mut p, seq).await;
    let l0 = kite(&w0, id).line_length_m;
    assert!(
        l0 < l_start,
        "the line shortens from the tick the input applies"
    );
    // 1.5 s of simulated time later the line is 2 m/s x 1.5 s = 3 m shorter.
    let (s1, w1) = p
        .snapshot_until("90 ticks later", |s, _| s.tick >= s0.tick + 90)
        .await;
    let l1 = kite(&w1, id).line_length_m;
    let simulated_s = (s1.tick - s0.tick) as f32 / tick_hz;
    let want = l0 - 2.0 * simulated_s;
    assert!(
        (l1 - want).abs() < LENGTH_TOLERANCE_M,
        "line {l0} m at tick {} -> {l1} m at tick {}: reeling in at 2 m/s for {simulated_s} s \
         gives {want} m",
        s0.tick,
        s1.tick
    );
    let stop = p
        .input(Input {
            reel_rate_m_s: 0.0,
            ..Input::default()
        })
        .await;
    let (s2, w2) = applied(&mut p, stop).await;
    assert!(
        s2.ack_input > seq,
        "the snapshot echoes the applied input seq ({} > {seq})",
        s2.ack_input
    );
    let l2 = kite(&w2, id).line_length_m;
    let (_, w3) = p
        .snapshot_until("30 ticks later", |s, _| s.tick >= s2.tick + 30)
        .await;
    let l3 = kite(&w3, id).line_length_m;
    assert!(
        (l3 - l2).abs() < LENGTH_TOLERANCE_M,
        "the line stays {l2} m once the reel stops, not {l3} m"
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
    let tick_hz = b.welcome().tick_hz;
    // B reels out; a spectator's input is ignored; A does nothing.
    let seq = b
        .input(Input {
            reel_rate_m_s: 3.0,
            hand_velocity: Some([0.0, 0.0, 2.0]),
            ..Input::default()
        })
        .await;
    let (s0, w0) = applied(&mut b, seq).await;
    let (a0, b0) = (kite(&w0, ka).line_length_m, kite(&w0, kb).line_length_m);
    // Every client reads on, for 90 ticks (1.5 s simulated) after B's input applied.
    let deadline = Instant::now() + DEADLINE;
    let (s1, w1) = loop {
        watcher
            .input(Input {
                reel_rate_m_s: -3.0,
                ..Input::default()
            })
            .await;
        a.snapshot().await;
        b.snapshot().await;
        let (s, w) = watcher.snapshot().await;
        if s.tick >= s0.tick + 90 {
            break (s, w);
        }
        assert!(
            Instant::now() < deadline,
            "no tick {} within {DEADLINE:?}",
            s0.tick + 90
        );
    };
    let (a1, b1) = (kite(&w1, ka).line_length_m, kite(&w1, kb).line_length_m);
    let simulated_s = (s1.tick - s0.tick) as f32 / tick_hz;
    let want = b0 + 3.0 * simulated_s;
    assert!(
        (b1 - want).abs() < LENGTH_TOLERANCE_M,
        "B's own line reeled out at 3 m/s for {simulated_s} s: {b0} m -> {b1} m, not {want} m"
    );
    assert!(
        (a1 - a0).abs() < LENGTH_TOLERANCE_M,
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
        resume_token: None,
        color: None,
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
    // Every family, its type, and a series of the room (what dashboards and `bots` read).
    for (name, kind, series) in [
        ("kitefest_connections_total", "counter", ""),
        ("kitefest_connections_open", "gauge", ""),
        ("kitefest_handshakes_refused_total", "counter", ""),
        (
            "kitefest_tick_duration_seconds",
            "histogram",
            "_bucket{room=\"festival\",le=\"+Inf\"}",
        ),
        (
            "kitefest_tick_duration_rolling_seconds",
            "gauge",
            "{room=\"festival\",quantile=\"0.99\"}",
        ),
        (
            "kitefest_tick_cpu_rolling_seconds",
            "gauge",
            "{room=\"festival\",quantile=\"1\"}",
        ),
        (
            "kitefest_ticks_late_total",
            "counter",
            "{room=\"festival\"}",
        ),
        ("kitefest_clients", "gauge", "{room=\"festival\"}"),
        ("kitefest_pilots", "gauge", "{room=\"festival\"}"),
        ("kitefest_kites", "gauge", "{room=\"festival\"}"),
        (
            "kitefest_snapshots_queued_total",
            "counter",
            "{room=\"festival\"}",
        ),
        (
            "kitefest_snapshots_dropped_total",
            "counter",
            "{room=\"festival\"}",
        ),
        (
            "kitefest_snapshot_encodings_total",
            "counter",
            "{room=\"festival\"}",
        ),
        ("kitefest_send_queue_frames", "gauge", "{room=\"festival\"}"),
        (
            "kitefest_bytes_sent_total",
            "counter",
            "{room=\"festival\"}",
        ),
        (
            "kitefest_frames_sent_total",
            "counter",
            "{room=\"festival\"}",
        ),
        (
            "kitefest_clients_dropped_slow_total",
            "counter",
            "{room=\"festival\"}",
        ),
        (
            "kitefest_clients_closed_bad_input_total",
            "counter",
            "{room=\"festival\"}",
        ),
        (
            "kitefest_joins_refused_total",
            "counter",
            "{room=\"festival\"}",
        ),
        ("kitefest_ticks_total", "counter", "{room=\"festival\"}"),
    ] {
        let typed = format!("# TYPE {name} {kind}\n");
        assert!(metrics.contains(&typed), "missing {typed:?} in\n{metrics}");
        let line = format!("\n{name}{series} ");
        assert!(metrics.contains(&line), "missing {line:?} in\n{metrics}");
    }
    assert!(server.metric("kitefest_connections_total").await >= 1.0);
    assert!(
        server
            .metric("kitefest_tick_duration_seconds_count{room=\"festival\"}")
            .await
            > 0.0
    );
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
    let festival = "kitefest_ticks_total{room=\"festival\"}";
    let mut c = Client::join_with(&server, hello("thesis-single", Role::Spectator, None)).await;
    c.snapshot().await;
    drop(c);
    // The festival, which runs without clients, is the clock: the room has stopped once it
    // ran no tick while the festival ran a simulated second.
    let deadline = Instant::now() + DEADLINE;
    let (mut t0, mut f0) = (server.metric(ticks).await, server.metric(festival).await);
    loop {
        tokio::time::sleep(Duration::from_millis(100)).await;
        let (t1, f1) = (server.metric(ticks).await, server.metric(festival).await);
        if t1 != t0 {
            (t0, f0) = (t1, f1);
        } else if f1 - f0 >= 60.0 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the room without clients still ticks after {DEADLINE:?} (tick {t1}), or the \
             festival does not (tick {f1})"
        );
    }
    let mut again = Client::join_with(&server, hello("thesis-single", Role::Spectator, None)).await;
    again.snapshot().await;
    again.snapshot().await;
}
