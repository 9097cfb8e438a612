//! Counters the room thread and the connection tasks update without locks, and one registry
//! per server that encodes them for `/metrics` in the Prometheus text format (version 0.0.4).
//!
//! The server-wide metrics are registered when the server starts. The rooms' are collected at
//! each scrape from the rooms open then, labelled `room`: a room reopened after its thread
//! stopped starts again from zero, as it gets a new [`RoomMetrics`].

use std::collections::VecDeque;
use std::sync::atomic::AtomicU64;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use prometheus_client::collector::Collector;
use prometheus_client::encoding::{prometheus_text, DescriptorEncoder, EncodeMetric};
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::metrics::MetricType;
use prometheus_client::registry::Registry;

use crate::rooms::Rooms;

/// Upper bounds of the tick duration histogram buckets, seconds.
pub const TICK_BUCKETS_S: [f64; 12] = [
    0.00025, 0.0005, 0.001, 0.002, 0.004, 0.006, 0.008, 0.012, 0.016, 0.033, 0.066, 0.25,
];

/// Upper bounds of the edge's state-lag histogram buckets, seconds: from a loopback NATS
/// (about 0.1 ms) to a room process whose states queue behind a reconnection.
pub const LAG_BUCKETS_S: [f64; 12] = [
    0.0001, 0.00025, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.5, 2.0,
];

/// Ticks over which the rolling quantiles are computed (10 s at 60 Hz).
const QUANTILE_WINDOW: usize = 600;

/// The `Content-Type` of [`render`]'s text.
pub const CONTENT_TYPE: &str = prometheus_text::CONTENT_TYPE;

/// Everything one room reports.
#[derive(Debug, Default)]
pub struct RoomMetrics {
    /// Tick durations (physics step plus snapshot encoding and fan-out).
    tick_duration: TickHistogram,
    ticks: Counter,
    /// (wall, cpu) time of the last [`QUANTILE_WINDOW`] ticks, ns, oldest first: the rolling
    /// p50, p99 and max are computed from them at each scrape, so they hold from the first
    /// tick on. The CPU time is the room thread's: the tick's own cost, without the time the
    /// thread waited for a core (on a loaded machine the two differ a lot).
    window: Mutex<VecDeque<(u64, u64)>>,
    /// Ticks the room thread started later than a full period behind schedule (it then resyncs).
    pub ticks_late: Counter,
    pub clients: Gauge,
    pub pilots: Gauge,
    pub kites: Gauge,
    /// Snapshot frames queued for clients.
    pub snapshots_queued: Counter,
    /// Snapshots a client's full queue did not take.
    pub snapshots_dropped: Counter,
    /// Delta encodings made (one per distinct baseline per snapshot tick).
    pub snapshot_encodings: Counter,
    /// Frames waiting in all send queues of the room, sampled at each snapshot.
    pub queued_frames: Gauge,
    /// Interest groups in use (`crate::interest`), sampled at each snapshot.
    pub interest_groups: Gauge,
    /// Room thread CPU time spent making and queueing snapshots (quantizing, interest,
    /// planning and queueing the frames, and encoding them where the room encodes inline), ns.
    pub snapshot_send_cpu_ns: Counter,
    /// CPU time spent encoding snapshot payloads and messages, ns: on the room's encoder
    /// thread, or on the room thread where a room encodes inline (then it is part of
    /// `snapshot_send_cpu_ns` too).
    pub snapshot_encode_cpu_ns: Counter,
    /// Snapshot ticks whose room thread waited for its encoder thread (2 encodings behind).
    pub encoder_waits: Counter,
    /// Bytes written to clients' WebSockets (payloads of binary frames).
    pub bytes_sent: Counter,
    pub frames_sent: Counter,
    /// Clients disconnected because they did not read (the room's queue overflowed or a write
    /// stalled), counted once per client by its connection.
    pub clients_dropped_slow: Counter,
    /// Clients disconnected because of a bad message (malformed, too large, rate, a second
    /// hello); a client that closes or aborts is not counted.
    pub clients_closed_bad_input: Counter,
    pub joins_refused: Counter,
    /// Pilots whose connection dropped and whose kite the room holds for a resume.
    pub sessions_held: Gauge,
    /// Held sessions taken up again with their resume token.
    pub sessions_resumed: Counter,
    /// Held sessions whose grace period ran out (the kite left).
    pub sessions_expired: Counter,
    /// Edges only: CPU time of one snapshot tick for the edge's clients of the room (interest
    /// groups, planning, encoding, queueing), per room state that became snapshots.
    edge_snapshot_cpu: TickHistogram,
    /// Edges only: time from the room process stamping a state message to the edge taking it
    /// off NATS (the two hosts' clock difference included when they differ).
    state_lag: LagHistogram,
}

