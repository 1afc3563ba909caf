//! One full MCC step (z2_inf, its gradient and tau_MC, i.e. `DpController::step`) for the
//! paper's vessel at the paper run's initial state, and the predictor parts alone.
//! Run: `cargo bench --bench mcc_step -- mcc_step`.

use criterion::{criterion_group, criterion_main, Criterion};
use holdfast_core::control::{ControllerConfig, DpController};
use holdfast_core::model::frames::relative_state;
use holdfast_core::model::Pose;
use nalgebra::Vector3;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let cfg = ControllerConfig::paper();
    let x0 = relative_state(
        &Pose::new(-2.0, -1.0, std::f64::consts::FRAC_PI_2),
        &Vector3::zeros(),
        &Pose::default(),
    );
    let mut dp = DpController::new(&cfg).unwrap();
    let p = *dp.predictor();
    c.bench_function("mcc_step/sensitivity", |b| {
        b.iter(|| dp.step(black_box(&x0)))
    });
    c.bench_function("mcc_step/z2_inf_only", |b| {
        b.iter(|| p.predict(black_box(&x0)).unwrap())
    });
    c.bench_function("mcc_step/finite_differences_7_runs", |b| {
        b.iter(|| p.gradient_fd(black_box(&x0), 1e-7).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
