//! Loopback harness for the server tests: an in-process server on 127.0.0.1:0 with a test scene,
//! and a tokio-tungstenite client that decodes snapshots with the protocol's
//! [`SnapshotDecoder`] (the baselines it acknowledged) and acknowledges each.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use kitefest_protocol::client_state::SnapshotDecoder;
use kitefest_protocol::codec::{decode_server, encode_client};
use kitefest_protocol::msg::{ClientMsg, ErrorCode, Input, Role, ServerMsg, Snapshot, Welcome};
use kitefest_protocol::quant::{KiteState, WorldState};
use kitefest_protocol::{KiteId, Tick, PROTOCOL_VERSION};
use kitefest_server::config::ServerConfig;
use tokio::net::{TcpSocket, TcpStream};
use tokio::sync::oneshot;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::WebSocketStream;

/// How long a test waits for a condition before it fails: generous, since a loaded machine
/// runs the server slowly. Tests judge by the ticks the server stamps, not by how fast they come.
pub const DEADLINE: Duration = Duration::from_secs(60);

/// A festival of one scene kite on a 30 m line (the room tops it up with server kites).
pub const FESTIVAL_SCENE: &str = include_str!("../../server/src/loopback_festival.toml");

/// A fresh scene directory under the target directory holding `festival.toml`.
pub fn scene_dir() -> PathBuf {
    static N: AtomicU32 = AtomicU32::new(0);
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "server-scenes-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).expect("scene dir");
    std::fs::write(dir.join("festival.toml"), FESTIVAL_SCENE).expect("scene file");
    dir
}

pub struct TestServer {
    pub addr: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<Result<(), kitefest_server::http::ServerError>>>,
}

impl TestServer {
    /// Starts a server with the default configuration changed by `edit`.
    pub async fn start(edit: impl FnOnce(&mut ServerConfig)) -> TestServer {
        let mut config = ServerConfig {
            scene_dir: scene_dir(),
            // The scene's one kite and two server-flown ones.
            festival_server_kites: Some(3),
            ..ServerConfig::default()
        };
        edit(&mut config);
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind loopback");
        let addr = listener.local_addr().expect("addr");
        let (stop, stopped) = oneshot::channel::<()>();
        let task = tokio::spawn(kitefest_server::run(listener, config, async move {
            let _ = stopped.await;
        }));
        TestServer {
            addr,
            stop: Some(stop),
            task: Some(task),
        }
    }

    pub fn url(&self) -> String {
        format!("ws://{}/ws", self.addr)
    }

    /// Signals shutdown and waits for `run` to return.
    pub async fn shutdown(&mut self) -> Result<(), kitefest_server::http::ServerError> {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        let task = self.task.take().expect("running");
        tokio::time::timeout(Duration::from_secs(20), task)
            .await
            .expect("run returns after shutdown")
            .expect("task")
    }

    /// `GET path` over a plain HTTP/1.1 connection: (status line, body).
    pub async fn get(&self, path: &str) -> (String, String) {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let mut s = TcpStream::connect(self.addr).await.expect("connect");
        let req = format!(
            "GET {path} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n",
            self.addr
        );
        s.write_all(req.as_bytes()).await.expect("write");
        let mut buf = Vec::new();
        s.read_to_end(&mut buf).await.expect("read");
        let text = String::from_utf8_lossy(&buf).to_string();
        let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
        (
            head.lines().next().unwrap_or("").to_string(),
            body.to_string(),
        )
    }

    /// The value of a `/metrics` series, e.g. `kitefest_clients{room="festival"}`.
    pub async fn metric(&self, series: &str) -> f64 {
        let (_, body) = self.get("/metrics").await;
        body.lines()
            .find_map(|l| l.strip_prefix(series).and_then(|v| v.trim().parse().ok()))
            .unwrap_or_else(|| panic!("no series {series} in /metrics"))
    }
}

pub type Ws = WebSocketStream<TcpStream>;

