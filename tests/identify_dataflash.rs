//! The DataFlash `.bin` path end to end: the SITL (on the lock-step harness) is driven in
//! MANUAL through RC overrides, writes its `.bin` as ArduPilot would, and
//! `holdfast::identify::dataflash::read` gives back what the SITL's truth and outputs were.
//! The same file is read by pymavlink's DFReader (a reader nobody here wrote) and both views
//! compared; the SITL service writes the file named by `sim.dataflash_log`, and keeps running
//! when the disk is full. Truncated and mutated logs never panic the reader.

mod companion_support;

use std::process::Command;

use holdfast::identify::log::{DriveLog, LogError};
use holdfast::identify::{dataflash, rms};
use holdfast::lockstep::{Op, Scenario};
use holdfast_core::model::frames::{wrap_pi, yaw_ned_to_psi, GeoPoint, LocalFrame};
use holdfast_mav::RoverMode;
use holdfast_sitl::physics::Truth;
use holdfast_sitl::{Sitl, SitlConfig};
use proptest::prelude::*;

/// A drive in MANUAL with the SITL's default sensor noise: surge, turns both ways, astern.
/// Returns the `.bin` and the truth after every physics step.
fn manual_drive(seed: u64, duration: f64) -> (Vec<u8>, Vec<Truth>) {
    let mut sc = Scenario::quiet(seed);
    sc.sitl.sensors = SitlConfig::default().sensors;
    let legs = [
        (2.0, 1500, 1800),
        (12.0, 1800, 1750),
        (22.0, 1200, 1750),
        (32.0, 1500, 1300),
        (42.0, 1650, 1850),
    ];
    sc.script = vec![(1.0, Op::Arm), (1.0, Op::Mode(RoverMode::Manual))];
    for (t, steering, throttle) in legs {
        sc.script.push((t, Op::Drive { steering, throttle }));
    }
    sc.script.push((52.0, Op::StopDriving));
    let mut s = sc.start().expect("scenario starts");
    s.h.vehicle.start_dataflash();
    let mut truth = Vec::new();
    while s.t() < duration {
        s.step();
        truth.push(s.h.truth());
    }
    let bin = s.h.vehicle.dataflash().expect("started").take();
    (bin, truth)
}

/// The truth at a sample's time: the log's clock starts at the vehicle's first step, the
/// first truth pushed.
fn truth_at(truth: &[Truth], t: f64) -> &Truth {
    let dt = truth[1].t - truth[0].t;
    let k = ((t / dt).round() as usize).min(truth.len() - 1);
    &truth[k]
}

fn max_abs(xs: &[f64]) -> f64 {
    xs.iter().fold(0.0, |m, x| m.max(x.abs()))
}

#[test]
fn a_minute_of_manual_driving_reads_back_as_the_truth() {
    let (bin, truth) = manual_drive(3, 60.0);
    let log = dataflash::read(&bin).expect("the SITL's log reads");
    assert_eq!(log.kind, holdfast::identify::log::LogKind::Dataflash);
    // ATT at 10 Hz from the first step.
    assert!(
        (599..=601).contains(&log.samples.len()),
        "{}",
        log.samples.len()
    );
    let t0 = truth[0];
    let (e0, n0) = (t0.east(), t0.north());
    let travelled: f64 = truth
        .windows(2)
        .map(|w| (w[1].east() - w[0].east()).hypot(w[1].north() - w[0].north()))
        .sum();
    assert!(travelled > 20.0, "the drive moved {travelled:.1} m");

    // The log's frame is fixed at its first position (the estimate's, with its GPS error),
    // the truth's at home: compare after removing the mean offset, and bound that offset.
    let d: Vec<(f64, f64)> = log
        .samples
        .iter()
        .map(|s| {
            let tr = truth_at(&truth, s.t);
            (s.east - (tr.east() - e0), s.north - (tr.north() - n0))
        })
        .collect();
    let m = d.len() as f64;
    let offset = (
        d.iter().map(|x| x.0).sum::<f64>() / m,
        d.iter().map(|x| x.1).sum::<f64>() / m,
    );
    let (mut pos, mut head, mut vel, mut rate) = (vec![], vec![], vec![], vec![]);
    for (s, (de, dn)) in log.samples.iter().zip(&d) {
        let tr = truth_at(&truth, s.t);
        pos.push((de - offset.0).hypot(dn - offset.1));
        head.push(wrap_pi(s.psi - tr.eta[2]).to_degrees());
        let (vn, ve, _) = tr.ned_velocity();
        let (e, n) = s.vel_en.expect("XKF1 velocity");
        vel.push((e - ve).hypot(n - vn));
        rate.push(s.yaw_rate.expect("IMU yaw rate") - tr.nu[2]);
        assert_eq!(
            s.pwm,
            Some((tr.steering_pwm, tr.throttle_pwm)),
            "RCOU is what drove the thrusters at t = {}",
            s.t
        );
    }
    let line = format!(
        "frame offset {:.3} m, position error RMS {:.3} m max {:.3} m, heading RMS {:.2} deg max {:.2} deg, \
         velocity RMS {:.3} m/s, yaw rate RMS {:.4} rad/s",
        offset.0.hypot(offset.1),
        rms(&pos),
        max_abs(&pos),
        rms(&head),
        max_abs(&head),
        rms(&vel),
        rms(&rate)
    );
    eprintln!("{line}");
    // What the autopilot estimates with 0.2 m GPS and 1 deg compass noise, against the truth.
    assert!(offset.0.hypot(offset.1) < 1.0, "{line}");
    assert!(rms(&pos) < 0.5 && max_abs(&pos) < 1.5, "{line}");
    assert!(rms(&head) < 2.0 && max_abs(&head) < 6.0, "{line}");
    assert!(rms(&vel) < 0.25, "{line}");
    assert!(rms(&rate) < 0.05, "{line}");
    // Every SITL parameter, with its value.
    assert_eq!(log.params.len(), holdfast_sitl::params::TABLE.len());
    assert_eq!(log.params.get("SERVO3_MAX"), Some(&1900.0));
    assert_eq!(log.params.get("RC1_DZ"), Some(&30.0));
}

