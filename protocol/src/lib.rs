//! # kitefest-protocol
//!
//! The wire between the kitefest server and its clients: bytes and messages, nothing of sockets,
//! tokio or physics. Read in this order:
//!
//! - [`msg`]: every message, [`msg::ClientMsg`] (client to server) and [`msg::ServerMsg`]
//!   (server to client). Both are MessagePack maps with a `"type"` key (`docs/protocol.md`).
//! - [`codec`]: MessagePack encoding and decoding of messages with size limits; [`strict`]: the
//!   client messages' strict decoding (a map, a string `type`, the documented field types).
//! - [`quant`]: the quantized world state a snapshot carries ([`quant::QuantState`]) and the
//!   ranges that bound its errors ([`quant::QuantRanges`]).
//! - [`delta`]: the snapshot payload: a [`quant::QuantState`] delta-coded against a baseline,
//!   in the integer coding of [`varint`] (LEB128 varints, zigzag for signed values).
//! - [`smallest_three`] (orientations) and `resample` (lines and tails to a few control points)
//!   are the two codings [`quant`] builds on.
//! - [`client_state`]: a client's side of the exchange, the baselines it keeps and the state it
//!   decodes from each snapshot ([`client_state::SnapshotDecoder`]).
//!
//! The server calls `QuantState::quantize` once per snapshot tick and `delta::encode` once per
//! distinct client baseline; a client calls `delta::decode` against the baseline the snapshot
//! names and `QuantState::dequantize` with the welcome's ranges, which
//! [`client_state::SnapshotDecoder::apply`] does for it. `docs/protocol.md` is the
//! byte-level description for clients in other languages.

pub mod client_state;
pub mod codec;
pub mod delta;
pub mod msg;
pub mod quant;
mod resample;
pub mod smallest_three;
pub mod strict;
pub mod varint;

/// Version of the wire format this code speaks. Version 2 adds the client's `view` message and
/// the interest-managed snapshot payload ([`delta::PAYLOAD_VERSION_2`]: a kite not listed keeps
/// its state). The server accepts hellos of [`OLDEST_PROTOCOL_VERSION`] up to this one and
/// speaks to each client in the version its hello named; any other is refused with
/// [`msg::ErrorCode::VersionMismatch`].
pub const PROTOCOL_VERSION: u16 = 2;
/// The oldest version the server still serves: version 1 clients get every kite in every
/// snapshot, at full detail (a correct, costlier stream), and may not send `view`.
pub const OLDEST_PROTOCOL_VERSION: u16 = 1;

/// Identifies a kite in a room for the room's lifetime (never reused within a room).
pub type KiteId = u32;
/// Identifies a connected client in a room.
pub type PlayerId = u32;
/// Physics tick counter of a room, starting at 0.
pub type Tick = u64;