/// A histogram with the [`LAG_BUCKETS_S`] buckets.
#[derive(Debug)]
struct LagHistogram(Histogram);

impl Default for LagHistogram {
    fn default() -> Self {
        LagHistogram(Histogram::new(LAG_BUCKETS_S))
    }
}

/// A histogram with the [`TICK_BUCKETS_S`] buckets.
#[derive(Debug)]
struct TickHistogram(Histogram);

impl Default for TickHistogram {
    fn default() -> Self {
        TickHistogram(Histogram::new(TICK_BUCKETS_S))
    }
}

/// The `quantile` label of each rolling gauge, and its quantile.
const QUANTILES: [(&str, f64); 3] = [("0.5", 0.5), ("0.99", 0.99), ("1", 1.0)];

/// p50, p99 and max of `ns`, in seconds (zeros before the first tick).
fn quantiles(mut ns: Vec<u64>) -> [f64; 3] {
    ns.sort_unstable();
    QUANTILES.map(|(_, p)| match ns.len() {
        0 => 0.0,
        n => Duration::from_nanos(ns[((n - 1) as f64 * p).round() as usize]).as_secs_f64(),
    })
}

impl RoomMetrics {
    /// Records one tick's wall time `d` and the room thread's CPU time `cpu` during it.
    pub fn record_tick(&self, d: Duration, cpu: Duration) {
        self.tick_duration.0.observe(d.as_secs_f64());
        self.ticks.inc();
        let ns = |d: Duration| d.as_nanos().min(u64::MAX as u128) as u64;
        let mut w = self.window.lock().expect("metrics window");
        if w.len() >= QUANTILE_WINDOW {
            w.pop_front();
        }
        w.push_back((ns(d), ns(cpu)));
    }

    /// An edge's snapshot tick for its clients took `cpu` of its thread.
    pub fn record_edge_snapshot(&self, cpu: Duration) {
        self.edge_snapshot_cpu.0.observe(cpu.as_secs_f64());
    }

    /// A state message reached the edge `lag` after the room stamped it.
    pub fn record_state_lag(&self, lag: Duration) {
        self.state_lag.0.observe(lag.as_secs_f64());
    }

    /// Rolling (wall, cpu) p50, p99 and max over the last [`QUANTILE_WINDOW`] ticks, seconds.
    pub fn tick_quantiles(&self) -> ([f64; 3], [f64; 3]) {
        let (wall, cpu): (Vec<u64>, Vec<u64>) = self
            .window
            .lock()
            .expect("metrics window")
            .iter()
            .copied()
            .unzip();
        (quantiles(wall), quantiles(cpu))
    }
}

/// Why a WebSocket connection ended: every connection is counted once, under one of these, in
/// `kitefest_connections_closed_total{reason}`. The error codes' names where the server closed
/// with that error (`docs/protocol.md`), and:
pub const CLOSE_REASONS: [&str; 18] = [
    // the client sent a close frame, or ended the stream after one
    "client_closed",
    // the socket failed or ended without a close (a TCP reset, a dropped network)
    "client_aborted",
    // no hello within `hello_timeout`
    "hello_timeout",
    // no message within `idle_timeout`
    "idle_timeout",
    // hellos to a room with a passcode over the address's attempts
    "passcode_rate_limited",
    // the room's thread stopped under the connection
    "room_stopped",
    "version_mismatch",
    "malformed",
    "too_large",
    "rate_limited",
    "protocol",
    "no_such_room",
    "wrong_passcode",
    "room_full",
    "busy",
    "too_slow",
    "shutting_down",
    // refused before the hello by the WebSocket layer (not a WebSocket at all)
    "websocket_error",
];

