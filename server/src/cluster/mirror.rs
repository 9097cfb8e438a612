//! [`MirrorCore`]: an edge's copy of one remote room, without NATS or clock (the shell that
//! feeds it is [`super::edge`]). It takes the room's messages in the room's order
//! ([`Sequencer`]) and the connections' admissions, views and departures, and does for its
//! clients what the room thread does for its own: the snapshot fan-out of `kitefest serve`
//! ([`crate::fanout::fan_out`], the same code on the same states, so the same bytes), events
//! forwarded as the room encoded them. What it says back (the room connections it gave up on)
//! is for the shell to publish.
//!
//! A join's welcome is made by the room between two of its messages; the reply names the
//! sequence number of the next one ([`JoinAt`]). The events the edge has already passed on when
//! the reply comes, from that number on, are replayed to the new client from
//! [`MirrorCore::recent_events`], so no event is lost between the welcome and the first one the
//! client is in the list for, and none is sent twice.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::Arc;

use bytes::Bytes;
use kitefest_protocol::msg::{ErrorCode, View};
use kitefest_protocol::quant::QuantRanges;
use kitefest_protocol::{KiteId, PlayerId};

use super::{EventsMsg, StateMsg};
use crate::config::Limits;
use crate::fanout::{fan_out, Frame, Subscriber, Subscription, TickState};
use crate::interest::{Interest, InterestConfig};
use crate::metrics::RoomMetrics;
use crate::room::{run_encode_job, ClientLink, LinkError};
use crate::room_runner::ChannelLink;

/// Messages held back waiting for a missing sequence number; beyond, the gap is skipped
/// (NATS lost a message, as it may while reconnecting).
const REORDER_WINDOW: usize = 4;
/// Events messages kept for replay to clients whose join reply comes after them (about 2 s of a
/// busy room at one message per tick; a join reply takes a NATS round trip).
const RECENT_EVENTS: usize = 128;

/// Where in the room's stream a welcome was made: `(epoch, seq)` of the room's next message.
pub type JoinAt = (u64, u64);

/// A client of this edge in a remote room.
pub struct EdgeClient<L = ChannelLink> {
    /// The connection's id on this edge (its commands name it).
    pub local: PlayerId,
    /// Its id in the room ([`super::JoinReply::Welcome`]).
    pub remote: PlayerId,
    pub version: u16,
    pub kite: Option<KiteId>,
    pub view: Option<View>,
    pub link: L,
    /// Its last applied input, from the room's last state (0 for spectators).
    ack_input: u32,
    sub: Subscription,
}

impl<L: ClientLink> EdgeClient<L> {
    pub fn new(
        local: PlayerId,
        remote: PlayerId,
        version: u16,
        kite: Option<KiteId>,
        link: L,
    ) -> Self {
        EdgeClient {
            local,
            remote,
            version,
            kite,
            view: None,
            link,
            ack_input: 0,
            sub: Subscription::default(),
        }
    }
}

impl<L: ClientLink> Subscriber for EdgeClient<L> {
    type Link = L;
    fn live(&self) -> bool {
        true
    }
    fn viewpoint(&self) -> (u16, Option<KiteId>, Option<View>) {
        (self.version, self.kite, self.view)
    }
    fn ack_input(&self) -> u32 {
        self.ack_input
    }
    fn subscription(&mut self) -> (&mut Subscription, &mut L) {
        (&mut self.sub, &mut self.link)
    }
}

/// A message of the room, on its way to the clients.
pub enum RoomOut {
    /// A snapshot tick's state; `true`: an older state of a burst, applied without snapshots.
    State(StateMsg, bool),
    Events(EventsMsg),
}

/// Puts a room's state and events back in the room's order (their sequence numbers).
#[derive(Default)]
pub struct Sequencer {
    epoch: Option<u64>,
    next: u64,
    pending: BTreeMap<u64, RoomOut>,
}

