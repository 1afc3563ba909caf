//! `holdfast identify` on a 10-minute log (issue 12: at most 2 s on one core): the tlog read
//! and the whole fit (series, equation error, output error, held-out judgement, checks).

use criterion::{criterion_group, criterion_main, Criterion};
use holdfast::identify::{identify, parse_log, IdentifyOptions};
use holdfast::lockstep::drive::{manoeuvre, record};

fn bench(c: &mut Criterion) {
    let mut sitl = holdfast_sitl::SitlConfig::from_toml(holdfast::demo::SITL_TOML).unwrap();
    sitl.sensors.gps_wander_m = 0.3;
    let tlog = record(&sitl, &manoeuvre(600.0, 3), 600.0, 10.0)
        .unwrap()
        .tlog;
    let log = parse_log(&tlog).unwrap();
    let opts = IdentifyOptions::default();
    let mut g = c.benchmark_group("identify");
    g.sample_size(10);
    g.bench_function("read_tlog_10min", |b| b.iter(|| parse_log(&tlog).unwrap()));
    g.bench_function("fit_10min", |b| b.iter(|| identify(&log, &opts).unwrap()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