/// The label set of `kitefest_connections_closed_total`.
pub type CloseLabels = [(&'static str, &'static str); 1];

/// Server-wide counters.
#[derive(Debug, Default)]
pub struct ServerMetrics {
    pub connections_total: Counter,
    pub connections_open: Gauge,
    /// Connections closed by the server before joining a room: no hello in time, a bad first
    /// message, an unknown room, a passcode, a full room.
    pub handshakes_refused: Counter,
    /// Connections ended, by reason ([`CLOSE_REASONS`]), each once.
    pub connections_closed: Family<CloseLabels, Counter>,
    /// TCP connections closed because no request completed within `upgrade_timeout`.
    pub upgrade_timeouts: Counter,
}

impl ServerMetrics {
    /// Counts one ended connection under `reason`, one of [`CLOSE_REASONS`].
    pub fn closed(&self, reason: &'static str) {
        debug_assert!(CLOSE_REASONS.contains(&reason), "unknown reason {reason}");
        self.connections_closed
            .get_or_create(&[("reason", reason)])
            .inc();
    }
}

/// One server's registry: `server`'s metrics, and at each scrape those of the rooms open.
///
/// Counters are named without their `_total`, which the encoder appends; the registry ends
/// each help text with a full stop.
pub fn registry(server: &ServerMetrics, rooms: Arc<Rooms>) -> Registry {
    let mut r = Registry::default();
    r.register(
        "kitefest_connections",
        "WebSocket connections accepted",
        server.connections_total.clone(),
    );
    r.register(
        "kitefest_connections_open",
        "WebSocket connections open",
        server.connections_open.clone(),
    );
    r.register(
        "kitefest_handshakes_refused",
        "Connections closed by the server before joining a room",
        server.handshakes_refused.clone(),
    );
    // Every reason is shown from the start, at 0.
    for reason in CLOSE_REASONS {
        let _ = server
            .connections_closed
            .get_or_create(&[("reason", reason)]);
    }
    r.register(
        "kitefest_connections_closed",
        "WebSocket connections ended, each once, by reason",
        server.connections_closed.clone(),
    );
    r.register(
        "kitefest_upgrade_timeouts",
        "TCP connections closed for completing no request within the upgrade deadline",
        server.upgrade_timeouts.clone(),
    );
    r.register_collector(Box::new(RoomsCollector(rooms)));
    r
}

/// The Prometheus text exposition (version 0.0.4) of `registry`.
pub fn render(registry: &Registry) -> String {
    let mut out = String::new();
    prometheus_text::encode(&mut out, registry).expect("writing to a String does not fail");
    if let Some(rss) = resident_bytes() {
        let eof = out.strip_suffix("# EOF\n").map(str::len);
        let line = format!(
            "# HELP process_resident_memory_bytes Resident set size of the server process.\n\
             # TYPE process_resident_memory_bytes gauge\n\
             process_resident_memory_bytes {rss}\n"
        );
        match eof {
            Some(at) => out.insert_str(at, &line),
            None => out.push_str(&line),
        }
    }
    out
}

/// Hands the allocator's free pages back to the system every `period`, for as long as the
/// task runs.
///
/// Why: with churn (connections opening and closing on every worker thread) glibc's malloc
/// keeps the pages of freed memory in its per-thread arenas, so the resident size follows the
/// high-water mark of what each arena ever held, not what the server holds now: a soak of 300
/// churning clients on `festival-200` climbed +3.1 % from minute 1 to minute 7 without this,
/// +1.5 % with it (`kitefest bots --soak 7`). `malloc_trim(0)` gives every arena's free pages
/// back (`madvise`), so the resident size tracks the memory in use. It walks each arena's free
/// lists under that arena's lock, about a millisecond in all for a server of 300 clients, on the
/// blocking pool. Other allocators than glibc's: a no-op.
pub async fn trim_memory_every(period: std::time::Duration) {
    let mut every = tokio::time::interval(period);
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    every.tick().await;
    loop {
        every.tick().await;
        let _ = tokio::task::spawn_blocking(trim_memory).await;
    }
}

