//! Accuracy, step count and time of the predictor against a converged reference, over dt and tol (how the defaults of `[predictor]` were chosen). Run: `cargo run --release -p holdfast-core --example predictor_tune`.
use holdfast_core::control::closed_loop::ClosedLoop;
use holdfast_core::control::{lqr_gain, ControllerConfig, Predictor, PredictorParams};
use holdfast_core::model::frames::relative_state;
use holdfast_core::model::Pose;
use nalgebra::Vector3;
use std::time::Instant;
fn main() {
    let cfg = ControllerConfig::paper();
    let g = lqr_gain(&cfg.vessel, &cfg.lqr).unwrap();
    let cl = ClosedLoop::new(cfg.vessel, &g, cfg.limits, cfg.disturbance);
    let x0 = relative_state(
        &Pose::new(-2.0, -1.0, std::f64::consts::FRAC_PI_2),
        &Vector3::zeros(),
        &Pose::default(),
    );
    let r = Predictor::new(
        cl,
        PredictorParams {
            dt: 0.002,
            horizon: 400.0,
            tol: 1e-10,
        },
    )
    .predict(&x0)
    .unwrap();
    println!("reference z2_inf {:.6} settle {:.1}s", r.z2_inf, r.t_settle);
    for dt in [0.2, 0.25, 0.4, 0.5] {
        for tol in [3e-3, 1e-2, 2e-2, 5e-2, 1e-1] {
            let p = Predictor::new(
                cl,
                PredictorParams {
                    dt,
                    horizon: 200.0,
                    tol,
                },
            );
            let a = p.predict_with_gradient(&x0).unwrap().0;
            let n = 2000;
            let t = Instant::now();
            for _ in 0..n {
                std::hint::black_box(p.predict_with_gradient(std::hint::black_box(&x0)).unwrap());
            }
            let us = t.elapsed().as_secs_f64() / n as f64 * 1e6;
            println!(
                "dt {dt:.1} tol {tol:.0e}: err {:+.2e} m, steps {:4}, tail {:+.2e}, {us:.1} us",
                a.z2_inf - r.z2_inf,
                a.steps,
                a.tail
            );
        }
    }
}
