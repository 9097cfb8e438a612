//! Snapshot fan-out: a tick's snapshot messages encoded once per (baseline, interest group),
//! away from the room thread, and handed to every connection as shared bytes.
//!
//! The room thread decides, for each client, which group state it is shown and which state it
//! is coded against ([`crate::interest`]), and queues a [`Frame`] at once: the queue slot, the
//! order among the client's frames and the baseline bookkeeping stay exact and on the room
//! thread. The bytes of a snapshot frame come later: [`SnapshotPlan::frame`] gives every client
//! that needs the same message the same pending frame, [`SnapshotPlan::into_job`] packs the
//! tick's work into an [`EncodeJob`] (owned, `Send`), and whoever runs it (the room's encoder
//! thread, or the room itself in tests) fills the frames in. A connection's [`send_queue`]
//! hands a pending frame over once it is filled, and the events queued after it wait behind it;
//! queueing a pending frame wakes no one, the encoder wakes each connection when it fills the
//! frame in, so the room thread makes no wake-ups for snapshots.
//!
//! [`fan_out`] is the whole snapshot tick after the quantization, shared by a room serving its
//! own clients (`RoomCore`, `kitefest serve`) and an edge serving a remote room's
//! (`cluster::edge`): each client's group, the groups' shown states, one planned frame per
//! client, the send-queue rules; the caller runs the returned job (here or on an encoder
//! thread). The same code on the same states gives the same bytes in both processes.
//! [`encode_payload`] and [`snapshot_message`] are the two encodings underneath.

use std::collections::{HashMap, VecDeque};
use std::future::poll_fn;
use std::sync::{Arc, Mutex, OnceLock};
use std::task::{Poll, Waker};

use bytes::Bytes;
use glam::Vec3;
use kitefest_protocol::codec::encode_server;
use kitefest_protocol::delta;
use kitefest_protocol::msg::{ErrorCode, ServerMsg, Snapshot, View};
use kitefest_protocol::quant::{QuantKite, QuantRanges, QuantState};
use kitefest_protocol::{KiteId, Tick};

use crate::config::Limits;
use crate::interest::{kite_positions, GroupId, GroupKey, GroupStates, Interest, Shown, TickKites};
use crate::metrics::RoomMetrics;
use crate::room::{ClientLink, LinkError};

/// One frame in a connection's send queue: bytes now, or a snapshot the encoder fills in.
#[derive(Clone)]
pub struct Frame(FrameInner);

#[derive(Clone)]
enum FrameInner {
    Ready(Bytes),
    Pending(Arc<Slot>),
}

/// Where an encoder puts a pending frame's bytes; waiters are woken when it does, or when the
/// job is dropped unrun (then the frame is abandoned and reads as `None`).
struct Slot {
    bytes: OnceLock<Option<Bytes>>,
    filled: tokio::sync::Notify,
    /// Send queues holding this frame, woken by whoever fills it (the encoder thread): the
    /// room thread queues a pending frame without waking its connection.
    queues: Mutex<Vec<Arc<QueueShared>>>,
}

impl Slot {
    fn fill(&self, bytes: Option<Bytes>) {
        let _ = self.bytes.set(bytes);
        self.filled.notify_waiters();
        let queues = std::mem::take(&mut *self.queues.lock().expect("slot queues"));
        for q in queues {
            q.wake();
        }
    }

    /// Wakes `q` when the frame is filled (at once if it is).
    fn watch(&self, q: &Arc<QueueShared>) {
        let mut queues = self.queues.lock().expect("slot queues");
        // Checked under the lock that `fill` takes after setting the bytes: no wake is lost.
        if self.bytes.get().is_some() {
            drop(queues);
            q.wake();
        } else {
            queues.push(q.clone());
        }
    }
}

impl Frame {
    /// A frame whose bytes are known (events, errors).
    pub fn ready(bytes: Bytes) -> Frame {
        Frame(FrameInner::Ready(bytes))
    }

    fn pending() -> (Frame, Arc<Slot>) {
        let slot = Arc::new(Slot {
            bytes: OnceLock::new(),
            filled: tokio::sync::Notify::new(),
            queues: Mutex::new(Vec::new()),
        });
        (Frame(FrameInner::Pending(slot.clone())), slot)
    }

