//! Pacing: simulated time never runs ahead of `speedup x wall time`, and keeps up roughly.

mod common;

use std::time::{Duration, Instant};

use common::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn speedup_bounds_simulated_time() {
    let mut c = quiet_config(5.0);
    c.links.tcp = String::new();
    c.links.udp = String::new();
    let start = Instant::now();
    let sitl = spawn(c).await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let t = sitl.truth().t;
    let wall = start.elapsed().as_secs_f64();
    assert!(
        t <= 5.0 * wall + 0.02,
        "ran ahead: {t} s simulated in {wall} s at 5x"
    );
    assert!(t > 1.0, "far behind: {t} s simulated in {wall} s at 5x");
    // Switch to as fast as possible: it goes far beyond 5x.
    sitl.set_speedup(0.0);
    let t0 = sitl.truth().t;
    let s = Instant::now();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let rate = (sitl.truth().t - t0) / s.elapsed().as_secs_f64();
    assert!(rate > 50.0, "as-fast-as-possible ran at {rate}x");
    sitl.shutdown().await;
}