#[test]
fn a_parameter_change_is_logged() {
    let mut sc = Scenario::quiet(1);
    sc.script = vec![(2.0, Op::SetVehicleParam("MOT_THR_MAX", 80.0))];
    let mut s = sc.start().unwrap();
    s.h.vehicle.start_dataflash();
    s.run_until(4.0);
    let log = dataflash::read(&s.h.vehicle.dataflash().unwrap().take()).unwrap();
    assert_eq!(log.params.get("MOT_THR_MAX"), Some(&80.0));
}

fn py_rows(v: &serde_json::Value, key: &str) -> Vec<Vec<f64>> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key} in pymavlink's output"))
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

/// pymavlink's DFReader reads the SITL's `.bin` (every FMT, every record) and decodes the
/// same values as holdfast's reader.
#[test]
fn pymavlink_reads_the_sitls_log_as_holdfast_does() {
    let py = companion_support::venv_python();
    let (bin, _) = manual_drive(5, 20.0);
    let path = std::env::temp_dir().join(format!("holdfast-df-{}.bin", std::process::id()));
    std::fs::write(&path, &bin).unwrap();
    let out = Command::new(py)
        .arg(companion_support::root().join("tests/interop/dataflash_read.py"))
        .arg(&path)
        .output()
        .expect("python runs");
    let _ = std::fs::remove_file(&path);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let formats: Vec<&str> = v["formats"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    for name in [
        "FMT", "PARM", "MSG", "MODE", "GPS", "ATT", "POS", "XKF1", "IMU", "RCIN", "RCOU",
    ] {
        assert!(formats.contains(&name), "{name} in {formats:?}");
    }
    let log: DriveLog = dataflash::read(&bin).unwrap();
    let att = py_rows(&v, "ATT");
    let pos = py_rows(&v, "POS");
    let rcou = py_rows(&v, "RCOU");
    let xkf = py_rows(&v, "XKF1");
    let imu = py_rows(&v, "IMU");
    assert_eq!(att.len(), log.samples.len());
    assert_eq!(
        (pos.len(), rcou.len(), xkf.len()),
        (att.len(), att.len(), att.len())
    );
    let frame = LocalFrame::new(GeoPoint::new(pos[0][1], pos[0][2], 0.0));
    for (k, s) in log.samples.iter().enumerate() {
        assert!(((att[k][0] - att[0][0]) * 1e-6 - s.t).abs() < 1e-9);
        assert!(wrap_pi(yaw_ned_to_psi(att[k][1].to_radians()) - s.psi).abs() < 1e-9);
        let ned = frame.to_ned(&GeoPoint::new(pos[k][1], pos[k][2], 0.0));
        assert!((ned[0] - s.north).abs() < 1e-6 && (ned[1] - s.east).abs() < 1e-6);
        assert_eq!(s.pwm, Some((rcou[k][1], rcou[k][2])));
        let (e, n) = s.vel_en.unwrap();
        assert!((xkf[k][2] - n).abs() < 1e-9 && (xkf[k][3] - e).abs() < 1e-9);
        assert!((imu[k][1] + s.yaw_rate.unwrap()).abs() < 1e-9);
    }
    let parm = v["PARM"].as_object().unwrap();
    assert_eq!(parm.len(), log.params.len());
    for (name, value) in parm {
        assert_eq!(
            Some(value.as_f64().unwrap()),
            log.params.get(name).copied(),
            "{name}"
        );
    }
    let gps = py_rows(&v, "GPS");
    assert!(gps.len() >= 95, "GPS at 5 Hz: {}", gps.len());
    assert!(gps.iter().all(|g| g[1] == 3.0), "3D fix throughout");
    let modes = py_rows(&v, "MODE");
    assert_eq!(modes[0][1], 0.0, "MANUAL at start");
    assert!(v["MSG"][0].as_str().unwrap().starts_with("ArduRover"));
    // ArduPilot's units, through the UNIT, MULT and FMTU records.
    let units = &v["units"];
    for (msg, field, unit) in [
        ("ATT", "Yaw", "degheading"),
        ("POS", "Lat", "deglatitude"),
        ("XKF1", "VN", "m/s"),
        ("RCOU", "C3", "us"),
        ("IMU", "GyrZ", "rad/s"),
        ("GPS", "Spd", "m/s"),
    ] {
        assert_eq!(
            units[msg][field].as_str(),
            Some(unit),
            "{msg}.{field}: {units}"
        );
    }
}

/// The SITL service writes the file `sim.dataflash_log` names, to its last record at shutdown.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_sitl_service_writes_its_dataflash_log() {
    let path = std::env::temp_dir().join(format!("holdfast-df-svc-{}.bin", std::process::id()));
    let mut c = SitlConfig::for_tests();
    c.links.udp = String::new();
    c.sim.speedup = 0.0;
    c.sim.dataflash_log = path.display().to_string();
    let sitl = Sitl::spawn(c).await.unwrap();
    let mut w = sitl.truth_watch();
    tokio::time::timeout(companion_support::WALL_TIMEOUT, w.wait_for(|t| t.t > 30.0))
        .await
        .expect("simulates")
        .unwrap();
    drop(w);
    sitl.shutdown().await;
    let bin = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    let log = dataflash::read(&bin).expect("reads");
    let last = log.samples.last().unwrap().t;
    assert!(last > 29.0, "the log reaches the end of the run: {last}");
    assert_eq!(log.params.len(), holdfast_sitl::params::TABLE.len());
}