    /// True when the bytes are there or the frame was abandoned.
    fn settled(&self) -> bool {
        match &self.0 {
            FrameInner::Ready(_) => true,
            FrameInner::Pending(s) => s.bytes.get().is_some(),
        }
    }

    /// The bytes if they are there: `None` while an encoder has not filled the frame, or if
    /// it was abandoned.
    pub fn now(&self) -> Option<Bytes> {
        match &self.0 {
            FrameInner::Ready(b) => Some(b.clone()),
            FrameInner::Pending(s) => s.bytes.get().cloned().flatten(),
        }
    }

    /// The bytes, once the encoder has filled them in; `None` if the job was dropped unrun
    /// (the room stopped).
    pub async fn wait(&self) -> Option<Bytes> {
        let slot = match &self.0 {
            FrameInner::Ready(b) => return Some(b.clone()),
            FrameInner::Pending(s) => s,
        };
        loop {
            // Registered before the check, so a fill between the two still wakes it.
            let filled = slot.filled.notified();
            if let Some(b) = slot.bytes.get() {
                return b.clone();
            }
            filled.await;
        }
    }
}

/// A connection's bounded send queue of [`Frame`]s, in order: [`send_queue`].
///
/// Unlike a channel, queueing a snapshot that is still pending does not wake the connection:
/// the encoder wakes it when it fills the frame in, so a snapshot tick costs each connection
/// one wake-up, on the encoder's thread, and the room thread none. Ready frames (events) wake
/// it at once. The reader takes a frame only once its bytes are there (or it was abandoned).
pub fn send_queue(capacity: usize) -> (QueueSender, QueueReceiver) {
    let shared = Arc::new(QueueShared {
        capacity,
        state: Mutex::new(QueueState::default()),
    });
    (QueueSender(shared.clone()), QueueReceiver(shared))
}

struct QueueShared {
    capacity: usize,
    state: Mutex<QueueState>,
}

#[derive(Default)]
struct QueueState {
    frames: VecDeque<Frame>,
    waker: Option<Waker>,
    sender_gone: bool,
    receiver_gone: bool,
}

impl QueueShared {
    fn lock(&self) -> std::sync::MutexGuard<'_, QueueState> {
        self.state.lock().expect("send queue")
    }

    fn wake(&self) {
        let waker = self.lock().waker.take();
        if let Some(w) = waker {
            w.wake();
        }
    }
}

/// Why a frame was not queued.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QueueError {
    Full,
    /// The connection is gone.
    Closed,
}

/// The room's end of a send queue.
pub struct QueueSender(Arc<QueueShared>);

impl QueueSender {
    /// Frames that may still be queued.
    pub fn capacity(&self) -> usize {
        let len = self.0.lock().frames.len();
        self.0.capacity.saturating_sub(len)
    }

    pub fn try_send(&self, frame: Frame) -> Result<(), QueueError> {
        self.try_send_keeping(frame, 0).map(|_| ())
    }

    /// Queues `frame` if more than `keep` slots are free (a snapshot keeps the slots events
    /// need), under one lock; returns the slots free after it.
    pub fn try_send_keeping(&self, frame: Frame, keep: usize) -> Result<usize, QueueError> {
        let mut st = self.0.lock();
        if st.receiver_gone {
            return Err(QueueError::Closed);
        }
        if st.frames.len() + keep >= self.0.capacity {
            return Err(QueueError::Full);
        }
        let pending = match &frame.0 {
            FrameInner::Pending(slot) if slot.bytes.get().is_none() => Some(slot.clone()),
            _ => None,
        };
        st.frames.push_back(frame);
        let free = self.0.capacity - st.frames.len();
        // A pending frame wakes the reader when it is filled (`Slot::watch`), a ready one now.
        let waker = if pending.is_none() {
            st.waker.take()
        } else {
            None
        };
        drop(st);
        if let Some(slot) = pending {
            slot.watch(&self.0);
        }
        if let Some(w) = waker {
            w.wake();
        }
        Ok(free)
    }
}

