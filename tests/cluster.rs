//! One room process, three edge processes and a real NATS server on loopback (Debian's
//! `nats-server`, started here on a free port; the test is skipped, saying so, when the binary
//! is not installed). Clients spread over the edges decode the same state for the same tick;
//! a pilot's input on edge 1 is seen by a spectator on edge 3 within 100 ms of room ticks plus
//! one snapshot of its application; killing an edge drops only its clients, who resume on
//! another; killing and restarting NATS loses no room state and the edges resume within 5 s.
//!
//! Judged by the ticks the room stamps and the states the clients decode; the only wall-clock
//! bound is the 5 s for the edges to resume after NATS is back.

mod server_support;

use std::collections::HashMap;
use std::hash::Hasher;
use std::io::{BufRead, BufReader};
use std::net::TcpStream as StdTcp;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::SinkExt;
use kitefest_protocol::client_state::SnapshotDecoder;
use kitefest_protocol::codec::encode_client;
use kitefest_protocol::msg::{ClientMsg, Input, Role, ServerMsg};
use kitefest_protocol::quant::WorldState;
use kitefest_protocol::{KiteId, Tick};
use server_support::{hello, next, send, Got, Ws, DEADLINE, FESTIVAL_SCENE};
use tokio_tungstenite::tungstenite::Message;

