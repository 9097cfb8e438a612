//! `kitefest fuzz`: the seeded session fuzzer ([`kitefest_server::session_fuzz`]) for a while:
//! whole sessions of fuzzed frames through the connection's message handling and a room core,
//! every invariant checked after every step. The first broken invariant ends the run with its
//! seed, round and step.

use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct FuzzArgs {
    /// How long to run, minutes.
    #[arg(long, default_value_t = 1.0)]
    pub minutes: f64,
    /// The seed of the run (a failure names it, to replay it).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Steps of each fuzzed room before a new one is made.
    #[arg(long, default_value_t = 600)]
    pub steps: u64,
}

pub fn run(a: FuzzArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.minutes > 0.0 && a.minutes.is_finite(),
        "--minutes must be a positive number"
    );
    let t0 = Instant::now();
    let deadline = t0 + Duration::from_secs_f64(a.minutes * 60.0);
    let report = kitefest_server::session_fuzz::run(a.seed, u64::MAX, a.steps, Some(deadline))
        .map_err(|e| anyhow::anyhow!("invariant broken: {e}"))?;
    let s = t0.elapsed().as_secs_f64();
    println!(
        "session fuzz, seed {}, {s:.0} s: no invariant broken",
        a.seed
    );
    println!("{report}");
    println!(
        "{:.0} executions/s, {:.0} frames/s",
        report.executions as f64 / s,
        report.frames as f64 / s
    );
    Ok(())
}