/// [`trim_memory_every`]'s one pass.
pub fn trim_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        let (before, t0) = (resident_bytes(), std::time::Instant::now());
        // SAFETY: malloc_trim only reorganises the allocator's own free lists; it takes the
        // arenas' locks like any malloc call.
        unsafe {
            libc::malloc_trim(0);
        }
        tracing::debug!(
            took_us = t0.elapsed().as_micros() as u64,
            released_kb = before
                .zip(resident_bytes())
                .map(|(b, a)| b.saturating_sub(a) / 1024),
            "memory trimmed"
        );
    }
}

/// The process's resident set size, bytes (Linux: `/proc/self/statm`).
fn resident_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    // SAFETY: sysconf only reads a system constant.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    (page > 0).then(|| pages * page as u64)
}

/// The rooms' metrics, one series per open room.
struct RoomsCollector(Arc<Rooms>);

impl std::fmt::Debug for RoomsCollector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RoomsCollector").finish_non_exhaustive()
    }
}

type PerRoom = (
    &'static str,
    &'static str,
    MetricType,
    fn(&RoomMetrics) -> &dyn EncodeMetric,
);

/// Name (counters without `_total`), help, type and value of the rooms' plain series.
const PER_ROOM: [PerRoom; 21] = [
    (
        "kitefest_ticks_late",
        "Ticks started more than a period late.",
        MetricType::Counter,
        |m| &m.ticks_late,
    ),
    (
        "kitefest_clients",
        "Clients in the room.",
        MetricType::Gauge,
        |m| &m.clients,
    ),
    (
        "kitefest_pilots",
        "Pilots in the room.",
        MetricType::Gauge,
        |m| &m.pilots,
    ),
    (
        "kitefest_kites",
        "Kites in the room.",
        MetricType::Gauge,
        |m| &m.kites,
    ),
    (
        "kitefest_snapshots_queued",
        "Snapshot frames queued for clients.",
        MetricType::Counter,
        |m| &m.snapshots_queued,
    ),
    (
        "kitefest_snapshots_dropped",
        "Snapshots not queued because a client's queue was full.",
        MetricType::Counter,
        |m| &m.snapshots_dropped,
    ),
    (
        "kitefest_snapshot_encodings",
        "Delta encodings (one per distinct baseline per snapshot).",
        MetricType::Counter,
        |m| &m.snapshot_encodings,
    ),
    (
        "kitefest_interest_groups",
        "Interest groups in use (clients sharing snapshot payloads).",
        MetricType::Gauge,
        |m| &m.interest_groups,
    ),
    (
        "kitefest_snapshot_send_cpu_ns",
        "Room thread CPU time making and queueing snapshots, ns.",
        MetricType::Counter,
        |m| &m.snapshot_send_cpu_ns,
    ),
    (
        "kitefest_snapshot_encode_cpu_ns",
        "CPU time encoding snapshots (the room's encoder thread), ns.",
        MetricType::Counter,
        |m| &m.snapshot_encode_cpu_ns,
    ),
    (
        "kitefest_snapshot_encoder_waits",
        "Snapshot ticks whose room thread waited for its encoder thread (2 encodings behind).",
        MetricType::Counter,
        |m| &m.encoder_waits,
    ),
    (
        "kitefest_send_queue_frames",
        "Frames waiting in the room's send queues.",
        MetricType::Gauge,
        |m| &m.queued_frames,
    ),
    (
        "kitefest_bytes_sent",
        "Bytes written to clients.",
        MetricType::Counter,
        |m| &m.bytes_sent,
    ),
    (
        "kitefest_frames_sent",
        "Frames written to clients.",
        MetricType::Counter,
        |m| &m.frames_sent,
    ),
    (
        "kitefest_clients_dropped_slow",
        "Clients disconnected for not reading.",
        MetricType::Counter,
        |m| &m.clients_dropped_slow,
    ),
    (
        "kitefest_clients_closed_bad_input",
        "Clients disconnected for a bad message.",
        MetricType::Counter,
        |m| &m.clients_closed_bad_input,
    ),
    (
        "kitefest_joins_refused",
        "Hellos the room refused (passcode, full).",
        MetricType::Counter,
        |m| &m.joins_refused,
    ),
    ("kitefest_ticks", "Ticks run.", MetricType::Counter, |m| {
        &m.ticks
    }),
    (
        "kitefest_sessions_held",
        "Dropped pilots whose kite is held for a resume.",
        MetricType::Gauge,
        |m| &m.sessions_held,
    ),
    (
        "kitefest_sessions_resumed",
        "Held sessions resumed with their token.",
        MetricType::Counter,
        |m| &m.sessions_resumed,
    ),
    (
        "kitefest_sessions_expired",
        "Held sessions whose grace period ran out.",
        MetricType::Counter,
        |m| &m.sessions_expired,
    ),
];

