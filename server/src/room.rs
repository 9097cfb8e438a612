//! [`RoomCore`]: one room as a sans-IO state machine: joins, inputs and acknowledgements go in,
//! [`RoomCore::tick`] steps the world and fans snapshots and events out to each client's
//! [`ClientLink`]. No clock, socket or thread in here: the room thread
//! ([`crate::room_runner`]) calls `tick` at the fixed rate, tests call it directly.
//!
//! A tick, in order:
//! 1. inputs: each pilot's latest input drives its own kite only; server-flown kites sway;
//! 2. the world steps `1 / tick_hz` seconds (in scene-sized sub-steps);
//! 3. on snapshot ticks the state is quantized once; each interest group ([`crate::interest`]:
//!    version-1 clients, or version-2 clients by viewpoint cell and own kite) makes its shown
//!    state from it, which is encoded once per distinct baseline (the group state last queued
//!    to a client, if still kept, else a keyframe) and the same bytes are queued to every
//!    client of that group on that baseline;
//! 4. events (joined, left, kite added, removed, reset) go to every client.
//!
//! Sessions: a pilot whose connection ends without a goodbye ([`RoomCore::disconnect`]) is
//! held for `limits.resume_grace`: its kite flies on its last input and the others see
//! `pilot_status` `reconnecting`; a hello with the welcome's resume token within that time
//! takes the session up again (same player, kite, line and name), after it the pilot leaves.

use std::sync::Arc;

use bytes::Bytes;
use glam::Vec3;
use kitefest_protocol::codec::encode_server;
use kitefest_protocol::msg::{
    ErrorCode, Event, Input, KiteInfo, PilotStatus, Role, RoomInfo, RoomListing, ServerMsg, View,
    Welcome,
};
use kitefest_protocol::quant::{QuantRanges, QuantState};
use kitefest_protocol::{KiteId, PlayerId, Tick};

use crate::fanout::{
    fan_out, EncodeJob, EncodeReport, Fanned, Frame, Subscriber, Subscription, TickState,
};
use crate::interest::{Interest, InterestConfig};

use crate::config::Limits;
use crate::metrics::RoomMetrics;
use crate::sim::{PilotInput, Scene, SimEvent, World};
use crate::snapshot_codec;

/// The room's side of a connection's bounded send queue.
pub trait ClientLink {
    /// Frames the queue can still take.
    fn free_slots(&self) -> usize;
    /// Queues a frame; a snapshot's may still be pending ([`Frame::wait`]) and is filled in
    /// by the tick's [`EncodeJob`].
    fn try_send(&mut self, frame: Frame) -> Result<(), LinkError>;
    /// Queues a frame if more than `keep` slots are free; returns the slots free after it. (A
    /// link whose queue is shared overrides this to check and queue under one lock.)
    fn try_send_keeping(&mut self, frame: Frame, keep: usize) -> Result<usize, LinkError> {
        if self.free_slots() <= keep {
            return Err(LinkError::Full);
        }
        self.try_send(frame)?;
        Ok(self.free_slots())
    }
    /// Tells the connection to close with `code`; the room forgets the client right after.
    fn kick(&mut self, code: ErrorCode, reason: String);
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkError {
    Full,
    /// The connection is gone.
    Closed,
}

/// Where a room whose clients are on edge processes (`kitefest room`, [`crate::cluster`])
/// sends each snapshot tick's quantized state and its events, instead of encoding snapshots
/// for clients of its own: the edges encode them for theirs.
pub trait RemoteSink: Send {
    /// The quantized state of snapshot tick `tick`, the room's snapshot number `snapshot`
    /// (0 for its first), with every live pilot connection's last applied input sequence (the
    /// snapshots' `ack_input`).
    fn state(&mut self, tick: Tick, snapshot: u64, state: QuantState, acks: Vec<(PlayerId, u32)>);
    /// Connection `conn` was admitted (a welcome was made) between the last messages sent and
    /// the next: the welcome is consistent with what was sent before, the events sent after
    /// are the client's.
    fn joined(&mut self, _conn: PlayerId) {}
    /// Events of tick `tick`.
    fn events(&mut self, tick: Tick, events: Vec<Event>);
}

/// How a pilot gets a kite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PilotPolicy {
    /// A new kite on its own line, launched beside the others (the festival).
    NewKite,
    /// The first scene kite without a pilot (the thesis rooms); none free: `room_full`.
    SceneKite,
}