impl Drop for QueueSender {
    fn drop(&mut self) {
        self.0.lock().sender_gone = true;
        self.0.wake();
    }
}

/// The connection's end of a send queue.
pub struct QueueReceiver(Arc<QueueShared>);

impl QueueReceiver {
    /// The next frame if its bytes are there (or it was abandoned), without waiting.
    pub fn try_recv(&mut self) -> Option<Frame> {
        let mut st = self.0.lock();
        match st.frames.front() {
            Some(f) if f.settled() => st.frames.pop_front(),
            _ => None,
        }
    }

    /// The next frame once its bytes are there (or it was abandoned: [`Frame::now`] is then
    /// `None`); `None` when the room dropped the queue and it is empty. Cancel-safe: a frame
    /// is taken only when this returns it.
    pub async fn recv(&mut self) -> Option<Frame> {
        poll_fn(|cx| {
            let mut st = self.0.lock();
            match st.frames.front() {
                Some(f) if f.settled() => Poll::Ready(st.frames.pop_front()),
                Some(_) => {
                    st.waker = Some(cx.waker().clone());
                    Poll::Pending
                }
                None if st.sender_gone => Poll::Ready(None),
                None => {
                    st.waker = Some(cx.waker().clone());
                    Poll::Pending
                }
            }
        })
        .await
    }
}

impl Drop for QueueReceiver {
    fn drop(&mut self) {
        let mut st = self.0.lock();
        st.receiver_gone = true;
        // Frames hold their slots, and a pending slot this queue: break the cycle.
        st.frames.clear();
    }
}

/// A client's baseline: the group state it was last queued, `(group, tick)`; none: a keyframe.
pub type Baseline = Option<(GroupId, Tick)>;

/// The wind particles and sensor forces of a tick (SPH rooms; empty otherwise), shared by
/// every payload of the tick.
#[derive(Clone, Default)]
pub struct TickExtras {
    pub wind_particles: Arc<[[i32; 3]]>,
    /// Their speeds (`QuantState::wind_speeds`), sent beside the payload in every message.
    pub wind_speeds: Arc<[u8]>,
    pub sensor_forces: Arc<[([i32; 3], [i32; 3])]>,
}

/// The snapshot frames of one tick being planned: one payload per (baseline, group), one
/// message per (baseline, group, input echo); clients that need the same get the same frame.
pub struct SnapshotPlan {
    job: EncodeJob,
    payload_index: HashMap<(Baseline, GroupId), usize>,
    frames: HashMap<(Baseline, GroupId, u32), Frame>,
}

impl SnapshotPlan {
    /// A plan whose payloads name the states they show ([`Target::Shown`]).
    pub fn new(tick: Tick, extras: TickExtras) -> Self {
        Self::with(tick, extras, None)
    }

    /// A plan whose payloads name group states ([`Target::Group`]) that the job makes first,
    /// from `prepare`: the encoding thread, not the planning one, refreshes the groups.
    pub fn deferred(tick: Tick, extras: TickExtras, prepare: Prepare) -> Self {
        Self::with(tick, extras, Some(prepare))
    }

    fn with(tick: Tick, extras: TickExtras, prepare: Option<Prepare>) -> Self {
        SnapshotPlan {
            job: EncodeJob {
                tick,
                extras,
                payloads: Vec::new(),
                prepare,
            },
            payload_index: HashMap::new(),
            frames: HashMap::new(),
        }
    }

    /// The frame for a client of group `group`, which shows `target` this tick, coded against
    /// `baseline` (the group state of `(group, tick)` it was last queued; none, or a group
    /// state no longer kept when the job runs: a keyframe), for a client of protocol `version`
    /// (1: payload version 1, every kite; 2: payload version 2) whose last applied input is
    /// `ack_input`. Pending until the job runs.
    pub fn frame(
        &mut self,
        (group, target): (GroupId, Target),
        baseline: Option<((GroupId, Tick), Target)>,
        version: u16,
        ack_input: u32,
    ) -> Frame {
        let base_key = baseline.as_ref().map(|(k, _)| *k);
        if let Some(f) = self.frames.get(&(base_key, group, ack_input)) {
            return f.clone();
        }
        let index = *self
            .payload_index
            .entry((base_key, group))
            .or_insert_with(|| {
                self.job.payloads.push(PayloadJob {
                    version,
                    target,
                    baseline: baseline.map(|((_, t), s)| (t, s)),
                    frames: Vec::new(),
                });
                self.job.payloads.len() - 1
            });
        let (frame, slot) = Frame::pending();
        self.job.payloads[index].frames.push((ack_input, slot));
        self.frames
            .insert((base_key, group, ack_input), frame.clone());
        frame
    }

