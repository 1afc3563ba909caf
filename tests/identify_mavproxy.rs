//! The MAVProxy `.tlog` path of `holdfast identify` (issue 12): MAVProxy (a real peer, from
//! `./.venv`) is the ground station of the `holdfast-sitl` binary (or the in-process SITL when only
//! this package is built), sped up 10x (the heavy hull 5x, [`speedup`]), and records `mav.tlog`
//! while a pymavlink script (`tests/interop/drive_manoeuvre.py`, through MAVProxy's `--out`) drives
//! the guided run's manoeuvre in MANUAL with RC_CHANNELS_OVERRIDE as the GCS sysid, with the SITL's
//! default sensor noise (GPS wander included), for each of the four truth hulls of
//! `lockstep::hulls::identify_hulls` (one with `a23`, `a32`). The tlog is then read with
//! pymavlink's own reader, and with `holdfast identify --log`.

mod companion_support;

use std::io::Write;
use std::process::Command;
use std::time::{Duration, Instant};

use companion_support::{
    run_peer, scratch_dir, start_mavproxy, stdout_lines, venv_python, AnySitl,
};
use holdfast::companion::excitation::{Drive, Excitation, IdentifyConfig};
use holdfast::lockstep::hulls::{identify_hulls, HEAVY};
use holdfast::lockstep::identify::ParamErrors;
use holdfast_core::actuator::ActuatorParams;
use holdfast_core::model::frames::Pose;
use holdfast_core::model::vessel::VesselParams;

const DURATION_S: f64 = 300.0;
const NOISE: [(&str, f64); 4] = [
    ("gps_noise_m", 0.2),
    ("gps_vel_noise_m_s", 0.05),
    ("compass_noise_deg", 1.0),
    ("gps_wander_m", 0.1),
];

/// The guided run's manoeuvre as (t, steering, throttle): the excitation with the boat at its
/// start (the SITL has open water all round: no steering back).
fn schedule() -> String {
    let cfg = IdentifyConfig {
        duration_s: DURATION_S,
        radius_m: 1e6,
        ..IdentifyConfig::default()
    };
    let mut e = Excitation::new(
        &cfg,
        &ActuatorParams::default(),
        0.0,
        &Pose::new(0., 0., 0.),
    );
    e.set_slew_rate(100.0);
    let mut out = String::from("t,steering,throttle\n");
    let mut t = 0.0;
    while let Drive::Pwm((st, th), _) = e.step(t, &Pose::new(0., 0., 0.), (0.0, 0.0)) {
        out += &format!("{t:.2},{st},{th}\n");
        t += 0.1;
    }
    out
}

/// How many times the wall clock the SITL runs for hull `hull` of [`identify_hulls`]: 10, but
/// 5 for the heavy hull, and every hull is held to the issue's bounds (10 % for the dampings
/// and thrusts, 0.02 absolute for `a23` and `a32`).
///
/// The heavy hull slides and turns little, and its `a23` is identified from the transient after
/// each steering change, so it follows their timing, and at 10x a millisecond that pymavlink,
/// MAVProxy or the SITL waits for a core is 10 ms of the boat's. Measured on 22 Dec with the SITL's
/// 100 Hz truth log beside the tlog: fitted with the SITL's own servo PWM instead of the track,
/// five drives (three at 10x, two at 5x with the suite beside) gave `a23` 0.0002-0.0007; with the
/// track, which put each steering change within -20..+10 ms of the SITL's clock, 0.0009-0.0185.
/// Fourteen 10x tlogs of the heavy hull (nothing else running, the identify tests or busy loops
/// beside, once the whole suite): `a23` 0.0009-0.0185 (mean 0.0096); two clean-clone CI runs, the
/// test sharing the two cores with the suite: 0.0205 and 0.0357 (`a22` and `b2` 5.7 % off then), so
/// the test runs alone (`.config/nextest.toml`). At 5x, six drives with nothing else running: `a23`
/// 0.0011-0.0112 (mean 0.0047), every parameter within 1.92 %; two with the whole suite beside:
/// 0.0009 and 0.0136. The other hulls at 10x within 1.64 % and 0.0045 over six drives each. A
/// boat's log runs at 1x. See docs/identify.md.
fn speedup(hull: usize) -> f64 {
    if hull == HEAVY {
        5.0
    } else {
        10.0
    }
}

#[test]
fn mavproxy_records_a_tlog_of_a_pymavlink_driven_manoeuvre() {
    let mut failed = Vec::new();
    for (hull, (name, t)) in identify_hulls().into_iter().enumerate() {
        let f = drive_and_identify(&t, speedup(hull));
        eprintln!("{name}\ntruth {t:?}\nfit   {f:?}");
        let e = ParamErrors::of(&t, &f);
        eprintln!(
            "errors: rel a11 a22 a33 b1 b2 b3 {:.4?}, abs a23 a32 {:.4?}",
            e.rel, e.abs
        );
        for (param, err) in e.beyond_issue() {
            failed.push(format!("{name}: {param} off by {err:.4}"));
        }
    }
    assert!(failed.is_empty(), "{failed:#?}");
}