/// What a room is made of.
#[derive(Debug, Clone)]
pub struct RoomSetup {
    pub name: String,
    pub scene: Scene,
    pub policy: PilotPolicy,
    /// Kites kept in the sky (only with `NewKite`): server-flown kites, the scene's first and
    /// then new ones, fill up to this count, each pilot taking the place of one; a pilot leaving
    /// brings one back. So the sky holds `max(server_kites, pilots)` kites. `None`: the
    /// scene's kite count.
    pub server_kites: Option<usize>,
    pub passcode: Option<String>,
    pub tick_hz: f32,
    pub snapshot_hz: f32,
    pub limits: Limits,
    /// Names of all rooms of the server, for the welcome's room picker.
    pub rooms: Vec<String>,
    /// The same rooms with their descriptions and whether they run SPH wind, for the picker.
    pub room_list: Vec<RoomListing>,
    /// Threads of the room's own rayon pool, the room thread being one of them (1: the step
    /// runs on the room thread alone); 0: the process-wide rayon pool.
    pub physics_threads: usize,
    /// The room's thread ends after this long without clients (it reopens on the next hello);
    /// `None`: it runs until the server stops (the festival).
    pub close_when_idle: Option<std::time::Duration>,
}

pub struct JoinRequest<L> {
    /// The connection's id: a new session's player id; every later command of this
    /// connection names it (a resumed session keeps its first player id).
    pub player_id: PlayerId,
    /// Protocol version of the client's hello (1 or 2); the welcome answers in it.
    pub version: u16,
    pub name: String,
    pub role: Role,
    pub passcode: Option<String>,
    /// The resume token of a held or live session to take up; unknown, spent or expired:
    /// a new session, as without one.
    pub resume_token: Option<String>,
    /// Colour asked for the pilot's kite (`#rrggbb`); used when valid, else one is assigned.
    pub color: Option<String>,
    pub link: L,
}

/// Why a hello was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub code: ErrorCode,
    pub message: String,
}

struct Client<L> {
    id: PlayerId,
    /// The connection attached now (`id` until the session is resumed).
    conn: PlayerId,
    /// Pilots only: what a hello must carry to take this session up (a new one per welcome).
    token: Option<String>,
    /// Set while the session is held after its connection dropped: the tick at which it ends.
    held_until: Option<Tick>,
    name: String,
    /// `None` for spectators.
    kite: Option<KiteId>,
    link: L,
    /// Last snapshot tick the client decoded (acks are kept for the record; the baseline is
    /// the last snapshot queued, which TCP delivers before the next).
    acked: Option<Tick>,
    /// Protocol version of its hello: 1 gets every kite every snapshot.
    version: u16,
    /// Its camera (version 2), if it told it.
    view: Option<View>,
    /// Its interest group, baseline and dropped snapshots ([`crate::fanout`]).
    sub: Subscription,
    /// Latest input; held until the next one (a hand target and a reel rate are states).
    input: PilotInput,
    /// A tug applies at one tick only.
    tug_pending: f32,
    seq_received: u32,
    /// Echoed in snapshots for input-to-effect latency.
    seq_applied: u32,
}

struct ServerKite {
    id: KiteId,
    hand0: Vec3,
    phase: f32,
}

/// Colours of pilots' and server-flown kites; a new kite takes the first one, from its own
/// offset on, that no kite in the room wears (see `free_color`), so kites stay told apart.
const PALETTE: [&str; 12] = [
    "#ff006e", "#3a86ff", "#06d6a0", "#8338ec", "#ffbe0b", "#2a9d8f", "#ef476f", "#118ab2",
    "#7cb518", "#f15bb5", "#00bbf9", "#fb8500",
];

/// The first palette colour from `start` on that no kite of `world` wears (the one at `start`
/// when every colour is taken).
fn free_color(world: &World, start: usize) -> &'static str {
    let worn: Vec<String> = world
        .kite_views()
        .into_iter()
        .map(|v| v.color.to_lowercase())
        .collect();
    (0..PALETTE.len())
        .map(|k| PALETTE[(start + k) % PALETTE.len()])
        .find(|c| !worn.iter().any(|w| w == c))
        .unwrap_or(PALETTE[start % PALETTE.len()])
}