    /// Payloads the job will encode.
    pub fn payloads(&self) -> usize {
        self.job.payloads.len()
    }

    pub fn into_job(self) -> EncodeJob {
        self.job
    }
}

/// A tick's snapshot encodings, ready to run on any thread. Jobs of one room that refresh its
/// groups ([`SnapshotPlan::deferred`]) must run in tick order: each group state is made from
/// the one before.
pub struct EncodeJob {
    tick: Tick,
    extras: TickExtras,
    payloads: Vec<PayloadJob>,
    prepare: Option<Prepare>,
}

/// A state a payload shows or is coded against.
#[derive(Clone)]
pub enum Target {
    /// This state.
    Shown(Shown),
    /// The group's state (of the job's tick for a target, of the baseline's tick for a
    /// baseline), as the job's [`Prepare`] makes and keeps them.
    Group(GroupId),
}

/// What a deferred job does before it encodes: the snapshot's group refreshes.
pub struct Prepare {
    pub states: Arc<Mutex<GroupStates>>,
    /// The room's snapshot number (the groups' floor slots count it).
    pub snapshot: u64,
    pub kites: Vec<QuantKite>,
    /// The kites' positions (`interest::kite_positions`, as the planning used them).
    pub positions: Vec<Vec3>,
    /// The groups this snapshot uses, sorted by id.
    pub used: Vec<(GroupId, GroupKey)>,
}

struct PayloadJob {
    version: u16,
    target: Target,
    baseline: Option<(Tick, Target)>,
    /// The messages around this payload: (input echo, where its bytes go).
    frames: Vec<(u32, Arc<Slot>)>,
}

/// What a job did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EncodeReport {
    pub payloads: usize,
    pub frames: usize,
    /// Bytes of all frames made (each shared frame once).
    pub bytes: usize,
}

impl EncodeJob {
    pub fn tick(&self) -> Tick {
        self.tick
    }

    /// Refreshes the groups (a deferred job), then encodes every payload once and every
    /// message around it once, and fills the frames in.
    pub fn run(mut self) -> EncodeReport {
        let mut report = EncodeReport::default();
        let prepared = self.prepare.take().map(|p| {
            let kites = TickKites::with_positions(p.kites, p.positions);
            (p.states, kites, p.snapshot, p.used)
        });
        // the groups' states, locked while the payloads read them
        let states = prepared.as_ref().map(|(states, kites, snapshot, used)| {
            let mut st = states.lock().expect("group states");
            st.update(self.tick, *snapshot, kites, used);
            st
        });
        // Keyframes of a group state, shared by the payloads whose baselines are gone.
        let mut keyframes: HashMap<GroupId, Arc<Vec<u8>>> = HashMap::new();
        for p in std::mem::take(&mut self.payloads) {
            let resolve = |t: &Target, tick: Tick| -> Option<Shown> {
                match t {
                    Target::Shown(s) => Some(s.clone()),
                    Target::Group(g) => {
                        states.as_deref().and_then(|st| st.shown(*g, tick)).cloned()
                    }
                }
            };
            let target = resolve(&p.target, self.tick);
            let baseline = p
                .baseline
                .as_ref()
                .and_then(|(bt, b)| resolve(b, *bt).map(|s| (*bt, s)));
            let Some(target) = target else {
                // a group the job did not make: nothing to send (the frames are abandoned)
                for (_, slot) in p.frames {
                    slot.fill(None);
                }
                continue;
            };
            let payload = match (&baseline, &p.target) {
                (None, Target::Group(g)) => keyframes
                    .entry(*g)
                    .or_insert_with(|| {
                        report.payloads += 1;
                        Arc::new(encode_payload(p.version, &target, None, &self.extras))
                    })
                    .clone(),
                _ => {
                    report.payloads += 1;
                    Arc::new(encode_payload(
                        p.version,
                        &target,
                        baseline.as_ref().map(|(_, s)| s),
                        &self.extras,
                    ))
                }
            };
            let baseline_tick = baseline.as_ref().map(|(t, _)| *t);
            for (ack_input, slot) in p.frames {
                let msg = snapshot_message(
                    (self.tick, baseline_tick, ack_input),
                    &payload,
                    &self.extras.wind_speeds,
                );
                report.frames += 1;
                report.bytes += msg.len();
                slot.fill(Some(msg));
            }
        }
        report
    }
}

