//! kill -9 of the real `holdfast` process while it drives the boat: nothing releases the
//! overrides, so the autopilot (the in-process SITL) must stop the thruster by itself after
//! RC_OVERRIDE_TIME (3 s, simulated), then slews the throttle to trim (MOT_SLEWRATE). The
//! flight log, written out every `FLUSH_PERIOD_S`, ends at most that long before the kill.

mod companion_support;

use companion_support::*;
use holdfast::companion::flightlog::FLUSH_PERIOD_S;
use holdfast_mav::RoverMode;
use mavlink::dialects::ardupilotmega::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_leaves_the_thruster_to_rc_override_time() {
    let speedup = 4.0;
    let sitl = spawn_sitl(sitl_config(speedup)).await;
    let port = sitl.tcp_port().unwrap();
    let dir = scratch_dir("kill");
    let (log, csv) = (dir.join("holdfast.log"), dir.join("flight.csv"));
    let mut child = holdfast_run(&format!("127.0.0.1:{port}"))
        .arg("--csv")
        .arg(&csv)
        .env("RUST_LOG", "info")
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("holdfast starts");
    let mut g = Gcs::connect(sitl.tcp_addr().unwrap()).await.unwrap();
    arm_and_drive(&mut g, &sitl, 1500, 1800, 6.0).await;
    assert_eq!(
        g.set_mode(RoverMode::Hold).await.unwrap(),
        MavResult::MAV_RESULT_ACCEPTED
    );
    g.wait_mode(Some(RoverMode::Manual)).await.unwrap();
    g.wait_text("engaged").await.unwrap();
    // Kill while it commands real thrust (it is bringing the boat back).
    wait_for(&sitl, "holdfast commanding thrust", 20.0, || {
        (sitl.truth().throttle_pwm - 1500.0).abs() > 60.0
    })
    .await;
    let t_before = sitl.truth().t;
    child.kill().expect("SIGKILL");
    let t_kill = sitl.truth().t;
    child.wait().unwrap();
    // The flight log's last row written out: a control step at most one flush period and a
    // control step before the kill (plus the scheduling between reading the SITL's time and
    // the signal landing, at 4x).
    let text = std::fs::read_to_string(&csv).unwrap();
    let last: f64 = text
        .lines()
        .last()
        .and_then(|l| l.split(',').next())
        .and_then(|t| t.parse().ok())
        .expect("a last row");
    assert!(
        last >= t_before - FLUSH_PERIOD_S - 0.1 - 0.1 && last <= t_kill + 0.05,
        "last row at {last:.2} s, killed between {t_before:.2} and {t_kill:.2} s"
    );
    let _ = std::fs::remove_file(&csv);
    let pwm_at_kill = sitl.truth().throttle_pwm;
    // The last override holds until it lapses...
    until_sim(&sitl, t_kill + 2.5).await;
    assert!(
        (sitl.truth().throttle_pwm - 1500.0).abs() > 20.0,
        "override lapsed early: {} at {:.2} s after the kill (was {pwm_at_kill})",
        sitl.truth().throttle_pwm,
        sitl.truth().t - t_kill
    );
    // ... and then it lapses: the throttle heads back to trim, at MOT_SLEWRATE (100 %/s of
    // the range: at most 1 s to trim, AP_MotorsUGV::output_throttle).
    let held = sitl.truth().throttle_pwm;
    let t_lapse = wait_for(&sitl, "the override lapsing", 2.0, || {
        (sitl.truth().throttle_pwm - held).abs() > 10.0
    })
    .await;
    let after = t_lapse - t_kill;
    assert!(
        (2.5..=3.3).contains(&after),
        "the override lapsed {after:.2} s after the kill"
    );
    let t_stop = wait_for(&sitl, "throttle back to trim", 2.0, || {
        sitl.truth().throttle_pwm == 1500.0
    })
    .await;
    assert!(
        t_stop - t_lapse <= 1.05,
        "trim {:.2} s after the lapse",
        t_stop - t_lapse
    );
    until_sim(&sitl, t_stop + 2.0).await;
    assert!(
        sitl.truth().thrust.abs() < 1e-3,
        "thrust {}",
        sitl.truth().thrust
    );
    let _ = std::fs::remove_dir_all(&dir);
    sitl.shutdown().await;
}
