//! `kitefest edge`: the HTTP and WebSocket side of `kitefest serve` ([`crate::http`],
//! [`crate::connection`], unchanged), whose rooms are mirrors of rooms hosted by room processes.
//!
//! A mirror is a task that looks to the connections like a room thread (a [`RoomHandle`] fed
//! by [`RoomCmd`]s): a hello becomes a NATS request to `kitefest.<room>.join`, inputs, goodbyes
//! and dropped connections are published on `kitefest.<room>.input`. From the room it takes the
//! quantized state of each snapshot tick and makes its clients' snapshots as the room thread
//! does for its own ([`MirrorCore`], which runs `kitefest serve`'s fan-out,
//! [`crate::fanout::fan_out`]). Events come encoded and are forwarded as they are.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use bytes::Bytes;
use futures_util::{FutureExt, StreamExt};
use kitefest_protocol::msg::ErrorCode;
use kitefest_protocol::PlayerId;
use tokio::sync::{mpsc, oneshot};

use super::mirror::{EdgeClient, JoinAt, MirrorCore, RoomOut};
use super::*;
use crate::config::{Limits, ServerConfig};
use crate::metrics::RoomMetrics;
use crate::room::{JoinRequest, Refusal};
use crate::room_runner::{ChannelLink, RoomCmd, RoomHandle};
use crate::rooms::{Backend, Rooms};

/// Commands queued to a mirror at most (as to a room thread).
const COMMAND_QUEUE: usize = 4096;
/// A join the room process does not answer in this time is refused as `busy`.
const JOIN_TIMEOUT: Duration = Duration::from_secs(5);

/// What every mirror of an edge process shares.
pub struct EdgeShared {
    pub nats: async_nats::Client,
    /// This edge's id in joins and heartbeats.
    pub id: String,
    pub limits: Limits,
    runtime: tokio::runtime::Handle,
}

/// The rooms of an edge process: mirrors opened on first hello. Call within a Tokio runtime;
/// also starts the edge's heartbeat.
pub fn edge_rooms(config: ServerConfig, nats: async_nats::Client) -> Arc<Rooms> {
    let shared = Arc::new(EdgeShared {
        id: format!("edge-{:016x}", random_u64()),
        limits: config.limits.clone(),
        nats,
        runtime: tokio::runtime::Handle::current(),
    });
    let hb = shared.clone();
    shared.runtime.spawn(async move {
        let mut every = tokio::time::interval(ALIVE_EVERY);
        let msg: Bytes = encode_named(&AliveMsg {
            edge: hb.id.clone(),
        })
        .into();
        loop {
            every.tick().await;
            let _ = hb.nats.publish(ALIVE_SUBJECT, msg.clone()).await;
        }
    });
    let backend = Backend::Edge(Arc::new(move |room: &str| {
        open_mirror(shared.clone(), room)
    }));
    Arc::new(Rooms::with_backend(Arc::new(config), backend))
}

fn open_mirror(shared: Arc<EdgeShared>, room: &str) -> Arc<RoomHandle> {
    let (tx, rx) = mpsc::channel(COMMAND_QUEUE);
    let metrics = Arc::new(RoomMetrics::default());
    let stop = Arc::new(AtomicBool::new(false));
    let handle = RoomHandle::detached(room.into(), tx, metrics.clone(), stop.clone());
    let mirror = Mirror {
        room: room.into(),
        core: MirrorCore::new(shared.limits.clone(), metrics),
        shared: shared.clone(),
    };
    shared.runtime.spawn(mirror.run(rx, stop));
    handle
}

/// A join answered by the room, back in the mirror.
struct Joined {
    req: JoinRequest<ChannelLink>,
    reply: oneshot::Sender<Result<kitefest_protocol::msg::Welcome, Refusal>>,
    result: Result<(PlayerId, kitefest_protocol::msg::Welcome, JoinAt), Refusal>,
}

struct Mirror {
    room: String,
    shared: Arc<EdgeShared>,
    core: MirrorCore,
}

