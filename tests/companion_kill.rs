//! kill -9 of the real `holdfast` process while it drives the boat: nothing releases the
//! overrides, so the autopilot (the in-process SITL) must stop the thruster by itself after
//! RC_OVERRIDE_TIME (3 s, simulated), then slews the throttle to trim (MOT_SLEWRATE).

mod companion_support;

use std::process::{Command, Stdio};

use companion_support::*;
use holdfast_mav::RoverMode;
use mavlink::dialects::ardupilotmega::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_leaves_the_thruster_to_rc_override_time() {
    let speedup = 4.0;
    let sitl = spawn_sitl(sitl_config(speedup)).await;
    let port = sitl.tcp_port().unwrap();
    let log = std::env::temp_dir().join(format!("holdfast-kill-{}.log", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_holdfast"))
        .args(["run", "--address", &format!("tcpout:127.0.0.1:{port}")])
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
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
    child.kill().expect("SIGKILL");
    let t_kill = sitl.truth().t;
    let pwm_at_kill = sitl.truth().throttle_pwm;
    child.wait().unwrap();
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
    let _ = std::fs::remove_file(&log);
    sitl.shutdown().await;
}
