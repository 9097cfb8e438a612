//! Server configuration: rates, budgets and limits, each with its unit and its consequence.
//!
//! Raw command-line flags are parsed by the binary, then validated here into a [`ServerConfig`]
//! that builds the runtime objects ([`crate::rooms::Rooms`], the router).

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Duration;

/// The built-in scenes, located at compile time (`server/scenes/`).
pub const DEFAULT_SCENE_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes");
/// The browser client, located at compile time (`web-client/` of the repository).
pub const DEFAULT_WEB_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../web-client");

/// The room a client lands in when it names none, created at start-up.
pub const FESTIVAL: &str = "festival";

/// The 200-kite festival (`festival-200.toml`): listed after `festival` when its scene exists.
/// It keeps its 200 kites in the sky, a pilot taking a server kite's place.
pub const FESTIVAL_200: &str = "festival-200";

/// Scene files whose name starts so are rooms (the thesis scenes); the scene directory also
/// holds experiment scenes that are not.
pub const THESIS_PREFIX: &str = "thesis-";

/// A configuration that cannot run.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("`{field}`: {problem}")]
    Invalid {
        field: &'static str,
        problem: String,
    },
}

/// Everything `run` needs besides the listener.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Physics ticks per second of every room. Each tick advances the world by `1 / tick_hz` s,
    /// in as many scene steps as the scene's `dt_s` asks for.
    pub tick_hz: f32,
    /// Snapshots per second sent to every client (at most `tick_hz`). Bandwidth per client is
    /// about `snapshot_hz x snapshot bytes`: 30/s x 1 KB = 240 kbit/s.
    pub snapshot_hz: f32,
    /// Directory of the scene files `<room>.toml`.
    pub scene_dir: PathBuf,
    /// Directory served at `/`.
    pub web_dir: PathBuf,
    /// Rooms that require a passcode: room name to passcode.
    pub passcodes: HashMap<String, String>,
    /// Rooms clients may join (created when first joined); the first is created at start-up.
    /// Empty: `festival`, `festival-200` (when its scene file is there), then every `thesis-*` scene file of `scene_dir` by name
    /// (`thesis-single`, `thesis-bridle`, ..., and their `-table` variants).
    pub rooms: Vec<String>,
    /// Threads stepping the festival's physics, the room thread included. 1: a festival of
    /// coarse table kites costs well under a millisecond per tick, and fork-join over rayon's
    /// workers only adds waits for a core on a busy machine; the other cores serve sockets.
    /// Other rooms (SPH wind) use the process-wide rayon pool.
    pub festival_physics_threads: usize,
    /// Kites the festival keeps in the sky: server-flown kites (the scene's first, then
    /// `skybot`s) fill up to this count, and each pilot takes the place of one, so that there
    /// are `max(festival_server_kites, pilots)` kites. `None`: the scene's kites (8 in the
    /// built-in festival).
    pub festival_server_kites: Option<usize>,
    /// Rooms with SPH wind open at once; a hello that would open one more is refused with
    /// `busy`. Each costs about a core while it runs (and runs until 30 s after its last client).
    pub max_sph_rooms: usize,
    pub limits: Limits,
}

