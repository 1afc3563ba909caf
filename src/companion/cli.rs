//! `holdfast run`: load the configuration, apply the flags, run until Ctrl-C or SIGTERM.

use std::path::PathBuf;

use anyhow::Context;

use holdfast_core::config::toml_string;

use super::config::{CompanionConfig, SHIPPED_TOML};

#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Configuration file; without it, the shipped config/holdfast.toml (embedded in the binary).
    #[arg(long, short)]
    pub config: Option<PathBuf>,
    /// Any config key: --set section.key=value (repeatable), e.g. --set engage.stale_limit_s=1.
    /// Applied before the specific flags below.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub sets: Vec<String>,
    /// MAVLink address: tcpout:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT, serial:DEV:BAUD.
    #[arg(long)]
    pub address: Option<String>,
    /// holdfast's system id; must equal the autopilot's SYSID_MYGCS.
    #[arg(long)]
    pub sysid: Option<u8>,
    /// The autopilot's system id (0 = the first heard).
    #[arg(long)]
    pub target_sysid: Option<u8>,
    /// The mode holdfast drives the boat in (Rover MANUAL = 0).
    #[arg(long)]
    pub takeover_mode: Option<u32>,
    /// Telemetry older than this (s) makes holdfast let go.
    #[arg(long)]
    pub stale_limit: Option<f64>,
    /// Controller rate (Hz).
    #[arg(long)]
    pub control_rate: Option<f64>,
    /// Write a CSV flight log here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

impl RunArgs {
    /// `--set` and then the specific flags, as `section.key=value` overrides.
    pub fn overrides(&self) -> Vec<String> {
        let mut sets = self.sets.clone();
        if let Some(a) = &self.address {
            sets.push(format!("link.address={}", toml_string(a)));
        }
        if let Some(s) = self.sysid {
            sets.push(format!("link.sysid={s}"));
        }
        if let Some(s) = self.target_sysid {
            sets.push(format!("link.target_sysid={s}"));
        }
        if let Some(m) = self.takeover_mode {
            sets.push(format!("engage.takeover_mode={m}"));
        }
        if let Some(s) = self.stale_limit {
            sets.push(format!("engage.stale_limit_s={s:?}"));
        }
        if let Some(r) = self.control_rate {
            sets.push(format!("engage.control_rate_hz={r:?}"));
        }
        if let Some(p) = &self.csv {
            sets.push(format!("log.csv={}", toml_string(&p.display().to_string())));
        }
        sets
    }

    /// The configuration: the file (or the shipped one) with the overrides applied, parsed
    /// and validated once by [`CompanionConfig::from_toml_with_overrides`].
    pub fn config(&self) -> anyhow::Result<CompanionConfig> {
        let sets = self.overrides();
        match &self.config {
            Some(p) => CompanionConfig::load_with_overrides(p, &sets),
            None => CompanionConfig::from_toml_with_overrides(SHIPPED_TOML, &sets)
                .context("embedded config/holdfast.toml"),
        }
    }
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let cfg = args.config()?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        tracing::info!("holdfast run: {}", cfg.link.address);
        // A guided identification run (MAV_CMD_USER_2) is fitted off the control loop.
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
        let fit_cfg = cfg.clone();
        tokio::spawn(async move {
            while let Some(r) = rx.recv().await {
                let cfg = fit_cfg.clone();
                let out = cfg.identify.out.clone();
                let fit = move || crate::identify::run::fit_and_write(&r, &cfg, &out);
                match tokio::task::spawn_blocking(fit).await {
                    Ok(Ok(text)) => tracing::info!("identify: {text}"),
                    Ok(Err(e)) => tracing::warn!("identify: {e:#}"),
                    Err(e) => tracing::warn!("identify: the fit panicked: {e}"),
                }
            }
        });
        let c = super::Companion::new(cfg)?;
        super::shell::run(c, shutdown_signal(), None, Some(tx)).await
    })
}

/// `holdfast check`: the same configuration flags as `run`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// Give up after this many seconds without an autopilot.
    #[arg(long, default_value_t = 15.0)]
    pub timeout: f64,
}

/// Connect, read the autopilot's safety parameters, print one line per parameter (value, ok /
/// warn / refuse, why) and fail when holdfast would refuse to hold.
pub fn check(args: CheckArgs) -> anyhow::Result<()> {
    let cfg = args.run.config()?;
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        anyhow::bail!("--timeout must be a positive number of seconds");
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let address = cfg.link.address.clone();
    let lines = rt.block_on(super::shell::check(
        cfg,
        std::time::Duration::from_secs_f64(args.timeout),
    ))?;
    println!("autopilot on {address}:");
    let mut refused = Vec::new();
    for l in &lines {
        println!("  {l}");
        if let super::audit::Verdict::Refuse(why) = l.verdict {
            refused.push(why);
        }
    }
    if refused.is_empty() {
        println!("ready: holdfast would hold on this autopilot");
        Ok(())
    } else {
        anyhow::bail!("holdfast would refuse to hold: {}", refused.join("; "))
    }
}

/// Ctrl-C or SIGTERM.
pub(crate) async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
    tracing::info!("shutdown requested");
}