/// An edge histogram's name, help and value.
type EdgeHistogram = (&'static str, &'static str, fn(&RoomMetrics) -> &Histogram);

/// The rolling quantile gauges (labelled `quantile` too): name, help, wall (0) or cpu (1).
const ROLLING: [(&str, &str, usize); 2] = [
    (
        "kitefest_tick_duration_rolling_seconds",
        "Tick wall time quantiles over the last 600 ticks.",
        0,
    ),
    (
        "kitefest_tick_cpu_rolling_seconds",
        "Tick CPU time of the room thread, quantiles over the last 600 ticks.",
        1,
    ),
];

impl Collector for RoomsCollector {
    fn encode(&self, mut encoder: DescriptorEncoder) -> Result<(), std::fmt::Error> {
        let rooms = self.0.metrics();
        let mut family = encoder.encode_descriptor(
            "kitefest_tick_duration_seconds",
            "Room tick: physics step, snapshot encoding, fan-out.",
            None,
            MetricType::Histogram,
        )?;
        for (room, m) in &rooms {
            let labels = [("room", room.as_str())];
            m.tick_duration.0.encode(family.encode_family(&labels)?)?;
        }
        let edge_histograms: [EdgeHistogram; 2] = [
            (
                "kitefest_edge_snapshot_cpu_seconds",
                "Edge: CPU time of one snapshot tick for the edge's clients (fan-out and encoding).",
                |m| &m.edge_snapshot_cpu.0,
            ),
            (
                "kitefest_edge_state_lag_seconds",
                "Edge: time from the room process stamping a state to the edge taking it from NATS.",
                |m| &m.state_lag.0,
            ),
        ];
        for (name, help, get) in edge_histograms {
            let mut family = encoder.encode_descriptor(name, help, None, MetricType::Histogram)?;
            for (room, m) in &rooms {
                let labels = [("room", room.as_str())];
                get(m).encode(family.encode_family(&labels)?)?;
            }
        }
        let rolling: Vec<_> = rooms.iter().map(|(_, m)| m.tick_quantiles()).collect();
        for (name, help, which) in ROLLING {
            let mut family = encoder.encode_descriptor(name, help, None, MetricType::Gauge)?;
            for ((room, _), (wall, cpu)) in rooms.iter().zip(&rolling) {
                let values = if which == 0 { wall } else { cpu };
                for (v, (q, _)) in values.iter().zip(QUANTILES) {
                    let labels = [("room", room.as_str()), ("quantile", q)];
                    let gauge = Gauge::<f64, AtomicU64>::default();
                    gauge.set(*v);
                    gauge.encode(family.encode_family(&labels)?)?;
                }
            }
        }
        for (name, help, kind, get) in PER_ROOM {
            let mut family = encoder.encode_descriptor(name, help, None, kind)?;
            for (room, m) in &rooms {
                let labels = [("room", room.as_str())];
                get(m).encode(family.encode_family(&labels)?)?;
            }
        }
        Ok(())
    }
}