/// A full disk stops the log, not the simulation.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_stops_the_log_not_the_sitl() {
    let mut c = SitlConfig::for_tests();
    c.links.udp = String::new();
    c.sim.speedup = 0.0;
    c.sim.dataflash_log = "/dev/full".into();
    let sitl = Sitl::spawn(c).await.unwrap();
    let mut w = sitl.truth_watch();
    // Past several 64 KiB writes (about 2.7 kB of records per simulated second).
    tokio::time::timeout(companion_support::WALL_TIMEOUT, w.wait_for(|t| t.t > 120.0))
        .await
        .expect("still simulating")
        .unwrap();
    drop(w);
    sitl.shutdown().await;
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// The SITL's own log cut anywhere or with bytes overwritten: a log or a clear error.
    #[test]
    fn cut_or_damaged_sitl_logs_never_panic(
        cut in 0.0f64..1.0,
        flips in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 0..16),
    ) {
        let (mut bin, _) = shared_drive();
        let n = bin.len();
        for (at, v) in flips {
            bin[((at * n as f64) as usize).min(n - 1)] = v;
        }
        bin.truncate((cut * n as f64) as usize);
        match dataflash::read(&bin) {
            Ok(log) => {
                prop_assert!(log.samples.windows(2).all(|w| w[0].t <= w[1].t));
                prop_assert!(log.samples.iter().all(|s| s.psi.is_finite() && s.east.is_finite()));
            }
            Err(LogError::Corrupt { .. } | LogError::Missing(_)) => {}
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }
}

/// One 20 s drive shared by the proptest cases.
fn shared_drive() -> (Vec<u8>, Vec<Truth>) {
    static BIN: std::sync::OnceLock<(Vec<u8>, Vec<Truth>)> = std::sync::OnceLock::new();
    BIN.get_or_init(|| manual_drive(7, 20.0)).clone()
}