pub struct RoomCore<L> {
    setup: RoomSetup,
    world: World,
    /// World steps per room tick (the scene's `dt_s` divides the tick exactly).
    substeps: u32,
    /// Room ticks per world step, for a scene whose step is longer than the tick (1 otherwise):
    /// the world steps on one tick of every `ticks_per_step`, placed between the snapshot ticks
    /// where it can be (see [`RoomCore::tick`]).
    ticks_per_step: u32,
    tick: Tick,
    /// Snapshots made so far: the next one's number (the interest groups' floor slots).
    snapshots: u64,
    /// Fraction of a snapshot owed; a snapshot goes out whenever it reaches one.
    snapshot_due: f32,
    ranges: QuantRanges,
    clients: Vec<Client<L>>,
    /// Interest groups and the states they showed: the baselines of their clients.
    interest: Interest,
    server_kites: Vec<ServerKite>,
    /// Kites kept in the sky: server-flown ones while no pilot is in the room.
    server_kites_full: usize,
    next_server_kite: u32,
    events: Vec<Event>,
    metrics: Arc<RoomMetrics>,
    /// Snapshot encodings are left to the caller ([`RoomCore::take_encode_job`]) instead of
    /// run at the end of the tick.
    encode_elsewhere: bool,
    /// The last snapshot tick's encodings, while the caller has not taken them.
    encode_job: Option<EncodeJob>,
    /// Set when the clients are on edge processes: state and events go there.
    remote: Option<Box<dyn RemoteSink>>,
}

impl<L: ClientLink> RoomCore<L> {
    pub fn new(mut setup: RoomSetup, metrics: Arc<RoomMetrics>) -> Self {
        let tick_dt = 1.0 / setup.tick_hz;
        // A finer scene step is kept (SPH needs it) and rounded so that it divides the tick; a
        // coarser one (a scene that needs no more, as the 200-kite festival at 30 Hz) is
        // rounded to a whole number of ticks, so the world keeps real time.
        let (substeps, ticks_per_step) = if setup.scene.dt_s > 1.5 * tick_dt {
            (1, (setup.scene.dt_s / tick_dt).round() as u32)
        } else {
            (
                (tick_dt / setup.scene.dt_s - 1e-3).ceil().max(1.0) as u32,
                1,
            )
        };
        setup.scene.dt_s = tick_dt * ticks_per_step as f32 / substeps as f32;
        let world = World::from_scene(&setup.scene);
        let mut room = RoomCore {
            world,
            substeps,
            ticks_per_step,
            tick: 0,
            snapshots: 0,
            // The first tick sends a snapshot, then one every tick_hz / snapshot_hz ticks.
            snapshot_due: 1.0 - setup.snapshot_hz / setup.tick_hz,
            ranges: QuantRanges::default(),
            clients: Vec::new(),
            interest: Interest::new(InterestConfig {
                history: setup.limits.history_snapshots.clamp(1, 16),
                ..InterestConfig::default()
            }),
            server_kites: Vec::new(),
            server_kites_full: 0,
            next_server_kite: 1,
            events: Vec::new(),
            metrics,
            encode_elsewhere: false,
            encode_job: None,
            remote: None,
            setup,
        };
        if room.setup.policy == PilotPolicy::NewKite {
            let views = room.world.kite_views();
            for (i, v) in views.iter().enumerate() {
                room.server_kites.push(ServerKite {
                    id: v.id,
                    hand0: v.hand,
                    phase: i as f32 * 1.7,
                });
            }
            room.server_kites_full = room.setup.server_kites.unwrap_or(views.len());
            room.balance_server_kites();
            room.events.clear();
        }
        room.update_gauges();
        room
    }

    pub fn name(&self) -> &str {
        &self.setup.name
    }

    /// Sends state and events to `sink` from now on: the room's clients are on edge processes,
    /// their links only carry kicks.
    pub fn set_remote(&mut self, sink: Box<dyn RemoteSink>) {
        self.remote = Some(sink);
    }
    pub fn tick_count(&self) -> Tick {
        self.tick
    }
    pub fn world(&self) -> &World {
        &self.world
    }
    pub fn ranges(&self) -> &QuantRanges {
        &self.ranges
    }
    pub fn client_count(&self) -> usize {
        self.clients.len()
    }

    /// With `true`, a snapshot tick leaves its encodings to the caller, who takes them with
    /// [`RoomCore::take_encode_job`] after each tick and runs them on another thread (the
    /// room runner's encoder); with `false` (the default, and in tests) the tick runs them
    /// itself, so its frames are filled in when it returns.
    pub fn encode_elsewhere(&mut self, on: bool) {
        self.encode_elsewhere = on;
    }

    /// The encodings of the last snapshot tick, when [`RoomCore::encode_elsewhere`] is on; the
    /// frames already queued wait for them.
    pub fn take_encode_job(&mut self) -> Option<EncodeJob> {
        self.encode_job.take()
    }

