//! One scripted client: a pilot that sweeps its hand and reels in and out, or a spectator.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use kitefest_protocol::msg::Input;
use tokio::sync::watch;

use super::stats::BotStats;
use crate::client::{Client, Incoming, JoinParams};

/// Pilots send inputs at 20 Hz, like a browser sending on pointer moves.
const INPUT_PERIOD: Duration = Duration::from_millis(50);

/// The window all bots measure in, announced once every bot has joined (or failed to).
#[derive(Clone, Copy)]
pub struct Window {
    pub start: Instant,
    pub end: Instant,
}

/// The input of a pilot bot `t` seconds into its script: the hand sweeps sideways, the line
/// reels in and out slowly, and a tug every 3 s.
pub(crate) fn scripted_input(t: f64, phase: f64) -> Input {
    let sweep = (0.8 * t + phase).cos() as f32;
    Input {
        seq: 0,
        hand_target: None,
        hand_velocity: Some([0.0, 0.0, 1.5 * sweep]),
        reel_rate_m_s: (0.8 * (0.4 * t + phase).sin()) as f32,
        tug: if (t + phase) % 3.0 < 0.2 { 1.0 } else { 0.0 },
    }
}

/// Every this many bots one decodes every snapshot payload against its baseline (bot 0, 10,
/// ...); the others read only the snapshot messages (tick, keyframe flag, input echo, size),
/// so that a thousand bots leave the machine's cores to the server they load.
pub const DECODE_EVERY: usize = 10;

/// Joins, reports the join on `joined`, then runs until the window closes.
pub async fn run(
    index: usize,
    params: JoinParams,
    pilot: bool,
    joined: tokio::sync::mpsc::Sender<()>,
    mut window_rx: watch::Receiver<Option<Window>>,
) -> BotStats {
    let mut stats = BotStats::new(pilot);
    let mut client = match Client::join(&params).await {
        Ok(c) => c,
        Err(e) => {
            stats.refused = Some(format!("bot {index}: {e:#}"));
            let _ = joined.send(()).await;
            return stats;
        }
    };
    let _ = joined.send(()).await;
    client.decode_payloads = index.is_multiple_of(DECODE_EVERY);
    stats.decoded = client.decode_payloads;
    stats.ticks_per_snapshot =
        f64::from(client.welcome().tick_hz) / f64::from(client.welcome().snapshot_hz);
    let begun = Instant::now();
    let phase = index as f64 * 0.37;
    let mut window: Option<Window> = None;
    let mut inputs = tokio::time::interval(INPUT_PERIOD);
    // A task that was not scheduled for a while sends one input, not the backlog of ticks.
    inputs.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut pending: VecDeque<(u32, Instant)> = VecDeque::new();
    let mut last_snapshot: Option<Instant> = None;
    let mut bytes_at_start = 0u64;
    loop {
        let deadline = window.map(|w| w.end);
        tokio::select! {
            // The window opens when every bot has joined.
            changed = window_rx.changed(), if window.is_none() => {
                if changed.is_err() {
                    break;
                }
                window = *window_rx.borrow();
                bytes_at_start = client.bytes_received;
            }
            // The window closes.
            _ = sleep_until_opt(deadline) => break,
            // A pilot's next scripted input.
            _ = inputs.tick(), if pilot => {
                let input = scripted_input(begun.elapsed().as_secs_f64(), phase);
                match client.send_input(input).await {
                    Ok(seq) => {
                        if window.is_some() {
                            pending.push_back((seq, Instant::now()));
                        }
                    }
                    Err(e) => {
                        stats.errors.push(format!("bot {index}: sending input: {e:#}"));
                        break;
                    }
                }
            }
            // The next server message.
            msg = client.recv() => {
                let now = Instant::now();
                let measuring = window.is_some_and(|w| now >= w.start && now < w.end);
                match msg {
                    Ok(Incoming::Snapshot { tick, keyframe, ack_input }) => {
                        if measuring {
                            stats.snapshots += 1;
                            stats.first_tick.get_or_insert(tick);
                            stats.last_tick = Some(tick);
                            stats.keyframes += keyframe as u64;
                            if let Some(prev) = last_snapshot {
                                let us = (now - prev).as_micros() as u64;
                                let _ = stats.interval_us.record(us.max(1));
                            }
                            last_snapshot = Some(now);
                            if let Some(n) = client.decoder.latest_kite_count() {
                                stats.kites_max = stats.kites_max.max(n);
                            }
                        }
                        while pending.front().is_some_and(|(seq, _)| *seq <= ack_input) {
                            let (_, sent) = pending.pop_front().expect("checked");
                            let _ = stats.latency_us.record(((now - sent).as_micros() as u64).max(1));
                        }
                    }
                    Ok(Incoming::BadSnapshot { tick, error }) => {
                        stats.errors.push(format!("bot {index}: snapshot {tick}: {error}"));
                    }
                    Ok(Incoming::Error { code, message }) => {
                        stats.errors.push(format!("bot {index}: server error {code:?}: {message}"));
                    }
                    Ok(Incoming::Closed(reason)) => {
                        stats.errors.push(format!("bot {index}: {reason}"));
                        break;
                    }
                    Ok(Incoming::Events(_)) | Ok(Incoming::Pong { .. }) => {}
                    Err(e) => {
                        stats.errors.push(format!("bot {index}: {e:#}"));
                        break;
                    }
                }
            }
        }
    }
    stats.bytes = client.bytes_received - bytes_at_start;
    if window.is_none() {
        stats.bytes = 0;
    }
    client.close().await;
    stats
}

async fn sleep_until_opt(deadline: Option<Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d.into()).await,
        None => std::future::pending().await,
    }
}
