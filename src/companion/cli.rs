//! `holdfast run`: load the configuration, apply the flags, run until Ctrl-C or SIGTERM.

use std::path::PathBuf;

use super::config::CompanionConfig;

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Configuration file; without it, the shipped config/holdfast.toml (embedded in the binary).
    #[arg(long, short)]
    pub config: Option<PathBuf>,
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
    /// The configuration: the file (or the defaults), then the flags on top, validated.
    pub fn config(&self) -> anyhow::Result<CompanionConfig> {
        let mut cfg = match &self.config {
            Some(p) => CompanionConfig::load(p)?,
            None => CompanionConfig::shipped()
                .map_err(|e| anyhow::anyhow!("embedded config/holdfast.toml: {e}"))?,
        };
        if let Some(a) = &self.address {
            cfg.link.address = a.clone();
        }
        if let Some(s) = self.sysid {
            cfg.link.sysid = s;
        }
        if let Some(s) = self.target_sysid {
            cfg.link.target_sysid = s;
        }
        if let Some(m) = self.takeover_mode {
            cfg.engage.takeover_mode = m;
        }
        if let Some(s) = self.stale_limit {
            cfg.engage.stale_limit_s = s;
        }
        if let Some(r) = self.control_rate {
            cfg.engage.control_rate_hz = r;
        }
        if let Some(p) = &self.csv {
            cfg.log.csv = Some(p.clone());
        }
        cfg.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(cfg)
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
        super::run_until(cfg, shutdown_signal(), None).await
    })
}

/// Ctrl-C or SIGTERM.
async fn shutdown_signal() {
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
