//! One task per WebSocket: the hello, the welcome, then a `select!` over the client's frames,
//! the room's queued frames, a kick from the room and the server's shutdown.
//!
//! Three layers, as in mini-redis: bytes (the WebSocket, whose frame and message size are
//! capped in [`crate::http`]), messages ([`kitefest_protocol::codec`], size and rate checked
//! here), commands to the room ([`RoomCmd`]). A bad message closes this connection only: an
//! `error` message, then a close frame whose reason repeats it.
//!
//! Every connection ends once, under one reason of [`crate::metrics::CLOSE_REASONS`], counted
//! in [`serve`] alone; so are the per-room counters of slow and bad clients.

use std::net::IpAddr;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::ws::{CloseFrame, Message, WebSocket};
use bytes::Bytes;
use kitefest_protocol::codec::{decode_client, encode_server, DecodeError};
use kitefest_protocol::msg::{ClientMsg, ErrorCode, Input, Role, ServerMsg, View};
use kitefest_protocol::quant::QuantRanges;
use kitefest_protocol::{OLDEST_PROTOCOL_VERSION, PROTOCOL_VERSION};
use tokio::sync::{mpsc, oneshot, watch};
use tokio::time::{timeout, Instant};

use crate::config::Limits;
use crate::fanout::{send_queue, QueueReceiver};
use crate::metrics::{RoomMetrics, ServerMetrics};
use crate::rate_limit::{AddressThrottle, TokenBucket};
use crate::room::JoinRequest;
use crate::room_runner::{ChannelLink, Kick, RoomCmd, RoomHandle};
use crate::rooms::Rooms;
use crate::sim::limits::{HAND_SPEED_MAX_M_S, REEL_RATE_MAX_M_S};

/// Time allowed to write the closing `error` message and close frame.
const CLOSE_WRITE_TIMEOUT: Duration = Duration::from_secs(1);
/// Time the client gets to answer our close frame before the socket is dropped.
const CLOSE_REPLY_TIMEOUT: Duration = Duration::from_millis(500);

/// What every connection shares.
#[derive(Clone)]
pub struct ConnContext {
    pub rooms: Arc<Rooms>,
    pub metrics: Arc<ServerMetrics>,
    /// Turns true when the server shuts down.
    pub shutdown: watch::Receiver<bool>,
    /// Held for the connection's lifetime: the server waits for every clone to drop.
    pub alive: mpsc::Sender<()>,
    /// Hellos to rooms with a passcode, per client address.
    pub passcode_throttle: Arc<AddressThrottle>,
    /// The origin of the throttle's clock.
    pub started: Instant,
}

/// A reason to close the connection: the error code the client gets, why, and the reason it
/// is counted under in `/metrics`.
#[derive(Debug)]
struct Close {
    code: ErrorCode,
    message: String,
    /// One of [`crate::metrics::CLOSE_REASONS`].
    reason: &'static str,
}

fn close(code: ErrorCode, message: impl Into<String>) -> Close {
    Close {
        code,
        message: message.into(),
        reason: code_name(code),
    }
}

impl Close {
    /// Counted under `reason` rather than the code's name.
    fn counted_as(mut self, reason: &'static str) -> Close {
        self.reason = reason;
        self
    }
}

/// How a connection ended that the server did not close.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ended {
    /// A close frame (or the stream's end after one).
    Clean,
    /// The socket failed or ended without a close.
    Aborted,
}

/// What one read from the socket gave.
enum Inbound {
    Msg(ClientMsg),
    /// A WebSocket ping or pong (tungstenite answers pings itself).
    Control,
    Ended(Ended),
}

/// The WebSocket with the byte counters and inbound limits of this connection.
struct Conn {
    ws: WebSocket,
    limits: Limits,
    bucket: TokenBucket,
    epoch: Instant,
    /// The room's counters once joined.
    room_metrics: Option<Arc<RoomMetrics>>,
    /// The client closed with code 1000 or with no code: it left, and its session is not held
    /// for a resume.
    goodbye: bool,
}