/// Per-connection and per-room budgets.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Frames a connection's send queue holds. At 30 snapshots/s, 32 frames are about 1 s of
    /// snapshots (about 32 KB in the festival): a client further behind loses snapshots instead
    /// of growing the server's memory.
    pub send_queue_frames: usize,
    /// Queue slots a snapshot never takes, kept for events (which are never dropped: a client that
    /// cannot take an event is disconnected, since it would otherwise miss a kite).
    pub event_reserve_frames: usize,
    /// Snapshots dropped in a row before a client is disconnected with `too_slow`
    /// (30 = one second at 30 snapshots/s).
    pub max_dropped_in_row: u32,
    /// A single WebSocket write that does not complete in this time disconnects the client.
    pub write_stall: Duration,
    /// Largest inbound message, bytes (the protocol's limit).
    pub max_inbound_bytes: usize,
    /// Largest message the WebSocket layer buffers, bytes: a connection holds at most this much
    /// of one frame. Anything over `max_inbound_bytes` gets a `too_large` error and close frame
    /// 1009: up to this size after it was read, beyond it as soon as its header is (the rest
    /// of the frame is read and discarded while the socket closes, see `edge_io`).
    pub ws_max_message_bytes: usize,
    /// Time a new TCP connection has to complete its HTTP request (the WebSocket upgrade), and
    /// an HTTP connection kept alive to send its next one; then it is closed.
    pub upgrade_timeout: Duration,
    /// A WebSocket from which no message came for this long is closed (`protocol`); clients
    /// ack every snapshot they decode, 30 per second.
    pub idle_timeout: Duration,
    /// Hellos to a room with a passcode that one address may make at once, and how many more
    /// per second after that; beyond, they are refused with `rate_limited` before the passcode
    /// is checked. A right passcode gives its attempt back. 10 at once and one per 5 s: a
    /// guesser gets 720 guesses a day.
    pub passcode_attempts_burst: f32,
    pub passcode_attempts_per_s: f32,
    /// Sustained inbound messages per second (inputs at 60/s plus acks at 30/s fit).
    pub inbound_rate_per_s: f32,
    /// Inbound messages allowed at once above the sustained rate: two seconds' worth, so that
    /// a client whose process stalled (and then sends its late acks and inputs at once) stays.
    pub inbound_burst: f32,
    /// Time a new connection has to send its hello.
    pub hello_timeout: Duration,
    /// Clients (pilots and spectators) a room admits; one more is refused with `room_full`.
    pub max_clients_per_room: usize,
    pub max_pilots_per_room: usize,
    /// Kernel send buffer of each client socket, bytes: bounds what a stalled client holds in
    /// the kernel (Linux doubles it), so that a reader that stops is noticed within seconds.
    pub socket_send_buffer_bytes: usize,
    /// Quantized snapshots kept as delta baselines (64 at 30/s: about 2 s of acknowledgement
    /// lag). Never more than a client keeps (`docs/protocol.md`: 64): an ack that arrives late
    /// could otherwise name a state the client has already let go. A client whose last ack is
    /// older gets keyframes.
    pub history_snapshots: usize,
    /// A room other than the default stops after this long without clients, so that an
    /// SPH room nobody watches does not keep a core busy.
    pub room_idle_close: Duration,
    /// Time connections get to send their close frames on shutdown.
    pub shutdown_grace: Duration,
    /// Wind particles and sensor forces at most in a snapshot of an SPH room. Each particle
    /// costs its three position words in the payload and one speed byte beside it
    /// (`wind_speeds`): 512 particles add 512 bytes a snapshot, 123 kbit/s at 30 snapshots/s.
    pub max_wind_particles: usize,
    pub max_sensor_forces: usize,
    /// A pilot whose connection ends without a normal close keeps its kite (flying on its last
    /// input, shown `reconnecting`) this long for a hello with its resume token; then the kite
    /// leaves as if the pilot had. Zero: no resume, the kite leaves at once.
    pub resume_grace: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            send_queue_frames: 32,
            event_reserve_frames: 4,
            max_dropped_in_row: 30,
            write_stall: Duration::from_secs(3),
            max_inbound_bytes: kitefest_protocol::codec::MAX_CLIENT_MSG_BYTES,
            ws_max_message_bytes: 64 * 1024,
            inbound_rate_per_s: 120.0,
            inbound_burst: 240.0,
            upgrade_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(30),
            passcode_attempts_burst: 10.0,
            passcode_attempts_per_s: 0.2,
            hello_timeout: Duration::from_secs(10),
            max_clients_per_room: 1000,
            max_pilots_per_room: 64,
            socket_send_buffer_bytes: 32 * 1024,
            history_snapshots: 64,
            shutdown_grace: Duration::from_secs(3),
            room_idle_close: Duration::from_secs(30),
            max_wind_particles: 512,
            max_sensor_forces: 128,
            resume_grace: Duration::from_secs(30),
        }
    }
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            tick_hz: 60.0,
            snapshot_hz: 30.0,
            scene_dir: PathBuf::from(DEFAULT_SCENE_DIR),
            web_dir: PathBuf::from(DEFAULT_WEB_DIR),
            passcodes: HashMap::new(),
            rooms: Vec::new(),
            festival_server_kites: None,
            max_sph_rooms: 1,
            festival_physics_threads: 1,
            limits: Limits::default(),
        }
    }
}

