//! Every case of issue 11's acceptance in one table (the figures `tests/scenario_wind.rs`
//! judges), for tuning: `cargo run --release --features sim --example wind_sweep -- [CASE]
//! [SECTION.KEY=VALUE ...]` (CASE: five, hold, fifteen, noisy, hulls, still; the settings override the
//! shipped companion configuration, as `--set` does). `HF_SEEDS=4-8` runs other seeds than the
//! tests' 1-3 (to see whether a setting tuned on those holds elsewhere).
use holdfast::companion::config::CompanionConfig;
use holdfast::lockstep::{Scenario, WindCase, WindResult};
use holdfast_core::control::HeadingMode;
use holdfast_core::model::vessel::VesselParams;
use holdfast_mav::RoverMode;

fn base(seed: u64, mode: HeadingMode) -> Scenario {
    let mut s = Scenario::quiet(seed).with_noise();
    let sets: Vec<String> = std::env::args().skip(2).collect();
    s.companion =
        CompanionConfig::from_toml_with_overrides(holdfast::companion::config::SHIPPED_TOML, &sets)
            .expect("settings");
    s.companion.heading.mode = mode;
    s
}

fn run(b: Scenario, force: f64, rel: f64) -> anyhow::Result<WindResult> {
    WindCase::new(b, force, rel, RoverMode::Hold).run()
}

fn row(name: &str, r: &WindResult) {
    let sd = (r.rms_off_force_deg.powi(2) - r.mean_off_force_deg.powi(2))
        .max(0.0)
        .sqrt();
    println!(
        "{name:<28} p95 {:.2} m  rms hdg {:5.2}  off force {:5.1} sd {:4.1}  MCC on {:2}  effort {:.4}  wv {}",
        r.metrics.p95_position_m,
        r.metrics.rms_heading_deg,
        r.mean_off_force_deg,
        sd,
        r.mcc_switch_ons,
        r.throttle_activity,
        r.outcome.saw_text("weathervaning") as u8
    );
}

fn main() -> anyhow::Result<()> {
    let only: Option<String> = std::env::args().nth(1);
    let want = |k: &str| {
        only.as_deref()
            .is_none_or(|o| o == "all" || k.starts_with(o))
    };
    let seeds = std::env::var("HF_SEEDS").unwrap_or_else(|_| "1-3".into());
    let (lo, hi) = seeds
        .split_once('-')
        .and_then(|(a, b)| Some((a.parse::<u64>().ok()?, b.parse::<u64>().ok()?)))
        .ok_or_else(|| anyhow::anyhow!("HF_SEEDS={seeds}: expected FIRST-LAST, e.g. 4-8"))?;
    for seed in lo..=hi {
        if want("five") {
            for rel in [0.0, 45.0, 90.0, 135.0, 180.0] {
                let r = run(base(seed, HeadingMode::Auto), 5.0, rel)?;
                row(&format!("five {rel} s{seed}"), &r);
            }
        }
        if want("hold") {
            let r = run(base(seed, HeadingMode::Hold), 5.0, 0.0)?;
            row(&format!("hold head-on s{seed}"), &r);
        }
        if want("fifteen") {
            for rel in [0.0, 45.0, 90.0, 135.0, 180.0] {
                let r = run(base(seed, HeadingMode::Auto), 15.0, rel)?;
                row(&format!("fifteen {rel} s{seed}"), &r);
            }
        }
        if want("noisy") {
            let mut b = base(seed, HeadingMode::Auto);
            b.sitl.sensors.gps_noise_m = 0.7;
            b.sitl.sensors.compass_noise_deg = 3.0;
            row(&format!("noisy s{seed}"), &run(b, 0.0, 0.0)?);
        }
        if want("hulls") {
            for (name, k) in holdfast::lockstep::hulls::MODEL_ERRORS {
                let mut s = base(seed, HeadingMode::Auto);
                s.sitl.vessel = VesselParams::paper_scaled(k);
                row(&format!("hulls {name} s{seed}"), &run(s, 0.0, 0.0)?);
            }
        }
        if want("still") {
            row(
                &format!("still s{seed}"),
                &run(base(seed, HeadingMode::Auto), 0.0, 0.0)?,
            );
        }
    }
    Ok(())
}