/// Background spectators in the test, spread over the three edges (the 300 bots);
/// `KITEFEST_CLUSTER_CLIENTS` sets another count.
fn background_clients() -> usize {
    std::env::var("KITEFEST_CLUSTER_CLIENTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300)
}

/// A child process killed when dropped.
struct Proc {
    child: Child,
    name: String,
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Proc {
    fn kill(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        eprintln!("killed {}", self.name);
    }
}

fn nats_server_binary() -> Option<std::path::PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin".into(), "/usr/bin".into()])
        .map(|d| d.join("nats-server"))
        .find(|p| p.is_file())
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port()
}

/// `nats-server` on 127.0.0.1:`port`, accepting connections.
fn start_nats(bin: &std::path::Path, port: u16) -> Proc {
    let child = Command::new(bin)
        .args(["-a", "127.0.0.1", "-p", &port.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start nats-server");
    let p = Proc {
        child,
        name: "nats-server".into(),
    };
    let start = Instant::now();
    while StdTcp::connect(("127.0.0.1", port)).is_err() {
        assert!(start.elapsed() < DEADLINE, "nats-server does not listen");
        std::thread::sleep(Duration::from_millis(20));
    }
    p
}

/// `kitefest <sub> --addr 127.0.0.1:0 ...`; returns it and its address from the first line.
fn start_kitefest(sub: &str, flags: &[&str]) -> (Proc, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_kitefest"))
        .args([sub, "--addr", "127.0.0.1:0"])
        .args(flags)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start kitefest");
    let mut stdout = BufReader::new(child.stdout.take().expect("stdout"));
    let mut first = String::new();
    stdout.read_line(&mut first).expect("first line");
    std::thread::spawn(move || std::io::copy(&mut stdout, &mut std::io::sink()));
    let addr = first
        .trim()
        .strip_prefix(&format!("kitefest {sub} listening on http://"))
        .unwrap_or_else(|| panic!("unexpected first line {first:?}"))
        .trim_end_matches('/')
        .to_string();
    (
        Proc {
            child,
            name: format!("kitefest {sub} at {addr}"),
        },
        addr,
    )
}

/// A hash of a decoded state: every field, floats by their bits (each is a quantized value
/// times its step, so equal bits are equal quantized fields).
fn state_hash(s: &WorldState) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    let mut floats = |v: &[f32]| v.iter().for_each(|x| h.write_u32(x.to_bits()));
    for k in &s.kites {
        floats(&[k.id as f32]);
        floats(&k.position);
        floats(&k.orientation);
        floats(&[k.line_length_m, k.tension_hand_n]);
        floats(&k.hand);
        k.line.iter().for_each(|p| floats(p));
        for t in &k.tails {
            t.iter().for_each(|p| floats(p));
        }
    }
    s.wind_particles.iter().for_each(|p| floats(p));
    for (p, f) in &s.sensor_forces {
        floats(p);
        floats(f);
    }
    h.finish()
}

fn hello_v(version: u16, role: Role, name: &str, token: Option<String>) -> ClientMsg {
    match hello("festival", role, None) {
        ClientMsg::Hello {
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

struct Client {
    ws: Ws,
    decoder: SnapshotDecoder,
    seq: u32,
}

async fn join(addr: &str, hello: ClientMsg) -> Client {
    let tcp = tokio::net::TcpStream::connect(addr)
        .await
        .expect("connect to an edge");
    let (mut ws, _) = tokio_tungstenite::client_async(format!("ws://{addr}/ws"), tcp)
        .await
        .expect("WebSocket to an edge");
    send(&mut ws, &hello).await;
    match next(&mut ws, Duration::from_secs(20)).await {
        Got::Msg(ServerMsg::Welcome(w)) => Client {
            ws,
            decoder: SnapshotDecoder::new(w),
            seq: 0,
        },
        other => panic!("expected a welcome from {addr}, got {other:?}"),
    }
}

/// What a client read next: a decoded snapshot (tick, ack_input, what of its state the reader
/// keeps), or the end.
enum Read<T = WorldState> {
    Snap(Tick, u32, T),
    Ended(String),
}

impl Client {
    async fn read(&mut self, wait: Duration) -> Read {
        self.read_with(wait, WorldState::clone).await
    }

    /// Reads the next snapshot, keeping `keep` of its decoded state.
    async fn read_with<T>(&mut self, wait: Duration, keep: fn(&WorldState) -> T) -> Read<T> {
        loop {
            match next(&mut self.ws, wait).await {
                Got::Msg(ServerMsg::Snapshot(s)) => {
                    let kept = keep(self.decoder.apply(&s).expect("snapshot decodes"));
                    // The connection may end under the ack (its edge was killed): then the
                    // next read tells it.
                    let ack = encode_client(&ClientMsg::Ack { tick: s.tick });
                    if let Err(e) = self.ws.send(Message::Binary(ack.into())).await {
                        return Read::Ended(format!("ack not sent: {e}"));
                    }
                    return Read::Snap(s.tick, s.ack_input, kept);
                }
                Got::Msg(ServerMsg::Events { events, .. }) => self.decoder.on_events(&events),
                Got::Msg(_) => {}
                Got::Timeout => return Read::Ended("timeout".into()),
                other => return Read::Ended(format!("{other:?}")),
            }
        }
    }

    async fn snap(&mut self) -> (Tick, u32, WorldState) {
        match self.read(Duration::from_secs(20)).await {
            Read::Snap(t, a, s) => (t, a, s),
            Read::Ended(why) => panic!("connection ended: {why}"),
        }
    }

    async fn input(&mut self, input: Input) -> u32 {
        self.seq += 1;
        let seq = self.seq;
        send(&mut self.ws, &ClientMsg::Input(Input { seq, ..input })).await;
        seq
    }
}

/// Reads (and acknowledges) whatever `c` gets until `end`.
async fn read_until(c: &mut Client, end: Instant) {
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        if let Read::Ended(why) = c.read(left).await {
            assert_eq!(why, "timeout", "connection ended while reading");
            return;
        }
    }
}

/// The first snapshot of `c` after tick `after`: its tick, state and the time since `since`.
async fn first_after(c: &mut Client, after: Tick, since: Instant) -> (Tick, WorldState, Duration) {
    loop {
        let (t, _, s) = c.snap().await;
        if t > after {
            return (t, s, since.elapsed());
        }
    }
}

/// The value of a series of the `/metrics` of the process at `addr`.
async fn metric(addr: &str, series: &str) -> f64 {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let req = format!("GET /metrics HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    s.write_all(req.as_bytes()).await.expect("write");
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).await.expect("read");
    let text = String::from_utf8_lossy(&buf).to_string();
    text.lines()
        .find_map(|l| l.strip_prefix(series).and_then(|v| v.trim().parse().ok()))
        .unwrap_or_else(|| panic!("no series {series} in the /metrics of {addr}"))
}

fn hand_of(s: &WorldState, kite: KiteId) -> Option<[f32; 3]> {
    s.kites.iter().find(|k| k.id == kite).map(|k| k.hand)
}

/// Each background client's decoded states: tick to state hash.
type Seen = Arc<Mutex<HashMap<Tick, u64>>>;

/// A spectator that reads, decodes and acknowledges until dropped; records the hash of every
/// state it decoded, and whether its connection ended.
fn spawn_reader(
    mut c: Client,
) -> (
    Seen,
    Arc<Mutex<Option<String>>>,
    tokio::task::JoinHandle<()>,
) {
    let seen: Seen = Arc::default();
    let ended = Arc::new(Mutex::new(None));
    let (s, e) = (seen.clone(), ended.clone());
    let task = tokio::spawn(async move {
        loop {
            match c.read_with(Duration::from_secs(30), state_hash).await {
                Read::Snap(t, _, hash) => {
                    s.lock().unwrap().insert(t, hash);
                }
                Read::Ended(why) => {
                    *e.lock().unwrap() = Some(why);
                    return;
                }
            }
        }
    });
    (seen, ended, task)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_room_process_three_edges_and_nats() {
    let Some(nats_bin) = nats_server_binary() else {
        eprintln!(
            "SKIPPED: no nats-server binary on PATH or in /usr/sbin (Debian package nats-server; \
             .ci/run installs it)"
        );
        return;
    };
    let port = free_port();
    let nats_url = format!("nats://127.0.0.1:{port}");
    let mut nats = start_nats(&nats_bin, port);
    let scenes = server_support::scene_dir();
    let scene_dir = scenes.to_str().expect("utf-8 path").to_string();
    std::fs::write(scenes.join("festival.toml"), FESTIVAL_SCENE).expect("scene");
    let common = [
        "--nats",
        &nats_url,
        "--scene-dir",
        &scene_dir,
        "--server-kites",
        "3",
    ];
    let (_room, _room_addr) = start_kitefest("room", &common);
    let mut edges: Vec<(Option<Proc>, String)> = (0..3)
        .map(|_| {
            let (p, a) = start_kitefest("edge", &common);
            (Some(p), a)
        })
        .collect();

    // Version-1 spectators (every kite, full detail) spread over the edges, and one pilot on
    // edge 1 and a version-2 spectator on edge 3.
    let total = background_clients();
    let mut readers = Vec::new();
    for i in 0..total {
        let (e, addr) = (i % 3, &edges[i % 3].1);
        let c = join(
            addr,
            hello_v(1, Role::Spectator, &format!("s{e}-{i}"), None),
        )
        .await;
        readers.push((e, spawn_reader(c)));
    }
    let on_edge_2 = readers.iter().filter(|(e, _)| *e == 1).count();
    let mut pilot = join(&edges[0].1, hello_v(2, Role::Pilot, "ada", None)).await;
    let kite = pilot.decoder.welcome().kite_id.expect("a pilot's kite");
    let pilot_player = pilot.decoder.welcome().player_id;
    let token = pilot.decoder.welcome().resume_token.clone().expect("token");
    let mut watcher = join(&edges[2].1, hello_v(2, Role::Spectator, "eve", None)).await;
    let every = {
        let w = watcher.decoder.welcome();
        (w.tick_hz / w.snapshot_hz).round() as u64
    };
    let tick_hz = watcher.decoder.welcome().tick_hz as f64;

    // 1. Same state for the same tick on every edge: read 60 snapshots on the pilot (all the
    // while the others read theirs), then compare the ticks everyone decoded.
    let mut last = (0, 0, WorldState::default());
    for _ in 0..60 {
        last = pilot.snap().await;
        let _ = watcher.snap().await;
    }
    let mut per_tick: HashMap<Tick, HashMap<u64, usize>> = HashMap::new();
    for (_, (seen, ended, _)) in &readers {
        assert!(
            ended.lock().unwrap().is_none(),
            "a spectator's connection ended"
        );
        for (t, h) in seen.lock().unwrap().iter() {
            *per_tick.entry(*t).or_default().entry(*h).or_default() += 1;
        }
    }
    let compared: Vec<(&Tick, &HashMap<u64, usize>)> = per_tick
        .iter()
        .filter(|(_, hs)| hs.values().sum::<usize>() == readers.len())
        .collect();
    assert!(
        compared.len() >= 30,
        "only {} ticks were decoded by all {} spectators",
        compared.len(),
        readers.len()
    );
    for (t, hs) in &compared {
        assert_eq!(
            hs.len(),
            1,
            "tick {t}: the edges' clients decoded {} different states",
            hs.len()
        );
    }
    eprintln!(
        "{} ticks decoded identically by {} spectators over 3 edges",
        compared.len(),
        readers.len()
    );

    // Each edge's /metrics: a histogram of its snapshot ticks' CPU time and one of the state
    // messages' lag, one observation per state that became snapshots (60 snapshots read here).
    for (_, addr) in &edges {
        for series in [
            "kitefest_edge_snapshot_cpu_seconds_count{room=\"festival\"}",
            "kitefest_edge_state_lag_seconds_count{room=\"festival\"}",
        ] {
            let n = metric(addr, series).await;
            assert!(n >= 30.0, "{addr}: {series} {n}");
        }
        let mean = |name: &'static str| async move {
            let label = "{room=\"festival\"}";
            metric(addr, &format!("{name}_sum{label}")).await
                / metric(addr, &format!("{name}_count{label}")).await
        };
        eprintln!(
            "edge {addr}: mean snapshot tick CPU {:.3} ms, mean state lag {:.3} ms",
            1e3 * mean("kitefest_edge_snapshot_cpu_seconds").await,
            1e3 * mean("kitefest_edge_state_lag_seconds").await
        );
    }

    // 2. The pilot on edge 1 moves its hand 4 m across; the spectator on edge 3 sees it.
    let before = hand_of(&last.2, kite).expect("own kite");
    let target = [before[0], before[1], before[2] + 4.0];
    let seq = pilot
        .input(Input {
            hand_target: Some(target),
            ..Input::default()
        })
        .await;
    let sent = Instant::now();
    let applied = loop {
        let (t, ack, _) = pilot.snap().await;
        if ack >= seq {
            break t;
        }
    };
    let seen_at = loop {
        let (t, _, s) = watcher.snap().await;
        let h = hand_of(&s, kite).expect("the pilot's kite in the spectator's state");
        if (h[2] - before[2]).abs() > 0.05 {
            break t;
        }
    };
    let bound = (0.1 * tick_hz).ceil() as u64 + every;
    eprintln!(
        "input applied at tick {applied}, seen on edge 3 at tick {seen_at} (bound {bound} ticks); \
         {:?} from send to seen",
        sent.elapsed()
    );
    assert!(
        seen_at <= applied + bound,
        "the spectator on edge 3 saw the move {} ticks after it was applied (bound {bound})",
        seen_at.saturating_sub(applied)
    );

    // 3. Edge 2 dies: its clients' connections end, the others' do not; a pilot of edge 2
    // resumes on edge 3 (same player, same kite).
    let mut pilot2 = join(&edges[1].1, hello_v(2, Role::Pilot, "bob", None)).await;
    let kite2 = pilot2.decoder.welcome().kite_id.expect("kite");
    let player2 = pilot2.decoder.welcome().player_id;
    let token2 = pilot2
        .decoder
        .welcome()
        .resume_token
        .clone()
        .expect("token");
    let _ = pilot2.snap().await;
    edges[1].0.take().expect("edge 2 runs").kill();
    match pilot2.read(Duration::from_secs(20)).await {
        Read::Ended(_) => {}
        Read::Snap(..) => {
            // A frame already on the way; the next read ends.
            assert!(matches!(
                pilot2.read(Duration::from_secs(20)).await,
                Read::Ended(_)
            ));
        }
    }
    let start = Instant::now();
    loop {
        let dead: Vec<usize> = readers
            .iter()
            .filter(|(_, (_, ended, _))| ended.lock().unwrap().is_some())
            .map(|(e, _)| *e)
            .collect();
        if dead.len() == on_edge_2 {
            assert!(
                dead.iter().all(|&e| e == 1),
                "clients of other edges dropped: {dead:?}"
            );
            break;
        }
        assert!(
            dead.iter().all(|&e| e == 1),
            "clients of other edges dropped: {dead:?}"
        );
        assert!(
            start.elapsed() < DEADLINE,
            "edge 2's clients still connected"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let mut resumed = join(&edges[2].1, hello_v(2, Role::Pilot, "bob", Some(token2))).await;
    assert_eq!(
        resumed.decoder.welcome().player_id,
        player2,
        "resumed as the same player"
    );
    assert_eq!(
        resumed.decoder.welcome().kite_id,
        Some(kite2),
        "with the same kite"
    );
    let (t, _, s) = resumed.snap().await;
    assert!(hand_of(&s, kite2).is_some(), "its kite flies at tick {t}");
    // The other edges' clients still read, and the first pilot still steers from edge 1.
    let (t1, _, _) = pilot.snap().await;
    let (t3, _, _) = watcher.snap().await;
    eprintln!("edge 2 killed: {on_edge_2} clients dropped, pilot resumed on edge 3 at tick {t}; edges 1 and 3 at ticks {t1}, {t3}");

    // 4. NATS dies and comes back on the same port: the room keeps its state (same session,
    // same kite, ticks go on), the edges resume within 5 s of its return.
    // From a state at least as new as the resumed pilot's (the others' queues may still hold
    // snapshots from before its resume), all three read at once.
    let now = Instant::now();
    let ((t_before, s_before, _), _, _) = tokio::join!(
        first_after(&mut pilot, t, now),
        first_after(&mut watcher, t, now),
        first_after(&mut resumed, t, now)
    );
    let kites_before: Vec<KiteId> = s_before.kites.iter().map(|k| k.id).collect();
    std::mem::replace(&mut nats, start_nats_placeholder()).kill();
    // The outage lasts 2 s; meanwhile both clients read what their edges still send (a client
    // left unread for a second or two is closed as too slow).
    let outage_end = Instant::now() + Duration::from_secs(2);
    // The resumed pilot is read too: closed as too slow, its session would be held and its
    // kite gone once the grace runs out, and the kites would differ for that.
    tokio::join!(
        read_until(&mut pilot, outage_end),
        read_until(&mut watcher, outage_end),
        read_until(&mut resumed, outage_end)
    );
    nats = start_nats(&nats_bin, port);
    let back = Instant::now();
    // Snapshots queued before the loss may still be read; wait for one of a later tick than
    // the outage began, on both a client of edge 1 and one of edge 3.
    // Both are read at once: a client left unread while the other catches up would be closed
    // as too slow by its edge (31 snapshots, about a second, on a loaded machine).
    let outage_ticks = (2.0 * tick_hz) as u64;
    let after = t_before + outage_ticks;
    let (p, w, _) = tokio::join!(
        first_after(&mut pilot, after, back),
        first_after(&mut watcher, after, back),
        first_after(&mut resumed, after, back)
    );
    let mut resumed_on = Vec::new();
    for (t, s, d) in [p, w] {
        resumed_on.push((t, d));
        let kites: Vec<KiteId> = s.kites.iter().map(|k| k.id).collect();
        assert_eq!(kites, kites_before, "the same kites after NATS came back");
    }
    eprintln!("after NATS came back: {resumed_on:?} (tick, time since its return)");
    for (_, d) in &resumed_on {
        assert!(
            *d < Duration::from_secs(5),
            "an edge resumed {d:?} after NATS came back"
        );
    }
    // The pilot's session is intact: its next input is applied.
    let seq = pilot
        .input(Input {
            hand_target: Some(before),
            ..Input::default()
        })
        .await;
    let start = Instant::now();
    loop {
        let (_, ack, _) = pilot.snap().await;
        if ack >= seq {
            break;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "the pilot's input after the outage not applied"
        );
    }
    assert_eq!(pilot.decoder.welcome().player_id, pilot_player);
    let _ = token;
    drop(nats);
}

/// A process that has already ended, standing in while NATS is down.
fn start_nats_placeholder() -> Proc {
    let child = Command::new("true").spawn().expect("spawn true");
    Proc {
        child,
        name: "placeholder".into(),
    }
}

/// Calls a fake Agones SDK gateway recorded: (method, path, body).
type Calls = Arc<Mutex<Vec<(String, String, String)>>>;

/// A fake of the SDK sidecar's REST gateway on a free loopback port: answers every request
/// `200 {}` and records it.
async fn fake_sdk() -> (u16, Calls) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let port = listener.local_addr().expect("addr").port();
    let calls: Calls = Arc::default();
    let c = calls.clone();
    tokio::spawn(async move {
        loop {
            let Ok((mut s, _)) = listener.accept().await else {
                return;
            };
            let c = c.clone();
            tokio::spawn(async move {
                let mut buf = Vec::new();
                let mut chunk = [0u8; 1024];
                let (head, body) = loop {
                    let n = s.read(&mut chunk).await.unwrap_or(0);
                    if n == 0 {
                        return;
                    }
                    buf.extend_from_slice(&chunk[..n]);
                    let text = String::from_utf8_lossy(&buf).to_string();
                    if let Some((head, body)) = text.split_once("\r\n\r\n") {
                        let len: usize = head
                            .lines()
                            .find_map(|l| {
                                l.to_ascii_lowercase()
                                    .strip_prefix("content-length:")
                                    .map(|v| v.trim().parse().unwrap_or(0))
                            })
                            .unwrap_or(0);
                        if body.len() >= len {
                            break (head.to_string(), body.to_string());
                        }
                    }
                };
                let mut words = head.split_whitespace();
                let (method, path) = (
                    words.next().unwrap_or("").to_string(),
                    words.next().unwrap_or("").to_string(),
                );
                c.lock().unwrap().push((method, path, body));
                let _ = s
                    .write_all(
                        b"HTTP/1.1 200 OK\r\nContent-Length: 2\r\nConnection: close\r\n\r\n{}",
                    )
                    .await;
            });
        }
    });
    (port, calls)
}

/// `kitefest room --agones` against a fake SDK gateway: labels naming its room, then Ready,
/// then health pings, the `players` counter following a client's join and leave, and once the
/// room has been empty for a while, Shutdown as the last call, and the process exits.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_room_process_under_agones() {
    let Some(nats_bin) = nats_server_binary() else {
        eprintln!("SKIPPED: no nats-server binary (Debian package nats-server)");
        return;
    };
    let port = free_port();
    let nats_url = format!("nats://127.0.0.1:{port}");
    let _nats = start_nats(&nats_bin, port);
    let (sdk_port, calls) = fake_sdk().await;
    let scenes = server_support::scene_dir();
    let scene_dir = scenes.to_str().expect("utf-8 path").to_string();
    let common = [
        "--nats",
        &nats_url,
        "--scene-dir",
        &scene_dir,
        "--server-kites",
        "3",
    ];
    let mut room = Command::new(env!("CARGO_BIN_EXE_kitefest"))
        .args([
            "room",
            "--addr",
            "127.0.0.1:0",
            "--agones",
            "--agones-health-ms",
            "100",
        ])
        .args(["--agones-empty-shutdown-s", "1", "--host-room", "festival"])
        .args(common)
        .env("AGONES_SDK_HTTP_PORT", sdk_port.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start kitefest room");
    let (_edge, edge_addr) = start_kitefest("edge", &common);
    let paths = |calls: &Calls| -> Vec<String> {
        calls
            .lock()
            .unwrap()
            .iter()
            .map(|(m, p, _)| format!("{m} {p}"))
            .collect()
    };
    let wait_for = |what: &str, f: &dyn Fn(&[String]) -> bool| {
        let start = Instant::now();
        loop {
            if f(&paths(&calls)) {
                return;
            }
            assert!(start.elapsed() < DEADLINE, "no {what}: {:?}", paths(&calls));
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    wait_for("Ready", &|p| p.iter().any(|c| c == "POST /ready"));
    let mut c = join(&edge_addr, hello_v(2, Role::Spectator, "eve", None)).await;
    let _ = c.snap().await;
    let counter = |calls: &Calls| -> Vec<String> {
        calls
            .lock()
            .unwrap()
            .iter()
            .filter(|(_, p, _)| p == "/v1beta1/counters/players")
            .map(|(_, _, b)| b.clone())
            .collect()
    };
    let start = Instant::now();
    while !counter(&calls).iter().any(|b| b.contains("\"1\"")) {
        assert!(
            start.elapsed() < DEADLINE,
            "players never 1: {:?}",
            counter(&calls)
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // A goodbye: the room empties; a second later the process shuts down.
    let _ = futures_util::SinkExt::send(
        &mut c.ws,
        tokio_tungstenite::tungstenite::Message::Close(None),
    )
    .await;
    let start = Instant::now();
    let status = loop {
        if let Some(s) = room.try_wait().expect("wait") {
            break s;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "the room process did not exit: {:?}",
            paths(&calls)
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(status.success(), "room process exit {status}");
    let p = paths(&calls);
    let ready = p.iter().position(|c| c == "POST /ready").expect("ready");
    let label = calls
        .lock()
        .unwrap()
        .iter()
        .position(|(m, path, b)| {
            m == "PUT"
                && path == "/metadata/label"
                && b.contains("room-festival")
                && b.contains("true")
        })
        .expect("a label naming the room");
    assert!(label < ready, "the label before Ready: {p:?}");
    let healths = p.iter().filter(|c| *c == "POST /health").count();
    assert!(healths >= 2, "health pings: {p:?}");
    assert!(
        p[..ready].iter().all(|c| c != "POST /health"),
        "no health ping before Ready: {p:?}"
    );
    assert_eq!(
        p.last().map(String::as_str),
        Some("POST /shutdown"),
        "Shutdown last: {p:?}"
    );
    assert_eq!(p.iter().filter(|c| *c == "POST /shutdown").count(), 1);
    let counts = counter(&calls);
    let one = counts.iter().position(|b| b.contains("\"1\"")).expect("1");
    assert!(
        counts[one..].iter().any(|b| b.contains("\"0\"")),
        "players back to 0 after the client left: {counts:?}"
    );
    eprintln!("Agones calls: {p:?}; players counter: {counts:?}");
}