impl Sequencer {
    /// The messages now ready in order, and whether `epoch` is a new opening of the room.
    fn push(&mut self, epoch: u64, seq: u64, out: RoomOut) -> (Vec<RoomOut>, bool) {
        let anew = self.epoch != Some(epoch);
        if anew {
            // The first message, or the room was opened anew.
            self.epoch = Some(epoch);
            self.next = seq;
            self.pending.clear();
        }
        if seq < self.next {
            return (Vec::new(), anew);
        }
        self.pending.insert(seq, out);
        let mut ready = Vec::new();
        loop {
            if let Some(o) = self.pending.remove(&self.next) {
                ready.push(o);
                self.next += 1;
            } else if self.pending.len() > REORDER_WINDOW {
                self.next = *self.pending.keys().next().expect("non-empty");
            } else {
                return (ready, anew);
            }
        }
    }
}

/// One remote room as an edge holds it (see the module doc).
pub struct MirrorCore<L = ChannelLink> {
    limits: Limits,
    clients: Vec<EdgeClient<L>>,
    interest: Interest,
    ranges: QuantRanges,
    metrics: Arc<RoomMetrics>,
    order: Sequencer,
    /// The room's last events messages passed on, `(epoch, seq, frame)`, oldest first.
    recent_events: VecDeque<(u64, u64, Bytes)>,
}

fn new_interest(limits: &Limits) -> Interest {
    Interest::new(InterestConfig {
        history: limits.history_snapshots.clamp(1, 16),
        ..InterestConfig::default()
    })
}

impl<L: ClientLink> MirrorCore<L> {
    pub fn new(limits: Limits, metrics: Arc<RoomMetrics>) -> Self {
        MirrorCore {
            interest: new_interest(&limits),
            limits,
            clients: Vec::new(),
            ranges: QuantRanges::default(),
            metrics,
            order: Sequencer::default(),
            recent_events: VecDeque::new(),
        }
    }

    pub fn metrics(&self) -> &Arc<RoomMetrics> {
        &self.metrics
    }

    pub fn client_count(&self) -> usize {
        self.clients.len()
    }

    /// Takes a client whose welcome (with the room's quantization `ranges`) the room made at
    /// `at`, and sends it the events it would otherwise miss: those passed on since. Returns
    /// the room connections given up on (a queue that cannot take them).
    pub fn admit(
        &mut self,
        client: EdgeClient<L>,
        ranges: QuantRanges,
        at: JoinAt,
    ) -> Vec<PlayerId> {
        self.ranges = ranges;
        self.clients.push(client);
        let c = self.clients.last_mut().expect("just pushed");
        let (epoch, seq) = at;
        let mut ok = true;
        for (_, _, frame) in self
            .recent_events
            .iter()
            .filter(|(e, s, _)| *e == epoch && *s >= seq)
        {
            if !send_event(c, frame) {
                ok = false;
                break;
            }
        }
        self.update_gauges();
        if ok {
            return Vec::new();
        }
        let c = self.clients.pop().expect("just pushed");
        self.update_gauges();
        vec![c.remote]
    }

    /// The room id of the connection `local`.
    pub fn remote(&self, local: PlayerId) -> Option<PlayerId> {
        self.clients
            .iter()
            .find(|c| c.local == local)
            .map(|c| c.remote)
    }

    pub fn set_view(&mut self, local: PlayerId, view: View) {
        if let Some(c) = self.clients.iter_mut().find(|c| c.local == local) {
            c.view = Some(view);
        }
    }

    /// Removes the client of connection `local`; its id in the room.
    pub fn forget(&mut self, local: PlayerId) -> Option<PlayerId> {
        let i = self.clients.iter().position(|c| c.local == local)?;
        let c = self.clients.swap_remove(i);
        self.update_gauges();
        Some(c.remote)
    }

    /// The room closed its connection `remote` (`code`, `reason`): the client is told and goes.
    pub fn kick(&mut self, remote: PlayerId, code: ErrorCode, reason: String) {
        if let Some(i) = self.clients.iter().position(|c| c.remote == remote) {
            let mut c = self.clients.swap_remove(i);
            c.link.kick(code, reason);
            self.update_gauges();
        }
    }

