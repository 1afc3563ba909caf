//! Print a summary of the paper's Section 5 run (a development aid).
use holdfast_core::control::ControllerConfig;
use holdfast_core::sim::{simulate, Scenario};

fn main() {
    let mut cfg = ControllerConfig::paper();
    let args: Vec<String> = std::env::args().collect();
    if args.len() > 1 {
        cfg.limits.tau_x_max = args[1].parse().unwrap();
        cfg.limits.tau_x_min = -cfg.limits.tau_x_max;
    }
    if args.len() > 2 {
        cfg.limits.tau_y_max = args[2].parse().unwrap();
    }
    if args.len() > 3 {
        cfg.vessel.coriolis = args[3] == "1";
    }
    let out = simulate(&cfg, &Scenario::default()).unwrap();
    let mut prev = false;
    for s in &out {
        if s.step.mcc_on != prev {
            println!("t={:.1} mcc -> {}", s.t, s.step.mcc_on);
            prev = s.step.mcc_on;
        }
        if (s.t * 10.0).round() as i64 % 50 == 0 {
            println!(
                "t={:5.1} X={:7.3} Y={:7.3} psi={:7.3} tau=({:6.3},{:6.3}) z2inf={:?} fb={:?}",
                s.t,
                s.pose.x,
                s.pose.y,
                s.pose.psi,
                s.step.tau[0],
                s.step.tau[1],
                s.step.z2_inf.map(|z| (z * 1e4).round() / 1e4),
                s.step.fallback
            );
        }
    }
}
