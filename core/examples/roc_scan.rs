//! Scan the (v, z2) plane for convergence of the state-feedback law (cf. Figure 2); `#` marks "did not converge". Run: `cargo run --release -p holdfast-core --example roc_scan`.
use holdfast_core::control::closed_loop::ClosedLoop;
use holdfast_core::control::{lqr_gain, ControllerConfig, Predictor, PredictorParams};
use holdfast_core::model::vessel::State;
fn main() {
    let mut cfg = ControllerConfig::paper();
    cfg.limits.tau_x_max = 1e3;
    cfg.limits.tau_x_min = -1e3;
    cfg.limits.tau_y_max = 1e3;
    let g = lqr_gain(&cfg.vessel, &cfg.lqr).unwrap();
    let p = Predictor::new(
        ClosedLoop::new(cfg.vessel, &g, cfg.limits, cfg.disturbance),
        PredictorParams::default(),
    );
    for vi in -6..=6 {
        let v = vi as f64 * 0.5;
        let row: String = (0..=20)
            .map(|zi| {
                let z2 = zi as f64 * 2.0 - 20.0;
                match p.predict(&State::from([0.0, v, 0.0, 0.0, z2, 0.0])) {
                    Ok(_) => '.',
                    Err(_) => '#',
                }
            })
            .collect();
        println!("v={v:5.1} {row}");
    }
}