    /// Admits a client, or says why not. A pilot gets its kite at once.
    pub fn join(&mut self, req: JoinRequest<L>) -> Result<Welcome, Refusal> {
        let conn = req.player_id;
        let joined = self.admit(req);
        if let (Ok(_), Some(sink)) = (&joined, &mut self.remote) {
            sink.joined(conn);
        }
        joined
    }

    fn admit(&mut self, req: JoinRequest<L>) -> Result<Welcome, Refusal> {
        let metrics = self.metrics.clone();
        let refuse = move |code, message: String| {
            metrics.joins_refused.inc();
            Err(Refusal { code, message })
        };
        if let Some(code) = &self.setup.passcode {
            let given = req.passcode.as_deref().unwrap_or("");
            if !constant_time_eq(given.as_bytes(), code.as_bytes()) {
                let what = if req.passcode.is_some() {
                    "wrong passcode"
                } else {
                    "this room needs a passcode"
                };
                return refuse(
                    ErrorCode::WrongPasscode,
                    format!("room `{}`: {what}", self.setup.name),
                );
            }
        }
        if let Some(i) = req
            .resume_token
            .as_deref()
            .and_then(|t| self.session_with_token(t))
        {
            return Ok(self.resume(i, req));
        }
        if self.clients.len() >= self.setup.limits.max_clients_per_room {
            return refuse(
                ErrorCode::RoomFull,
                format!(
                    "room `{}` has its maximum of {} clients",
                    self.setup.name, self.setup.limits.max_clients_per_room
                ),
            );
        }
        let name = self.unique_name(match req.name.trim() {
            "" => format!("pilot {}", req.player_id),
            n => n.to_string(),
        });
        let kite = match req.role {
            Role::Spectator => None,
            Role::Pilot => {
                let pilots = self.clients.iter().filter(|c| c.kite.is_some()).count();
                if pilots >= self.setup.limits.max_pilots_per_room {
                    return refuse(
                        ErrorCode::RoomFull,
                        format!("room `{}` has its maximum of pilots", self.setup.name),
                    );
                }
                Some(match self.setup.policy {
                    PilotPolicy::NewKite => {
                        let color = match req.color.as_deref() {
                            Some(c) if kitefest_protocol::strict::valid_color(c) => c,
                            _ => free_color(&self.world, req.player_id as usize),
                        };
                        // A server kite about to give way: the pilot takes its hand and line.
                        let full = self.server_kites_full.saturating_sub(pilots + 1);
                        let retired = (self.server_kites.len() > full)
                            .then(|| self.server_kites.pop())
                            .flatten()
                            .and_then(|s| {
                                let len = self
                                    .world
                                    .kite_views()
                                    .iter()
                                    .find(|v| v.id == s.id)
                                    .map(|v| v.line_length_m);
                                self.world.remove_kite(s.id);
                                self.events.push(Event::KiteRemoved { kite_id: s.id });
                                len.map(|l| (s.hand0, l))
                            });
                        match retired {
                            Some((hand, len)) => {
                                self.world.add_pilot_kite_at(&name, color, hand, len)
                            }
                            None => self.world.add_pilot_kite(&name, color),
                        }
                    }
                    PilotPolicy::SceneKite => {
                        let taken: Vec<KiteId> =
                            self.clients.iter().filter_map(|c| c.kite).collect();
                        match self
                            .world
                            .kite_ids()
                            .into_iter()
                            .find(|id| !taken.contains(id))
                        {
                            Some(id) => id,
                            None => {
                                return refuse(
                                    ErrorCode::RoomFull,
                                    format!(
                                        "every kite of room `{}` has a pilot; join as a spectator",
                                        self.setup.name
                                    ),
                                );
                            }
                        }
                    }
                })
            }
        };
        self.events.push(Event::Joined {
            player_id: req.player_id,
            name: name.clone(),
        });
        let token = kite.and_then(|_| new_token());
        self.clients.push(Client {
            id: req.player_id,
            conn: req.player_id,
            token: token.clone(),
            held_until: None,
            name: name.clone(),
            kite,
            link: req.link,
            acked: None,
            version: req.version,
            view: None,
            sub: Subscription::default(),
            input: PilotInput::default(),
            tug_pending: 0.0,
            seq_received: 0,
            seq_applied: 0,
        });
        if let Some(id) = kite {
            if self.setup.policy == PilotPolicy::NewKite {
                if let Some(info) = self.kite_infos().into_iter().find(|k| k.id == id) {
                    self.events.push(Event::KiteAdded { kite: info });
                }
            }
            self.balance_server_kites();
        }
        self.update_gauges();
        Ok(self.welcome(req.player_id, req.version, kite, token, name))
    }