impl Conn {
    async fn send_bytes(&mut self, frame: Bytes) -> Result<(), axum::Error> {
        let n = frame.len() as u64;
        self.ws.send(Message::Binary(frame)).await?;
        if let Some(m) = &self.room_metrics {
            m.bytes_sent.inc_by(n);
            m.frames_sent.inc();
        }
        Ok(())
    }

    async fn send_msg(&mut self, msg: &ServerMsg) -> Result<(), axum::Error> {
        self.send_bytes(Bytes::from(encode_server(msg))).await
    }

    /// Reads the next message, applying the rate and size limits.
    async fn recv(&mut self) -> Result<Inbound, Close> {
        let frame = match self.ws.recv().await {
            None => return Ok(Inbound::Ended(Ended::Aborted)),
            Some(Ok(frame)) => frame,
            Some(Err(e)) => return ws_error(e),
        };
        if !self.bucket.take(self.epoch.elapsed()) {
            let l = &self.limits;
            return Err(close(
                ErrorCode::RateLimited,
                format!(
                    "more than {} messages per second (burst {})",
                    l.inbound_rate_per_s, l.inbound_burst
                ),
            ));
        }
        match frame {
            Message::Binary(bytes) => match decode_frame(&bytes) {
                Ok(msg) => Ok(Inbound::Msg(msg)),
                Err((code, why)) => Err(close(code, why)),
            },
            Message::Text(_) => Err(close(
                ErrorCode::Malformed,
                "text frame: messages are binary MessagePack",
            )),
            Message::Ping(_) | Message::Pong(_) => Ok(Inbound::Control),
            Message::Close(frame) => {
                self.goodbye = frame.as_ref().is_none_or(|f| f.code == 1000);
                Ok(Inbound::Ended(Ended::Clean))
            }
        }
    }

    /// Sends the `error` message and a close frame with the same reason, then waits briefly
    /// for the client's close. Best effort: a client that does not read may never see them.
    async fn close(&mut self, why: &Close) {
        let err = ServerMsg::Error {
            code: why.code,
            message: why.message.clone(),
        };
        let frame = Message::Close(Some(CloseFrame {
            code: close_code(why.code),
            reason: close_reason(why.code, &why.message).into(),
        }));
        let sent = timeout(CLOSE_WRITE_TIMEOUT, async {
            self.send_msg(&err).await?;
            self.ws.send(frame).await
        })
        .await;
        if matches!(sent, Ok(Ok(()))) {
            let _ = timeout(CLOSE_REPLY_TIMEOUT, async {
                while let Some(Ok(m)) = self.ws.recv().await {
                    if matches!(m, Message::Close(_)) {
                        break;
                    }
                }
            })
            .await;
        }
    }
}

/// A binary frame as a client message, or the error code and message that close the
/// connection.
pub fn decode_frame(bytes: &[u8]) -> Result<ClientMsg, (ErrorCode, String)> {
    decode_client(bytes).map_err(|e| match e {
        DecodeError::TooLarge(n, max) => (
            ErrorCode::TooLarge,
            format!("message of {n} bytes exceeds the limit of {max} bytes"),
        ),
        DecodeError::Malformed(why) => {
            (ErrorCode::Malformed, format!("not a client message: {why}"))
        }
    })
}

/// What a hello asks for that no room needs to judge: the protocol version and a room name.
pub fn check_hello(version: u16, room: &str, rooms: &[String]) -> Result<(), (ErrorCode, String)> {
    if !(OLDEST_PROTOCOL_VERSION..=PROTOCOL_VERSION).contains(&version) {
        return Err((
            ErrorCode::VersionMismatch,
            format!(
                "client speaks protocol {version}, this server {OLDEST_PROTOCOL_VERSION} to \
                 {PROTOCOL_VERSION}"
            ),
        ));
    }
    if room.is_empty() {
        return Err((
            ErrorCode::NoSuchRoom,
            format!("the hello names no room (rooms: {})", rooms.join(", ")),
        ));
    }
    Ok(())
}

