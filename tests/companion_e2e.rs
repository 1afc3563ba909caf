//! holdfast against the in-process SITL over loopback TCP, sped up: the engage flows and the
//! failsafes. Assertions are on simulated time and the SITL's truth.

mod companion_support;

use companion_support::*;
use holdfast::companion::spawn;
use holdfast_mav::{Address, RoverMode};
use mavlink::dialects::ardupilotmega::*;

const SPEEDUP: f64 = 5.0;

/// Pressing HOLD while the boat coasts: holdfast captures the pose at the press, takes MANUAL
/// and brings the boat back to it, within 0.5 m and 5 deg, and stays there.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hold_pressed_while_coasting_returns_to_the_captured_pose() {
    hold_while_coasting(sitl_config(SPEEDUP)).await;
}

/// The same with the SITL's default sensor noise (GPS 0.2 m and 0.05 m/s, compass 1 deg).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hold_while_coasting_with_gps_and_compass_noise() {
    let mut c = sitl_config(SPEEDUP);
    let d = holdfast_sitl::SitlConfig::default().sensors;
    c.sensors.gps_noise_m = d.gps_noise_m;
    c.sensors.gps_vel_noise_m_s = d.gps_vel_noise_m_s;
    c.sensors.compass_noise_deg = d.compass_noise_deg;
    hold_while_coasting(c).await;
}

async fn hold_while_coasting(c: holdfast_sitl::SitlConfig) {
    let home = c.home();
    let sitl = spawn_sitl(c).await;
    let holdfast = spawn(holdfast_config(&sitl)).unwrap();
    let mut g = Gcs::connect(sitl.tcp_addr().unwrap()).await.unwrap();
    arm_and_drive(&mut g, &sitl, 1560, 1750, 8.0).await;
    let speed = sitl.truth().nu[0];
    assert!(speed > 0.3, "coasting forward at {speed} m/s");
    assert_eq!(
        g.set_mode(RoverMode::Hold).await.unwrap(),
        MavResult::MAV_RESULT_ACCEPTED
    );
    g.wait_text("pressed").await.unwrap();
    g.wait_mode(Some(RoverMode::Manual)).await.unwrap();
    g.wait_text("engaged").await.unwrap();
    let s = holdfast.status();
    assert_eq!(s.phase, "engaged");
    let target = s.target_geo.expect("target");
    let yaw = s.target.unwrap().to_ned().2;
    // It coasts on past the target, then comes back.
    let t_engaged = sitl.truth().t;
    until_sim(&sitl, t_engaged + 3.0).await;
    let (away, _) = error_to(&sitl, home, target, yaw);
    assert!(away > 0.5, "the boat coasted past the target ({away:.2} m)");
    // Back within 0.5 m and 5 deg within 90 s of the press, and still there 30 s later.
    let trace = track(&sitl, home, target, yaw, t_engaged + 120.0).await;
    let (settle, worst) = settled(&trace, 0.5, 5.0, t_engaged + 90.0);
    let settle = settle.expect("inside the tolerance at the end");
    eprintln!(
        "HOLD: settled {:.1} s after engaging; worst after 90 s {worst:?}",
        settle - t_engaged
    );
    assert!(
        settle - t_engaged <= 90.0,
        "settled only after {:.1} s",
        settle - t_engaged
    );
    assert!(
        worst.0 < 0.5 && worst.1 < 5.0,
        "worst error while holding: {worst:?}"
    );
    assert_eq!(holdfast.status().phase, "engaged");
    // Coasting past the target puts z2_inf beyond z2_tol2: the MCC must have run (Figure 4),
    // and the controller stepped at 10 Hz over the minute of holding.
    assert!(g.saw_text("MCC on"), "no 'MCC on' STATUSTEXT");
    let steps = holdfast.status().steps;
    assert!(steps > 300, "only {steps} controller steps");
    g.drain();
    let names: Vec<_> = g.named.iter().map(|(n, _)| n.as_str()).collect();
    for n in ["z2_inf", "pos_err", "hdg_err"] {
        assert!(
            names.contains(&n),
            "NAMED_VALUE_FLOAT {n} missing: {names:?}"
        );
    }
    holdfast.stop().await.unwrap();
    sitl.shutdown().await;
}

