//! `kitefest`: the festival server and its command-line clients and experiments.
//! This file only dispatches; each subcommand lives in its own module.

use clap::{Parser, Subcommand};

mod bench;
mod bots;
mod client;
mod fly;
mod fuzz_cmd;
mod serve;
mod sim_cmd;

#[derive(Parser)]
#[command(
    name = "kitefest",
    version,
    about = "Kite-flight simulator: server, clients, experiments"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run the server with the default festival (the default command).
    Serve(serve::ServeArgs),
    /// Fly a kite from the terminal against a running server.
    Fly(fly::FlyArgs),
    /// Run load-test pilots and spectators against a server on this machine.
    Bots(bots::BotsArgs),
    /// Fuzz whole sessions through the connection's message handling and a room.
    Fuzz(fuzz_cmd::FuzzArgs),
    /// Run a scene headless and print a summary.
    Sim(sim_cmd::SimArgs),
    /// Speed, accuracy and stability experiments.
    Bench(bench::BenchArgs),
    /// Run every experiment and write charts and docs/RESULTS.md.
    Chart(bench::chart::ChartArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli
        .command
        .unwrap_or(Command::Serve(serve::ServeArgs::default()))
    {
        Command::Serve(a) => serve::run(a),
        Command::Fly(a) => fly::run(a),
        Command::Bots(a) => bots::run(a),
        Command::Fuzz(a) => fuzz_cmd::run(a),
        Command::Sim(a) => sim_cmd::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Chart(a) => bench::chart::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