/// Opens a WebSocket; `recv_buffer` shrinks the client's kernel receive buffer.
pub async fn connect(server: &TestServer, recv_buffer: Option<u32>) -> Ws {
    let socket = TcpSocket::new_v4().expect("socket");
    if let Some(n) = recv_buffer {
        socket.set_recv_buffer_size(n).expect("SO_RCVBUF");
    }
    let tcp = socket.connect(server.addr).await.expect("connect");
    let (ws, _) = tokio_tungstenite::client_async(server.url(), tcp)
        .await
        .expect("WebSocket handshake");
    ws
}

pub fn hello(room: &str, role: Role, passcode: Option<&str>) -> ClientMsg {
    ClientMsg::Hello {
        version: PROTOCOL_VERSION,
        name: "tester".into(),
        room: room.into(),
        passcode: passcode.map(String::from),
        role,
        resume_token: None,
        color: None,
    }
}

pub async fn send(ws: &mut Ws, msg: &ClientMsg) {
    ws.send(Message::Binary(encode_client(msg).into()))
        .await
        .expect("send");
}

/// What the server sent next.
// A test helper's return value, short-lived: its `ServerMsg` (a welcome is large) stays unboxed.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Got {
    Msg(ServerMsg),
    Close(Option<(CloseCode, String)>),
    /// The socket ended without a close frame (or with a transport error).
    Ended(String),
    Timeout,
}

pub async fn next(ws: &mut Ws, wait: Duration) -> Got {
    loop {
        match tokio::time::timeout(wait, ws.next()).await {
            Err(_) => return Got::Timeout,
            Ok(None) => return Got::Ended("end of stream".into()),
            Ok(Some(Err(e))) => return Got::Ended(e.to_string()),
            Ok(Some(Ok(Message::Binary(b)))) => {
                return Got::Msg(decode_server(&b).expect("server message decodes"))
            }
            Ok(Some(Ok(Message::Close(c)))) => {
                return Got::Close(c.map(|c| (c.code, c.reason.to_string())))
            }
            Ok(Some(Ok(_))) => continue,
        }
    }
}

/// Reads until an `error` message and the close frame after it: (code, close code, reason).
/// The reason is the close frame's, which starts like the error message (cut to 123 bytes).
pub async fn expect_error_then_close(ws: &mut Ws) -> (ErrorCode, CloseCode, String) {
    let (code, close, _, reason) = expect_error_message_then_close(ws).await;
    (code, close, reason)
}

/// As [`expect_error_then_close`], with the error message too: (code, close code, message, reason).
pub async fn expect_error_message_then_close(
    ws: &mut Ws,
) -> (ErrorCode, CloseCode, String, String) {
    let mut error = None;
    loop {
        match next(ws, Duration::from_secs(10)).await {
            Got::Msg(ServerMsg::Error { code, message }) => error = Some((code, message)),
            Got::Msg(_) => {}
            Got::Close(Some((cc, reason))) => {
                let (code, message) = error.expect("an error message before the close frame");
                let start: String = message.chars().take(40).collect();
                assert!(
                    reason.contains(&start),
                    "close reason `{reason}` repeats `{message}`"
                );
                return (code, cc, message, reason);
            }
            other => panic!(
                "expected an error then a close frame, got {other:?} (error so far {error:?})"
            ),
        }
    }
}

/// A joined client that decodes and acknowledges snapshots.
pub struct Client {
    pub ws: Ws,
    pub decoder: SnapshotDecoder,
    pub seq: u32,
}

impl Client {
    pub async fn join(server: &TestServer, role: Role) -> Client {
        Self::join_with(server, hello("festival", role, None)).await
    }

    pub async fn join_with(server: &TestServer, hello: ClientMsg) -> Client {
        let mut ws = connect(server, None).await;
        send(&mut ws, &hello).await;
        match next(&mut ws, Duration::from_secs(10)).await {
            Got::Msg(ServerMsg::Welcome(welcome)) => Client {
                ws,
                decoder: SnapshotDecoder::new(welcome),
                seq: 0,
            },
            other => panic!("expected a welcome, got {other:?}"),
        }
    }

