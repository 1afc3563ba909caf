//! `holdfast identify --run`: the companion drives the guided manoeuvre
//! ([`crate::companion::excitation`]) once the boat is armed with a fix, records it, fits it
//! ([`super::identify`]) and writes the `[vessel]` section. The flag is the operator's
//! consent; every release and failsafe rule of `holdfast run` stays in force, and an abort
//! (sticks, mode change, stale telemetry, ...) ends the command with the reason and no model.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use holdfast_mav::RoverMode;

use super::{identify, IdentifyOptions};
use crate::companion::cli::RunArgs;
use crate::companion::guided::{RunEnd, RunResult};
use crate::companion::{Companion, CompanionConfig};

/// `holdfast identify`: from a log (`--log`) or from a guided run (`--run`).
#[derive(Debug, clap::Args)]
pub struct IdentifyArgs {
    /// The log: a MAVLink .tlog, a DataFlash .bin or holdfast's flight-log CSV (detected from
    /// the content).
    #[arg(long, conflicts_with = "run")]
    pub log: Option<PathBuf>,
    /// Write PNG plots of the held-out fit here (with --log).
    #[arg(long, requires = "log")]
    pub plots: Option<PathBuf>,
    /// Masses m11,m22,m33 (kg, kg, kg m^2) instead of the config's (with --log).
    #[arg(long, value_name = "M11,M22,M33", requires = "log")]
    pub masses: Option<String>,
    /// Fraction of the log, at its end, kept out of the fit to judge it (with --log).
    #[arg(long, default_value_t = 0.2)]
    pub holdout: f64,
    /// Drive the guided manoeuvre now (the operator's consent): MANUAL through holdfast's
    /// overrides, `[identify]` duration and radius, as soon as the boat is armed with a fix.
    #[arg(long)]
    pub run: bool,
    /// Write the identified `[vessel]` section here (default: `identify.out`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Length of the manoeuvre (s); `identify.duration_s`.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Radius around the start (m); `identify.radius_m`.
    #[arg(long)]
    pub radius: Option<f64>,
    /// The companion's configuration and link, as for `holdfast run`.
    #[command(flatten)]
    pub link: RunArgs,
}

impl IdentifyArgs {
    pub fn config(&self) -> anyhow::Result<CompanionConfig> {
        let mut link = self.link.clone();
        if let Some(d) = self.duration {
            link.sets.push(format!("identify.duration_s={d:?}"));
        }
        if let Some(r) = self.radius {
            link.sets.push(format!("identify.radius_m={r:?}"));
        }
        if let Some(o) = &self.out {
            link.sets.push(format!(
                "identify.out={}",
                holdfast_core::config::toml_string(&o.display().to_string())
            ));
        }
        link.config()
    }
}

/// The fit's options from the companion's configuration: its thruster and masses.
pub fn options(cfg: &CompanionConfig) -> IdentifyOptions {
    let v = cfg.controller.vessel;
    IdentifyOptions {
        actuator: cfg.actuator,
        masses: (v.m11, v.m22, v.m33),
        coriolis: v.coriolis,
        ..IdentifyOptions::default()
    }
}

/// Fit a finished run and write the `[vessel]` section to `out`; the report as text.
pub fn fit_and_write(r: &RunResult, cfg: &CompanionConfig, out: &Path) -> anyhow::Result<String> {
    if let RunEnd::Aborted(why) = &r.end {
        anyhow::bail!(
            "the guided run was aborted ({why}) after {} samples: no model",
            r.log.samples.len()
        );
    }
    let id = identify(&r.log, &options(cfg)).context("identify from the guided run")?;
    let toml = id.vessel_toml();
    super::cli::write_vessel(out, &toml)?;
    Ok(format!(
        "{}{toml}wrote {}\n",
        id.report.table(),
        out.display()
    ))
}

pub fn run(a: IdentifyArgs) -> anyhow::Result<()> {
    if let Some(log) = a.log {
        let cfg = a.link.config()?;
        return super::cli::run(
            super::cli::LogArgs {
                log,
                out: a.out,
                plots: a.plots,
                masses: a.masses,
                holdout: a.holdout,
            },
            &cfg,
        );
    }
    if !a.run {
        anyhow::bail!("holdfast identify needs --log FILE (fit a drive's log) or --run (drive the guided manoeuvre)");
    }
    run_guided(a.config()?)
}

/// The guided run with a validated configuration (`identify.out` is where the model goes).
pub fn run_guided(cfg: CompanionConfig) -> anyhow::Result<()> {
    let out = cfg.identify.out.clone();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let mut c = Companion::new(cfg.clone())?;
        c.identify_when_ready();
        let (handle, mut results) = crate::companion::shell::spawn_identifying(c);
        tracing::info!(
            "identify --run on {}: waiting for the boat to be armed with a fix ({:.0} s within {:.0} m)",
            cfg.link.address,
            cfg.identify.duration_s,
            cfg.identify.radius_m
        );
        let result = tokio::select! {
            r = results.recv() => r,
            _ = crate::companion::cli::shutdown_signal() => None,
        };
        let Some(result) = result else {
            handle.stop().await?;
            anyhow::bail!("stopped before the guided run ended");
        };
        // The release (neutral, then 0) and the HOLD command are under way: see HOLD.
        let mut status = handle.watch();
        let hold = RoverMode::Hold.number();
        let _ = tokio::time::timeout(
            Duration::from_secs(3),
            status.wait_for(|s| s.mode == Some(hold) && s.pwm.is_none()),
        )
        .await;
        handle.stop().await?;
        let text = tokio::task::spawn_blocking(move || fit_and_write(&result, &cfg, &out))
            .await
            .context("the fit panicked")??;
        print!("{text}");
        Ok(())
    })
}