    fn welcome(
        &self,
        player: PlayerId,
        version: u16,
        kite: Option<KiteId>,
        token: Option<String>,
        name: String,
    ) -> Welcome {
        Welcome {
            version,
            player_id: player,
            kite_id: kite,
            tick_hz: self.setup.tick_hz,
            snapshot_hz: self.setup.snapshot_hz,
            room: self.room_info(),
            resume_token: token,
            resume_grace_s: self.setup.limits.resume_grace.as_secs_f32(),
            name,
        }
    }

    /// The session whose token is `token`, compared in constant time with every token.
    fn session_with_token(&self, token: &str) -> Option<usize> {
        let mut found = None;
        for (i, c) in self.clients.iter().enumerate() {
            if let Some(t) = &c.token {
                if constant_time_eq(t.as_bytes(), token.as_bytes()) {
                    found = Some(i);
                }
            }
        }
        found
    }

    /// Attaches `req`'s connection to the session at `i`: held, or still attached to a
    /// connection the client has given up on (a half-open socket), which is closed.
    fn resume(&mut self, i: usize, req: JoinRequest<L>) -> Welcome {
        let token = new_token();
        let c = &mut self.clients[i];
        let was_held = c.held_until.take().is_some();
        if !was_held {
            c.link.kick(
                ErrorCode::Protocol,
                "the session was resumed by another connection".into(),
            );
        }
        c.link = req.link;
        c.conn = req.player_id;
        c.token = token.clone();
        // The new connection has no baseline: it starts from a keyframe. The session keeps
        // its camera and interest group; the stream is in the version of the new hello.
        c.acked = None;
        c.sub.last_queued = None;
        c.version = req.version;
        if c.version < 2 {
            c.view = None;
        }
        c.sub.dropped_in_row = 0;
        let (id, kite, name) = (c.id, c.kite, c.name.clone());
        if was_held {
            if let Some(kite_id) = kite {
                self.events.push(Event::PilotStatus {
                    kite_id,
                    status: PilotStatus::Flying,
                });
            }
        }
        self.metrics.sessions_resumed.inc();
        self.update_gauges();
        self.welcome(id, req.version, kite, token, name)
    }

    /// `wanted` cut to 32 characters, or when a client of the room has that name already,
    /// `wanted 2`, `wanted 3`, ... (cut so that the whole stays within 32 characters).
    fn unique_name(&self, wanted: String) -> String {
        let taken = |n: &str| self.clients.iter().any(|c| c.name.eq_ignore_ascii_case(n));
        let base: String = wanted.chars().take(32).collect();
        if !taken(&base) {
            return base;
        }
        (2..)
            .map(|k| {
                let suffix = format!(" {k}");
                let keep = 32 - suffix.chars().count();
                let stem: String = base.chars().take(keep).collect();
                format!("{}{suffix}", stem.trim_end())
            })
            .find(|n| !taken(n))
            .expect("some suffix is free")
    }

    /// The connection `conn` ended without a goodbye: a pilot's session is held for the
    /// resume grace (its kite flies on its last input), anyone else leaves. Idempotent.
    pub fn disconnect(&mut self, conn: PlayerId) {
        let Some(i) = self.clients.iter().position(|c| c.conn == conn) else {
            return;
        };
        self.hold(i);
    }

    /// Holds the session at `i`, or removes the client when it cannot be resumed.
    fn hold(&mut self, i: usize) {
        let grace_ticks =
            (self.setup.limits.resume_grace.as_secs_f32() * self.setup.tick_hz).ceil() as Tick;
        let c = &mut self.clients[i];
        if c.held_until.is_some() {
            return;
        }
        match c.kite {
            Some(kite_id) if c.token.is_some() && grace_ticks > 0 => {
                c.held_until = Some(self.tick + grace_ticks);
                c.acked = None;
                c.sub.last_queued = None;
                self.events.push(Event::PilotStatus {
                    kite_id,
                    status: PilotStatus::Reconnecting,
                });
                self.update_gauges();
            }
            _ => {
                let id = c.id;
                self.remove(id);
            }
        }
    }

    /// Removes the sessions whose grace ran out.
    fn expire_held(&mut self) {
        let now = self.tick;
        let expired: Vec<PlayerId> = self
            .clients
            .iter()
            .filter(|c| c.held_until.is_some_and(|t| t <= now))
            .map(|c| c.id)
            .collect();
        for id in expired {
            self.metrics.sessions_expired.inc();
            self.remove(id);
        }
    }