    pub fn welcome(&self) -> &Welcome {
        self.decoder.welcome()
    }

    pub fn kite_id(&self) -> KiteId {
        self.welcome().kite_id.expect("a pilot")
    }

    /// The next snapshot, decoded and acknowledged (other messages are skipped).
    pub async fn snapshot(&mut self) -> (Snapshot, WorldState) {
        loop {
            match next(&mut self.ws, Duration::from_secs(10)).await {
                Got::Msg(ServerMsg::Snapshot(s)) => {
                    let state = self
                        .decoder
                        .apply(&s)
                        .expect("the server codes against a tick this client acknowledged")
                        .clone();
                    assert_eq!(
                        self.decoder.latest().map(|(t, _)| t),
                        Some(s.tick),
                        "snapshot ticks grow"
                    );
                    send(&mut self.ws, &ClientMsg::Ack { tick: s.tick }).await;
                    return (s, state);
                }
                Got::Msg(ServerMsg::Events { events, .. }) => self.decoder.on_events(&events),
                Got::Msg(_) => {}
                other => panic!("expected a snapshot, got {other:?}"),
            }
        }
    }

    /// Reads snapshots until `done` holds for one, which is returned; panics after [`DEADLINE`].
    pub async fn snapshot_until(
        &mut self,
        what: &str,
        mut done: impl FnMut(&Snapshot, &WorldState) -> bool,
    ) -> (Snapshot, WorldState) {
        let deadline = Instant::now() + DEADLINE;
        loop {
            let (s, state) = self.snapshot().await;
            if done(&s, &state) {
                return (s, state);
            }
            assert!(
                Instant::now() < deadline,
                "no snapshot {what} within {DEADLINE:?} (last at tick {})",
                s.tick
            );
        }
    }

    /// The ticks of the next `n` snapshots; panics when they take longer than [`DEADLINE`].
    pub async fn snapshot_ticks(&mut self, n: usize) -> Vec<Tick> {
        let mut ticks = Vec::with_capacity(n);
        self.snapshot_until(&format!("{n} of {n}"), |s, _| {
            ticks.push(s.tick);
            ticks.len() == n
        })
        .await;
        ticks
    }

    /// Room ticks between two snapshots (`tick_hz / snapshot_hz` of the welcome).
    pub fn ticks_per_snapshot(&self) -> u64 {
        ticks_per_snapshot(self.welcome())
    }

    pub async fn input(&mut self, input: Input) -> u32 {
        self.seq += 1;
        send(
            &mut self.ws,
            &ClientMsg::Input(Input {
                seq: self.seq,
                ..input
            }),
        )
        .await;
        self.seq
    }
}

/// Room ticks between two snapshots: `tick_hz / snapshot_hz`, a whole number in these tests.
pub fn ticks_per_snapshot(w: &Welcome) -> u64 {
    let every = w.tick_hz / w.snapshot_hz;
    assert!(
        every >= 1.0 && every.fract() == 0.0,
        "{} Hz ticks, {} Hz snapshots",
        w.tick_hz,
        w.snapshot_hz
    );
    every as u64
}

/// Snapshots a client missed between its first and its last, on the room's grid of one snapshot
/// every `every` ticks. Panics when two consecutive ticks are not a positive multiple of `every`
/// apart: a snapshot off the grid, repeated or out of order.
pub fn missed_snapshots(ticks: &[Tick], every: u64) -> u64 {
    ticks
        .windows(2)
        .map(|w| {
            let gap = w[1].saturating_sub(w[0]);
            assert!(
                gap > 0 && gap % every == 0,
                "snapshot ticks {} then {}: not one snapshot every {every} ticks",
                w[0],
                w[1]
            );
            gap / every - 1
        })
        .sum()
}

pub fn kite(state: &WorldState, id: KiteId) -> &KiteState {
    state
        .kites
        .iter()
        .find(|k| k.id == id)
        .unwrap_or_else(|| panic!("kite {id} in the snapshot"))
}

/// Resident set size of this process (which runs the server), bytes.
pub fn rss_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmRSS");
    kb * 1024
}