/// DO_REPOSITION (COMMAND_INT) to holdfast's component, 10 m away with the heading 90 deg from
/// the boat's, no wind: within 0.5 m and 5 deg inside 90 simulated s, and it stays.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reposition_10m_away_and_90_degrees_round() {
    let sitl = spawn_sitl(sitl_config(SPEEDUP)).await;
    let home = sitl_config(SPEEDUP).home();
    let holdfast = spawn(holdfast_config(&sitl)).unwrap();
    let mut g = Gcs::connect(sitl.tcp_addr().unwrap()).await.unwrap();
    g.recv_match("autopilot HEARTBEAT", |h, m| {
        matches!(m, MavMessage::HEARTBEAT(_)) && h.system_id == 1
    })
    .await
    .unwrap();
    g.arm_accepted().await.unwrap();
    assert_eq!(
        g.set_mode(RoverMode::Hold).await.unwrap(),
        MavResult::MAV_RESULT_ACCEPTED
    );
    // holdfast needs a fix; HOLD at start is not a press (no transition seen yet or seen).
    wait_for(&sitl, "holdfast connected", 30.0, || {
        holdfast.status().connected
    })
    .await;
    until_sim(&sitl, sitl.truth().t + 2.0).await;
    let (_, n0, e0, yaw0) = truth_ne(&sitl);
    let target = geo_at(home, n0 + 6.0, e0 + 8.0);
    let target_yaw = yaw0 + std::f64::consts::FRAC_PI_2;
    let (lat, lon, _) = target.to_e7();
    g.send(&MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: -1.0,
        param2: 0.0,
        param3: 0.0,
        param4: target_yaw.to_degrees() as f32,
        x: lat,
        y: lon,
        z: 0.0,
        command: MavCmd::MAV_CMD_DO_REPOSITION,
        target_system: 255,
        target_component: 191,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        current: 0,
        autocontinue: 0,
    }))
    .await
    .unwrap();
    let r = g
        .ack_from(Address::new(255, 191), MavCmd::MAV_CMD_DO_REPOSITION)
        .await
        .unwrap();
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    let t0 = sitl.truth().t;
    g.wait_mode(Some(RoverMode::Manual)).await.unwrap();
    let trace = track(&sitl, home, target, target_yaw, t0 + 120.0).await;
    let (settle, worst) = settled(&trace, 0.5, 5.0, t0 + 90.0);
    let settle = settle.expect("inside the tolerance at the end");
    eprintln!(
        "reposition: settled {:.1} s after the command; worst after 90 s {worst:?}",
        settle - t0
    );
    assert!(
        settle - t0 <= 90.0,
        "settled only after {:.1} s",
        settle - t0
    );
    assert!(
        worst.0 < 0.5 && worst.1 < 5.0,
        "worst error after 90 s: {worst:?}"
    );
    holdfast.stop().await.unwrap();
    sitl.shutdown().await;
}

/// Armed, driven a little, HOLD pressed and holdfast engaged: the start of the failsafe tests.
async fn engaged(
    speedup: f64,
) -> (
    holdfast_sitl::SitlHandle,
    holdfast::companion::CompanionHandle,
    Gcs,
) {
    let sitl = spawn_sitl(sitl_config(speedup)).await;
    let holdfast = spawn(holdfast_config(&sitl)).unwrap();
    let mut g = Gcs::connect(sitl.tcp_addr().unwrap()).await.unwrap();
    arm_and_drive(&mut g, &sitl, 1500, 1700, 3.0).await;
    assert_eq!(
        g.set_mode(RoverMode::Hold).await.unwrap(),
        MavResult::MAV_RESULT_ACCEPTED
    );
    g.wait_mode(Some(RoverMode::Manual)).await.unwrap();
    g.wait_text("engaged").await.unwrap();
    until_sim(&sitl, sitl.truth().t + 2.0).await;
    assert!(holdfast.status().pwm.is_some(), "overriding");
    (sitl, holdfast, g)
}

/// An operator's mode change: holdfast releases its overrides within one control step of
/// seeing the new mode, and does not command a mode itself.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn operator_mode_change_releases_overrides_within_one_step() {
    let (sitl, holdfast, mut g) = engaged(SPEEDUP).await;
    let period = 0.1;
    let t_change = sitl.truth().t;
    assert_eq!(
        g.set_mode(RoverMode::Loiter).await.unwrap(),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let t_released = wait_for(&sitl, "overrides released", 2.0, || {
        holdfast.status().pwm.is_none()
    })
    .await;
    let s = holdfast.status();
    assert_eq!(s.phase, "idle");
    // The autopilot's HEARTBEAT (10 Hz on holdfast's link) shows the change within a step;
    // no override step is taken after it.
    assert!(
        t_released - t_change <= 2.0 * period + 0.05,
        "released {:.3} s after the change",
        t_released - t_change
    );
    let last_step = s.last_step_t.unwrap();
    assert!(
        last_step <= t_change + period + 0.05,
        "step at {last_step} after change at {t_change}"
    );
    g.wait_text("operator chose LOITER").await.unwrap();
    // The boat stays in LOITER: holdfast commanded nothing.
    until_sim(&sitl, sitl.truth().t + 2.0).await;
    g.drain();
    assert_eq!(
        g.last_heartbeat.unwrap().custom_mode,
        RoverMode::Loiter.number()
    );
    holdfast.stop().await.unwrap();
    sitl.shutdown().await;
}