    /// The client of connection `conn` left with a goodbye: it goes at once, its kite too.
    /// Idempotent; a connection whose session was resumed elsewhere no longer names it.
    pub fn leave(&mut self, conn: PlayerId) {
        if let Some(c) = self.clients.iter().find(|c| c.conn == conn) {
            let id = c.id;
            self.remove(id);
        }
    }

    /// Forgets the session of player `player` and its kite.
    fn remove(&mut self, player: PlayerId) {
        let Some(i) = self.clients.iter().position(|c| c.id == player) else {
            return;
        };
        let c = self.clients.swap_remove(i);
        self.events.push(Event::Left { player_id: c.id });
        if let Some(kite) = c.kite {
            if self.setup.policy == PilotPolicy::NewKite {
                self.world.remove_kite(kite);
                self.events.push(Event::KiteRemoved { kite_id: kite });
            }
            self.balance_server_kites();
        }
        self.update_gauges();
    }

    /// A pilot's input, applied at the next tick to its own kite; ignored from spectators.
    /// The connection has checked that every number is finite.
    pub fn input(&mut self, player: PlayerId, input: Input) {
        let Some(c) = self
            .clients
            .iter_mut()
            .find(|c| c.conn == player && c.kite.is_some() && c.held_until.is_none())
        else {
            return;
        };
        c.input = PilotInput {
            hand_target: input.hand_target.map(Vec3::from),
            hand_velocity: input.hand_velocity.map(Vec3::from),
            reel_rate_m_s: input.reel_rate_m_s,
            tug: 0.0,
        };
        c.tug_pending = c.tug_pending.max(input.tug.clamp(0.0, 1.0));
        c.seq_received = input.seq;
    }

    /// Where a (version 2) client's camera is; the connection has checked that it is finite.
    pub fn view(&mut self, player: PlayerId, view: View) {
        if let Some(c) = self
            .clients
            .iter_mut()
            .find(|c| c.conn == player && c.held_until.is_none())
        {
            c.view = Some(view);
        }
    }

    /// The protocol version and the view of the session of connection `conn` (tests).
    #[cfg(test)]
    pub(crate) fn session_view(&self, conn: PlayerId) -> Option<(u16, Option<View>)> {
        self.clients
            .iter()
            .find(|c| c.conn == conn)
            .map(|c| (c.version, c.view))
    }

    /// Interest groups in use (metrics and tests).
    pub fn interest_groups(&self) -> usize {
        self.interest.group_count()
    }

    /// The client decoded the snapshot of `tick`; later acks only (TCP keeps order).
    pub fn ack(&mut self, player: PlayerId, tick: Tick) {
        let now = self.tick;
        if let Some(c) = self
            .clients
            .iter_mut()
            .find(|c| c.conn == player && c.held_until.is_none())
        {
            if tick <= now && c.acked.is_none_or(|a| tick > a) {
                c.acked = Some(tick);
            }
        }
    }

    /// One fixed tick: inputs, world step, snapshot when due, events. Returns true when a
    /// snapshot went out.
    pub fn tick(&mut self) -> bool {
        self.expire_held();
        // With a step of several ticks the world steps on the last tick of each group: the
        // snapshots, from the first tick on, fall on the others where the rates allow (at
        // 30 steps and 30 snapshots a second of 60 ticks they alternate), so that a tick does
        // the physics or a snapshot's planning, not both.
        if (self.tick + 1).is_multiple_of(self.ticks_per_step as u64) {
            self.step_world();
        }
        self.tick += 1;
        for e in self.world.drain_events() {
            match e {
                SimEvent::KiteReset { kite, reason, .. } => self.events.push(Event::KiteReset {
                    kite_id: kite,
                    reason,
                }),
                // no kite to name on the wire: the scene's line-only lines are the server's own
                SimEvent::LineReset { line, reason, .. } => {
                    tracing::warn!(room = %self.setup.name, line, reason, "line reset")
                }
            }
        }
        self.snapshot_due += self.setup.snapshot_hz / self.setup.tick_hz;
        let snapshot = self.snapshot_due >= 1.0 - 1e-4;
        if snapshot {
            self.snapshot_due -= 1.0;
            self.send_snapshot();
        }
        self.flush_events();
        snapshot
    }

    /// Whether the last [`RoomCore::tick`] stepped the world (a scene whose step is several
    /// ticks long steps on one tick of them).
    pub fn last_tick_stepped(&self) -> bool {
        self.tick > 0 && self.tick.is_multiple_of(self.ticks_per_step as u64)
    }

