//! The room thread: runs a [`RoomCore`] at its fixed rate on an OS thread of its own, fed by
//! commands from the connection tasks over a channel. The physics never runs on the async
//! workers and nothing is locked around it: the thread owns the world outright.

use std::sync::Arc;
use std::time::{Duration, Instant};

use kitefest_protocol::msg::{ErrorCode, Input, Welcome};
use kitefest_protocol::{PlayerId, Tick};
use tokio::sync::{mpsc, oneshot};

use crate::fanout::{EncodeJob, Frame, QueueError, QueueSender};
use crate::metrics::RoomMetrics;
use crate::room::{
    run_encode_job, ClientLink, JoinRequest, LinkError, Refusal, RemoteSink, RoomCore, RoomSetup,
};

/// The most ticks run back to back to catch up after the thread waited for a core (half a
/// second at 60 Hz; a tick costs well under a millisecond of CPU in the festival); beyond that
/// the room resyncs, and simulated time lags wall time rather than spiralling.
const MAX_CATCH_UP_TICKS: u32 = 30;

/// Fixed-rate schedule, sans-IO: fed with the time elapsed since the start, it says how many
/// ticks are due and how long to sleep.
#[derive(Debug, Clone)]
pub struct Pacer {
    period: Duration,
    /// Start time of the next tick, relative to the start.
    next: Duration,
}

impl Pacer {
    pub fn new(period: Duration) -> Self {
        Pacer {
            period,
            next: Duration::ZERO,
        }
    }

    /// Ticks due at `elapsed` (at most [`MAX_CATCH_UP_TICKS`]); the second value is true when
    /// the schedule had fallen further behind and was reset.
    pub fn due(&mut self, elapsed: Duration) -> (u32, bool) {
        let mut n = 0;
        while self.next <= elapsed && n < MAX_CATCH_UP_TICKS {
            self.next += self.period;
            n += 1;
        }
        let late = self.next <= elapsed;
        if late {
            self.next = elapsed + self.period;
        }
        (n, late)
    }

    /// Time to sleep at `elapsed` before the next tick is due.
    pub fn until_next(&self, elapsed: Duration) -> Duration {
        self.next.saturating_sub(elapsed)
    }
}

/// What a connection sends its room.
pub enum RoomCmd {
    Join {
        req: JoinRequest<ChannelLink>,
        reply: oneshot::Sender<Result<Welcome, Refusal>>,
    },
    Input {
        player: PlayerId,
        input: Input,
    },
    Ack {
        player: PlayerId,
        tick: Tick,
    },
    View {
        player: PlayerId,
        view: kitefest_protocol::msg::View,
    },
    /// The client said goodbye (a close frame with code 1000 or none): it leaves at once.
    Leave {
        player: PlayerId,
    },
    /// The connection ended otherwise: a pilot's session is held for a resume.
    Disconnect {
        player: PlayerId,
    },
}

/// Why the room closes a connection on its own.
#[derive(Debug, Clone)]
pub struct Kick {
    pub code: ErrorCode,
    pub reason: String,
}

/// A connection's bounded send queue as the room sees it.
pub struct ChannelLink {
    pub frames: QueueSender,
    pub kick: Option<oneshot::Sender<Kick>>,
}

fn link_error(e: QueueError) -> LinkError {
    match e {
        QueueError::Full => LinkError::Full,
        QueueError::Closed => LinkError::Closed,
    }
}

impl ClientLink for ChannelLink {
    fn free_slots(&self) -> usize {
        self.frames.capacity()
    }
    fn try_send(&mut self, frame: Frame) -> Result<(), LinkError> {
        self.frames.try_send(frame).map_err(link_error)
    }
    fn try_send_keeping(&mut self, frame: Frame, keep: usize) -> Result<usize, LinkError> {
        self.frames
            .try_send_keeping(frame, keep)
            .map_err(link_error)
    }
    fn kick(&mut self, code: ErrorCode, reason: String) {
        if let Some(k) = self.kick.take() {
            let _ = k.send(Kick { code, reason });
        }
    }
}

/// A running room: its command channel, metrics and thread.
pub struct RoomHandle {
    pub name: String,
    /// The room runs SPH wind (it counts towards `max_sph_rooms`).
    pub sph_wind: bool,
    pub commands: mpsc::Sender<RoomCmd>,
    pub metrics: Arc<RoomMetrics>,
    thread: std::sync::Mutex<Option<std::thread::JoinHandle<()>>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
}

/// Commands queued to a room at most; a connection waits (its own inbound rate is limited).
const COMMAND_QUEUE: usize = 4096;

impl RoomHandle {
    /// Builds the room on a new thread and starts ticking it every `period`.
    pub fn spawn(
        setup: RoomSetup,
        period: Duration,
        sph_wind: bool,
    ) -> std::io::Result<Arc<RoomHandle>> {
        Self::spawn_with(setup, period, sph_wind, None)
    }