impl ServerConfig {
    /// Checks that the configuration can run; every error names its field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field, problem: &str| {
            Err(ConfigError::Invalid {
                field,
                problem: problem.into(),
            })
        };
        if !(self.tick_hz.is_finite() && self.tick_hz >= 1.0 && self.tick_hz <= 1000.0) {
            return bad("tick_hz", "must be in [1, 1000] ticks per second");
        }
        if !(self.snapshot_hz.is_finite()
            && self.snapshot_hz > 0.0
            && self.snapshot_hz <= self.tick_hz)
        {
            return bad("snapshot_hz", "must be positive and at most tick_hz");
        }
        let rooms = self.room_names();
        for room in self.passcodes.keys() {
            if !rooms.contains(room) {
                let known = rooms.join(", ");
                return bad(
                    "passcode",
                    &format!("no room named `{room}` (rooms: {known})"),
                );
            }
        }
        let l = &self.limits;
        if l.send_queue_frames <= l.event_reserve_frames {
            return bad(
                "limits.send_queue_frames",
                "must exceed event_reserve_frames",
            );
        }
        if l.ws_max_message_bytes < l.max_inbound_bytes {
            return bad(
                "limits.ws_max_message_bytes",
                "must be at least max_inbound_bytes",
            );
        }
        if !(l.inbound_rate_per_s > 0.0 && l.inbound_burst >= 1.0) {
            return bad(
                "limits.inbound_rate_per_s",
                "rate must be positive and burst at least 1",
            );
        }
        if !(l.passcode_attempts_per_s >= 0.0 && l.passcode_attempts_burst >= 1.0) {
            return bad(
                "limits.passcode_attempts_burst",
                "rate must not be negative and burst at least 1",
            );
        }
        if l.max_clients_per_room == 0 {
            return bad("max_clients", "must be at least 1");
        }
        if l.upgrade_timeout.is_zero() || l.idle_timeout.is_zero() {
            return bad("upgrade_timeout_ms", "timeouts must be positive");
        }
        if l.history_snapshots == 0 {
            return bad("limits.history_snapshots", "must be at least 1");
        }
        Ok(())
    }

    /// The rooms of this server: `rooms`, or when empty `festival` and every `thesis-*` scene
    /// file of `scene_dir` by its name.
    pub fn room_names(&self) -> Vec<String> {
        if !self.rooms.is_empty() {
            return self.rooms.clone();
        }
        let mut found: Vec<String> = std::fs::read_dir(&self.scene_dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                let path = e.path();
                let stem = path.file_stem()?.to_str()?.to_string();
                (path.extension()? == "toml" && stem.starts_with(THESIS_PREFIX)).then_some(stem)
            })
            .collect();
        found.sort();
        if self
            .scene_dir
            .join(format!("{FESTIVAL_200}.toml"))
            .is_file()
        {
            found.insert(0, FESTIVAL_200.to_string());
        }
        found.insert(0, FESTIVAL.to_string());
        found
    }

    /// Duration of one room tick.
    pub fn tick_period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.tick_hz as f64)
    }
}

/// Parses `ROOM=CODE`.
pub fn parse_passcode(s: &str) -> Result<(String, String), String> {
    match s.split_once('=') {
        Some((room, code)) if !room.is_empty() && !code.is_empty() => {
            Ok((room.to_string(), code.to_string()))
        }
        _ => Err(format!("expected ROOM=CODE, got `{s}`")),
    }
}
