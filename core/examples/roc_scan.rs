//! Scan the (v, z2) plane for convergence of the state-feedback law (cf. Figure 2) with the
//! paper's vessel, gains and the default box limits; `#` marks "did not converge".
//! Run: `cargo run --release -p holdfast-core --example roc_scan`.

use holdfast_core::control::closed_loop::ClosedLoop;
use holdfast_core::control::{lqr_gain, ControllerConfig, Predictor, PredictorParams};
use holdfast_core::model::vessel::State;

fn main() {
    let cfg = ControllerConfig::paper();
    let g = lqr_gain(&cfg.vessel, &cfg.lqr).expect("paper gains");
    let p = Predictor::new(
        ClosedLoop::new(cfg.vessel, &g, cfg.limits, cfg.disturbance),
        PredictorParams::default(),
    );
    println!("z2 from -500 m to 500 m in steps of 50 m; rows: v in m/s");
    for vi in -6..=6 {
        let v = vi as f64 * 2.0;
        let row: String = (0..=20)
            .map(|zi| {
                let z2 = zi as f64 * 50.0 - 500.0;
                match p.predict(&State::from([0.0, v, 0.0, 0.0, z2, 0.0])) {
                    Ok(_) => '.',
                    Err(_) => '#',
                }
            })
            .collect();
        println!("v={v:5.1} {row}");
    }
}