    /// Every client is told to reconnect (`code`, `reason`) and goes; their room ids.
    pub fn kick_all(&mut self, code: ErrorCode, reason: &str) -> Vec<PlayerId> {
        let gone = std::mem::take(&mut self.clients)
            .into_iter()
            .map(|mut c| {
                c.link.kick(code, reason.to_string());
                c.remote
            })
            .collect();
        self.update_gauges();
        gone
    }

    /// A message of the room: applied in the room's order. Returns the room connections given
    /// up on (closed, or too slow).
    pub fn room_out(&mut self, epoch: u64, seq: u64, out: RoomOut) -> Vec<PlayerId> {
        let (ready, anew) = self.order.push(epoch, seq, out);
        if anew {
            // A room opened anew counts its ticks from 0 again: the groups' shown states and
            // the clients' baselines of the old opening would be mistaken for the new one's.
            self.interest = new_interest(&self.limits);
            self.recent_events.clear();
            for c in &mut self.clients {
                c.sub = Subscription::default();
            }
        }
        let mut gone = Vec::new();
        for o in ready {
            gone.extend(match o {
                RoomOut::State(_, true) => Vec::new(),
                RoomOut::State(s, false) => self.snapshot(s),
                RoomOut::Events(e) => self.events(e),
            });
        }
        gone
    }

    /// `kitefest serve`'s snapshot path for this edge's clients, after the quantization (which
    /// the room did); the frames are encoded here at once.
    fn snapshot(&mut self, s: StateMsg) -> Vec<PlayerId> {
        if self.clients.is_empty() {
            return Vec::new();
        }
        let cpu0 = crate::room_runner::thread_cpu_time();
        let acks: HashMap<PlayerId, u32> = s.acks.into_iter().collect();
        for c in &mut self.clients {
            c.ack_input = acks.get(&c.remote).copied().unwrap_or(0);
        }
        let now = TickState {
            tick: s.tick,
            snapshot: s.snapshot,
            state: s.state,
        };
        let fanned = fan_out(
            &mut self.interest,
            now,
            &self.ranges,
            &mut self.clients,
            &self.limits,
            &self.metrics,
        );
        run_encode_job(fanned.job, &self.metrics);
        let gone = self.forget_all(fanned.gone);
        let cpu = crate::room_runner::thread_cpu_time().saturating_sub(cpu0);
        self.metrics
            .snapshot_send_cpu_ns
            .inc_by(cpu.as_nanos() as u64);
        self.metrics.record_edge_snapshot(cpu);
        gone
    }

    fn events(&mut self, e: EventsMsg) -> Vec<PlayerId> {
        let frame = Bytes::from(e.frame);
        if self.recent_events.len() >= RECENT_EVENTS {
            self.recent_events.pop_front();
        }
        self.recent_events
            .push_back((e.epoch, e.seq, frame.clone()));
        let mut gone = Vec::new();
        for (i, c) in self.clients.iter_mut().enumerate() {
            if !send_event(c, &frame) {
                gone.push(i);
            }
        }
        self.forget_all(gone)
    }

    /// Removes the clients at `indices` (ascending); their room ids.
    fn forget_all(&mut self, indices: Vec<usize>) -> Vec<PlayerId> {
        if indices.is_empty() {
            return Vec::new();
        }
        let gone: Vec<PlayerId> = indices
            .iter()
            .rev()
            .map(|&i| self.clients.swap_remove(i).remote)
            .collect();
        self.update_gauges();
        gone
    }

    fn update_gauges(&self) {
        self.metrics.clients.set(self.clients.len() as i64);
        self.metrics
            .pilots
            .set(self.clients.iter().filter(|c| c.kite.is_some()).count() as i64);
    }
}

/// Queues an events frame; a queue that cannot take it closes its client as too slow (false).
fn send_event<L: ClientLink>(c: &mut EdgeClient<L>, frame: &Bytes) -> bool {
    match c.link.try_send(Frame::ready(frame.clone())) {
        Ok(()) => true,
        Err(LinkError::Full) => {
            c.link.kick(
                ErrorCode::TooSlow,
                "send queue full, an event could not be queued".into(),
            );
            false
        }
        Err(LinkError::Closed) => false,
    }
}