/// Telemetry stalled by the SITL's fault injection (SIM_TLM_STALL): holdfast stops overriding
/// within the stale limit (0.5 s), says so, and puts the boat in HOLD, which it does not take
/// as a new press.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn telemetry_stall_stops_overriding_within_the_stale_limit() {
    let (sitl, holdfast, mut g) = engaged(SPEEDUP).await;
    let t_stall = sitl.truth().t;
    g.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 5.0,
        target_system: 1,
        target_component: 1,
        param_id: "SIM_TLM_STALL".into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    }))
    .await
    .unwrap();
    let t_released = wait_for(&sitl, "overrides released", 3.0, || {
        holdfast.status().pwm.is_none()
    })
    .await;
    let last_step = holdfast.status().last_step_t.unwrap();
    eprintln!(
        "stall: last step {:.3} s, released {:.3} s after the stall was requested",
        last_step - t_stall,
        t_released - t_stall
    );
    // The last sample before the stall is at most one telemetry period before it; release
    // comes at most the stale limit after that sample, plus scheduling slack.
    assert!(
        t_released - last_step <= 0.5 + 0.15,
        "released {:.3} s after the last sample",
        t_released - last_step
    );
    assert!(
        t_released - t_stall <= 0.5 + 0.25,
        "released {:.3} s after the stall",
        t_released - t_stall
    );
    g.wait_text("telemetry stale").await.unwrap();
    g.wait_mode(Some(RoverMode::Hold)).await.unwrap();
    // After the stall the telemetry resumes; holdfast stays out (its own HOLD is no press).
    until_sim(&sitl, t_stall + 8.0).await;
    assert_eq!(holdfast.status().phase, "idle");
    assert!(holdfast.status().pwm.is_none());
    holdfast.stop().await.unwrap();
    sitl.shutdown().await;
}

/// The disengage command (COMPONENT_ARM_DISARM param1 = 0 to holdfast's component) lets go and
/// leaves the boat in HOLD; the stop of the library handle does the same.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn disengage_command_and_shutdown_leave_the_boat_in_hold() {
    let (sitl, holdfast, mut g) = engaged(SPEEDUP).await;
    let r = g
        .command_to(
            Address::new(255, 191),
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
        .unwrap();
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    g.wait_mode(Some(RoverMode::Hold)).await.unwrap();
    g.wait_text("disengaged").await.unwrap();
    assert!(holdfast.status().pwm.is_none());
    until_sim(&sitl, sitl.truth().t + 2.0).await;
    assert_eq!(
        holdfast.status().phase,
        "idle",
        "its own HOLD is not a press"
    );
    // Engage again at the current pose (COMPONENT_ARM param1 = 1), then stop the companion.
    let r = g
        .command_to(
            Address::new(255, 191),
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
        .unwrap();
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    g.wait_mode(Some(RoverMode::Manual)).await.unwrap();
    holdfast.stop().await.unwrap();
    g.wait_mode(Some(RoverMode::Hold)).await.unwrap();
    g.wait_text("shutting down").await.unwrap();
    sitl.shutdown().await;
}

/// Pilot input: a watched RC channel holdfast does not drive (here ch4) moves beyond the
/// deadband in RC_CHANNELS. holdfast releases and leaves the boat in MANUAL for the pilot.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stick_input_releases_and_leaves_manual() {
    let sitl = spawn_sitl(sitl_config(SPEEDUP)).await;
    let mut cfg = holdfast_config(&sitl);
    cfg.rc.watch_channels = vec![1, 3, 4];
    let holdfast = spawn(cfg).unwrap();
    let mut g = Gcs::connect(sitl.tcp_addr().unwrap()).await.unwrap();
    arm_and_drive(&mut g, &sitl, 1500, 1700, 3.0).await;
    assert_eq!(
        g.set_mode(RoverMode::Hold).await.unwrap(),
        MavResult::MAV_RESULT_ACCEPTED
    );
    g.wait_text("engaged").await.unwrap();
    until_sim(&sitl, sitl.truth().t + 2.0).await;
    assert!(holdfast.status().pwm.is_some());
    // The "pilot" (a ground station with the GCS sysid) moves the yaw stick, ch4 only.
    g.send(&MavMessage::RC_CHANNELS_OVERRIDE(
        RC_CHANNELS_OVERRIDE_DATA {
            chan1_raw: u16::MAX,
            chan2_raw: u16::MAX,
            chan3_raw: u16::MAX,
            chan4_raw: 1800,
            chan5_raw: u16::MAX,
            chan6_raw: u16::MAX,
            chan7_raw: u16::MAX,
            chan8_raw: u16::MAX,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        },
    ))
    .await
    .unwrap();
    // RC_CHANNELS comes at 5 Hz: released within a couple of its periods.
    wait_for(&sitl, "released on stick input", 1.0, || {
        holdfast.status().pwm.is_none()
    })
    .await;
    g.wait_text("pilot stick input").await.unwrap();
    assert_eq!(holdfast.status().phase, "idle");
    until_sim(&sitl, sitl.truth().t + 2.0).await;
    g.drain();
    assert_eq!(
        g.last_heartbeat.clone().unwrap().custom_mode,
        RoverMode::Manual.number(),
        "left in MANUAL"
    );
    holdfast.stop().await.unwrap();
    sitl.shutdown().await;
}