/// What a message of a joined client asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// An input for the room (checked and clamped).
    Input(Input),
    Ack(kitefest_protocol::Tick),
    /// The camera of a version-2 client (finite numbers).
    View(View),
    /// A pong to send back.
    Pong(u64),
    /// Nothing (a spectator's input).
    Nothing,
}

/// The connection's handling of one message after the welcome, without the socket: what it
/// asks for, or the error that closes the connection.
pub fn on_message(
    msg: ClientMsg,
    role: Role,
    version: u16,
    ranges: &QuantRanges,
) -> Result<Action, (ErrorCode, String)> {
    Ok(match msg {
        ClientMsg::Hello { .. } => return Err((ErrorCode::Protocol, "a second hello".into())),
        // Spectators only watch: their inputs are dropped here, before the room.
        ClientMsg::Input(_) if role != Role::Pilot => Action::Nothing,
        ClientMsg::Input(input) => {
            Action::Input(check_input(input, ranges).map_err(|why| (ErrorCode::Malformed, why))?)
        }
        ClientMsg::Ack { tick } => Action::Ack(tick),
        // The camera of a version-2 client; version 1 has no such message.
        ClientMsg::View(_) if version < 2 => {
            return Err((
                ErrorCode::Malformed,
                "`view` is a protocol version 2 message; the hello named version 1".into(),
            ))
        }
        ClientMsg::View(view) => {
            let finite = view
                .eye
                .iter()
                .chain(&view.target)
                .chain([&view.fov_deg])
                .all(|c| c.is_finite());
            if !finite {
                return Err((
                    ErrorCode::Malformed,
                    "`view` with a non-finite number".into(),
                ));
            }
            Action::View(view)
        }
        ClientMsg::Ping { nonce } => Action::Pong(nonce),
    })
}

/// Classifies an error of the WebSocket layer by its type: the client's end, an oversize
/// frame, or a breach of the WebSocket protocol.
fn ws_error(e: axum::Error) -> Result<Inbound, Close> {
    use tungstenite::error::{CapacityError, Error as WsError, ProtocolError};
    let e = match e.into_inner().downcast::<WsError>() {
        Ok(e) => *e,
        Err(other) => {
            return Err(close(
                ErrorCode::Protocol,
                format!("WebSocket error: {other}"),
            ));
        }
    };
    match e {
        WsError::ConnectionClosed => Ok(Inbound::Ended(Ended::Clean)),
        WsError::AlreadyClosed
        | WsError::Io(_)
        | WsError::Protocol(ProtocolError::ResetWithoutClosingHandshake) => {
            Ok(Inbound::Ended(Ended::Aborted))
        }
        // The WebSocket layer refuses a frame over `ws_max_message_bytes` from its header on.
        WsError::Capacity(CapacityError::MessageTooLong { size, max_size }) => Err(close(
            ErrorCode::TooLarge,
            format!("frame of {size} bytes exceeds the limit of {max_size} bytes"),
        )),
        WsError::Capacity(c) => Err(close(ErrorCode::TooLarge, c.to_string())),
        WsError::Utf8(why) => Err(close(
            ErrorCode::Malformed,
            format!("text frame not UTF-8 ({why}): messages are binary MessagePack"),
        )),
        other => Err(close(
            ErrorCode::Protocol,
            format!("WebSocket error: {other}"),
        )),
    }
}

/// Serves one WebSocket from `peer` until it closes.
pub async fn serve(ws: WebSocket, ctx: ConnContext, peer: IpAddr) {
    ctx.metrics.connections_total.inc();
    ctx.metrics.connections_open.inc();
    let limits = ctx.rooms.config().limits.clone();
    let epoch = Instant::now();
    let bucket = TokenBucket::new(
        limits.inbound_rate_per_s,
        limits.inbound_burst,
        Duration::ZERO,
    );
    let mut conn = Conn {
        ws,
        limits,
        bucket,
        epoch,
        room_metrics: None,
        goodbye: false,
    };
    let reason = match run(&mut conn, &ctx, peer).await {
        Ok(Ended::Clean) => "client_closed",
        Ok(Ended::Aborted) => "client_aborted",
        Err(why) => {
            match &conn.room_metrics {
                None => {
                    ctx.metrics.handshakes_refused.inc();
                }
                Some(m) => match why.reason {
                    "malformed" | "too_large" | "rate_limited" | "protocol" => {
                        m.clients_closed_bad_input.inc();
                    }
                    "too_slow" => {
                        m.clients_dropped_slow.inc();
                    }
                    _ => {}
                },
            }
            tracing::debug!(code = ?why.code, message = why.message, "closing connection");
            conn.close(&why).await;
            why.reason
        }
    };
    ctx.metrics.closed(reason);
    ctx.metrics.connections_open.dec();
}

