//! Station keeping in wind and GPS noise: holdfast (HOLD pressed) against the SITL's imitation
//! of ArduPilot's boat LOITER, on the same seeds and the same physics, on the lock-step
//! harness. Prints, per seed and in total, the 95th percentile position error and the RMS
//! heading error after settling, from the SITL's truth against the pose to keep (holdfast: its
//! captured target; LOITER: the pose at the press).
//!
//! Run: `cargo bench --bench hold_vs_loiter` (env: HOLDFAST_SEEDS=5, HOLDFAST_WIND_N=5,
//! HOLDFAST_WIND_FROM_DEG=45, HOLDFAST_GUST_N=1).

use holdfast::lockstep::{hold_metrics, HoldMetrics, Op, Scenario};
use holdfast_core::model::frames::Pose;
use holdfast_mav::RoverMode;

const PRESS_S: f64 = 14.0;
const SETTLE_S: f64 = 40.0;
const HOLD_S: f64 = 160.0;

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Drive away for 12 s in MANUAL, then press `keeper` and keep the boat for HOLD_S.
fn session(keeper: RoverMode, seed: u64, wind: (f64, f64, f64)) -> anyhow::Result<HoldMetrics> {
    let mut s = Scenario::quiet(seed)
        .with_noise()
        .with_wind(wind.0, wind.1, wind.2)
        .with_duration(PRESS_S + HOLD_S);
    s.script = vec![
        (1.0, Op::Arm),
        (1.2, Op::Mode(RoverMode::Manual)),
        (
            1.5,
            Op::Drive {
                steering: 1620,
                throttle: 1800,
            },
        ),
        (PRESS_S - 0.5, Op::StopDriving),
        (PRESS_S, Op::Mode(keeper)),
    ];
    let out = s.run()?;
    let target = match keeper {
        RoverMode::Hold => out
            .target()
            .ok_or_else(|| anyhow::anyhow!("holdfast did not engage"))?,
        _ => {
            let t = out
                .truth
                .iter()
                .find(|t| t.t >= PRESS_S)
                .expect("truth at the press");
            Pose::new(t.eta[0], t.eta[1], t.eta[2])
        }
    };
    Ok(hold_metrics(
        &out.truth,
        &target,
        PRESS_S + SETTLE_S,
        PRESS_S + HOLD_S,
        PRESS_S,
        (0.5, 5.0),
    ))
}

fn main() -> anyhow::Result<()> {
    if std::env::args().any(|a| a == "--list") {
        return Ok(());
    }
    let seeds: u64 = env("HOLDFAST_SEEDS", 5);
    let wind = (
        env("HOLDFAST_WIND_N", 5.0),
        env("HOLDFAST_WIND_FROM_DEG", 45.0),
        env("HOLDFAST_GUST_N", 1.0),
    );
    println!(
        "station keeping: wind {} N from {} deg, gusts {} N std, SITL GPS noise 0.2 m, compass 1 deg; \
         statistics over t_press + [{SETTLE_S}, {HOLD_S}] s",
        wind.0, wind.1, wind.2
    );
    println!(
        "{:>4} {:>9} {:>12} {:>17}",
        "seed", "keeper", "p95 err [m]", "RMS heading [deg]"
    );
    let keepers = [RoverMode::Hold, RoverMode::Loiter];
    let mut all = Vec::new();
    for seed in 1..=seeds {
        for k in keepers {
            let m = session(k, seed, wind)?;
            let name = if k == RoverMode::Hold {
                "holdfast"
            } else {
                "LOITER"
            };
            println!(
                "{seed:>4} {name:>9} {:>12.2} {:>17.1}",
                m.p95_position_m, m.rms_heading_deg
            );
            all.push((k, m));
        }
    }
    for k in keepers {
        let v: Vec<&HoldMetrics> = all
            .iter()
            .filter(|(x, _)| *x == k)
            .map(|(_, m)| m)
            .collect();
        let n = v.len() as f64;
        let name = if k == RoverMode::Hold {
            "holdfast"
        } else {
            "LOITER"
        };
        println!(
            "mean {name:>9} {:>12.2} {:>17.1}",
            v.iter().map(|m| m.p95_position_m).sum::<f64>() / n,
            v.iter().map(|m| m.rms_heading_deg).sum::<f64>() / n
        );
    }
    Ok(())
}
