//! Benchmark-style scenario, not a timed test: a steady wind and the SITL's default GPS and
//! compass noise; holdfast holding the pose captured at a HOLD press, side by side with the
//! SITL's LOITER on the same seeds. Prints the 95th percentile position error and the RMS
//! heading error after settling. Run with
//! `cargo test -p holdfast --test companion_benchmark -- --ignored --nocapture`
//! (`HOLDFAST_BENCH_SEEDS=1,2` picks the seeds).

mod companion_support;

use companion_support::*;
use holdfast::companion::spawn;
use mavlink::dialects::ardupilotmega::*;

const SPEEDUP: f64 = 10.0;
/// Wind and current force (N) and where it comes from (deg, from north).
const FORCE_N: f64 = 5.0;
const FROM_DEG: f64 = 30.0;
const SETTLE_S: f64 = 60.0;
const MEASURE_S: f64 = 120.0;

#[derive(Clone, Copy, PartialEq)]
enum Who {
    Loiter,
    Holdfast { known_force: bool },
}

fn scenario(seed: u64) -> holdfast_sitl::SitlConfig {
    let mut c = holdfast_sitl::SitlConfig::for_tests();
    c.links.udp = String::new();
    c.sim.speedup = SPEEDUP;
    c.sim.seed = seed;
    c.disturbance.force_n = FORCE_N;
    c.disturbance.from_deg = FROM_DEG;
    c
}

fn p95(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[((v.len() as f64 * 0.95) as usize).min(v.len() - 1)]
}

async fn run(seed: u64, who: Who) -> (f64, f64) {
    let c = scenario(seed);
    let home = c.home();
    let sitl = spawn_sitl(c).await;
    let mut g = Gcs::connect(sitl.tcp_addr().unwrap()).await;
    let holdfast = match who {
        Who::Holdfast { known_force } => {
            let mut cfg = holdfast_config(&sitl);
            if known_force {
                // Coming from FROM_DEG, pushing the other way: paper frame X east, Y north.
                let to = (FROM_DEG + 180.0).to_radians();
                cfg.controller.disturbance.force_east = FORCE_N * to.sin();
                cfg.controller.disturbance.force_north = FORCE_N * to.cos();
            }
            Some(spawn(cfg).unwrap())
        }
        Who::Loiter => None,
    };
    arm_and_drive(&mut g, &sitl, 1500, 1500, 2.0).await;
    let (target, yaw, t0) = match &holdfast {
        Some(h) => {
            assert_eq!(g.set_mode(HOLD).await, MavResult::MAV_RESULT_ACCEPTED);
            g.wait_text("engaged").await;
            let s = h.status();
            (
                s.target_geo.unwrap(),
                s.target.unwrap().to_ned().2,
                sitl.truth().t,
            )
        }
        None => {
            let (t, n, e, yaw) = truth_ne(&sitl);
            assert_eq!(g.set_mode(LOITER).await, MavResult::MAV_RESULT_ACCEPTED);
            (geo_at(home, n, e), yaw, t)
        }
    };
    let trace = track(&sitl, home, target, yaw, t0 + SETTLE_S + MEASURE_S).await;
    let after: Vec<_> = trace.iter().filter(|s| s.0 >= t0 + SETTLE_S).collect();
    let pos = p95(after.iter().map(|s| s.1).collect());
    let hdg = (after.iter().map(|s| s.2 * s.2).sum::<f64>() / after.len() as f64).sqrt();
    if let Some(h) = holdfast {
        h.stop().await.unwrap();
    }
    sitl.shutdown().await;
    (pos, hdg)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "benchmark-style scenario: run with --ignored --nocapture"]
async fn hold_versus_loiter_with_wind_and_gps_noise() {
    std::env::set_var("HOLDFAST_TEST_NOISY", "1");
    println!(
        "steady force {FORCE_N} N from {FROM_DEG} deg, GPS noise 0.2 m, compass 1 deg; \
         after {SETTLE_S} s, over {MEASURE_S} s (simulated)"
    );
    println!("seed | holdfast p95 m / RMS hdg deg | holdfast+known force | SITL LOITER");
    let seeds: Vec<u64> = std::env::var("HOLDFAST_BENCH_SEEDS")
        .map(|s| s.split(',').map(|x| x.parse().unwrap()).collect())
        .unwrap_or(vec![1, 2, 3]);
    for seed in seeds {
        let a = run(seed, Who::Holdfast { known_force: false }).await;
        let b = run(seed, Who::Holdfast { known_force: true }).await;
        let l = run(seed, Who::Loiter).await;
        println!(
            "{seed} | {:.2} / {:.1} | {:.2} / {:.1} | {:.2} / {:.1}",
            a.0, a.1, b.0, b.1, l.0, l.1
        );
    }
}