/// The connection's life; an `Err` is sent to the client before closing.
async fn run(conn: &mut Conn, ctx: &ConnContext, peer: IpAddr) -> Result<Ended, Close> {
    let mut shutdown = ctx.shutdown.clone();
    let hello_timeout = conn.limits.hello_timeout;
    let hello = tokio::select! {
        _ = shutting_down(&mut shutdown) => return Err(close(ErrorCode::ShuttingDown, "server shutting down")),
        first = timeout(hello_timeout, conn.recv()) => match first {
            Err(_) => return Err(close(ErrorCode::Protocol, format!("no hello within {hello_timeout:?}")).counted_as("hello_timeout")),
            Ok(Ok(Inbound::Msg(m))) => m,
            Ok(Ok(Inbound::Ended(how))) => return Ok(how),
            Ok(Ok(Inbound::Control)) => return Err(close(ErrorCode::Protocol, "the first message must be a hello")),
            Ok(Err(why)) => return Err(why),
        },
    };
    let ClientMsg::Hello {
        version,
        name,
        room,
        passcode,
        role,
        resume_token,
        color,
    } = hello
    else {
        return Err(close(
            ErrorCode::Protocol,
            "the first message must be a hello",
        ));
    };
    let room_name = room;
    check_hello(version, &room_name, &ctx.rooms.available()).map_err(|(c, m)| close(c, m))?;
    // Guesses at a passcode are limited per address, before the room sees them.
    let guarded = ctx.rooms.config().passcodes.contains_key(&room_name);
    if guarded && !ctx.passcode_throttle.take(peer, ctx.started.elapsed()) {
        return Err(close(
            ErrorCode::RateLimited,
            format!("too many hellos to room `{room_name}` from your address; wait and retry"),
        )
        .counted_as("passcode_rate_limited"));
    }
    let player = ctx.rooms.next_player_id();
    // A room closing for idleness just as this hello arrives drops the hello: then the room is
    // opened again, once.
    let mut attempt = 0;
    let (room, welcome, frames, kick) = loop {
        attempt += 1;
        let room = ctx.rooms.get_or_open(&room_name).map_err(|e| {
            tracing::debug!(room = room_name, "hello refused: {e}");
            if guarded {
                ctx.passcode_throttle.give_back(peer);
            }
            let r = e.refusal();
            close(r.code, r.message)
        })?;
        let (frames_tx, frames) = send_queue(conn.limits.send_queue_frames);
        let (kick_tx, kick) = oneshot::channel::<Kick>();
        let (reply_tx, reply) = oneshot::channel();
        let req = JoinRequest {
            player_id: player,
            version,
            name: name.clone(),
            role,
            passcode: passcode.clone(),
            resume_token: resume_token.clone(),
            color: color.clone(),
            link: ChannelLink {
                frames: frames_tx,
                kick: Some(kick_tx),
            },
        };
        let joined = match room
            .commands
            .send(RoomCmd::Join {
                req,
                reply: reply_tx,
            })
            .await
        {
            Ok(()) => reply.await.ok(),
            Err(_) => None,
        };
        match joined {
            Some(result) => {
                // Only a wrong passcode spends the address's attempt.
                if guarded && !matches!(&result, Err(r) if r.code == ErrorCode::WrongPasscode) {
                    ctx.passcode_throttle.give_back(peer);
                }
                let welcome = result.map_err(|r| close(r.code, r.message))?;
                break (room, welcome, frames, kick);
            }
            None if attempt < 2 => continue,
            None => return Err(room_stopped()),
        }
    };
    conn.room_metrics = Some(room.metrics.clone());
    let mut session = Session {
        ranges: welcome.room.ranges.clone(),
        room: &room,
        player,
        role,
        frames,
        kick,
    };
    let result = joined(conn, &mut session, welcome, &mut shutdown).await;
    // A goodbye ends the session; any other end holds a pilot's for a resume.
    let end = match conn.goodbye {
        true => RoomCmd::Leave { player },
        false => RoomCmd::Disconnect { player },
    };
    let _ = room.commands.send(end).await;
    result
}