impl Drop for EncodeJob {
    /// A job dropped unrun (its room stopped) abandons its frames, so no connection waits on
    /// them for ever.
    fn drop(&mut self) {
        for p in &self.payloads {
            for (_, slot) in &p.frames {
                slot.fill(None);
            }
        }
    }
}

/// The payload of `target` against `baseline` (none: a keyframe), in payload version 1 for a
/// version-1 client and 2 otherwise (`kitefest_protocol::delta`).
pub fn encode_payload(
    version: u16,
    target: &Shown,
    baseline: Option<&Shown>,
    extras: &TickExtras,
) -> Vec<u8> {
    let t: Vec<&QuantKite> = target.iter().map(|k| k.as_ref()).collect();
    let b: Option<Vec<&QuantKite>> = baseline.map(|s| s.iter().map(|k| k.as_ref()).collect());
    let encode = if version < 2 {
        delta::encode_v1
    } else {
        delta::encode_v2
    };
    encode(
        &t,
        b.as_deref(),
        &extras.wind_particles,
        &extras.sensor_forces,
    )
}

/// The snapshot message of `tick` around `payload`, coded against `baseline_tick` (none: a
/// keyframe), echoing input `ack_input`, with the payload's wind particle speeds.
pub fn snapshot_message(
    (tick, baseline_tick, ack_input): (Tick, Option<Tick>, u32),
    payload: &[u8],
    wind_speeds: &[u8],
) -> Bytes {
    Bytes::from(encode_server(&ServerMsg::Snapshot(Snapshot {
        tick,
        baseline: baseline_tick.unwrap_or(tick),
        keyframe: baseline_tick.is_none(),
        ack_input,
        payload: payload.to_vec(),
        wind_speeds: wind_speeds.to_vec(),
    })))
}

/// What the fan-out keeps of one client from one snapshot to the next.
#[derive(Debug, Clone, Copy, Default)]
pub struct Subscription {
    /// Its interest group's key (kept while the viewpoint stays near the cell).
    pub group_key: Option<GroupKey>,
    /// The group state last queued to it, (group, tick): the baseline of its next snapshot.
    pub last_queued: Baseline,
    /// Snapshots in a row its full queue did not take.
    pub dropped_in_row: u32,
}

/// A client as the fan-out sees it: a room's own ([`crate::room::RoomCore`]) or an edge's.
pub trait Subscriber {
    type Link: ClientLink;
    /// Whether it is sent snapshots now (a held session is not).
    fn live(&self) -> bool;
    /// Its protocol version, own kite and view: its interest group.
    fn viewpoint(&self) -> (u16, Option<KiteId>, Option<View>);
    /// The last applied input of its pilot, echoed in its snapshots.
    fn ack_input(&self) -> u32;
    fn subscription(&mut self) -> (&mut Subscription, &mut Self::Link);
}

/// One snapshot tick's state as the room quantized it: its tick, the room's snapshot number
/// (the interest groups' floor slots count it) and the state.
pub struct TickState {
    pub tick: Tick,
    pub snapshot: u64,
    pub state: QuantState,
}

/// What a snapshot tick's fan-out leaves to its caller.
pub struct Fanned {
    /// The encodings the queued frames wait for: run here or on another thread.
    pub job: EncodeJob,
    /// Indices (in the slice given) of the clients that are gone: closed, or kicked as too slow.
    pub gone: Vec<usize>,
}

