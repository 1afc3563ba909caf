//! One hold of `WindCase` with its flight log and truth written out, to see where a hold's
//! error comes from: `cargo run --release --features sim --example wind_trace -- FORCE_N
//! FROM_REL_DEG SEED [hold|weathervane|auto] [GPS_NOISE_M COMPASS_NOISE_DEG] OUT_PREFIX
//! [SECTION.KEY=VALUE ...]` writes `OUT_PREFIX.flight.csv` (the companion's flight log) and
//! `OUT_PREFIX.truth.csv`; the settings override the shipped companion configuration (as
//! `wind_sweep`'s do).
use std::io::Write;

use anyhow::Context;
use holdfast::companion::config::{CompanionConfig, SHIPPED_TOML};
use holdfast::lockstep::{Scenario, WindCase};
use holdfast_core::control::HeadingMode;
use holdfast_mav::RoverMode;
use holdfast_sitl::physics::TruthLog;
use serde::de::value::StrDeserializer;
use serde::de::IntoDeserializer;
use serde::Deserialize;

fn main() -> anyhow::Result<()> {
    let (sets, args): (Vec<String>, Vec<String>) =
        std::env::args().skip(1).partition(|a| a.contains('='));
    let num = |i: usize| -> anyhow::Result<f64> {
        args.get(i)
            .context("FORCE_N FROM_REL_DEG SEED MODE [GPS_M COMPASS_DEG] OUT_PREFIX")?
            .parse()
            .with_context(|| format!("argument {}", i + 1))
    };
    let (force, rel, seed) = (num(0)?, num(1)?, num(2)? as u64);
    let mode: HeadingMode = heading_mode(args.get(3).map(String::as_str).unwrap_or("auto"))?;
    let noisy = args.len() >= 7;
    let out = args.last().context("OUT_PREFIX")?;
    let mut base = Scenario::quiet(seed).with_noise();
    base.companion = CompanionConfig::from_toml_with_overrides(SHIPPED_TOML, &sets)?;
    base.companion.heading.mode = mode;
    if noisy {
        base.sitl.sensors.gps_noise_m = num(4)?;
        base.sitl.sensors.compass_noise_deg = num(5)?;
    }
    base.companion.log.csv = Some(format!("{out}.flight.csv").into());
    let r = WindCase::new(base, force, rel, RoverMode::Hold).run()?;
    let mut truth = TruthLog::new(std::io::BufWriter::new(std::fs::File::create(format!(
        "{out}.truth.csv"
    ))?))?;
    for t in &r.outcome.truth {
        truth.write(t)?;
    }
    if let Some(t) = r.outcome.target() {
        std::fs::write(format!("{out}.target"), format!("{} {}\n", t.x, t.y))?;
    }
    let mut o = std::io::stdout().lock();
    writeln!(
        o,
        "{force} N from {rel} seed {seed}: p95 {:.2} m RMS hdg {:.1} deg (off force {:.1}/{:.1}), MCC on {} x, from {:.0}, target {:?}",
        r.metrics.p95_position_m,
        r.metrics.rms_heading_deg,
        r.mean_off_force_deg,
        r.rms_off_force_deg,
        r.mcc_switch_ons,
        r.from_deg,
        r.outcome.target()
    )?;
    Ok(())
}

/// `hold`, `weathervane` or `auto`, as `heading.mode` is spelt in the configuration.
fn heading_mode(s: &str) -> anyhow::Result<HeadingMode> {
    let de: StrDeserializer<serde::de::value::Error> = s.into_deserializer();
    HeadingMode::deserialize(de).with_context(|| format!("mode {s}"))
}
