//! The `holdfast` command line: `run` (the companion), `simulate`, `lqr`, `demo`.

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "holdfast",
    version,
    about = "Dynamic positioning for underactuated boats over MAVLink"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the companion against an autopilot (holds position and heading when HOLD is pressed).
    Run(holdfast::companion::cli::RunArgs),
    /// Read the autopilot's safety parameters and say whether holdfast would hold on it.
    Check(holdfast::companion::cli::CheckArgs),
    /// Run a scenario offline with the paper's controller and write a CSV and plots.
    Simulate(holdfast::simulate::SimulateArgs),
    /// Drive a guided manoeuvre (--run), record it and fit the vessel model (eq 7-8).
    Identify(holdfast::identify::run::GuidedArgs),
    /// Print the LQR gain of a configuration.
    Lqr(holdfast::simulate::LqrArgs),
    /// SITL + companion + a scripted operator pressing HOLD; writes a trajectory plot.
    #[cfg(feature = "sim")]
    Demo(holdfast::demo::DemoArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    // The demo prints a progress line and a summary; its logs are there with RUST_LOG.
    #[cfg(feature = "sim")]
    let quiet = matches!(cli.command, Command::Demo(_) | Command::Check(_));
    #[cfg(not(feature = "sim"))]
    let quiet = matches!(cli.command, Command::Check(_));
    holdfast::logging::init(if quiet { "warn" } else { "info" });
    match cli.command {
        Command::Run(a) => holdfast::companion::cli::run(a),
        Command::Check(a) => holdfast::companion::cli::check(a),
        Command::Simulate(a) => holdfast::simulate::run(a),
        Command::Lqr(a) => holdfast::simulate::lqr(a),
        Command::Identify(a) => holdfast::identify::run::run(a),
        #[cfg(feature = "sim")]
        Command::Demo(a) => holdfast::demo::run(a),
    }
}
