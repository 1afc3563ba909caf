//! Throughput of the `holdfast maps` sweeps: closed-loop simulations per second on 1 and 2
//! worker threads, and the time of the 100 x 100 (v, z2) x 3^4 grid (810,000 runs)
//! extrapolated from the measured 2-thread rate. Prints a table; not run in CI.
//! Run: `cargo bench --bench maps` (`MAPS_BENCH_FULL=1` also runs the 810,000-run grid).

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use holdfast::maps::sweep::{pool, sweep};
use holdfast_core::control::{ControllerConfig, DpController, Predictor};
use holdfast_core::maps::roc::{roc_cell, RocGrid};
use holdfast_core::maps::Axis;

/// Runs of `grid` per second on `threads` workers, and the converged share.
fn rate(p: &Predictor, grid: &RocGrid, threads: usize) -> (f64, f64) {
    let (cells, samples) = (grid.cells(), grid.samples());
    let pool = pool(threads).expect("pool");
    let cancel = AtomicBool::new(false);
    let t0 = Instant::now();
    let s = sweep(&pool, cells.len(), "bench", false, &cancel, |i| {
        roc_cell(p, cells[i].0, cells[i].1, &samples)
    });
    let secs = t0.elapsed().as_secs_f64();
    let conv: usize = s.cells.iter().flatten().map(|c| c.converged).sum();
    (grid.runs() as f64 / secs, conv as f64 / grid.runs() as f64)
}

fn main() {
    let cfg = ControllerConfig::from_toml(include_str!("../config/paper.toml")).expect("paper");
    let dp = DpController::new(&cfg).expect("controller");
    let map = *dp.predictor();
    // The same closed loop never declared settled: every run is the full 200 s (400 RK4 steps).
    let mut full = map;
    full.params.tol = f64::MIN_POSITIVE;
    let small = RocGrid {
        v: Axis::new(-3.0, 3.0, 20),
        z2: Axis::new(-200.0, 200.0, 20),
        ..RocGrid::default()
    };
    println!(
        "{:<44} {:>8} {:>14} {:>10}",
        "closed-loop runs (paper vessel, 200 s horizon)", "threads", "runs/s", "converged"
    );
    let mut two = 0.0;
    for (name, p) in [
        ("map (stops when x5 settles)", &map),
        ("full 200 s each", &full),
    ] {
        for threads in [1, 2] {
            let (r, c) = rate(p, &small, threads);
            if threads == 2 && std::ptr::eq(p, &map) {
                two = r;
            }
            println!("{name:<44} {threads:>8} {r:>14.0} {:>9.1}%", 100.0 * c);
        }
    }
    let big = RocGrid {
        v: Axis::new(-3.0, 3.0, 100),
        z2: Axis::new(-200.0, 200.0, 100),
        ..RocGrid::default()
    };
    println!(
        "100 x 100 (v, z2) x 3^4 = {} runs on 2 threads: {:.0} s estimated",
        big.runs(),
        big.runs() as f64 / two
    );
    if std::env::var_os("MAPS_BENCH_FULL").is_some() {
        let t0 = Instant::now();
        let (r, _) = rate(&map, &big, 2);
        println!(
            "  measured: {:.1} s ({r:.0} runs/s)",
            t0.elapsed().as_secs_f64()
        );
    }
}
