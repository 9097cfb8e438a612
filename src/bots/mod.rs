//! `kitefest bots`: scripted pilots and spectators load a server on this machine, then a table
//! of what they received (snapshot rate and interval, bandwidth, input-to-effect latency).
//!
//! All bots join first; then every bot measures over the same window of `--seconds`.

pub(crate) mod bot;
mod server_metrics;
mod soak;
mod stats;
mod target;

use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use kitefest_protocol::msg::Role;
use tokio::sync::{mpsc, watch};

use crate::client::JoinParams;

#[derive(clap::Args)]
pub struct BotsArgs {
    /// WebSocket URL of the server; loopback hosts only.
    #[arg(long, default_value = "ws://127.0.0.1:8080/ws")]
    pub url: String,
    /// Room to join (festival, thesis-single, ...; the server's welcome lists them).
    #[arg(long, default_value = "festival")]
    pub room: String,
    /// Number of clients.
    #[arg(long, default_value_t = 8)]
    pub count: usize,
    /// Length of the measurement window, seconds (after every bot has joined).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// How many of the clients are pilots (the rest are spectators); default: all, up to 16.
    #[arg(long)]
    pub pilots: Option<usize>,
    /// Passcode of a room that has one (the server's --passcode ROOM=CODE).
    #[arg(long)]
    pub passcode: Option<String>,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Instead of a measurement window: a soak of this many minutes with churn (clients join,
    /// leave, abort and resume), with the server's memory, tick p99 and drops per minute.
    #[arg(long, value_name = "MINUTES")]
    pub soak: Option<f64>,
    /// Threads the bots run on (all bots are tasks of one runtime); 1 leaves the other cores
    /// of a small machine to the server under test.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

/// Clients joining at once are spread over this long, so a large run does not arrive as one
/// burst of handshakes.
const JOIN_SPREAD: Duration = Duration::from_millis(1000);

pub fn run(a: BotsArgs) -> anyhow::Result<()> {
    target::check_loopback(&a.url)?;
    if a.count == 0 {
        bail!("--count must be at least 1");
    }
    if !(a.seconds > 0.0 && a.seconds.is_finite()) {
        bail!("--seconds must be a positive number of seconds");
    }
    let pilots = a.pilots.unwrap_or(a.count.min(16));
    if pilots > a.count {
        bail!("--pilots {pilots} exceeds --count {}", a.count);
    }
    if a.threads == 0 {
        bail!("--threads must be at least 1");
    }
    let runtime = match a.threads {
        1 => tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build(),
        n => tokio::runtime::Builder::new_multi_thread()
            .worker_threads(n)
            .enable_all()
            .build(),
    }
    .context("starting the async runtime")?;
    if let Some(minutes) = a.soak {
        if !(minutes > 0.0 && minutes.is_finite()) {
            bail!("--soak must be a positive number of minutes");
        }
        return runtime.block_on(soak::run(
            &a.url,
            &a.room,
            a.passcode.clone(),
            a.count,
            pilots,
            minutes,
        ));
    }
    let summary = runtime.block_on(run_bots(&a, pilots))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{summary}");
    }
    Ok(())
}

async fn run_bots(a: &BotsArgs, pilots: usize) -> anyhow::Result<stats::Summary> {
    let (joined_tx, mut joined_rx) = mpsc::channel(a.count);
    let (window_tx, window_rx) = watch::channel(None);
    let mut tasks = Vec::with_capacity(a.count);
    for i in 0..a.count {
        let pilot = i < pilots;
        let params = JoinParams {
            url: a.url.clone(),
            room: a.room.clone(),
            name: format!("{}{i}", if pilot { "bot" } else { "watcher" }),
            role: if pilot { Role::Pilot } else { Role::Spectator },
            passcode: a.passcode.clone(),
            resume_token: None,
        };
        let delay = JOIN_SPREAD.mul_f64(i as f64 / a.count as f64);
        let (joined, window) = (joined_tx.clone(), window_rx.clone());
        tasks.push(tokio::spawn(async move {
            tokio::time::sleep(delay).await;
            bot::run(i, params, pilot, joined, window).await
        }));
    }
    drop(joined_tx);
    let mut n_joined = 0;
    while n_joined < a.count && joined_rx.recv().await.is_some() {
        n_joined += 1;
    }
    let start = Instant::now();
    let end = start + Duration::from_secs_f64(a.seconds);
    let _ = window_tx.send(Some(bot::Window { start, end }));
    // Read the server's figures while the load is still on.
    tokio::time::sleep_until((end - Duration::from_millis(100)).into()).await;
    let server = server_metrics::scrape(&a.url, &a.room).await;
    let mut all = Vec::with_capacity(a.count);
    for t in tasks {
        all.push(t.await.context("a bot task panicked")?);
    }
    if all.iter().all(|b| b.snapshots == 0) {
        let why = all
            .iter()
            .find_map(|b| b.refused.as_ref().or(b.errors.first()))
            .map_or("no error reported", |s| s.as_str());
        bail!("no bot received anything: {why}");
    }
    Ok(stats::summarize(&a.url, a.seconds, &all, server))
}
