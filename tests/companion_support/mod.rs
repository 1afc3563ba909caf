//! Shared pieces of the companion's end-to-end tests: an in-process SITL on loopback (port 0),
//! a scripted ground station (sysid 255, compid 190) over its own TCP connection, and waits on
//! simulated time.
#![allow(dead_code, unused_imports)]

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use holdfast::companion::CompanionConfig;
use holdfast_core::model::frames::{wrap_pi, GeoPoint, LocalFrame};
use holdfast_sitl::{Sitl, SitlConfig, SitlHandle};
use holdfast_testkit::SitlProcess;
use mavlink::dialects::ardupilotmega::*;
use nalgebra::Vector3;

/// Wall-clock bound of any single wait: generous for a loaded 2-core machine.
pub const WALL_TIMEOUT: Duration = Duration::from_secs(120);

/// The SITL with exact sensors, no wind, sped up (`HOLDFAST_TEST_NOISY=1`: the SITL's default
/// GPS and compass noise).
pub fn sitl_config(speedup: f64) -> SitlConfig {
    let mut c = SitlConfig::for_tests();
    c.sim.speedup = speedup;
    c.links.udp = String::new();
    if let Ok(seed) = std::env::var("HOLDFAST_TEST_SEED") {
        c.sim.seed = seed.parse().expect("HOLDFAST_TEST_SEED");
    }
    if std::env::var("HOLDFAST_TEST_NOISY").is_err() {
        c.sensors.gps_noise_m = 0.0;
        c.sensors.gps_vel_noise_m_s = 0.0;
        c.sensors.compass_noise_deg = 0.0;
    }
    c
}

pub async fn spawn_sitl(c: SitlConfig) -> SitlHandle {
    Sitl::spawn(c).await.expect("SITL starts")
}

/// The shipped `config/holdfast.toml` (or `HOLDFAST_TEST_TOML`) pointed at the SITL.
pub fn holdfast_config(sitl: &SitlHandle) -> CompanionConfig {
    let mut c = match std::env::var("HOLDFAST_TEST_TOML") {
        Ok(p) => CompanionConfig::load(std::path::Path::new(&p)).expect("HOLDFAST_TEST_TOML"),
        Err(_) => CompanionConfig::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/holdfast.toml"
        )))
        .expect("config/holdfast.toml"),
    };
    c.link.address = format!("tcpout:{}", sitl.tcp_addr().unwrap());
    c.link.reconnect_s = 0.2;
    if let Ok(p) = std::env::var("HOLDFAST_TEST_CSV") {
        c.log.csv = Some(p.into());
    }
    c
}

/// The SITL's truth position in its local NED frame, and NED yaw.
pub fn truth_ne(sitl: &SitlHandle) -> (f64, f64, f64, f64) {
    let t = sitl.truth();
    (t.t, t.north(), t.east(), t.yaw())
}

/// Distance (m) and absolute heading error (deg) of the truth from a WGS84 target and NED yaw.
pub fn error_to(sitl: &SitlHandle, home: GeoPoint, target: GeoPoint, yaw: f64) -> (f64, f64) {
    let f = LocalFrame::new(home);
    let p = f.to_ned(&GeoPoint::new(target.lat_deg, target.lon_deg, home.alt_m));
    let (_, n, e, y) = truth_ne(sitl);
    (
        (n - p[0]).hypot(e - p[1]),
        wrap_pi(y - yaw).abs().to_degrees(),
    )
}

/// WGS84 of a point of the SITL's local frame.
pub fn geo_at(home: GeoPoint, north: f64, east: f64) -> GeoPoint {
    LocalFrame::new(home).from_ned(&Vector3::new(north, east, 0.0))
}

/// Wait until simulated time reaches `t` (s).
pub async fn until_sim(sitl: &SitlHandle, t: f64) {
    let what = format!("simulated t = {t}");
    wait_for(sitl, &what, f64::INFINITY, || sitl.truth().t >= t).await;
}

/// Wait (in simulated time, at most `sim_timeout` s) until `f` holds, checking at each truth
/// update; returns the simulated time it first held.
pub async fn wait_for(
    sitl: &SitlHandle,
    what: &str,
    sim_timeout: f64,
    mut f: impl FnMut() -> bool,
) -> f64 {
    let t0 = sitl.truth().t;
    let mut w = sitl.truth_watch();
    let deadline = tokio::time::Instant::now() + WALL_TIMEOUT;
    loop {
        let t = w.borrow_and_update().t;
        if f() {
            return t;
        }
        if t > t0 + sim_timeout {
            panic!("{what}: not within {sim_timeout} simulated s");
        }
        match tokio::time::timeout_at(deadline, w.changed()).await {
            Ok(Ok(())) => {}
            Ok(Err(_)) => panic!("SITL stopped while waiting for {what}"),
            Err(_) => panic!("{what}: wall-clock timeout"),
        }
    }
}

/// Sample the error to a target at every truth update until simulated time `t_end`:
/// `(t, distance m, heading error deg)`.
pub async fn track(
    sitl: &SitlHandle,
    home: GeoPoint,
    target: GeoPoint,
    yaw: f64,
    t_end: f64,
) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    wait_for(sitl, "tracking", t_end - sitl.truth().t + 5.0, || {
        let (d, h) = error_to(sitl, home, target, yaw);
        let t = sitl.truth().t;
        out.push((t, d, h));
        t >= t_end
    })
    .await;
    out
}

