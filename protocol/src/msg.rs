//! Messages. Every message is a MessagePack map whose `"type"` key names the variant
//! (serde's internally tagged representation); field names are the map keys.

use serde::{Deserialize, Serialize};

use crate::{KiteId, PlayerId, Tick};

/// Role a client asks for in its hello.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Gets a kite and steers it.
    Pilot,
    /// Only watches.
    Spectator,
}

/// Client to server. Decoded strictly by [`crate::strict`] (a map with a string `type` and
/// the documented field types), not by serde's derived, looser decoding.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ClientMsg {
    /// First message of every connection; anything else first is an error.
    Hello {
        /// [`crate::OLDEST_PROTOCOL_VERSION`] to [`crate::PROTOCOL_VERSION`]; the welcome
        /// answers in the same version.
        version: u16,
        /// Shown above the pilot's kite; at most 32 characters.
        name: String,
        /// Room to join (for example `festival`, `thesis-single`).
        room: String,
        /// Required when the room has one.
        #[serde(default)]
        passcode: Option<String>,
        role: Role,
        /// The `resume_token` of an earlier welcome: a pilot whose connection dropped gets its
        /// kite, line and name back within the room's grace period. Nil or absent: a new session.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        resume_token: Option<String>,
        /// Colour the pilot asks for its kite, `#rrggbb` (kept by the browser across rejoins);
        /// the server uses it when valid (see [`crate::strict::valid_color`]), else assigns
        /// one. Nil or absent: none.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        color: Option<String>,
    },
    /// String-pull input of a pilot; applied at the room's next tick. Ignored from spectators.
    Input(Input),
    /// The last snapshot tick this client decoded: the server delta-codes against it.
    Ack { tick: Tick },
    /// Round-trip probe; answered by [`ServerMsg::Pong`] with the same `nonce`.
    Ping { nonce: u64 },
    /// Where the client's camera is (version 2 only; from a version-1 client it is malformed).
    /// Sent when the camera moves, at most 10 per second: the server sends the kites near it
    /// more often and in more detail.
    View(View),
}

/// A client's camera: eye and the point it looks at, metres, and its vertical field of view.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct View {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub fov_deg: f32,
}

/// What a pilot does with the line: where the hand goes, how fast the line reels, a tug.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Input {
    /// Increases by one per input; the server echoes the last applied one in snapshots
    /// (input-to-effect latency is measured from it).
    pub seq: u32,
    /// Hand position target in metres (x downwind, y up, z across), if set.
    #[serde(default)]
    pub hand_target: Option<[f32; 3]>,
    /// Hand velocity in m/s, used when no target is set.
    #[serde(default)]
    pub hand_velocity: Option<[f32; 3]>,
    /// Line reel rate in m/s: positive reels out (longer), negative reels in; nil or absent: 0.
    #[serde(default, deserialize_with = "crate::strict::nil_as_zero")]
    pub reel_rate_m_s: f32,
    /// A short pull of the hand towards the pilot, 0..1 of the maximal tug; nil or absent: 0.
    #[serde(default, deserialize_with = "crate::strict::nil_as_zero")]
    pub tug: f32,
}

/// Server to client.
// The welcome (room info, kites, room list) is much larger than the other variants; it is sent
// once per session and a message lives only while it is encoded or decoded, so boxing it would
// change every use for no gain.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMsg {
    /// Answer to a good hello.
    Welcome(Welcome),
    /// World state at `tick`, delta-coded against `baseline` (0 and `keyframe` true: none).
    Snapshot(Snapshot),
    /// Things that happened in the room.
    Events { tick: Tick, events: Vec<Event> },
    /// Sent before the server closes the connection because of the client.
    Error { code: ErrorCode, message: String },
    /// Answer to [`ClientMsg::Ping`].
    Pong { nonce: u64 },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Welcome {
    pub version: u16,
    pub player_id: PlayerId,
    /// The kite this client steers; `None` for spectators.
    pub kite_id: Option<KiteId>,
    pub tick_hz: f32,
    pub snapshot_hz: f32,
    pub room: RoomInfo,
    /// Pilots only: 32 hex digits (128 random bits) to send as `hello.resume_token` after a
    /// dropped connection; `None` for spectators.
    #[serde(default)]
    pub resume_token: Option<String>,
    /// How long the room holds a dropped pilot's kite for a resume, seconds.
    #[serde(default)]
    pub resume_grace_s: f32,
    /// The name this client has in the room, unique there (a second "ada" is "ada 2").
    #[serde(default)]
    pub name: String,
}

