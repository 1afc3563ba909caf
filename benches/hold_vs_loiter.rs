//! Station keeping in wind and GPS noise: holdfast (HOLD pressed) against the SITL's imitation
//! of ArduPilot's boat LOITER, on the same seeds and the same physics. Prints, per seed and in
//! total, the 95th percentile position error and the RMS heading error after settling, measured
//! from the SITL's truth against the pose at the press (holdfast: its captured target).
//!
//! Run: `cargo bench --bench hold_vs_loiter` (env: HOLDFAST_SEEDS=5, HOLDFAST_WIND_N=5,
//! HOLDFAST_WIND_FROM_DEG=45, HOLDFAST_GUST_N=1, HOLDFAST_SPEEDUP=20).

use holdfast::demo::{run_session, Keeper, Session, SessionRun};
use holdfast_core::model::frames::wrap_pi;

const SETTLE_S: f64 = 40.0;
const HOLD_S: f64 = 160.0;

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

struct Stats {
    p95_m: f64,
    rms_heading_deg: f64,
    /// Mean position's distance from the target, and p95 distance from that mean.
    offset_m: f64,
    p95_spread_m: f64,
}

fn p95(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 * 0.95).ceil() as usize).clamp(1, v.len()) - 1]
}

fn stats(run: &SessionRun) -> Stats {
    let (tx, ty, tpsi) = run.target;
    let pts: Vec<_> = run
        .track
        .iter()
        .filter(|p| p.t >= run.t_press + SETTLE_S && p.t <= run.t_press + HOLD_S)
        .collect();
    assert!(pts.len() > 100, "too few samples after settling");
    let n = pts.len() as f64;
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.x / n, a.1 + p.y / n));
    Stats {
        p95_m: p95(pts.iter().map(|p| (p.x - tx).hypot(p.y - ty)).collect()),
        rms_heading_deg: (pts
            .iter()
            .map(|p| wrap_pi(p.psi - tpsi).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
            .to_degrees(),
        offset_m: (mx - tx).hypot(my - ty),
        p95_spread_m: p95(pts.iter().map(|p| (p.x - mx).hypot(p.y - my)).collect()),
    }
}

fn main() -> anyhow::Result<()> {
    if std::env::args().any(|a| a == "--list") {
        return Ok(());
    }
    let seeds: u64 = env("HOLDFAST_SEEDS", 5);
    let wind_n: f64 = env("HOLDFAST_WIND_N", 5.0);
    let wind_from: f64 = env("HOLDFAST_WIND_FROM_DEG", 45.0);
    let gust: f64 = env("HOLDFAST_GUST_N", 1.0);
    let speedup: f64 = env("HOLDFAST_SPEEDUP", 20.0);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    println!(
        "station keeping: wind {wind_n} N from {wind_from} deg, gusts {gust} N std, SITL GPS noise 0.2 m, compass 1 deg; \
         statistics over t_press + [{SETTLE_S}, {HOLD_S}] s"
    );
    println!(
        "{:>4} {:>9} {:>12} {:>16} {:>10} {:>14}",
        "seed", "keeper", "p95 err [m]", "RMS heading [deg]", "offset [m]", "p95 spread [m]"
    );
    let mut all: Vec<(Keeper, Stats)> = Vec::new();
    for seed in 1..=seeds {
        for keeper in [Keeper::Holdfast, Keeper::Loiter] {
            let s = Session {
                keeper,
                speedup,
                seed,
                wind_n,
                wind_from_deg: wind_from,
                gust_std_n: gust,
                drive_s: 12.0,
                drive_pwm: (1620, 1800),
                hold_s: HOLD_S,
                flight_log: None,
            };
            let run = rt.block_on(run_session(&s))?;
            let st = stats(&run);
            println!(
                "{seed:>4} {:>9} {:>12.2} {:>16.1} {:>10.2} {:>14.2}",
                format!("{keeper:?}"),
                st.p95_m,
                st.rms_heading_deg,
                st.offset_m,
                st.p95_spread_m
            );
            all.push((keeper, st));
        }
    }
    for keeper in [Keeper::Holdfast, Keeper::Loiter] {
        let v: Vec<&Stats> = all
            .iter()
            .filter(|(k, _)| *k == keeper)
            .map(|(_, s)| s)
            .collect();
        let n = v.len() as f64;
        println!(
            "mean {:>9} {:>12.2} {:>16.1} {:>10.2} {:>14.2}",
            format!("{keeper:?}"),
            v.iter().map(|s| s.p95_m).sum::<f64>() / n,
            v.iter().map(|s| s.rms_heading_deg).sum::<f64>() / n,
            v.iter().map(|s| s.offset_m).sum::<f64>() / n,
            v.iter().map(|s| s.p95_spread_m).sum::<f64>() / n
        );
    }
    Ok(())
}