impl Mirror {
    async fn run(mut self, mut rx: mpsc::Receiver<RoomCmd>, stop: Arc<AtomicBool>) {
        let nats = self.shared.nats.clone();
        let subs = (
            nats.subscribe(state_subject(&self.room)).await,
            nats.subscribe(events_subject(&self.room)).await,
            nats.subscribe(kick_subject(&self.room)).await,
            nats.subscribe(drain_subject(&self.room)).await,
        );
        let (mut states, mut events, mut kicks, mut drains) = match subs {
            (Ok(a), Ok(b), Ok(c), Ok(d)) => (a, b, c, d),
            _ => {
                tracing::error!(room = self.room, "cannot subscribe to the room's subjects");
                return;
            }
        };
        let (joined_tx, mut joined_rx) = mpsc::channel::<Joined>(256);
        let mut check = tokio::time::interval(Duration::from_millis(500));
        loop {
            tokio::select! {
                // A connection's hello, input, view or departure.
                cmd = rx.recv() => match cmd {
                    Some(cmd) => self.command(cmd, &joined_tx).await,
                    None => break,
                },
                // The room's answer to a hello forwarded earlier.
                Some(j) = joined_rx.recv() => self.joined(j).await,
                // A snapshot tick's state (or a burst of them).
                Some(m) = states.next() => {
                    // A burst (the room's states published while NATS was away arrive at once
                    // when it returns) is applied in order, but only its newest state becomes
                    // snapshots: one snapshot per state of the burst would overflow every
                    // client's queue and close them all as too slow.
                    let mut burst = vec![m];
                    while let Some(Some(next)) = states.next().now_or_never() {
                        burst.push(next);
                    }
                    let last = burst.len() - 1;
                    let now = unix_us();
                    for (i, m) in burst.into_iter().enumerate() {
                        match decode::<StateMsg>(&m.payload) {
                            Ok(s) => {
                                let lag = now.saturating_sub(s.sent_unix_us);
                                self.core.metrics().record_state_lag(Duration::from_micros(lag));
                                let (e, q) = (s.epoch, s.seq);
                                self.room_out(e, q, RoomOut::State(s, i < last)).await;
                            }
                            Err(e) => tracing::warn!(room = self.room, "bad state message: {e}"),
                        }
                    }
                },
                // A tick's events, encoded by the room.
                Some(m) = events.next() => match decode::<EventsMsg>(&m.payload) {
                    Ok(s) => {
                        let (e, q) = (s.epoch, s.seq);
                        self.room_out(e, q, RoomOut::Events(s)).await;
                    }
                    Err(e) => tracing::warn!(room = self.room, "bad events message: {e}"),
                },
                // The room closed a connection (its session was resumed elsewhere).
                Some(m) = kicks.next() => if let Ok(k) = decode::<KickMsg>(&m.payload) {
                    self.core.kick(k.conn, k.code, k.reason);
                },
                // The room process is going away.
                Some(m) = drains.next() => if let Ok(d) = decode::<DrainMsg>(&m.payload) {
                    // Pilots' sessions stay held in the room for their resume elsewhere.
                    tracing::info!(room = self.room, clients = self.core.client_count(), "room drains: clients told to reconnect");
                    let why = format!("{}; reconnect", d.reason);
                    for conn in self.core.kick_all(ErrorCode::ShuttingDown, &why) {
                        self.publish(EdgeMsg::Disconnect { conn }).await;
                    }
                },
                _ = check.tick() => if stop.load(Ordering::Relaxed) { break },
            }
        }
    }

    async fn publish(&self, msg: EdgeMsg) {
        let _ = self
            .shared
            .nats
            .publish(input_subject(&self.room), encode_named(&msg).into())
            .await;
    }

    /// Tells the room the connections this edge gave up on.
    async fn disconnected(&self, gone: Vec<PlayerId>) {
        for conn in gone {
            self.publish(EdgeMsg::Disconnect { conn }).await;
        }
    }