/// A snapshot tick after the quantization, for every client in `clients`: each live client's
/// interest group ([`group_key`]), the groups' shown states of this tick, one frame per client
/// (shared per baseline, group and input echo, [`SnapshotPlan`]) queued at once under the
/// send-queue rules ([`queue_snapshot`]). Counts into `metrics` what it queued and dropped, and
/// the payloads the job will encode.
pub fn fan_out<S: Subscriber>(
    interest: &mut Interest,
    now: TickState,
    ranges: &QuantRanges,
    clients: &mut [S],
    limits: &Limits,
    metrics: &RoomMetrics,
) -> Fanned {
    let TickState {
        tick,
        snapshot,
        state: q,
    } = now;
    let (wind_particles, wind_speeds, sensor_forces) =
        (q.wind_particles, q.wind_speeds, q.sensor_forces);
    let places = KitePlaces {
        positions: kite_positions(&q.kites, ranges),
        ids: q.kites.iter().map(|k| k.id).collect(),
    };
    // Each client's group: version 1 all in one; version 2 by viewpoint cell and own kite.
    let centre = room_centre(&places);
    let mut used: Vec<(GroupId, GroupKey)> = Vec::with_capacity(clients.len());
    let mut client_groups: Vec<Option<GroupId>> = Vec::with_capacity(clients.len());
    for c in clients.iter_mut() {
        if !c.live() {
            client_groups.push(None);
            continue;
        }
        let (version, kite, view) = c.viewpoint();
        let (sub, _) = c.subscription();
        let key = group_key(
            interest,
            &places,
            centre,
            (version, kite, view, sub.group_key),
        );
        sub.group_key = Some(key);
        let g = interest.group(key);
        client_groups.push(Some(g));
        used.push((g, key));
    }
    used.sort_unstable_by_key(|(g, _)| *g);
    used.dedup_by_key(|(g, _)| *g);
    interest.mark_used(tick, &used);
    metrics.interest_groups.set(interest.group_count() as i64);
    // The groups' refreshes are the job's: the encoder thread makes them, in tick order.
    let mut plan = SnapshotPlan::deferred(
        tick,
        TickExtras {
            wind_particles: wind_particles.into(),
            wind_speeds: wind_speeds.into(),
            sensor_forces: sensor_forces.into(),
        },
        Prepare {
            states: interest.states(),
            snapshot,
            kites: q.kites,
            positions: places.positions,
            used,
        },
    );
    let mut gone = Vec::new();
    let mut queued_frames = 0usize;
    for (i, (c, &g)) in clients.iter_mut().zip(&client_groups).enumerate() {
        let Some(g) = g else {
            continue;
        };
        let (version, ack_input) = (c.viewpoint().0, c.ack_input());
        let (sub, link) = c.subscription();
        let baseline = sub
            .last_queued
            .map(|(bg, bt)| ((bg, bt), Target::Group(bg)));
        let frame = plan.frame((g, Target::Group(g)), baseline, version, ack_input);
        match queue_snapshot(sub, link, frame, limits, metrics) {
            Queued::Yes(free) => {
                sub.last_queued = Some((g, tick));
                queued_frames += limits.send_queue_frames.saturating_sub(free);
            }
            // a full queue: at least all but the events' reserve
            Queued::Dropped => {
                queued_frames += limits
                    .send_queue_frames
                    .saturating_sub(limits.event_reserve_frames)
            }
            Queued::Gone => gone.push(i),
        }
    }
    metrics.queued_frames.set(queued_frames as i64);
    metrics.snapshot_encodings.inc_by(plan.payloads() as u64);
    Fanned {
        job: plan.into_job(),
        gone,
    }
}

/// The kites of a snapshot tick as the planning needs them: ids (ascending) and positions.
pub struct KitePlaces {
    pub ids: Vec<KiteId>,
    pub positions: Vec<Vec3>,
}

