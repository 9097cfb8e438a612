//! `kitefest bench room [--scene S] [--clients N] [--pilots P] [--seconds T] [--json]`: a room's
//! tick as the server runs it, without sockets: a [`RoomCore`] with `N` clients on the server's
//! own send queues (`P` of them pilots steering and reeling, the others spectators), ticked at the
//! scene's rate as fast as it goes. Prints the room thread's CPU per tick (physics, inputs,
//! interest and the snapshot plan: what `kitefest_tick_cpu_rolling_seconds` reads on a server)
//! and, apart, the CPU of each snapshot's encoding (the encoder thread's share on a server), and
//! the bytes each client is sent. The clients' queues are emptied between ticks, outside the
//! timing. Thread CPU time, not wall time: on a shared machine it is the figure that speaks for
//! the code (`valgrind --tool=callgrind` gives a count independent of load).

use std::time::Duration;

use kitefest_protocol::msg::{Input, Role, View};
use kitefest_protocol::PROTOCOL_VERSION;
use kitefest_server::config::Limits;
use kitefest_server::fanout::{send_queue, QueueReceiver};
use kitefest_server::metrics::RoomMetrics;
use kitefest_server::room::{run_encode_job, JoinRequest, PilotPolicy, RoomCore, RoomSetup};
use kitefest_server::room_runner::{thread_cpu_time, ChannelLink};
use kitefest_server::sim::rng::unit_f32;
use serde_json::json;

use crate::sim_cmd::percentiles_ms;

