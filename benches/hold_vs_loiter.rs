//! Station keeping in wind and GPS noise: holdfast (HOLD pressed, the shipped configuration)
//! against the SITL's imitation of ArduPilot's boat LOITER, on the same seeds and the same
//! physics, on the lock-step harness ([`WindCase`]): the table of issue 11. Per row, over the
//! seeds: the range of the 95th percentile position error and of the RMS heading error
//! (holdfast: about the held heading, or about the force direction where it weathervanes),
//! from 60 s to 180 s after the press, on the SITL's truth; LOITER's p95 against the pose at
//! the press. Also the still-water row, the noisy-sensor row (GPS 0.7 m, compass 3 deg) and
//! the MCC switch-ons.
//!
//! Run: `cargo bench --bench hold_vs_loiter` (env: HOLDFAST_SEEDS=3).

use holdfast::lockstep::{Scenario, WindCase, WindResult};
use holdfast_core::control::HeadingMode;
use holdfast_mav::RoverMode;

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

struct Row {
    label: &'static str,
    force_n: f64,
    from_rel: &'static [f64],
    mode: HeadingMode,
    noisy: bool,
}

fn run(row: &Row, seed: u64, rel: f64, keeper: RoverMode) -> anyhow::Result<WindResult> {
    let mut base = Scenario::quiet(seed).with_noise();
    base.companion.heading.mode = row.mode;
    if row.noisy {
        base.sitl.sensors.gps_noise_m = 0.7;
        base.sitl.sensors.compass_noise_deg = 3.0;
    }
    WindCase::new(base, row.force_n, rel, keeper).run()
}

fn range(v: &[f64]) -> String {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    format!("{lo:.2}-{hi:.2}")
}

fn main() -> anyhow::Result<()> {
    if std::env::args().any(|a| a == "--list") {
        return Ok(());
    }
    let seeds: u64 = env("HOLDFAST_SEEDS", 3);
    let rows = [
        Row {
            label: "still water",
            force_n: 0.0,
            from_rel: &[0.0],
            mode: HeadingMode::Auto,
            noisy: false,
        },
        Row {
            label: "still, GPS 0.7 m, compass 3 deg",
            force_n: 0.0,
            from_rel: &[0.0],
            mode: HeadingMode::Auto,
            noisy: true,
        },
        Row {
            label: "5 N from 0 (head-on), hold",
            force_n: 5.0,
            from_rel: &[0.0],
            mode: HeadingMode::Hold,
            noisy: false,
        },
        Row {
            label: "5 N from 0 (head-on), auto",
            force_n: 5.0,
            from_rel: &[0.0],
            mode: HeadingMode::Auto,
            noisy: false,
        },
        Row {
            label: "5 N from 45, 90, 135, auto",
            force_n: 5.0,
            from_rel: &[45.0, 90.0, 135.0],
            mode: HeadingMode::Auto,
            noisy: false,
        },
        Row {
            label: "5 N from 180, auto",
            force_n: 5.0,
            from_rel: &[180.0],
            mode: HeadingMode::Auto,
            noisy: false,
        },
        Row {
            label: "15 N from 90, auto",
            force_n: 15.0,
            from_rel: &[90.0],
            mode: HeadingMode::Auto,
            noisy: false,
        },
        Row {
            label: "15 N from 0, 180, auto",
            force_n: 15.0,
            from_rel: &[0.0, 180.0],
            mode: HeadingMode::Auto,
            noisy: false,
        },
    ];
    println!(
        "holds of 180 s judged from 60 s after the press, seeds 1-{seeds}, 1 N gusts with a force, \
         SITL sensor noise and GPS wander; holdfast's shipped configuration"
    );
    println!(
        "| {:<32} | {:>11} | {:>15} | {:>11} | {:>10} | {:>11} |",
        "case", "holdfast p95", "RMS heading", "LOITER p95", "MCC ons", "thr. effort"
    );
    for row in &rows {
        let (mut p95, mut hdg, mut loiter, mut ons, mut act) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for seed in 1..=seeds {
            for &rel in row.from_rel {
                let h = run(row, seed, rel, RoverMode::Hold)?;
                let l = run(row, seed, rel, RoverMode::Loiter)?;
                p95.push(h.metrics.p95_position_m);
                let weathervaned = h.outcome.saw_text("weathervaning");
                hdg.push(if weathervaned {
                    h.rms_off_force_deg
                } else {
                    h.metrics.rms_heading_deg
                });
                loiter.push(l.metrics.p95_position_m);
                ons.push(h.mcc_switch_ons as f64);
                act.push(h.throttle_activity);
            }
        }
        println!(
            "| {:<32} | {:>10} m | {:>11} deg | {:>9} m | {:>10} | {:>11} |",
            row.label,
            range(&p95),
            range(&hdg),
            range(&loiter),
            range(&ons),
            range(&act)
        );
    }
    Ok(())
}
