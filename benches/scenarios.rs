//! Lock-step scenario benchmark: how fast a 180 s HOLD with the SITL's sensor noise runs on
//! one core (simulated seconds per wall second), without and with the SITL's DataFlash log
//! (drained in 64 KiB chunks, as `holdfast_sitl::runtime` does, here to a sink), and the
//! control quality table over seeds (p95 position error, RMS heading error, settle time)
//! judged on the simulator's truth.
//!
//! Run: `cargo bench --bench scenarios` (env: HOLDFAST_SEEDS=5, HOLDFAST_REPS=10).

use std::time::Instant;

use holdfast::lockstep::{Outcome, Scenario};

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> anyhow::Result<()> {
    if std::env::args().any(|a| a == "--list") {
        return Ok(());
    }
    let seeds: u64 = env("HOLDFAST_SEEDS", 5);
    let reps: usize = env("HOLDFAST_REPS", 10);
    // HOLD pressed at 10 s while coasting, then 180 s of holding.
    let scenario = |seed| {
        Scenario::hold_while_coasting(seed)
            .with_noise()
            .with_duration(190.0)
    };

    for dataflash in [false, true] {
        let mut walls = Vec::new();
        for _ in 0..reps {
            let s = scenario(1);
            let t0 = Instant::now();
            let out = run(&s, dataflash)?;
            walls.push(t0.elapsed().as_secs_f64());
            assert!(out.truth.len() > 1800);
        }
        walls.sort_by(f64::total_cmp);
        let median = walls[walls.len() / 2];
        println!(
            "lock-step 190 s scenario (180 s noisy HOLD){}, {reps} runs on one core: median {:.1} ms, min {:.1} ms, max {:.1} ms wall; {:.0} simulated s per wall s",
            if dataflash { " with the DataFlash log" } else { "" },
            median * 1e3,
            walls[0] * 1e3,
            walls[walls.len() - 1] * 1e3,
            190.0 / median
        );
    }

    println!("\nHOLD while coasting, SITL noise (GPS 0.2 m, 0.05 m/s, compass 1 deg), statistics from 60 s after the press to 180 s:");
    println!(
        "{:>4} {:>12} {:>12} {:>17} {:>12} {:>8}",
        "seed", "p95 err [m]", "max err [m]", "RMS heading [deg]", "settle [s]", "steps"
    );
    for seed in 1..=seeds {
        let out = scenario(seed).run()?;
        let m = out.hold_metrics(60.0, (0.5, 5.0)).expect("engaged");
        let settle = m
            .settled_at
            .map(|t| format!("{:.1}", t - out.t_press.unwrap_or(0.0)))
            .unwrap_or_else(|| "never".into());
        println!(
            "{seed:>4} {:>12.3} {:>12.3} {:>17.2} {:>12} {:>8}",
            m.p95_position_m, m.max_position_m, m.rms_heading_deg, settle, out.status.steps
        );
    }
    Ok(())
}

/// Run `s`, with the vehicle writing its DataFlash log if `dataflash`.
fn run(s: &Scenario, dataflash: bool) -> anyhow::Result<Outcome> {
    if !dataflash {
        return s.run();
    }
    let mut session = s.start()?;
    session.h.vehicle.start_dataflash();
    let mut sink = std::io::sink();
    let dt = session.h.vehicle.physics.dt();
    while session.t() + 0.5 * dt < s.duration {
        session.step();
        if let Some(df) = session.h.vehicle.dataflash() {
            if df.pending() >= 64 * 1024 {
                df.drain_into(&mut sink)?;
            }
        }
    }
    Ok(session.finish())
}