/// The simulated time after which every sample is within `d_max` m and `h_max` deg (`None`
/// if the last sample is not), and the worst error over `[from, end]`.
pub fn settled(
    trace: &[(f64, f64, f64)],
    d_max: f64,
    h_max: f64,
    from: f64,
) -> (Option<f64>, (f64, f64)) {
    let last_out = trace
        .iter()
        .rev()
        .find(|(_, d, h)| *d >= d_max || *h >= h_max);
    let settle = match last_out {
        None => trace.first().map(|s| s.0),
        Some(s) if s.0 >= trace.last().map(|l| l.0).unwrap_or(0.0) => None,
        Some(s) => Some(s.0),
    };
    let worst = trace
        .iter()
        .filter(|s| s.0 >= from)
        .fold((0.0f64, 0.0f64), |w, s| (w.0.max(s.1), w.1.max(s.2)));
    (settle, worst)
}

pub use holdfast_mav::gcs::Gcs;
pub use holdfast_mav::RoverMode;

/// Drive in MANUAL with the given sticks for `secs` simulated seconds, then release them.
pub async fn drive(g: &mut Gcs, sitl: &SitlHandle, steering: u16, throttle: u16, secs: f64) {
    let t_end = sitl.truth().t + secs;
    while sitl.truth().t < t_end {
        g.rc_override(steering, throttle).await.unwrap();
        let next = sitl.truth().t + 0.2;
        until_sim(sitl, next.min(t_end)).await;
        g.drain();
    }
    g.rc_override(0, 0).await.unwrap();
}

/// Arm, drive forward for `secs` in MANUAL; the boat is left coasting.
pub async fn arm_and_drive(
    g: &mut Gcs,
    sitl: &SitlHandle,
    steering: u16,
    throttle: u16,
    secs: f64,
) {
    g.wait_mode(None).await.unwrap();
    g.arm_accepted().await.unwrap();
    assert_eq!(
        g.set_mode(RoverMode::Manual).await.unwrap(),
        MavResult::MAV_RESULT_ACCEPTED
    );
    drive(g, sitl, steering, throttle, secs).await;
}

pub use holdfast_testkit::{
    key_file, mavproxy, root, run_peer, scratch_dir, start_mavproxy, stdout_lines, venv_python,
    Kill,
};

/// The speed-up of [`AnySitl`].
const ANY_SITL_SPEEDUP: f64 = 5.0;

/// The `holdfast-sitl` binary when it has been built next to `holdfast` (a workspace build),
/// at 5x with exact sensors, then `sets` (`sim.speedup=10` replaces the 5x); it and its TCP
/// address.
pub fn sitl_binary_with(sets: &[String]) -> Option<(Kill, String)> {
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_holdfast"))
        .parent()?
        .join("holdfast-sitl");
    if !bin.exists() {
        return None;
    }
    let sitl = SitlProcess::tcp(&bin, ANY_SITL_SPEEDUP, sets);
    let tcp = sitl.addr("tcp");
    Some((sitl.child, tcp))
}

/// The SITL for a test of the real binaries: [`sitl_binary_with`] when built, else the same
/// SITL (the same `--set` overrides) in this process, on a runtime of its own, shut down on
/// drop.
pub struct AnySitl {
    /// `host:port` of its TCP server.
    pub tcp: String,
    _binary: Option<Kill>,
    in_process: Option<(tokio::runtime::Runtime, SitlHandle)>,
}

impl AnySitl {
    pub fn start(sets: &[String]) -> AnySitl {
        if let Some((k, tcp)) = sitl_binary_with(sets) {
            return AnySitl {
                tcp,
                _binary: Some(k),
                in_process: None,
            };
        }
        eprintln!("holdfast-sitl binary not built: using the in-process SITL");
        let all = holdfast_testkit::sitl_sets(ANY_SITL_SPEEDUP, sets);
        let text = holdfast_sitl::config::apply_overrides("", &all).expect("--set overrides");
        let mut c = SitlConfig::from_toml(&text).expect("the SITL's config");
        c.links.tcp = "127.0.0.1:0".into();
        c.links.udp = String::new();
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("a tokio runtime");
        let sitl = rt.block_on(Sitl::spawn(c)).expect("SITL starts");
        AnySitl {
            tcp: sitl.tcp_addr().expect("TCP server").to_string(),
            _binary: None,
            in_process: Some((rt, sitl)),
        }
    }
}

impl Drop for AnySitl {
    fn drop(&mut self) {
        if let Some((rt, sitl)) = self.in_process.take() {
            rt.block_on(sitl.shutdown());
        }
    }
}

/// `holdfast run` against the autopilot at `tcp` (`host:port`), logging at warn, stdout
/// discarded: add arguments, then spawn it into a [`Kill`].
pub fn holdfast_run(tcp: &str) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_holdfast"));
    cmd.args(["run", "--address", &format!("tcpout:{tcp}")])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null());
    cmd
}