    /// One world step (in `substeps`) under the pilots' inputs, a pending tug in the first.
    fn step_world(&mut self) {
        let inputs = self.gather_inputs();
        let mut tug_inputs = inputs.clone();
        // The pilots' tugs, taken once: `gather_inputs` lists the pilots' kites first, in the
        // clients' order.
        let mut pilots = self.clients.iter_mut().filter(|c| c.kite.is_some());
        for (id, input) in &mut tug_inputs {
            match pilots.next() {
                Some(c) if c.kite == Some(*id) => input.tug = std::mem::take(&mut c.tug_pending),
                _ => break,
            }
        }
        for s in 0..self.substeps {
            self.world.step(if s == 0 { &tug_inputs } else { &inputs });
        }
        for c in &mut self.clients {
            c.seq_applied = c.seq_received;
        }
    }

    fn gather_inputs(&self) -> Vec<(KiteId, PilotInput)> {
        let t = self.world.time_s() as f32;
        let mut inputs: Vec<(KiteId, PilotInput)> = self
            .clients
            .iter()
            .filter_map(|c| c.kite.map(|k| (k, c.input)))
            .collect();
        // Server-flown kites: the hand walks slowly across the wind, so the kites swing.
        for s in &self.server_kites {
            let across = 2.0 * (std::f32::consts::TAU * t / 9.0 + s.phase).sin();
            let target = s.hand0 + Vec3::new(0.0, 0.0, across);
            inputs.push((
                s.id,
                PilotInput {
                    hand_target: Some(target),
                    ..PilotInput::default()
                },
            ));
        }
        inputs
    }

    fn send_snapshot(&mut self) {
        let cpu0 = crate::room_runner::thread_cpu_time();
        let limits = &self.setup.limits;
        let state = snapshot_codec::world_state(
            &self.world,
            limits.max_wind_particles,
            limits.max_sensor_forces,
        );
        let q = snapshot_codec::quantize(&state, &self.ranges);
        let snapshot = self.snapshots;
        self.snapshots += 1;
        if let Some(sink) = &mut self.remote {
            let acks = self
                .clients
                .iter()
                .filter(|c| c.kite.is_some() && c.held_until.is_none())
                .map(|c| (c.conn, c.seq_applied))
                .collect();
            sink.state(self.tick, snapshot, q, acks);
            let cpu = crate::room_runner::thread_cpu_time().saturating_sub(cpu0);
            self.metrics
                .snapshot_send_cpu_ns
                .inc_by(cpu.as_nanos() as u64);
            return;
        }
        let now = TickState {
            tick: self.tick,
            snapshot,
            state: q,
        };
        let Fanned { job, gone } = fan_out(
            &mut self.interest,
            now,
            &self.ranges,
            &mut self.clients,
            limits,
            &self.metrics,
        );
        let gone: Vec<PlayerId> = gone.into_iter().map(|i| self.clients[i].id).collect();
        if self.encode_elsewhere {
            // A caller that ticked twice without taking the first job: run it, so that no
            // queued frame is left unfilled.
            if let Some(earlier) = self.encode_job.replace(job) {
                run_encode_job(earlier, &self.metrics);
            }
        } else {
            run_encode_job(job, &self.metrics);
        }
        for id in gone {
            self.drop_player(id);
        }
        let cpu = crate::room_runner::thread_cpu_time().saturating_sub(cpu0);
        self.metrics
            .snapshot_send_cpu_ns
            .inc_by(cpu.as_nanos() as u64);
    }

    /// The room gave up on player `id`'s connection (closed, or kicked as too slow).
    fn drop_player(&mut self, id: PlayerId) {
        if let Some(i) = self.clients.iter().position(|c| c.id == id) {
            self.hold(i);
        }
    }

    fn flush_events(&mut self) {
        if self.events.is_empty() {
            return;
        }
        if let Some(sink) = &mut self.remote {
            sink.events(self.tick, std::mem::take(&mut self.events));
            return;
        }
        let msg = ServerMsg::Events {
            tick: self.tick,
            events: std::mem::take(&mut self.events),
        };
        let frame = Frame::ready(Bytes::from(encode_server(&msg)));
        let mut gone = Vec::new();
        for c in self.clients.iter_mut().filter(|c| c.held_until.is_none()) {
            match c.link.try_send(frame.clone()) {
                Ok(()) => {}
                Err(LinkError::Full) => {
                    // The connection counts the client as dropped when it closes.
                    c.link.kick(
                        ErrorCode::TooSlow,
                        "send queue full, an event could not be queued".into(),
                    );
                    gone.push(c.id);
                }
                Err(LinkError::Closed) => gone.push(c.id),
            }
        }
        for id in gone {
            self.drop_player(id);
        }
    }