/// MAVProxy records the pymavlink-driven manoeuvre on a SITL with the truth hull `v`; the
/// vessel `holdfast identify --log mav.tlog` fits.
fn drive_and_identify(v: &VesselParams, speedup: f64) -> VesselParams {
    let v = *v;
    let py = venv_python();
    let dir = scratch_dir("tlog");
    let sched = dir.join("schedule.csv");
    std::fs::write(&sched, schedule()).unwrap();
    let sets: Vec<String> = [
        ("a11", v.a11),
        ("a22", v.a22),
        ("a23", v.a23),
        ("a32", v.a32),
        ("a33", v.a33),
        ("b1", v.b1),
        ("b2", v.b2),
        ("b3", v.b3),
    ]
    .iter()
    .map(|(k, x)| format!("vessel.{k}={x:?}"))
    .chain([format!("sim.speedup={speedup:?}")])
    // The SITL's default sensor noise (the helper turns it off) and GPS wander.
    .chain(NOISE.iter().map(|(k, x)| format!("sensors.{k}={x:?}")))
    .collect();
    let sitl = AnySitl::start(&sets);
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let wall = Instant::now();
    let out = format!("--out=udp:127.0.0.1:{port}");
    // MAVProxy asks for its streams again from time to time (REQUEST_DATA_STREAM, 4 Hz by
    // default), over the script's 10 Hz SET_MESSAGE_INTERVAL.
    let mut mp = start_mavproxy(&py, &sitl.tcp, &[&out, "--streamrate=10"], &dir, true);
    // Its console read as it comes, so that a full pipe never stalls it.
    let _console = stdout_lines(&mut mp.0);
    let connect = format!("udpin:127.0.0.1:{port}");
    let schedule = sched.display().to_string();
    let said = run_peer(
        &py,
        "tests/interop/drive_manoeuvre.py",
        ["--connect", &connect, "--schedule", &schedule],
        Duration::from_secs(600),
    );
    eprintln!("{said}");
    // Let MAVProxy write the last frames, then stop it.
    std::thread::sleep(Duration::from_millis(500));
    let _ = writeln!(mp.0.stdin.as_mut().unwrap(), "exit");
    std::thread::sleep(Duration::from_millis(500));
    drop(mp);
    let drive_wall = wall.elapsed().as_secs_f64();
    let tlog = dir.join("mav.tlog");
    assert!(tlog.exists(), "no {}", tlog.display());
    // pymavlink's tlog reader: the frames the fit needs, over the whole manoeuvre in
    // autopilot time (the tlog's own stamps are MAVProxy's wall clock, compressed by the
    // speedup).
    let count = Command::new(&py)
        .arg("-c")
        .arg(
            r#"
import sys, collections
from pymavlink import mavutil
m = mavutil.mavlink_connection(sys.argv[1])
n = collections.Counter(); t = []
while True:
    msg = m.recv_match()
    if msg is None: break
    if (msg.get_srcSystem(), msg.get_srcComponent()) != (1, 1): continue
    n[msg.get_type()] += 1
    if msg.get_type() == 'ATTITUDE': t.append(msg.time_boot_ms / 1000.0)
print(n['GLOBAL_POSITION_INT'], n['ATTITUDE'], n['SERVO_OUTPUT_RAW'], n['RC_CHANNELS'], t[-1] - t[0])
"#,
        )
        .arg(&tlog)
        .output()
        .expect("pymavlink reads the tlog");
    let line = String::from_utf8_lossy(&count.stdout);
    let v: Vec<f64> = line
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    eprintln!(
        "tlog: {} GLOBAL_POSITION_INT, {} ATTITUDE, {} SERVO_OUTPUT_RAW, {} RC_CHANNELS over {:.0} s; drive {drive_wall:.1} s wall",
        v[0], v[1], v[2], v[3], v[4]
    );
    // 10 Hz asked: at least 80 % of it over the 300 s manoeuvre.
    let want = 0.8 * 10.0 * DURATION_S;
    assert!(v[0] > want && v[1] > want && v[2] > want, "{line}");
    assert!(v[4] > DURATION_S, "{line}");
    let f = identify_from_the_tlog(&tlog, &dir);
    drop(sitl);
    let _ = std::fs::remove_dir_all(&dir);
    f
}

/// `holdfast identify --log mav.tlog --out vessel.toml`, which `holdfast run` loads.
fn identify_from_the_tlog(tlog: &std::path::Path, dir: &std::path::Path) -> VesselParams {
    let out = dir.join("vessel.toml");
    let run = Command::new(env!("CARGO_BIN_EXE_holdfast"))
        .args(["identify", "--log"])
        .arg(tlog)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    eprintln!("{}", String::from_utf8_lossy(&run.stderr));
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let cfg =
        holdfast::companion::CompanionConfig::from_toml(&std::fs::read_to_string(&out).unwrap())
            .expect("holdfast run loads it");
    cfg.controller.vessel
}