    /// As [`RoomHandle::spawn`]; with a `remote` sink the room's state and events go there
    /// (its clients are on edge processes, [`RoomCore::set_remote`]).
    pub fn spawn_with(
        setup: RoomSetup,
        period: Duration,
        sph_wind: bool,
        remote: Option<Box<dyn RemoteSink>>,
    ) -> std::io::Result<Arc<RoomHandle>> {
        let metrics = Arc::new(RoomMetrics::default());
        let (tx, rx) = mpsc::channel(COMMAND_QUEUE);
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let name = setup.name.clone();
        let (m, s) = (metrics.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name(format!("room {name}"))
            .spawn(move || room_loop(setup, period, rx, m, s, remote))?;
        Ok(Arc::new(RoomHandle {
            name,
            sph_wind,
            commands: tx,
            metrics,
            thread: std::sync::Mutex::new(Some(thread)),
            stop,
        }))
    }

    /// A handle whose commands are served by a task of the caller's (an edge process's mirror
    /// of a room hosted elsewhere, [`crate::cluster`]); `stop` sets `stop`.
    pub fn detached(
        name: String,
        commands: mpsc::Sender<RoomCmd>,
        metrics: Arc<RoomMetrics>,
        stop: Arc<std::sync::atomic::AtomicBool>,
    ) -> Arc<RoomHandle> {
        Arc::new(RoomHandle {
            name,
            sph_wind: false,
            commands,
            metrics,
            thread: std::sync::Mutex::new(None),
            stop,
        })
    }

    /// True while the room thread runs (a panic in the physics ends it).
    pub fn is_running(&self) -> bool {
        !self.commands.is_closed()
    }

    /// Stops the thread and waits for it.
    pub fn stop(&self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.lock().expect("room thread handle").take() {
            let _ = t.join();
        }
    }
}

fn room_loop(
    setup: RoomSetup,
    period: Duration,
    mut rx: mpsc::Receiver<RoomCmd>,
    metrics: Arc<RoomMetrics>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    remote: Option<Box<dyn RemoteSink>>,
) {
    // The room's own pool includes this thread, so that a one-thread pool steps here directly.
    let pool = match setup.physics_threads {
        0 => None,
        n => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .use_current_thread()
            .thread_name(|i| format!("room physics {i}"))
            .build()
            .map_err(|e| tracing::warn!("room pool not built, using the shared one: {e}"))
            .ok(),
    };
    let close_when_idle = setup.close_when_idle;
    let encoder = Encoder::spawn(&setup.name, metrics.clone());
    let mut room: RoomCore<ChannelLink> = RoomCore::new(setup, metrics.clone());
    room.encode_elsewhere(encoder.is_some());
    if let Some(sink) = remote {
        room.set_remote(sink);
    }
    let mut pacer = Pacer::new(period);
    let start = Instant::now();
    let mut idle_since = Some(start);
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        drain_commands(&mut room, &mut rx);
        if room.client_count() > 0 {
            idle_since = None;
        } else {
            let since = *idle_since.get_or_insert_with(Instant::now);
            if close_when_idle.is_some_and(|limit| since.elapsed() >= limit) {
                // A hello still queued finds its reply dropped and reopens the room.
                rx.close();
                break;
            }
        }
        let (due, late) = pacer.due(start.elapsed());
        if late {
            metrics.ticks_late.inc();
        }
        for i in 0..due {
            // Joins and inputs are taken between catch-up ticks too: a slow (SPH) room may
            // run many ticks in a row.
            if i > 0 {
                drain_commands(&mut room, &mut rx);
            }
            let (t0, c0) = (Instant::now(), thread_cpu_time());
            match &pool {
                Some(pool) => pool.install(|| room.tick()),
                None => room.tick(),
            };
            metrics.record_tick(t0.elapsed(), thread_cpu_time().saturating_sub(c0));
            if let Some(job) = room.take_encode_job() {
                match &encoder {
                    Some(e) => e.send(job, &metrics),
                    None => {
                        run_encode_job(job, &metrics);
                    }
                }
            }
        }
        std::thread::sleep(pacer.until_next(start.elapsed()));
    }
    tracing::info!(
        room = room.name(),
        ticks = room.tick_count(),
        "room stopped"
    );
}

/// Snapshot encodings a room's encoder thread may have waiting; beyond them the room thread
/// waits for it (the encoder fell behind: the room slows down rather than queue without
/// bound; it cannot encode a tick itself, as each job refreshes the interest groups from the
/// one before, in tick order).
const ENCODE_QUEUE: usize = 2;

/// A room's encoder thread: runs each snapshot tick's [`EncodeJob`], so the room thread only
/// plans the frames and the connections wait for their bytes ([`crate::fanout`]). It ends
/// when the room drops it.
struct Encoder {
    jobs: std::sync::mpsc::SyncSender<EncodeJob>,
}

impl Encoder {
    /// `None` if no thread could be made: the room then encodes on its own thread.
    fn spawn(room: &str, metrics: Arc<RoomMetrics>) -> Option<Encoder> {
        let (jobs, rx) = std::sync::mpsc::sync_channel::<EncodeJob>(ENCODE_QUEUE);
        std::thread::Builder::new()
            .name(format!("room {room} encoder"))
            .spawn(move || {
                for job in rx {
                    run_encode_job(job, &metrics);
                }
            })
            .map_err(|e| tracing::warn!(room, "no encoder thread, encoding inline: {e}"))
            .ok()?;
        Some(Encoder { jobs })
    }