/// A client's interest group this snapshot, from its (protocol version, own kite, view, last
/// group): version 1 in the one group of everything; version 2 by the cell of its viewpoint
/// (its view's eye, else its own kite, else `centre`), kept while the viewpoint stays near
/// the last group's cell.
pub fn group_key(
    interest: &Interest,
    kites: &KitePlaces,
    centre: Vec3,
    (version, kite, view, last): (u16, Option<KiteId>, Option<View>, Option<GroupKey>),
) -> GroupKey {
    if version < 2 {
        return GroupKey::Everything;
    }
    let own_pos = kite
        .and_then(|k| kites.ids.binary_search(&k).ok())
        .map(|i| kites.positions[i]);
    let point = view
        .map(|v| Vec3::from(v.eye))
        .or(own_pos)
        .unwrap_or(centre);
    match last {
        Some(k @ GroupKey::View { cell, own })
            if own == kite && interest.near_cell(point, cell) =>
        {
            k
        }
        _ => GroupKey::View {
            cell: interest.cell(point),
            own: kite,
        },
    }
}

/// Centre of the kites' positions (the viewpoint of a spectator that told no view).
pub fn room_centre(kites: &KitePlaces) -> Vec3 {
    if kites.positions.is_empty() {
        return Vec3::ZERO;
    }
    kites.positions.iter().copied().sum::<Vec3>() / kites.positions.len() as f32
}

enum Queued {
    /// Queued; the queue's free slots after it.
    Yes(usize),
    Dropped,
    Gone,
}

