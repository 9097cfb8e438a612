//! `kitefest room`: rooms stepped on their own threads as in `kitefest serve`, their clients on
//! edge processes. Joins come by request-reply on `kitefest.<room>.join`, inputs, leaves and
//! dropped connections on `kitefest.<room>.input`; each snapshot tick's quantized state and
//! each tick's events go out on `kitefest.<room>.state` and `.events` ([`super`]).
//!
//! The room's own session logic is untouched: a remote client is a [`ChannelLink`] whose frame
//! queue is never used (the room sends nothing to it, [`RemoteSink`]) and whose kick is
//! published to the edges. Connections of an edge silent for [`EDGE_TIMEOUT`] are dropped in
//! their rooms, while this process itself has been connected to NATS at least that long (a
//! NATS outage is not every edge's death).

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use bytes::Bytes;
use futures_util::StreamExt;
use kitefest_protocol::codec::encode_server;
use kitefest_protocol::msg::{ErrorCode, Event, ServerMsg};
use kitefest_protocol::quant::QuantState;
use kitefest_protocol::{PlayerId, Tick};
use tokio::sync::{mpsc, oneshot};

use super::*;
use crate::config::ServerConfig;
use crate::room::{JoinRequest, RemoteSink};
use crate::room_runner::{ChannelLink, Kick, RoomCmd};
use crate::rooms::{Backend, RoomError, Rooms};

/// Messages waiting for the NATS client; beyond, state is dropped (stale anyway) and counted.
const PUBLISH_QUEUE: usize = 4096;

/// What the room process has published, for `/metrics`-like reports and tests.
#[derive(Debug, Default)]
pub struct HostStats {
    pub state_msgs: AtomicU64,
    pub state_bytes: AtomicU64,
    pub event_msgs: AtomicU64,
    pub event_bytes: AtomicU64,
    /// Messages the publisher queue could not take.
    pub dropped: AtomicU64,
}

/// A room's sink: encodes on the room thread, hands the bytes to the publisher task.
struct NatsSink {
    state_subject: String,
    events_subject: String,
    epoch: u64,
    seq: u64,
    tx: mpsc::Sender<(String, Bytes)>,
    stats: Arc<HostStats>,
    /// Where each welcome was made in this room's stream, `(epoch, seq)`, until its join's
    /// reply takes it ([`RoomHost`]'s `join_at`).
    join_at: JoinSeqs,
}

/// Per connection, the `(epoch, seq)` of the room's next message when its welcome was made.
pub(crate) type JoinSeqs = Arc<Mutex<HashMap<PlayerId, (u64, u64)>>>;