    fn send(&self, job: EncodeJob, metrics: &RoomMetrics) {
        use std::sync::mpsc::TrySendError;
        let job = match self.jobs.try_send(job) {
            Ok(()) => return,
            Err(TrySendError::Full(job)) => {
                metrics.encoder_waits.inc();
                match self.jobs.send(job) {
                    Ok(()) => return,
                    Err(e) => e.0,
                }
            }
            Err(TrySendError::Disconnected(job)) => job,
        };
        // the encoder thread is gone (it panicked): every job it took has run or been dropped
        run_encode_job(job, metrics);
    }
}

/// CPU time this thread has used (zero where the clock is not available).
pub fn thread_cpu_time() -> Duration {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes only into the timespec we pass.
        if unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0 {
            return Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32);
        }
    }
    Duration::ZERO
}

/// Applies every queued command, so that inputs apply at the next tick.
fn drain_commands(room: &mut RoomCore<ChannelLink>, rx: &mut mpsc::Receiver<RoomCmd>) {
    while let Ok(cmd) = rx.try_recv() {
        match cmd {
            RoomCmd::Join { req, reply } => {
                let player = req.player_id;
                let joined = room.join(req);
                let ok = joined.is_ok();
                // The connection may have gone while waiting; then forget the client again.
                if reply.send(joined).is_err() && ok {
                    room.disconnect(player);
                }
            }
            RoomCmd::Input { player, input } => room.input(player, input),
            RoomCmd::Ack { player, tick } => room.ack(player, tick),
            RoomCmd::View { player, view } => room.view(player, view),
            RoomCmd::Leave { player } => room.leave(player),
            RoomCmd::Disconnect { player } => room.disconnect(player),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fanout::send_queue;
    use kitefest_protocol::codec::decode_server;
    use kitefest_protocol::msg::{Role, ServerMsg};

    /// A room whose encoder thread is [`ENCODE_QUEUE`] jobs behind waits for it, counted once
    /// in `encoder_waits`, and goes on when the encoder takes a job; the jobs run in tick order
    /// and every snapshot reaches the client, in that order.
    #[test]
    fn a_room_waits_for_an_encoder_that_is_behind_and_keeps_the_tick_order() {
        let metrics = Arc::new(RoomMetrics::default());
        let mut room: RoomCore<ChannelLink> =
            RoomCore::new(crate::room_tests::setup(2, None), metrics.clone());
        room.encode_elsewhere(true);
        let (frames, mut client) = send_queue(64);
        room.join(JoinRequest {
            player_id: 1,
            version: kitefest_protocol::PROTOCOL_VERSION,
            name: "watcher".into(),
            role: Role::Spectator,
            passcode: None,
            resume_token: None,
            color: None,
            link: ChannelLink { frames, kick: None },
        })
        .expect("joined");
        // an encoder whose thread takes no job until the test says so
        let (jobs, taken) = std::sync::mpsc::sync_channel::<EncodeJob>(ENCODE_QUEUE);
        let encoder = Encoder { jobs };
        let mut made = Vec::new();
        while made.len() < ENCODE_QUEUE {
            room.tick();
            if let Some(job) = room.take_encode_job() {
                made.push(job.tick());
                encoder.send(job, &metrics);
            }
        }
        assert_eq!(metrics.encoder_waits.get(), 0, "a queue with room: no wait");
        let job = loop {
            room.tick();
            if let Some(job) = room.take_encode_job() {
                break job;
            }
        };
        made.push(job.tick());
        let m = metrics.clone();
        let room_thread = std::thread::spawn(move || encoder.send(job, &m));
        // the room thread is blocked until a job is taken (waiting for an event, not a rate)
        let t0 = Instant::now();
        while metrics.encoder_waits.get() == 0 && t0.elapsed() < Duration::from_secs(60) {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(
            metrics.encoder_waits.get(),
            1,
            "the full queue counts one wait"
        );
        std::thread::sleep(Duration::from_millis(50));
        assert!(!room_thread.is_finished(), "the room waits for its encoder");
        let mut ran = Vec::new();
        for _ in 0..made.len() {
            let job = taken.recv().expect("a job");
            ran.push(job.tick());
            run_encode_job(job, &metrics);
        }
        room_thread.join().expect("the room thread went on");
        assert_eq!(ran, made, "jobs run in tick order");
        assert!(made.windows(2).all(|w| w[0] < w[1]), "ticks {made:?}");
        let mut seen = Vec::new();
        while let Some(frame) = client.try_recv() {
            if let ServerMsg::Snapshot(s) =
                decode_server(&frame.now().expect("bytes filled")).expect("decodes")
            {
                seen.push(s.tick);
            }
        }
        assert_eq!(seen, made, "every snapshot reached the client, in order");
        assert_eq!(metrics.encoder_waits.get(), 1);
    }
}
