//! `kitefest bench ...`: speed, accuracy and stability experiments, one file each.
//! Each experiment prints its figures (JSON with `--json`); `kitefest chart` runs them all.

use clap::{Args, Subcommand};

pub mod aero_exp;
pub mod chart;
pub mod flight_exp;
pub mod line_exp;
pub mod plot;
pub mod room;
pub mod sph_block;
pub mod sph_stability;
pub mod step;

#[derive(Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub which: BenchCmd,
}

#[derive(Subcommand)]
pub enum BenchCmd {
    /// Steps per second and ms per step of a scene.
    Step(step::StepArgs),
    /// A room's tick with N clients on the server's send queues, no sockets: room-thread and
    /// encoding CPU per tick, bytes per client.
    Room(room::RoomArgs),
    /// A dense block of SPH fluid at rest in a box of Akinci wall particles.
    SphBlock(sph_block::SphBlockArgs),
    /// One line experiment: a method against the catenary, the chain's mode or a hanging load.
    Line(line_exp::LineArgs),
    /// A flat plate held still in a uniform wind: CL and CD from the table or the SPH wind.
    Aero(aero_exp::AeroArgs),
    /// A scene's kite in a steady wind against the quasi-static prediction.
    Flight(flight_exp::FlightArgs),
    /// Where the WCSPH wind blows up against the Courant numbers, and how sub-steps move it.
    SphStability(sph_stability::SphStabilityArgs),
}

pub fn run(a: BenchArgs) -> anyhow::Result<()> {
    match a.which {
        BenchCmd::Step(a) => step::run(a),
        BenchCmd::Room(a) => room::run(a),
        BenchCmd::SphBlock(a) => sph_block::run(a),
        BenchCmd::Line(a) => line_exp::run(a),
        BenchCmd::Aero(a) => aero_exp::run(a),
        BenchCmd::Flight(a) => flight_exp::run(a),
        BenchCmd::SphStability(a) => sph_stability::run(a),
    }
}