    /// Retires server-flown kites as pilots come and brings them back as pilots leave.
    fn balance_server_kites(&mut self) {
        if self.setup.policy != PilotPolicy::NewKite {
            return;
        }
        let pilots = self.clients.iter().filter(|c| c.kite.is_some()).count();
        let target = self.server_kites_full.saturating_sub(pilots);
        while self.server_kites.len() > target {
            let s = self.server_kites.pop().expect("non-empty");
            self.world.remove_kite(s.id);
            self.events.push(Event::KiteRemoved { kite_id: s.id });
        }
        while self.server_kites.len() < target {
            let n = self.next_server_kite;
            self.next_server_kite += 1;
            let color = free_color(&self.world, n as usize + 3);
            let id = self.world.add_pilot_kite(&format!("skybot {n}"), color);
            let hand0 = self
                .world
                .kite_views()
                .iter()
                .find(|v| v.id == id)
                .map_or(Vec3::Y, |v| v.hand);
            self.server_kites.push(ServerKite {
                id,
                hand0,
                phase: n as f32 * 1.7,
            });
            if let Some(info) = self.kite_infos().into_iter().find(|k| k.id == id) {
                self.events.push(Event::KiteAdded { kite: info });
            }
        }
    }

    fn kite_infos(&self) -> Vec<KiteInfo> {
        self.world
            .kite_views()
            .into_iter()
            .map(|v| KiteInfo {
                id: v.id,
                pilot: self
                    .clients
                    .iter()
                    .find(|c| c.kite == Some(v.id))
                    .map(|c| c.id),
                name: self
                    .clients
                    .iter()
                    .find(|c| c.kite == Some(v.id))
                    .map_or(v.name, |c| c.name.clone()),
                color: v.color,
                faces: v
                    .faces
                    .iter()
                    .map(|f| f.iter().map(|p| p.to_array()).collect())
                    .collect(),
                tails: v.tails.len().min(u8::MAX as usize) as u8,
            })
            .collect()
    }

    fn room_info(&self) -> RoomInfo {
        RoomInfo {
            name: self.setup.name.clone(),
            description: self.setup.scene.description.clone(),
            kites: self.kite_infos(),
            wind_m_s: self.world.wind_at_10m().to_array(),
            sph_wind: self.world.has_sph_wind(),
            ranges: self.ranges.clone(),
            rooms: self.setup.rooms.clone(),
            room_list: self.setup.room_list.clone(),
        }
    }

    fn update_gauges(&self) {
        let held = self
            .clients
            .iter()
            .filter(|c| c.held_until.is_some())
            .count();
        self.metrics.sessions_held.set(held as i64);
        self.metrics.clients.set((self.clients.len() - held) as i64);
        self.metrics
            .pilots
            .set(self.clients.iter().filter(|c| c.kite.is_some()).count() as i64);
        self.metrics.kites.set(self.world.kite_ids().len() as i64);
    }
}

/// A resume token: 128 bits from the operating system's generator as 32 hex digits; `None`
/// (no resume for this session) if the generator fails.
fn new_token() -> Option<String> {
    let mut bytes = [0u8; 16];
    match getrandom::fill(&mut bytes) {
        Ok(()) => Some(bytes.iter().map(|b| format!("{b:02x}")).collect()),
        Err(e) => {
            tracing::warn!("no resume token: {e}");
            None
        }
    }
}

/// Compares passcodes in time independent of where they differ.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Runs a tick's encodings here and counts their CPU time.
pub fn run_encode_job(job: EncodeJob, metrics: &RoomMetrics) -> EncodeReport {
    let cpu0 = crate::room_runner::thread_cpu_time();
    let report = job.run();
    let cpu = crate::room_runner::thread_cpu_time().saturating_sub(cpu0);
    metrics.snapshot_encode_cpu_ns.inc_by(cpu.as_nanos() as u64);
    report
}

impl<L: ClientLink> Subscriber for Client<L> {
    type Link = L;
    fn live(&self) -> bool {
        // A held session is sent nothing until it is resumed.
        self.held_until.is_none()
    }
    fn viewpoint(&self) -> (u16, Option<KiteId>, Option<View>) {
        (self.version, self.kite, self.view)
    }
    fn ack_input(&self) -> u32 {
        self.seq_applied
    }
    fn subscription(&mut self) -> (&mut Subscription, &mut L) {
        (&mut self.sub, &mut self.link)
    }
}
