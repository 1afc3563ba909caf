//! `holdfast-sitl`: the simulator as a program.

use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use holdfast_core::config::toml_string;
use holdfast_sitl::config::{apply_overrides, SitlConfig};
use holdfast_sitl::Sitl;

/// An ArduPilot-Rover-style boat autopilot and vessel simulator speaking MAVLink.
#[derive(Parser, Debug)]
#[command(name = "holdfast-sitl", version)]
struct Args {
    /// TOML configuration (see config/sitl.toml); defaults apply to missing keys.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Simulated seconds per wall second; 0 = as fast as possible.
    #[arg(long)]
    speedup: Option<f64>,
    /// Seed of every random process.
    #[arg(long)]
    seed: Option<u64>,
    /// TCP server address (host:port, "" disables).
    #[arg(long)]
    tcp: Option<String>,
    /// UDP server address (host:port, "" disables).
    #[arg(long)]
    udp: Option<String>,
    /// Home as LAT,LON (degrees).
    #[arg(long, value_name = "LAT,LON")]
    home: Option<String>,
    /// Truth log CSV path.
    #[arg(long)]
    truth_log: Option<PathBuf>,
    /// DataFlash log (.bin) path, as ArduPilot's SITL writes.
    #[arg(long)]
    dataflash: Option<PathBuf>,
    /// Any config key: --set section.key=value (repeatable), e.g. --set environment.force_n=20.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    sets: Vec<String>,
    /// Print the effective configuration as TOML and exit.
    #[arg(long)]
    print_config: bool,
}

fn load(args: &Args) -> anyhow::Result<SitlConfig> {
    let text = match &args.config {
        Some(p) => {
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?
        }
        None => String::new(),
    };
    let mut sets = args.sets.clone();
    if let Some(s) = args.speedup {
        sets.push(format!("sim.speedup={s}"));
    }
    if let Some(s) = args.seed {
        sets.push(format!("sim.seed={s}"));
    }
    if let Some(t) = &args.tcp {
        sets.push(format!("links.tcp={}", toml_string(t)));
    }
    if let Some(u) = &args.udp {
        sets.push(format!("links.udp={}", toml_string(u)));
    }
    if let Some(p) = &args.truth_log {
        sets.push(format!(
            "sim.truth_log={}",
            toml_string(&p.display().to_string())
        ));
    }
    if let Some(p) = &args.dataflash {
        sets.push(format!(
            "sim.dataflash_log={}",
            toml_string(&p.display().to_string())
        ));
    }
    if let Some(h) = &args.home {
        let (lat, lon) = h.split_once(',').context("--home must be LAT,LON")?;
        let lat: f64 = lat.trim().parse().context("--home latitude")?;
        let lon: f64 = lon.trim().parse().context("--home longitude")?;
        sets.push(format!("sim.home_lat_deg={lat}"));
        sets.push(format!("sim.home_lon_deg={lon}"));
    }
    let where_ = args
        .config
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| "defaults".into());
    let merged =
        apply_overrides(&text, &sets).with_context(|| format!("configuration ({where_})"))?;
    SitlConfig::from_toml(&merged).with_context(|| format!("configuration ({where_})"))
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("holdfast-sitl: error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let config = load(&args)?;
    if args.print_config {
        print!("{}", toml::to_string(&config)?);
        return Ok(());
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let sitl = Sitl::spawn(config).await?;
        // Machine-readable line for scripts and tests that start the binary with port 0.
        println!(
            "holdfast-sitl ready tcp={} udp={}",
            sitl.tcp_addr().map(|a| a.to_string()).unwrap_or_default(),
            sitl.udp_addr().map(|a| a.to_string()).unwrap_or_default()
        );
        // SIGINT (ctrl-c) and SIGTERM (kill, systemd, CI) both stop the simulation cleanly:
        // the truth log is flushed to its last row before the process exits.
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .context("installing the SIGTERM handler")?;
        tokio::select! {
            r = tokio::signal::ctrl_c() => r.context("waiting for ctrl-c")?,
            _ = term.recv() => {}
        }
        tracing::info!("signal received, stopping");
        sitl.shutdown().await;
        anyhow::Ok(())
    })
}