    async fn command(&mut self, cmd: RoomCmd, joined: &mpsc::Sender<Joined>) {
        match cmd {
            RoomCmd::Join { req, reply } => {
                let msg = JoinMsg {
                    edge: self.shared.id.clone(),
                    version: req.version,
                    name: req.name.clone(),
                    role: req.role,
                    passcode: req.passcode.clone(),
                    resume_token: req.resume_token.clone(),
                    color: req.color.clone(),
                };
                let nats = self.shared.nats.clone();
                let (room, back) = (self.room.clone(), joined.clone());
                tokio::spawn(async move {
                    let result = request_join(&nats, &room, &msg).await;
                    let _ = back.send(Joined { req, reply, result }).await;
                });
            }
            RoomCmd::Input { player, input } => {
                if let Some(conn) = self.core.remote(player) {
                    self.publish(EdgeMsg::Input { conn, input }).await;
                }
            }
            // Acks are only recorded by a room; the baseline is the last snapshot queued.
            RoomCmd::Ack { .. } => {}
            RoomCmd::View { player, view } => self.core.set_view(player, view),
            RoomCmd::Leave { player } => {
                if let Some(conn) = self.core.forget(player) {
                    self.publish(EdgeMsg::Leave { conn }).await;
                }
            }
            RoomCmd::Disconnect { player } => {
                if let Some(conn) = self.core.forget(player) {
                    self.publish(EdgeMsg::Disconnect { conn }).await;
                }
            }
        }
    }

    async fn joined(&mut self, j: Joined) {
        let Joined { req, reply, result } = j;
        match result {
            Ok((remote, welcome, at)) => {
                let ranges = welcome.room.ranges.clone();
                let client = EdgeClient::new(
                    req.player_id,
                    remote,
                    req.version,
                    welcome.kite_id,
                    req.link,
                );
                if reply.send(Ok(welcome)).is_err() {
                    // The connection went while the room answered.
                    self.publish(EdgeMsg::Disconnect { conn: remote }).await;
                    return;
                }
                let gone = self.core.admit(client, ranges, at);
                self.disconnected(gone).await;
            }
            Err(r) => {
                self.core.metrics().joins_refused.inc();
                let _ = reply.send(Err(r));
            }
        }
    }

    async fn room_out(&mut self, epoch: u64, seq: u64, out: RoomOut) {
        let gone = self.core.room_out(epoch, seq, out);
        self.disconnected(gone).await;
    }
}

/// A hello to the room process hosting `room`, answered with the connection's id there and
/// the welcome, or the refusal.
async fn request_join(
    nats: &async_nats::Client,
    room: &str,
    msg: &JoinMsg,
) -> Result<(PlayerId, kitefest_protocol::msg::Welcome, JoinAt), Refusal> {
    let refuse = |code, message: String| Err(Refusal { code, message });
    let asked = tokio::time::timeout(
        JOIN_TIMEOUT,
        nats.request(join_subject(room), encode_named(msg).into()),
    )
    .await;
    let answer = match asked {
        Err(_) => {
            return refuse(
                ErrorCode::Busy,
                format!(
                    "room `{room}`: its room process did not answer within {JOIN_TIMEOUT:?}; retry"
                ),
            )
        }
        Ok(Err(e)) if e.kind() == async_nats::RequestErrorKind::NoResponders => {
            return refuse(
                ErrorCode::NoSuchRoom,
                format!("room `{room}` is not hosted by any room process now"),
            )
        }
        Ok(Err(e)) => {
            return refuse(
                ErrorCode::Busy,
                format!("room `{room}`: asking its room process: {e}; retry"),
            )
        }
        Ok(Ok(m)) => m,
    };
    match decode::<JoinReply>(&answer.payload) {
        Ok(JoinReply::Welcome {
            conn,
            welcome,
            epoch,
            seq,
        }) => Ok((conn, welcome, (epoch, seq))),
        Ok(JoinReply::Refused { code, message }) => refuse(code, message),
        Err(e) => refuse(
            ErrorCode::Busy,
            format!("room `{room}`: unreadable answer from its room process: {e}"),
        ),
    }
}
