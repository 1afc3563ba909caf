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
    /// Fit the vessel model (eq 7-8) from a log of the boat being driven (--log), or drive a
    /// guided manoeuvre, record it and fit (--run); writes [vessel].
    Identify(holdfast::identify::run::IdentifyArgs),
    /// Print the LQR gain of a configuration.
    Lqr(holdfast::simulate::LqrArgs),
    /// The region of convergence (Figure 2), the contraction check (eq 16) and the manifold
    /// (Figure 3) of a configuration, as CSV and PNG.
    #[cfg(feature = "maps")]
    Maps(holdfast::maps::MapsArgs),
    /// SITL + companion + a scripted operator pressing HOLD; writes a trajectory plot.
    #[cfg(feature = "sim")]
    Demo(holdfast::demo::DemoArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    // The demo and maps print progress and a summary; their logs are there with RUST_LOG.
    let quiet = matches!(cli.command, Command::Check(_));
    #[cfg(feature = "sim")]
    let quiet = quiet || matches!(cli.command, Command::Demo(_));
    #[cfg(feature = "maps")]
    let quiet = quiet || matches!(cli.command, Command::Maps(_));
    holdfast::logging::init(if quiet { "warn" } else { "info" });
    match cli.command {
        Command::Run(a) => holdfast::companion::cli::run(a),
        Command::Check(a) => holdfast::companion::cli::check(a),
        Command::Simulate(a) => holdfast::simulate::run(a),
        Command::Lqr(a) => holdfast::simulate::lqr(a),
        #[cfg(feature = "maps")]
        Command::Maps(a) => holdfast::maps::run(a),
        Command::Identify(a) => holdfast::identify::run::run(a),
        #[cfg(feature = "sim")]
        Command::Demo(a) => holdfast::demo::run(a),
    }
}