/// A joined client as the connection task keeps it: its room, who it is there, and the channels
/// the room feeds it through.
struct Session<'a> {
    room: &'a RoomHandle,
    player: u32,
    role: Role,
    /// The room's quantization ranges: inputs are clamped into them.
    ranges: QuantRanges,
    /// Snapshots and events the room queued for this client (the bounded send queue).
    frames: QueueReceiver,
    /// The room giving up on this client (it did not read its snapshots), once.
    kick: oneshot::Receiver<Kick>,
}

async fn joined(
    conn: &mut Conn,
    session: &mut Session<'_>,
    welcome: kitefest_protocol::msg::Welcome,
    shutdown: &mut watch::Receiver<bool>,
) -> Result<Ended, Close> {
    let Session {
        room,
        player,
        role,
        ranges,
        frames,
        kick,
    } = session;
    let (room, player, role) = (*room, *player, *role);
    let write_stall = conn.limits.write_stall;
    let idle_timeout = conn.limits.idle_timeout;
    // The protocol version this client speaks (the welcome answers in the hello's).
    let version = welcome.version;
    if conn.send_msg(&ServerMsg::Welcome(welcome)).await.is_err() {
        return Ok(Ended::Aborted);
    }
    let idle = tokio::time::sleep(idle_timeout);
    tokio::pin!(idle);
    loop {
        tokio::select! {
            // Shutdown and kicks first: a client flooding us must not delay its own close.
            biased;
            // The server is shutting down: say so with a close frame.
            _ = shutting_down(shutdown) => {
                return Err(close(ErrorCode::ShuttingDown, "server shutting down"));
            }
            // The room gave up on this client (it did not read its snapshots), or stopped.
            k = &mut *kick => {
                return Err(match k {
                    Ok(k) => close(k.code, k.reason),
                    Err(_) => room_stopped(),
                });
            }
            // Nothing came from the client for `idle_timeout`.
            _ = &mut idle => {
                return Err(close(ErrorCode::Protocol, format!("no message within {idle_timeout:?}")).counted_as("idle_timeout"));
            }
            // The next snapshot or events the room queued for this client.
            frame = frames.recv() => {
                let Some(frame) = frame else { return Err(room_stopped()) };
                // A snapshot is queued before its bytes are encoded (`crate::fanout`); the
                // queue hands it over once they are there, or abandoned (the room stopped).
                let Some(bytes) = frame.now() else { return Err(room_stopped()) };
                match timeout(write_stall, conn.send_bytes(bytes)).await {
                    Ok(Ok(())) => {}
                    Ok(Err(_)) => return Ok(Ended::Aborted),
                    Err(_) => {
                        return Err(close(ErrorCode::TooSlow, format!("a write stalled for {write_stall:?}")));
                    }
                }
            }
            // The next message from the client.
            inbound = conn.recv() => {
                let inbound = inbound?;
                if matches!(inbound, Inbound::Msg(_)) {
                    idle.as_mut().reset(Instant::now() + idle_timeout);
                }
                let msg = match inbound {
                    Inbound::Ended(how) => return Ok(how),
                    Inbound::Control => continue,
                    Inbound::Msg(msg) => msg,
                };
                match on_message(msg, role, version, ranges).map_err(|(c, m)| close(c, m))? {
                    Action::Input(input) => send_cmd(room, RoomCmd::Input { player, input }).await?,
                    // Acks do not choose the baseline (the last snapshot queued does), so they
                    // stay here: at 30 a second from each of 1 000 clients they would be the
                    // room thread's most frequent command. They count for the idle deadline.
                    Action::Ack(_) => {}
                    Action::View(view) => send_cmd(room, RoomCmd::View { player, view }).await?,
                    Action::Pong(nonce) => {
                        if conn.send_msg(&ServerMsg::Pong { nonce }).await.is_err() {
                            return Ok(Ended::Aborted);
                        }
                    }
                    Action::Nothing => {}
                }
            }
        }
    }
}