/// The static description of a room: what does not change from snapshot to snapshot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoomInfo {
    pub name: String,
    pub description: String,
    /// Kites present when the welcome was sent; later ones come in `kite_added` events.
    pub kites: Vec<KiteInfo>,
    /// Ambient wind at 10 m height, m/s, as [x, y, z].
    pub wind_m_s: [f32; 3],
    /// True when the room runs SPH wind and snapshots may carry wind particles.
    pub sph_wind: bool,
    pub ranges: crate::quant::QuantRanges,
    /// Other rooms of this server, for the room picker.
    pub rooms: Vec<String>,
    /// The same rooms with what a picker shows of them: description and SPH wind. Absent from
    /// an older server (then empty); not sent when empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub room_list: Vec<RoomListing>,
}

/// One room of the server as the room picker shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoomListing {
    pub name: String,
    /// The scene's one-line description.
    pub description: String,
    /// True when the room runs SPH wind (its snapshots carry wind particles).
    pub sph_wind: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KiteInfo {
    pub id: KiteId,
    /// Pilot's name, or the scene's kite name for server-flown kites.
    pub name: String,
    /// CSS colour, `#rrggbb`.
    pub color: String,
    /// Outline polygons in the kite's body frame (metres): one for a flat kite, the faces for a box.
    pub faces: Vec<Vec<[f32; 3]>>,
    pub tails: u8,
    pub pilot: Option<PlayerId>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    pub tick: Tick,
    /// Tick of the snapshot this one is coded against; equal to `tick` for a keyframe.
    pub baseline: Tick,
    pub keyframe: bool,
    /// Last input `seq` of this client applied before `tick` (0: none).
    pub ack_input: u32,
    /// [`crate::delta`] bytes of a [`crate::quant::QuantState`].
    #[serde(with = "serde_bytes")]
    pub payload: Vec<u8>,
    /// One byte per wind particle of the payload, in its order: the particle's speed in
    /// [`crate::quant::WIND_SPEED_STEP_M_S`] units (SPH rooms; absent when empty). A key of
    /// the message, not of the payload, so that clients that predate it still decode
    /// (unknown keys are ignored, `docs/protocol.md` section 1).
    #[serde(default, skip_serializing_if = "Vec::is_empty", with = "serde_bytes")]
    pub wind_speeds: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Event {
    Joined {
        player_id: PlayerId,
        name: String,
    },
    Left {
        player_id: PlayerId,
    },
    KiteAdded {
        kite: KiteInfo,
    },
    KiteRemoved {
        kite_id: KiteId,
    },
    /// A kite's state went non-finite and was reset to its launch pose.
    KiteReset {
        kite_id: KiteId,
        reason: String,
    },
    /// A pilot's connection dropped (`reconnecting`: the kite holds its last input for the
    /// grace period) or it came back (`flying`).
    PilotStatus {
        kite_id: KiteId,
        status: PilotStatus,
    },
}

/// What [`Event::PilotStatus`] says of a pilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PilotStatus {
    Reconnecting,
    Flying,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    VersionMismatch,
    /// Not MessagePack, or not a known message.
    Malformed,
    /// Larger than the server's inbound limit.
    TooLarge,
    /// More messages per second than the server's inbound limit.
    RateLimited,
    /// The first message was not a hello, or a second hello came.
    Protocol,
    NoSuchRoom,
    WrongPasscode,
    RoomFull,
    /// The server runs as many costly (SPH) rooms as it may; try again later.
    Busy,
    /// The client did not read its snapshots fast enough.
    TooSlow,
    ShuttingDown,
}
