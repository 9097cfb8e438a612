//! Beyond one process: rooms on room processes (`kitefest room`, [`room_host`]), connections
//! on edge processes (`kitefest edge`, [`edge`]), NATS between them.
//!
//! A room process steps its rooms as `kitefest serve` does, but a room's clients are remote:
//! each snapshot tick it publishes the quantized state once (not per-client bytes) and each
//! tick's events once. An edge serves `/`, `/ws`, `/healthz` and `/metrics`, keeps each room's
//! interest groups and their shown states (the snapshot history), and encodes snapshots per
//! baseline and group for its own clients with the room's own code ([`mirror::MirrorCore`]
//! runs [`crate::fanout::fan_out`]), so a client sees the same protocol and the same bytes as
//! from `kitefest serve`. Joins go to the room by request-reply, inputs by publish.
//!
//! Subjects, `<room>` a room name:
//!
//! | subject | from | payload |
//! |---|---|---|
//! | `kitefest.<room>.state` | room | [`StateMsg`] per snapshot tick (MessagePack arrays) |
//! | `kitefest.<room>.events` | room | [`EventsMsg`]: the `events` message's bytes as clients get them |
//! | `kitefest.<room>.kick` | room | [`KickMsg`]: close this connection (session resumed elsewhere) |
//! | `kitefest.<room>.join` | edge, request | [`JoinMsg`], answered by [`JoinReply`] |
//! | `kitefest.<room>.input` | edge | [`EdgeMsg`]: a pilot's input, a leave, a dropped connection |
//! | `kitefest.edges.alive` | edge | [`AliveMsg`] every second; a room process lets an edge silent for 3 s go |
//! | `kitefest.<room>.drain` | room | [`DrainMsg`]: the room process is going away, clients should reconnect |
//!
//! The room directory is NATS itself: whichever process subscribes `kitefest.<room>.join`
//! hosts the room (one per room: Agones allocates room processes by label); a join with no
//! responder is refused as `no_such_room`.
//!
//! State and events of a room carry the room process's `epoch` (random per opening) and one
//! sequence: the edge takes them in that order, whatever order its two subscriptions deliver.

pub mod agones;
pub mod edge;
pub mod mirror;
#[cfg(test)]
mod mirror_tests;
pub mod room_host;

use std::time::Duration;

use kitefest_protocol::msg::{ErrorCode, Input, Role, Welcome};
use kitefest_protocol::quant::QuantState;
use kitefest_protocol::{PlayerId, Tick};
use serde::{Deserialize, Serialize};

pub fn state_subject(room: &str) -> String {
    format!("kitefest.{room}.state")
}
pub fn events_subject(room: &str) -> String {
    format!("kitefest.{room}.events")
}
pub fn kick_subject(room: &str) -> String {
    format!("kitefest.{room}.kick")
}
pub fn join_subject(room: &str) -> String {
    format!("kitefest.{room}.join")
}
pub fn input_subject(room: &str) -> String {
    format!("kitefest.{room}.input")
}
pub fn drain_subject(room: &str) -> String {
    format!("kitefest.{room}.drain")
}
pub const ALIVE_SUBJECT: &str = "kitefest.edges.alive";

/// An edge unheard of this long is taken for gone: its connections are dropped in the rooms
/// (pilots' sessions held for a resume, spectators leave).
pub const EDGE_TIMEOUT: Duration = Duration::from_secs(3);
/// How often an edge says it is alive.
pub const ALIVE_EVERY: Duration = Duration::from_secs(1);

/// One snapshot tick's quantized state (not yet per-client: the edges do that).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StateMsg {
    pub epoch: u64,
    pub seq: u64,
    pub tick: Tick,
    /// The room's snapshot number (0 for its first): the interest groups' floor slots count
    /// it, so an edge's refreshes are those of `kitefest serve` for the same states.
    pub snapshot: u64,
    pub state: QuantState,
    /// When the room process made the message, microseconds since the Unix epoch (the edges'
    /// `kitefest_edge_state_lag_seconds`).
    pub sent_unix_us: u64,
    /// (connection, last applied input sequence) of every live pilot: the `ack_input` of its
    /// snapshots.
    pub acks: Vec<(PlayerId, u32)>,
}

/// One tick's events, as the `events` message clients get (encoded once in the room).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EventsMsg {
    pub epoch: u64,
    pub seq: u64,
    pub tick: Tick,
    #[serde(with = "serde_bytes")]
    pub frame: Vec<u8>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct KickMsg {
    pub conn: PlayerId,
    pub code: ErrorCode,
    pub reason: String,
}

/// A hello, forwarded by the edge that has the connection.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct JoinMsg {
    pub edge: String,
    pub version: u16,
    pub name: String,
    pub role: Role,
    pub passcode: Option<String>,
    pub resume_token: Option<String>,
    pub color: Option<String>,
}

// One reply per join, serialized as soon as it is made: boxing the welcome would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub enum JoinReply {
    /// `conn` names the connection in every later [`EdgeMsg`] and [`KickMsg`]; the welcome
    /// was made before the room's message `seq` of `epoch` (the client's events start there).
    Welcome {
        conn: PlayerId,
        welcome: Welcome,
        epoch: u64,
        seq: u64,
    },
    Refused {
        code: ErrorCode,
        message: String,
    },
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub enum EdgeMsg {
    Input {
        conn: PlayerId,
        input: Input,
    },
    /// A goodbye: the client leaves at once.
    Leave {
        conn: PlayerId,
    },
    /// The connection ended otherwise: a pilot's session is held for a resume.
    Disconnect {
        conn: PlayerId,
    },
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct AliveMsg {
    pub edge: String,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct DrainMsg {
    pub reason: String,
}

/// MessagePack with field names (joins, inputs, kicks: small and rare beside the state).
pub fn encode_named<T: Serialize>(msg: &T) -> Vec<u8> {
    rmp_serde::to_vec_named(msg).expect("cluster messages serialize")
}

pub fn decode<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> Result<T, rmp_serde::decode::Error> {
    rmp_serde::from_slice(bytes)
}

/// Connects to NATS at `url`, reconnecting for ever after a loss at 100 ms, 200 ms, ... at
/// most 500 ms apart (the edges resume within a second of the server's return).
pub async fn connect(
    url: &str,
    name: &str,
) -> Result<async_nats::Client, async_nats::ConnectError> {
    async_nats::ConnectOptions::new()
        .name(name)
        .max_reconnects(None)
        .ping_interval(Duration::from_secs(2))
        .reconnect_delay_callback(|attempts| {
            Duration::from_millis((100 * attempts as u64).clamp(100, 500))
        })
        .connect(url)
        .await
}

/// Microseconds since the Unix epoch (0 if the clock is before it).
pub fn unix_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// A random 64-bit number from the operating system (epochs, edge ids).
pub fn random_u64() -> u64 {
    let mut b = [0u8; 8];
    if getrandom::fill(&mut b).is_err() {
        // Only for telling epochs apart: the time will do.
        return std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
    }
    u64::from_le_bytes(b)
}