#[derive(clap::Args)]
pub struct RoomArgs {
    #[arg(long, help = crate::scene_arg::HELP, default_value = "festival-200")]
    pub scene: std::path::PathBuf,
    /// Clients in the room (pilots included).
    #[arg(long, default_value_t = 1000)]
    pub clients: usize,
    /// Clients that fly a kite of their own; each steers its hand and reels, 30 inputs per second.
    #[arg(long, default_value_t = 64)]
    pub pilots: usize,
    /// Simulated seconds to time, after one second of warm-up.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Spectators send a camera view (protocol version 2's `view`), spread over the field, so
    /// the interest groups are as many as a real audience makes.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub views: bool,
    /// Threads stepping the physics, the room thread included (the server's festival setting: 1).
    #[arg(long, default_value_t = 1)]
    pub physics_threads: usize,
    /// Ticks per second of the room (the server's default).
    #[arg(long, default_value_t = 60.0)]
    pub tick_hz: f32,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

struct Pilot {
    player: u32,
    phase: f64,
    seq: u32,
}

pub fn run(a: RoomArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.seconds.is_finite() && a.seconds > 0.0,
        "--seconds must be positive"
    );
    anyhow::ensure!(
        a.pilots <= a.clients,
        "--pilots ({}) must not exceed --clients ({})",
        a.pilots,
        a.clients
    );
    let scene = crate::scene_arg::load(&a.scene)?;
    let limits = Limits {
        max_clients_per_room: a.clients.max(Limits::default().max_clients_per_room),
        ..Limits::default()
    };
    let setup = RoomSetup {
        name: scene.name.clone(),
        scene,
        policy: PilotPolicy::NewKite,
        server_kites: None,
        passcode: None,
        tick_hz: a.tick_hz,
        snapshot_hz: 30.0f32.min(a.tick_hz),
        limits: limits.clone(),
        rooms: Vec::new(),
        room_list: Vec::new(),
        physics_threads: a.physics_threads,
        close_when_idle: None,
    };
    // as the room thread does it: a pool of its own that includes this thread
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.physics_threads.max(1))
        .use_current_thread()
        .build()?;
    let metrics = std::sync::Arc::new(RoomMetrics::default());
    let mut room = RoomCore::new(setup, metrics.clone());
    room.encode_elsewhere(true);

    let mut queues: Vec<QueueReceiver> = Vec::with_capacity(a.clients);
    let mut pilots = Vec::new();
    let mut rng = 7u64;
    for i in 0..a.clients {
        let (frames, rx) = send_queue(limits.send_queue_frames);
        let player = i as u32 + 1;
        let role = if i < a.pilots {
            Role::Pilot
        } else {
            Role::Spectator
        };
        room.join(JoinRequest {
            player_id: player,
            version: PROTOCOL_VERSION,
            name: format!("bench {i}"),
            role,
            passcode: None,
            resume_token: None,
            color: None,
            link: ChannelLink { frames, kick: None },
        })
        .map_err(|r| anyhow::anyhow!("client {i} refused: {:?} {}", r.code, r.message))?;
        queues.push(rx);
        if role == Role::Pilot {
            pilots.push(Pilot {
                player,
                phase: i as f64 * 0.37,
                seq: 0,
            });
        } else if a.views {
            // eyes spread over a 200 m wide field, looking downwind and up
            let x = -20.0 + 10.0 * unit_f32(&mut rng);
            let z = -100.0 + 200.0 * unit_f32(&mut rng);
            room.view(
                player,
                View {
                    eye: [x, 1.7, z],
                    target: [x + 40.0, 25.0, z],
                    fov_deg: 60.0,
                },
            );
        }
    }

    let warmup_ticks = a.tick_hz.round() as u64;
    let ticks = (a.seconds * a.tick_hz as f64).round().max(1.0) as u64;
    let (mut tick_ns, mut encode_ns) = (Vec::new(), Vec::new());
    // the room thread's CPU of the ticks that stepped the world and of those that made a snapshot
    let (mut step_ticks_ns, mut snapshot_ticks_ns) = (Vec::new(), Vec::new());
    let mut bytes_per_client_snapshot = Vec::new();
    let mut sent_bytes = vec![0u64; a.clients];
    let mut snapshots = 0u64;
    for t in 0..warmup_ticks + ticks {
        // pilots: 30 inputs per second, the bots' script (the hand sweeping, the line reeling, a tug)
        if t % 2 == 0 {
            let time = t as f64 / a.tick_hz as f64;
            for p in &mut pilots {
                p.seq += 1;
                let input = Input {
                    seq: p.seq,
                    ..crate::bots::bot::scripted_input(time, p.phase)
                };
                room.input(p.player, input);
            }
        }
        let c0 = thread_cpu_time();
        let snapshot = pool.install(|| room.tick());
        let c1 = thread_cpu_time();
        let job = room.take_encode_job();
        let c2 = thread_cpu_time();
        if let Some(job) = job {
            run_encode_job(job, &metrics);
        }
        let c3 = thread_cpu_time();
        let timed = t >= warmup_ticks;
        if timed {
            let t_ns = ns(c1.saturating_sub(c0) + c2.saturating_sub(c1));
            tick_ns.push(t_ns);
            if room.last_tick_stepped() {
                step_ticks_ns.push(t_ns);
            }
            if snapshot {
                snapshot_ticks_ns.push(t_ns);
            }
            if snapshot {
                encode_ns.push(ns(c3.saturating_sub(c2)));
                snapshots += 1;
            }
        }
        for (rx, sent) in queues.iter_mut().zip(&mut sent_bytes) {
            while let Some(f) = rx.try_recv() {
                if let (true, Some(b)) = (timed, f.now()) {
                    *sent += b.len() as u64;
                }
            }
        }
    }
    if snapshots > 0 {
        bytes_per_client_snapshot.extend(sent_bytes.iter().map(|b| *b / snapshots));
    }
    bytes_per_client_snapshot.sort_unstable();
    let mean_ms = |v: &[u64]| v.iter().sum::<u64>() as f64 / v.len().max(1) as f64 / 1e6;
    let (tick_mean, enc_mean) = (mean_ms(&tick_ns), mean_ms(&encode_ns));
    let tick_max = tick_ns.iter().copied().max().unwrap_or(0) as f64 / 1e6;
    let (tick_p50, tick_p99) = percentiles_ms(&mut tick_ns);
    let (enc_p50, enc_p99) = percentiles_ms(&mut encode_ns);
    let (step_n, snap_n) = (step_ticks_ns.len(), snapshot_ticks_ns.len());
    let (step_p50, step_p99) = percentiles_ms(&mut step_ticks_ns);
    let (snap_p50, snap_p99) = percentiles_ms(&mut snapshot_ticks_ns);
    let median_bytes = bytes_per_client_snapshot
        .get(bytes_per_client_snapshot.len() / 2)
        .copied()
        .unwrap_or(0);
    let max_bytes = bytes_per_client_snapshot.last().copied().unwrap_or(0);
    let kbit = |b: u64| b as f64 * 8.0 * 30.0f64.min(a.tick_hz as f64) / 1000.0;
    if a.json {
        println!(
            "{}",
            json!({
                "scene": a.scene.display().to_string(),
                "clients": a.clients,
                "pilots": a.pilots,
                "physics_threads": a.physics_threads,
                "ticks": ticks,
                "snapshots": snapshots,
                "tick_cpu_ms": {"mean": tick_mean, "p50": tick_p50, "p99": tick_p99, "max": tick_max},
                "encode_cpu_ms": {"mean": enc_mean, "p50": enc_p50, "p99": enc_p99},
                "stepping_tick_cpu_ms": {"ticks": step_n, "p50": step_p50, "p99": step_p99},
                "snapshot_tick_cpu_ms": {"ticks": snap_n, "p50": snap_p50, "p99": snap_p99},
                "bytes_per_client_snapshot": {"median": median_bytes, "max": max_bytes},
            })
        );
    } else {
        println!(
            "room {}: {} clients ({} pilots, views {}), {} physics threads, {ticks} ticks, {snapshots} snapshots",
            a.scene.display(),
            a.clients,
            a.pilots,
            a.views,
            a.physics_threads
        );
        println!("room thread CPU per tick   mean {tick_mean:.3} ms   p50 {tick_p50:.3} ms   p99 {tick_p99:.3} ms   max {tick_max:.3} ms");
        println!("  ticks that stepped      {step_n} ticks   p50 {step_p50:.3} ms   p99 {step_p99:.3} ms");
        println!("  ticks with a snapshot   {snap_n} ticks   p50 {snap_p50:.3} ms   p99 {snap_p99:.3} ms");
        println!("encoding CPU per snapshot  mean {enc_mean:.3} ms   p50 {enc_p50:.3} ms   p99 {enc_p99:.3} ms   (the encoder thread's on a server)");
        println!(
            "sent per client            median {median_bytes} B per snapshot ({:.1} kbit/s)   max {max_bytes} B ({:.1} kbit/s)",
            kbit(median_bytes),
            kbit(max_bytes)
        );
    }
    Ok(())
}

fn ns(d: Duration) -> u64 {
    d.as_nanos() as u64
}
