//! Counters the room thread and the connection tasks update without locks, and one registry
//! per server that encodes them for `/metrics` in the Prometheus text format (version 0.0.4).
//!
//! The server-wide metrics are registered when the server starts. The rooms' are collected at
//! each scrape from the rooms open then, labelled `room`: a room reopened after its thread
//! stopped starts again from zero, as it gets a new [`RoomMetrics`].

use std::sync::atomic::AtomicU64;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use prometheus_client::collector::Collector;
use prometheus_client::encoding::{prometheus_text, DescriptorEncoder, EncodeMetric};
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::metrics::MetricType;
use prometheus_client::registry::Registry;

use crate::rooms::Rooms;

/// Upper bounds of the tick duration histogram buckets, seconds.
pub const TICK_BUCKETS_S: [f64; 12] = [
    0.00025, 0.0005, 0.001, 0.002, 0.004, 0.006, 0.008, 0.012, 0.016, 0.033, 0.066, 0.25,
];

/// Ticks over which the rolling quantiles are computed (10 s at 60 Hz; a room slower than
/// 60 Hz computes them every 10 s).
const QUANTILE_WINDOW: usize = 600;

/// The `Content-Type` of [`render`]'s text.
pub const CONTENT_TYPE: &str = prometheus_text::CONTENT_TYPE;

/// Everything one room reports.
#[derive(Debug, Default)]
pub struct RoomMetrics {
    /// Tick durations (physics step plus snapshot encoding and fan-out).
    tick_duration: TickHistogram,
    ticks: Counter,
    /// Rolling p50, p99 and max of the wall time over the last [`QUANTILE_WINDOW`] ticks.
    tick_wall: Quantiles,
    /// The same for the room thread's CPU time: the tick's own cost, without the time the
    /// thread waited for a core (on a loaded machine the two differ a lot).
    tick_cpu: Quantiles,
    /// (wall, cpu) of the ticks since the quantiles were last computed, ns, and when the
    /// window began.
    window: Mutex<(Vec<u64>, Vec<u64>, Option<Instant>)>,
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
    /// Bytes written to clients' WebSockets (payloads of binary frames).
    pub bytes_sent: Counter,
    pub frames_sent: Counter,
    /// Clients disconnected because they did not read.
    pub clients_dropped_slow: Counter,
    /// Clients disconnected because of a bad message (malformed, too large, rate).
    pub clients_closed_bad_input: Counter,
    pub joins_refused: Counter,
}

/// A histogram with the [`TICK_BUCKETS_S`] buckets.
#[derive(Debug)]
struct TickHistogram(Histogram);

impl Default for TickHistogram {
    fn default() -> Self {
        TickHistogram(Histogram::new(TICK_BUCKETS_S))
    }
}

/// p50, p99, max in seconds.
#[derive(Debug, Default)]
struct Quantiles([Gauge<f64, AtomicU64>; 3]);

/// The `quantile` label of each of [`Quantiles`]' gauges.
const QUANTILE_LABELS: [&str; 3] = ["0.5", "0.99", "1"];

impl Quantiles {
    fn store(&self, sorted: &[u64]) {
        let q = |p: f64| sorted[((sorted.len() - 1) as f64 * p).round() as usize];
        for (gauge, p) in self.0.iter().zip([0.5, 0.99, 1.0]) {
            gauge.set(Duration::from_nanos(q(p)).as_secs_f64());
        }
    }
}

impl RoomMetrics {
    /// Records one tick's wall time `d` and the room thread's CPU time `cpu` during it.
    pub fn record_tick(&self, d: Duration, cpu: Duration) {
        self.tick_duration.0.observe(d.as_secs_f64());
        self.ticks.inc();
        let mut w = self.window.lock().expect("metrics window");
        w.0.push(d.as_nanos().min(u64::MAX as u128) as u64);
        w.1.push(cpu.as_nanos().min(u64::MAX as u128) as u64);
        let began = *w.2.get_or_insert_with(Instant::now);
        // A full window, or 10 s of a slow room's ticks.
        if w.0.len() >= QUANTILE_WINDOW || began.elapsed() >= Duration::from_secs(10) {
            w.2 = None;
            let (wall, cpu, _) = &mut *w;
            for (v, q) in [(wall, &self.tick_wall), (cpu, &self.tick_cpu)] {
                v.sort_unstable();
                q.store(v);
                v.clear();
            }
        }
    }
}

/// Server-wide counters.
#[derive(Debug, Default)]
pub struct ServerMetrics {
    pub connections_total: Counter,
    pub connections_open: Gauge,
    /// Connections refused before joining a room (bad hello, unknown room, passcode).
    pub handshakes_refused: Counter,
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
        "Connections refused at the hello",
        server.handshakes_refused.clone(),
    );
    r.register_collector(Box::new(RoomsCollector(rooms)));
    r
}

/// The Prometheus text exposition (version 0.0.4) of `registry`.
pub fn render(registry: &Registry) -> String {
    let mut out = String::new();
    prometheus_text::encode(&mut out, registry).expect("writing to a String does not fail");
    out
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
const PER_ROOM: [PerRoom; 14] = [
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
];

type Rolling = (&'static str, &'static str, fn(&RoomMetrics) -> &Quantiles);

/// The rolling quantile gauges, labelled `quantile` too.
const ROLLING: [Rolling; 2] = [
    (
        "kitefest_tick_duration_rolling_seconds",
        "Tick wall time quantiles over the last 600 ticks or 10 s.",
        |m| &m.tick_wall,
    ),
    (
        "kitefest_tick_cpu_rolling_seconds",
        "Tick CPU time of the room thread, quantiles over the last 600 ticks or 10 s.",
        |m| &m.tick_cpu,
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
        for (name, help, get) in ROLLING {
            let mut family = encoder.encode_descriptor(name, help, None, MetricType::Gauge)?;
            for (room, m) in &rooms {
                for (gauge, q) in get(m).0.iter().zip(QUANTILE_LABELS) {
                    let labels = [("room", room.as_str()), ("quantile", q)];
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