/// Completes once the server shuts down (or the server is gone).
async fn shutting_down(rx: &mut watch::Receiver<bool>) {
    let _ = rx.wait_for(|down| *down).await;
}

async fn send_cmd(room: &RoomHandle, cmd: RoomCmd) -> Result<(), Close> {
    room.commands.send(cmd).await.map_err(|_| room_stopped())
}

fn room_stopped() -> Close {
    close(ErrorCode::ShuttingDown, "the room stopped").counted_as("room_stopped")
}

/// Refuses non-finite numbers and clamps the rest into what a hand can do.
pub fn check_input(mut i: Input, ranges: &QuantRanges) -> Result<Input, String> {
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    for (field, ok) in [
        ("hand_target", i.hand_target.is_none_or(|v| finite(&v))),
        ("hand_velocity", i.hand_velocity.is_none_or(|v| finite(&v))),
        ("reel_rate_m_s", i.reel_rate_m_s.is_finite()),
        ("tug", i.tug.is_finite()),
    ] {
        if !ok {
            return Err(format!("input field `{field}` is not a finite number"));
        }
    }
    if let Some(t) = &mut i.hand_target {
        for (c, (min, max)) in t
            .iter_mut()
            .zip(ranges.position_min.iter().zip(&ranges.position_max))
        {
            *c = c.clamp(*min, *max);
        }
    }
    if let Some(v) = &mut i.hand_velocity {
        let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if speed > HAND_SPEED_MAX_M_S {
            v.iter_mut().for_each(|c| *c *= HAND_SPEED_MAX_M_S / speed);
        }
    }
    i.reel_rate_m_s = i.reel_rate_m_s.clamp(-REEL_RATE_MAX_M_S, REEL_RATE_MAX_M_S);
    i.tug = i.tug.clamp(0.0, 1.0);
    Ok(i)
}

/// WebSocket close code for an error code (RFC 6455 section 7.4.1).
fn close_code(code: ErrorCode) -> u16 {
    match code {
        ErrorCode::ShuttingDown => 1001,
        ErrorCode::Malformed => 1007,
        ErrorCode::TooLarge => 1009,
        ErrorCode::TooSlow | ErrorCode::RoomFull | ErrorCode::Busy => 1013,
        ErrorCode::VersionMismatch
        | ErrorCode::RateLimited
        | ErrorCode::Protocol
        | ErrorCode::NoSuchRoom
        | ErrorCode::WrongPasscode => 1008,
    }
}

/// The wire name of an error code (`docs/protocol.md`, section 4).
fn code_name(code: ErrorCode) -> &'static str {
    match code {
        ErrorCode::VersionMismatch => "version_mismatch",
        ErrorCode::Malformed => "malformed",
        ErrorCode::TooLarge => "too_large",
        ErrorCode::RateLimited => "rate_limited",
        ErrorCode::Protocol => "protocol",
        ErrorCode::NoSuchRoom => "no_such_room",
        ErrorCode::WrongPasscode => "wrong_passcode",
        ErrorCode::RoomFull => "room_full",
        ErrorCode::Busy => "busy",
        ErrorCode::TooSlow => "too_slow",
        ErrorCode::ShuttingDown => "shutting_down",
    }
}

/// `code: message`, cut to the 123 bytes a close frame's reason may hold.
fn close_reason(code: ErrorCode, message: &str) -> String {
    let name = code_name(code);
    let mut reason = format!("{name}: {message}");
    if reason.len() > 123 {
        let mut cut = 123;
        while !reason.is_char_boundary(cut) {
            cut -= 1;
        }
        reason.truncate(cut);
    }
    reason
}