impl NatsSink {
    fn send(&mut self, subject: String, bytes: Vec<u8>) {
        if self.tx.try_send((subject, Bytes::from(bytes))).is_err() {
            self.stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl RemoteSink for NatsSink {
    fn state(&mut self, tick: Tick, snapshot: u64, state: QuantState, acks: Vec<(PlayerId, u32)>) {
        let msg = StateMsg {
            epoch: self.epoch,
            seq: self.seq,
            tick,
            snapshot,
            state,
            sent_unix_us: unix_us(),
            acks,
        };
        self.seq += 1;
        let bytes = rmp_serde::to_vec(&msg).expect("state serializes");
        self.stats.state_msgs.fetch_add(1, Ordering::Relaxed);
        self.stats
            .state_bytes
            .fetch_add(bytes.len() as u64, Ordering::Relaxed);
        self.send(self.state_subject.clone(), bytes);
    }

    fn events(&mut self, tick: Tick, events: Vec<Event>) {
        let frame = encode_server(&ServerMsg::Events { tick, events });
        let msg = EventsMsg {
            epoch: self.epoch,
            seq: self.seq,
            tick,
            frame,
        };
        self.seq += 1;
        let bytes = rmp_serde::to_vec(&msg).expect("events serialize");
        self.stats.event_msgs.fetch_add(1, Ordering::Relaxed);
        self.stats
            .event_bytes
            .fetch_add(bytes.len() as u64, Ordering::Relaxed);
        self.send(self.events_subject.clone(), bytes);
    }

    fn joined(&mut self, conn: PlayerId) {
        self.join_at
            .lock()
            .expect("join seqs")
            .insert(conn, (self.epoch, self.seq));
    }
}

/// A room's NATS sink whose messages go to `tx` as `(subject, bytes)` (tests: the room's
/// stream without a NATS server).
#[cfg(test)]
pub(crate) fn test_sink(
    room: &str,
    epoch: u64,
    tx: mpsc::Sender<(String, Bytes)>,
) -> (Box<dyn RemoteSink>, JoinSeqs) {
    let join_at: JoinSeqs = Arc::default();
    let sink = NatsSink {
        state_subject: state_subject(room),
        events_subject: events_subject(room),
        epoch,
        seq: 0,
        tx,
        stats: Arc::default(),
        join_at: join_at.clone(),
    };
    (Box::new(sink), join_at)
}

/// A remote connection: its room and edge.
struct Remote {
    room: String,
    edge: String,
}

/// A running room process.
pub struct RoomHost {
    pub rooms: Arc<Rooms>,
    pub stats: Arc<HostStats>,
    nats: async_nats::Client,
    conns: Arc<Mutex<HashMap<PlayerId, Remote>>>,
    edges_seen: Arc<Mutex<HashMap<String, Instant>>>,
    join_at: JoinSeqs,
    /// Rooms this process hosts (it answers their joins).
    pub hosted: Vec<String>,
}

impl RoomHost {
    /// Opens the default room and starts serving joins and inputs of `hosted` rooms (empty:
    /// every room of `config`) over `nats`. Call from within a Tokio runtime.
    pub async fn start(
        config: ServerConfig,
        nats: async_nats::Client,
        hosted: Vec<String>,
    ) -> Result<Arc<RoomHost>, RoomError> {
        let stats = Arc::new(HostStats::default());
        let (tx, mut rx) = mpsc::channel::<(String, Bytes)>(PUBLISH_QUEUE);
        let publisher = nats.clone();
        tokio::spawn(async move {
            while let Some((subject, bytes)) = rx.recv().await {
                if let Err(e) = publisher.publish(subject, bytes).await {
                    tracing::warn!("publishing to NATS: {e}");
                }
            }
        });
        let sink_stats = stats.clone();
        let join_at: JoinSeqs = Arc::default();
        let sink_joins = join_at.clone();
        let backend = Backend::Remote(Arc::new(move |room: &str| {
            Box::new(NatsSink {
                state_subject: state_subject(room),
                events_subject: events_subject(room),
                epoch: random_u64(),
                seq: 0,
                tx: tx.clone(),
                stats: sink_stats.clone(),
                join_at: sink_joins.clone(),
            }) as Box<dyn RemoteSink>
        }));
        let rooms = Arc::new(Rooms::with_backend(Arc::new(config), backend));
        let hosted = if hosted.is_empty() {
            rooms.available()
        } else {
            hosted
        };
        // The first hosted room opens now: a missing scene fails before anything is served.
        if let Some(first) = hosted.first() {
            rooms.get_or_open(first)?;
        }
        let host = Arc::new(RoomHost {
            rooms,
            stats,
            nats,
            conns: Arc::new(Mutex::new(HashMap::new())),
            edges_seen: Arc::new(Mutex::new(HashMap::new())),
            join_at,
            hosted,
        });
        for room in host.hosted.clone() {
            let (joins, inputs) = match (
                host.nats.subscribe(join_subject(&room)).await,
                host.nats.subscribe(input_subject(&room)).await,
            ) {
                (Ok(j), Ok(i)) => (j, i),
                (Err(e), _) | (_, Err(e)) => {
                    tracing::error!(room, "cannot subscribe: {e}");
                    continue;
                }
            };
            tokio::spawn(host.clone().serve_joins(room.clone(), joins));
            tokio::spawn(host.clone().serve_inputs(room, inputs));
        }
        match host.nats.subscribe(ALIVE_SUBJECT).await {
            Ok(alive) => {
                tokio::spawn(host.clone().watch_edges(alive));
            }
            Err(e) => tracing::error!("cannot subscribe to {ALIVE_SUBJECT}: {e}"),
        }
        // Subscriptions reach the server before the caller says it is ready.
        let _ = host.nats.flush().await;
        Ok(host)
    }

    /// Clients (pilots and spectators, held sessions not counted) per hosted room.
    pub fn players(&self) -> Vec<(String, i64)> {
        let open = self.rooms.metrics();
        self.hosted
            .iter()
            .map(|r| {
                let n = open
                    .iter()
                    .find(|(name, _)| name == r)
                    .map_or(0, |(_, m)| m.clients.get());
                (r.clone(), n)
            })
            .collect()
    }

    /// Tells every edge to have its clients of every hosted room reconnect (a drain), then
    /// waits until the message has left.
    pub async fn drain(&self, reason: &str) {
        for room in &self.hosted {
            let msg = DrainMsg {
                reason: reason.into(),
            };
            let _ = self
                .nats
                .publish(drain_subject(room), encode_named(&msg).into())
                .await;
        }
        let _ = self.nats.flush().await;
    }

    /// Stops every room thread.
    pub fn stop(&self) {
        self.rooms.stop_all();
    }

    async fn serve_joins(self: Arc<Self>, room: String, mut joins: async_nats::Subscriber) {
        while let Some(msg) = joins.next().await {
            let Some(reply_to) = msg.reply.clone() else {
                continue;
            };
            let host = self.clone();
            let room = room.clone();
            tokio::spawn(async move {
                let reply = host.join(&room, &msg.payload).await;
                let _ = host
                    .nats
                    .publish(reply_to, encode_named(&reply).into())
                    .await;
            });
        }
    }

    async fn join(self: &Arc<Self>, room: &str, payload: &[u8]) -> JoinReply {
        let refused = |code, message: String| JoinReply::Refused { code, message };
        let req: JoinMsg = match decode(payload) {
            Ok(r) => r,
            Err(e) => return refused(ErrorCode::Malformed, format!("join request: {e}")),
        };
        let rooms = self.rooms.clone();
        let name = room.to_string();
        // Opening a room reads its scene: off the async workers.
        let handle = match tokio::task::spawn_blocking(move || rooms.get_or_open(&name)).await {
            Ok(Ok(h)) => h,
            Ok(Err(e)) => {
                let r = e.refusal();
                return refused(r.code, r.message);
            }
            Err(e) => return refused(ErrorCode::Busy, format!("opening room: {e}")),
        };
        let conn = self.rooms.next_player_id();
        // The room never queues frames for a remote client; the channel only has to exist.
        let (frames, _unused) = crate::fanout::send_queue(1);
        let (kick_tx, kick_rx) = oneshot::channel::<Kick>();
        let (reply_tx, reply_rx) = oneshot::channel();
        let edge = req.edge.clone();
        let join = JoinRequest {
            player_id: conn,
            version: req.version,
            name: req.name,
            role: req.role,
            passcode: req.passcode,
            resume_token: req.resume_token,
            color: req.color,
            link: ChannelLink {
                frames,
                kick: Some(kick_tx),
            },
        };
        if handle
            .commands
            .send(RoomCmd::Join {
                req: join,
                reply: reply_tx,
            })
            .await
            .is_err()
        {
            return refused(ErrorCode::Busy, format!("room `{room}` stopped; retry"));
        }
        match reply_rx.await {
            Ok(Ok(welcome)) => {
                self.edges_seen
                    .lock()
                    .expect("edges")
                    .entry(edge.clone())
                    .or_insert_with(Instant::now);
                self.conns.lock().expect("conns").insert(
                    conn,
                    Remote {
                        room: room.into(),
                        edge,
                    },
                );
                tokio::spawn(self.clone().watch_kick(room.to_string(), conn, kick_rx));
                // Made by the room thread as it admitted the client (`RemoteSink::joined`).
                let (epoch, seq) = self
                    .join_at
                    .lock()
                    .expect("join seqs")
                    .remove(&conn)
                    .unwrap_or((0, 0));
                JoinReply::Welcome {
                    conn,
                    welcome,
                    epoch,
                    seq,
                }
            }
            Ok(Err(r)) => refused(r.code, r.message),
            Err(_) => refused(ErrorCode::Busy, format!("room `{room}` stopped; retry")),
        }
    }

    /// Publishes the room's kick of `conn`; the link's end (the room forgot the client)
    /// forgets the connection here too.
    async fn watch_kick(
        self: Arc<Self>,
        room: String,
        conn: PlayerId,
        kick: oneshot::Receiver<Kick>,
    ) {
        if let Ok(k) = kick.await {
            let msg = KickMsg {
                conn,
                code: k.code,
                reason: k.reason,
            };
            let _ = self
                .nats
                .publish(kick_subject(&room), encode_named(&msg).into())
                .await;
        }
        self.conns.lock().expect("conns").remove(&conn);
    }

    async fn serve_inputs(self: Arc<Self>, room: String, mut inputs: async_nats::Subscriber) {
        while let Some(msg) = inputs.next().await {
            let Ok(m) = decode::<EdgeMsg>(&msg.payload) else {
                tracing::warn!(room, "malformed message on {}", msg.subject);
                continue;
            };
            let cmd = match m {
                EdgeMsg::Input { conn, input } => RoomCmd::Input {
                    player: conn,
                    input,
                },
                EdgeMsg::Leave { conn } => {
                    self.conns.lock().expect("conns").remove(&conn);
                    RoomCmd::Leave { player: conn }
                }
                EdgeMsg::Disconnect { conn } => {
                    self.conns.lock().expect("conns").remove(&conn);
                    RoomCmd::Disconnect { player: conn }
                }
            };
            if let Some(h) = self.rooms.running(&room) {
                let _ = h.commands.send(cmd).await;
            }
        }
    }

    /// Drops the connections of edges silent for [`EDGE_TIMEOUT`] while this process has been
    /// connected for at least as long.
    async fn watch_edges(self: Arc<Self>, mut alive: async_nats::Subscriber) {
        let mut check = tokio::time::interval(ALIVE_EVERY);
        let mut connected_since: Option<Instant> = None;
        loop {
            tokio::select! {
                msg = alive.next() => {
                    let Some(msg) = msg else { return };
                    if let Ok(a) = decode::<AliveMsg>(&msg.payload) {
                        self.edges_seen.lock().expect("edges").insert(a.edge, Instant::now());
                    }
                }
                _ = check.tick() => {
                    let now = Instant::now();
                    if self.nats.connection_state() != async_nats::connection::State::Connected {
                        connected_since = None;
                        continue;
                    }
                    let since = *connected_since.get_or_insert(now);
                    if now - since < EDGE_TIMEOUT {
                        // Just back: the edges' heartbeats have not had time to come.
                        let mut seen = self.edges_seen.lock().expect("edges");
                        for t in seen.values_mut() {
                            *t = (*t).max(since);
                        }
                        continue;
                    }
                    let gone: Vec<String> = {
                        let mut seen = self.edges_seen.lock().expect("edges");
                        let gone: Vec<String> = seen
                            .iter()
                            .filter(|(_, t)| now - **t > EDGE_TIMEOUT)
                            .map(|(e, _)| e.clone())
                            .collect();
                        for e in &gone {
                            seen.remove(e);
                        }
                        gone
                    };
                    if gone.is_empty() {
                        continue;
                    }
                    let dropped: Vec<(PlayerId, String)> = {
                        let mut conns = self.conns.lock().expect("conns");
                        let ids: Vec<PlayerId> = conns
                            .iter()
                            .filter(|(_, r)| gone.contains(&r.edge))
                            .map(|(id, _)| *id)
                            .collect();
                        ids.into_iter()
                            .filter_map(|id| conns.remove(&id).map(|r| (id, r.room)))
                            .collect()
                    };
                    tracing::info!(edges = ?gone, connections = dropped.len(), "edges silent; their connections dropped");
                    for (conn, room) in dropped {
                        if let Some(h) = self.rooms.running(&room) {
                            let _ = h.commands.send(RoomCmd::Disconnect { player: conn }).await;
                        }
                    }
                }
            }
        }
    }
}

/// Serves `/healthz` and `/metrics` (rooms, clients, what was published) of a room process on
/// `listener` until `shutdown`.
pub async fn serve_health(
    listener: tokio::net::TcpListener,
    host: Arc<RoomHost>,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    use axum::routing::get;
    let app = axum::Router::new()
        .route("/healthz", get(|| async { "ok\n" }))
        .route(
            "/metrics",
            get(move || {
                let host = host.clone();
                async move { host.metrics_text() }
            }),
        );
    axum::serve(listener, app)
        .with_graceful_shutdown(shutdown)
        .await
}

impl RoomHost {
    /// The room process's figures in the Prometheus text format.
    pub fn metrics_text(&self) -> String {
        let s = &self.stats;
        let mut out = String::new();
        for (room, n) in self.players() {
            out.push_str(&format!("kitefest_room_clients{{room=\"{room}\"}} {n}\n"));
        }
        let l = |v: &AtomicU64| v.load(Ordering::Relaxed);
        out.push_str(&format!(
            "kitefest_nats_state_msgs_total {}\nkitefest_nats_state_bytes_total {}\n\
             kitefest_nats_event_msgs_total {}\nkitefest_nats_event_bytes_total {}\n\
             kitefest_nats_dropped_total {}\n",
            l(&s.state_msgs),
            l(&s.state_bytes),
            l(&s.event_msgs),
            l(&s.event_bytes),
            l(&s.dropped)
        ));
        out
    }
}