/// Queues a snapshot for a client, keeping `event_reserve_frames` of its queue for events; a
/// client that has not read `max_dropped_in_row` snapshots is kicked as too slow. Returns
/// whether it was queued, dropped or the client is gone.
fn queue_snapshot<L: ClientLink>(
    sub: &mut Subscription,
    link: &mut L,
    frame: Frame,
    limits: &Limits,
    metrics: &RoomMetrics,
) -> Queued {
    match link.try_send_keeping(frame, limits.event_reserve_frames) {
        Ok(free) => {
            sub.dropped_in_row = 0;
            metrics.snapshots_queued.inc();
            Queued::Yes(free)
        }
        Err(LinkError::Full) => {
            sub.dropped_in_row += 1;
            metrics.snapshots_dropped.inc();
            if sub.dropped_in_row > limits.max_dropped_in_row {
                let why = format!("{} snapshots in a row not read", sub.dropped_in_row);
                link.kick(ErrorCode::TooSlow, why);
                return Queued::Gone;
            }
            Queued::Dropped
        }
        Err(LinkError::Closed) => Queued::Gone,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kitefest_protocol::codec::decode_server;
    use kitefest_protocol::quant::QuantKite;

    fn shown(ids: &[u32]) -> Shown {
        Arc::new(
            ids.iter()
                .map(|&id| {
                    Arc::new(QuantKite {
                        id,
                        ..QuantKite::default()
                    })
                })
                .collect(),
        )
    }

    fn snapshot(f: &Frame) -> Snapshot {
        match decode_server(&f.now().expect("filled")).expect("decodes") {
            ServerMsg::Snapshot(s) => s,
            other => panic!("not a snapshot: {other:?}"),
        }
    }

    #[test]
    fn frames_are_pending_until_the_job_runs_and_shared_per_baseline_group_and_echo() {
        let (a, b) = (shown(&[1, 2]), shown(&[1, 2, 3]));
        let mut plan = SnapshotPlan::new(12, TickExtras::default());
        let f1 = plan.frame(
            (1, Target::Shown(b.clone())),
            Some(((1, 10), Target::Shown(a.clone()))),
            2,
            5,
        );
        let f2 = plan.frame(
            (1, Target::Shown(b.clone())),
            Some(((1, 10), Target::Shown(a.clone()))),
            2,
            5,
        );
        let f3 = plan.frame(
            (1, Target::Shown(b.clone())),
            Some(((1, 10), Target::Shown(a.clone()))),
            2,
            6,
        );
        let key = plan.frame((1, Target::Shown(b.clone())), None, 2, 5);
        assert_eq!(plan.payloads(), 2, "one payload per (baseline, group)");
        assert!(f1.now().is_none(), "pending before the job runs");
        let report = plan.into_job().run();
        assert_eq!((report.payloads, report.frames), (2, 3));
        let (b1, b2) = (f1.now().expect("filled"), f2.now().expect("filled"));
        assert_eq!(b1.as_ptr(), b2.as_ptr(), "one buffer for the same message");
        let (s1, s3, sk) = (snapshot(&f1), snapshot(&f3), snapshot(&key));
        assert_eq!(
            (s1.tick, s1.baseline, s1.keyframe, s1.ack_input),
            (12, 10, false, 5)
        );
        assert_eq!((s3.ack_input, s3.payload.clone()), (6, s1.payload.clone()));
        assert_eq!((sk.baseline, sk.keyframe), (12, true));
        let base = delta::decode(&encode_payload(2, &a, None, &TickExtras::default()), None)
            .expect("baseline decodes");
        let from_delta = delta::decode(&s1.payload, Some(&base)).expect("delta decodes");
        let from_key = delta::decode(&sk.payload, None).expect("keyframe decodes");
        assert_eq!(from_delta, from_key);
        assert_eq!(from_key.kites.len(), 3);
    }

    #[test]
    fn a_job_dropped_unrun_abandons_its_frames() {
        let a = shown(&[1]);
        let mut plan = SnapshotPlan::new(3, TickExtras::default());
        let f = plan.frame((1, Target::Shown(a.clone())), None, 2, 0);
        drop(plan.into_job());
        let waited = tokio::runtime::Builder::new_current_thread()
            .build()
            .expect("runtime")
            .block_on(f.wait());
        assert!(waited.is_none());
    }
    #[test]
    fn a_send_queue_hands_frames_over_in_order_once_filled_and_counts_its_room() {
        let a = shown(&[1]);
        let (tx, mut rx) = send_queue(3);
        let mut plan = SnapshotPlan::new(3, TickExtras::default());
        let pending = plan.frame((1, Target::Shown(a.clone())), None, 2, 0);
        tx.try_send(pending).expect("room");
        tx.try_send(Frame::ready(Bytes::from_static(b"event")))
            .expect("room");
        assert_eq!(tx.capacity(), 1);
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .expect("runtime");
        // The event behind the pending snapshot waits for it: the order is kept.
        let early = rt.block_on(async {
            tokio::time::timeout(std::time::Duration::from_millis(20), rx.recv()).await
        });
        assert!(
            early.is_err(),
            "nothing is handed over before the snapshot is filled"
        );
        let job = plan.into_job();
        let filler = std::thread::spawn(move || job.run());
        let first = rt.block_on(rx.recv()).expect("the snapshot");
        assert!(matches!(
            snapshot(&first),
            Snapshot {
                tick: 3,
                keyframe: true,
                ..
            }
        ));
        let second = rt.block_on(rx.recv()).expect("the event");
        assert_eq!(second.now().as_deref(), Some(&b"event"[..]));
        assert_eq!(filler.join().expect("encoder").frames, 1);
        tx.try_send(Frame::ready(Bytes::new())).expect("room");
        tx.try_send(Frame::ready(Bytes::new())).expect("room");
        tx.try_send(Frame::ready(Bytes::new())).expect("room");
        assert_eq!(
            tx.try_send(Frame::ready(Bytes::new())),
            Err(QueueError::Full)
        );
        drop(rx);
        assert_eq!(
            tx.try_send(Frame::ready(Bytes::new())),
            Err(QueueError::Closed)
        );
        let (tx, mut rx) = send_queue(1);
        drop(tx);
        assert!(
            rt.block_on(rx.recv()).is_none(),
            "the room dropped the queue"
        );
        // A frame whose job is dropped unrun is handed over abandoned, not waited on for ever.
        let (tx, mut rx) = send_queue(2);
        let mut plan = SnapshotPlan::new(4, TickExtras::default());
        tx.try_send(plan.frame((1, Target::Shown(a.clone())), None, 2, 0))
            .expect("room");
        drop(plan.into_job());
        let abandoned = rt.block_on(rx.recv()).expect("the abandoned frame");
        assert!(abandoned.now().is_none());
    }
}
