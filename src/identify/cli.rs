//! `holdfast identify --log FILE [--out vessel.toml] [--plots DIR]`.

use std::path::PathBuf;

use anyhow::Context;

use super::{identify, read_log, IdentifyOptions};
use crate::companion::CompanionConfig;

#[derive(Debug, clap::Args)]
pub struct LogArgs {
    /// The log: a MAVLink .tlog, a DataFlash .bin or holdfast's flight-log CSV (detected from
    /// the content).
    #[arg(long)]
    pub log: PathBuf,
    /// Write the identified `[vessel]` section here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write PNG plots of the held-out fit here.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Masses m11,m22,m33 (kg, kg, kg m^2) instead of the config's.
    #[arg(long, value_name = "M11,M22,M33")]
    pub masses: Option<String>,
    /// Fraction of the log, at its end, kept out of the fit to judge it.
    #[arg(long, default_value_t = 0.2)]
    pub holdout: f64,
}

fn parse_masses(s: &str) -> anyhow::Result<(f64, f64, f64)> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--masses {s}: want three numbers M11,M22,M33"))?;
    match v[..] {
        [a, b, c] if [a, b, c].iter().all(|m| m.is_finite() && *m > 0.0) => Ok((a, b, c)),
        _ => anyhow::bail!("--masses {s}: want three positive numbers M11,M22,M33"),
    }
}

/// Fit `a.log` with the actuator and masses of `cfg` (the companion's configuration, `--set`
/// applied, as `holdfast run` reads it).
pub fn run(a: LogArgs, cfg: &CompanionConfig) -> anyhow::Result<()> {
    if !(0.0..=0.9).contains(&a.holdout) {
        anyhow::bail!("--holdout {}: must be within 0..0.9", a.holdout);
    }
    let mut opts = super::run::options(cfg);
    opts.holdout_fraction = a.holdout;
    if let Some(m) = &a.masses {
        opts.masses = parse_masses(m)?;
    }
    let log = read_log(&a.log).with_context(|| format!("log {}", a.log.display()))?;
    tracing::info!(
        "{:?} log: {} samples over {:.0} s",
        log.kind,
        log.samples.len(),
        log.samples.last().map(|s| s.t).unwrap_or(0.0)
    );
    let id = identify(&log, &opts).with_context(|| format!("identify from {}", a.log.display()))?;
    print!("{}", id.report.table());
    let toml = id.vessel_toml();
    match &a.out {
        Some(p) => {
            write_vessel(p, &toml)?;
            println!("wrote {}", p.display());
        }
        None => print!("{toml}"),
    }
    if let Some(dir) = &a.plots {
        plots(&log, &opts, &id, dir)?;
    }
    Ok(())
}

/// Write the `[vessel]` text to `path`, making its directory.
pub(super) fn write_vessel(path: &std::path::Path, toml: &str) -> anyhow::Result<()> {
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("create {}", d.display()))?;
    }
    std::fs::write(path, toml).with_context(|| format!("write {}", path.display()))
}

#[cfg(feature = "sim")]
fn plots(
    log: &super::log::DriveLog,
    opts: &IdentifyOptions,
    id: &super::Identified,
    dir: &std::path::Path,
) -> anyhow::Result<()> {
    let files = super::plots::write(log, opts, id, dir)?;
    for f in files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

#[cfg(not(feature = "sim"))]
fn plots(
    _: &super::log::DriveLog,
    _: &IdentifyOptions,
    _: &super::Identified,
    _: &std::path::Path,
) -> anyhow::Result<()> {
    anyhow::bail!("--plots needs the `sim` feature (plotters); this build has none")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masses_are_checked() {
        assert_eq!(parse_masses("145, 209,163").unwrap(), (145.0, 209.0, 163.0));
        assert!(parse_masses("145,209").is_err());
        assert!(parse_masses("145,-1,3").is_err());
        assert!(parse_masses("a,b,c").is_err());
    }
}
