//! How well the best linear law can hold a weathervaning boat against the SITL's gusts: the
//! lean law of `holdfast_core::control::lean` on its own linear model, the state known exactly,
//! no sensor noise, no saturation, so every real hold does worse. For each weight pair it prints
//! the stationary standard deviations (`lateral_covariance`) and, from a Monte Carlo of 120 s
//! windows (issue 11's judged span), how often one hold would meet issue 11's bullets.
//! `cargo run --release --features sim --example lean_bound [FORCE_N] [WINDOWS]`.
use holdfast::lockstep::metrics::quantile;
use holdfast_core::control::lean::{
    lateral_covariance, lean_gain, GustedLoop, LeanGain, LeanWeights,
};
use holdfast_core::control::LqrWeights;
use holdfast_core::model::vessel::{ix, VesselParams};
use holdfast_sitl::rng::Rng;

/// Issue 11's span of a hold that is judged (s) and the SITL's gusts (`WindCase`).
const WINDOW_S: f64 = 120.0;
const GUST_STD_N: f64 = 1.0;
const GUST_TC_S: f64 = 5.0;
const DT: f64 = 0.1;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let force: f64 = args.next().map_or(Ok(5.0), |a| a.parse())?;
    let windows: usize = args.next().map_or(Ok(300), |a| a.parse())?;
    let v = VesselParams::paper();
    println!("{force} N from ahead, gusts {GUST_STD_N} N per axis ({GUST_TC_S} s), {windows} windows of {WINDOW_S} s");
    println!("q_z2  q_psi | sd z2 (m)  sd psi (deg) | median p95 (m)  median RMS psi | P(p95<=0.6, psi<=5)  P(p95<=0.5, psi<=3)");
    for q_z2 in [3.0, 10.0, 30.0, 100.0] {
        for q_psi in [30.0, 100.0, 300.0, 1000.0] {
            let w = LeanWeights {
                lqr: LqrWeights::paper(),
                q_z2,
                q_psi,
            };
            let g = lean_gain(&v, &w, -force, DT)?;
            let c = lateral_covariance(&v, &g, GUST_STD_N, GUST_TC_S)
                .ok_or_else(|| anyhow::anyhow!("no covariance"))?;
            let holds = monte_carlo(&v, &g, windows);
            let median = |mut x: Vec<f64>| {
                x.sort_by(f64::total_cmp);
                x[x.len() / 2]
            };
            let rate = |p: f64, h: f64| {
                holds.iter().filter(|(a, b)| *a <= p && *b <= h).count() as f64 / holds.len() as f64
            };
            println!(
                "{q_z2:5} {q_psi:6} | {:9.3}  {:12.2} | {:14.2}  {:14.1} | {:19.2}  {:19.2}",
                c[(ix::Z2, ix::Z2)].sqrt(),
                c[(ix::PSI, ix::PSI)].sqrt().to_degrees(),
                median(holds.iter().map(|h| h.0).collect()),
                median(holds.iter().map(|h| h.1).collect()),
                rate(0.6, 5.0),
                rate(0.5, 3.0),
            );
        }
    }
    Ok(())
}

/// `(p95 of |(z1, z2)|, RMS heading error in deg)` of `n` windows, each after 300 s run-in.
fn monte_carlo(v: &VesselParams, g: &LeanGain, n: usize) -> Vec<(f64, f64)> {
    let mut rng = Rng::stream(1, 0);
    let mut sim = GustedLoop::new(v, g, GUST_STD_N, GUST_TC_S);
    (0..n)
        .map(|_| {
            for _ in 0..(300.0 / DT) as usize {
                sim.step(|| rng.normal());
            }
            let mut err = Vec::new();
            let mut psi2 = 0.0;
            for _ in 0..(WINDOW_S / DT) as usize {
                let x = sim.step(|| rng.normal());
                err.push(x[ix::Z1].hypot(x[ix::Z2]));
                psi2 += x[ix::PSI] * x[ix::PSI];
            }
            let rms_psi = (psi2 / err.len() as f64).sqrt().to_degrees();
            (quantile(&mut err, 0.95), rms_psi)
        })
        .collect()
}
