//! The pure `Vehicle` stepped in a loop: what a GPS loss does to the telemetry (EKF3's
//! constant-position mode), the MANUAL output chain against a hand calculation from
//! ArduPilot's formulas, and the statistics of the GPS wander.

// REQUEST_DATA_STREAM is deprecated but ArduPilot and ground stations use it.
#![allow(deprecated)]

use holdfast_mav::dialect::*;
use holdfast_mav::{msg, Address};
use holdfast_sitl::physics::Physics;
use holdfast_sitl::vehicle::{Outgoing, Vehicle};
use holdfast_sitl::SitlConfig;
use mavlink::{MavHeader, MessageData};

const GCS: Address = Address::new(255, 190);
const PEER: u64 = 7;

fn header() -> MavHeader {
    MavHeader {
        system_id: GCS.system.into(),
        component_id: GCS.component,
        sequence: 0,
    }
}

fn send(v: &mut Vehicle, m: MavMessage) -> Vec<Outgoing> {
    let mut out = Vec::new();
    v.handle(PEER, &header(), &m, &mut out);
    out
}

fn command(v: &mut Vehicle, cmd: MavCmd, p1: f32, p2: f32) -> MavResult {
    let out = send(
        v,
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            target_component: 1,
            command: cmd,
            param1: p1,
            param2: p2,
            ..Default::default()
        }),
    );
    out.iter()
        .find_map(|o| match &o.msg {
            MavMessage::COMMAND_ACK(a) => Some(a.result),
            _ => None,
        })
        .expect("COMMAND_ACK")
}

fn set_param(v: &mut Vehicle, name: &str, value: f32) {
    let out = send(v, msg::param_set(Address::new(1, 1), name, value));
    let echoed = out
        .iter()
        .any(|o| matches!(&o.msg, MavMessage::PARAM_VALUE(p) if p.param_value == value));
    assert!(echoed, "{name} = {value} refused: {out:?}");
}

fn interval(v: &mut Vehicle, id: u32, us: f32) {
    assert_eq!(
        command(v, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id as f32, us),
        MavResult::MAV_RESULT_ACCEPTED
    );
}

fn quiet() -> SitlConfig {
    let mut c = SitlConfig::default();
    c.sensors.gps_noise_m = 0.0;
    c.sensors.gps_vel_noise_m_s = 0.0;
    c.sensors.compass_noise_deg = 0.0;
    c
}

/// Step `n` times, returning every message sent (time-stamped by simulated seconds).
fn run(v: &mut Vehicle, n: usize) -> Vec<(f64, MavMessage)> {
    let mut all = Vec::new();
    let mut out = Vec::new();
    for _ in 0..n {
        out.clear();
        v.step(&mut out);
        let t = v.physics.time();
        all.extend(out.drain(..).map(|o| (t, o.msg)));
    }
    all
}

#[test]
fn gps_loss_freezes_global_position_and_drops_fix_and_ekf_flags() {
    let mut v = Vehicle::new(&quiet());
    v.add_peer(PEER, &mut Vec::new());
    for id in [
        GLOBAL_POSITION_INT_DATA::ID,
        GPS_RAW_INT_DATA::ID,
        EKF_STATUS_REPORT_DATA::ID,
        SYS_STATUS_DATA::ID,
    ] {
        interval(&mut v, id, 100_000.0);
    }
    // Drift a little so a frozen position is not just "at rest".
    v.physics.sensors.gps_noise_m = 0.0;
    set_param(&mut v, "SIM_DIST_FORCE", 5.0);
    let before = run(&mut v, 1000);
    let last_ekf = before.iter().rev().find_map(|(_, m)| match m {
        MavMessage::EKF_STATUS_REPORT(e) => Some(e.flags),
        _ => None,
    });
    let healthy = EkfStatusFlags::EKF_ATTITUDE
        | EkfStatusFlags::EKF_VELOCITY_HORIZ
        | EkfStatusFlags::EKF_POS_HORIZ_REL
        | EkfStatusFlags::EKF_POS_HORIZ_ABS
        | EkfStatusFlags::EKF_PRED_POS_HORIZ_ABS;
    assert!(last_ekf.unwrap().contains(healthy), "{last_ekf:?}");
    let last_sys = before.iter().rev().find_map(|(_, m)| match m {
        MavMessage::SYS_STATUS(s) => Some(s.clone()),
        _ => None,
    });
    let s = last_sys.unwrap();
    let need = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
        | MavSysStatusSensor::MAV_SYS_STATUS_AHRS
        | MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
    for bits in [
        s.onboard_control_sensors_present,
        s.onboard_control_sensors_enabled,
        s.onboard_control_sensors_health,
    ] {
        assert!(bits.contains(need), "{s:?}");
    }

    set_param(&mut v, "SIM_GPS_DISABLE", 1.0);
    let t_lost = v.physics.time();
    let after = run(&mut v, 2000);
    let gpi: Vec<(f64, i32, i32)> = after
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::GLOBAL_POSITION_INT(g) => Some((*t, g.lat, g.lon)),
            _ => None,
        })
        .collect();
    assert!(
        gpi.len() >= 195,
        "GLOBAL_POSITION_INT keeps flowing: {}",
        gpi.len()
    );
    // After EKF3's 7 s of dead reckoning: constant position mode, the position frozen.
    let frozen: Vec<_> = gpi.iter().filter(|(t, ..)| *t > t_lost + 7.5).collect();
    assert!(frozen.len() > 100);
    assert!(
        frozen
            .iter()
            .all(|(_, la, lo)| (*la, *lo) == (frozen[0].1, frozen[0].2)),
        "frozen position"
    );
    // ... while the truth keeps drifting.
    assert!(
        v.truth().north() < -0.5,
        "pushed south: {}",
        v.truth().north()
    );
    for (t, m) in &after {
        match m {
            MavMessage::GPS_RAW_INT(r) => {
                assert_eq!(r.fix_type, GpsFixType::GPS_FIX_TYPE_NO_FIX);
                assert_eq!(r.satellites_visible, 0);
            }
            MavMessage::SYS_STATUS(s) => {
                assert!(!s
                    .onboard_control_sensors_health
                    .contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS));
                assert!(s
                    .onboard_control_sensors_present
                    .contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS));
            }
            MavMessage::EKF_STATUS_REPORT(e) if *t > t_lost + 7.5 => {
                assert!(
                    e.flags.contains(EkfStatusFlags::EKF_CONST_POS_MODE),
                    "{e:?}"
                );
                assert!(!e.flags.intersects(
                    EkfStatusFlags::EKF_POS_HORIZ_ABS
                        | EkfStatusFlags::EKF_POS_HORIZ_REL
                        | EkfStatusFlags::EKF_VELOCITY_HORIZ
                ));
                assert!(e.flags.contains(EkfStatusFlags::EKF_ATTITUDE));
            }
            _ => {}
        }
    }
    assert!(!v.ekf().position_ok());
    // Mode::enter: LOITER needs ekf_position_ok.
    assert_eq!(
        command(&mut v, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 5.0),
        MavResult::MAV_RESULT_FAILED
    );
    // The fix comes back: the EKF resets to it and aids again.
    set_param(&mut v, "SIM_GPS_DISABLE", 0.0);
    run(&mut v, 50);
    assert!(v.ekf().position_ok());
    assert_eq!(
        command(&mut v, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 5.0),
        MavResult::MAV_RESULT_ACCEPTED
    );
}

#[test]
fn ekf_status_report_is_in_extra3_and_requestable() {
    let mut v = Vehicle::new(&quiet());
    v.add_peer(PEER, &mut Vec::new());
    send(
        &mut v,
        MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            target_system: 1,
            target_component: 1,
            req_stream_id: MavDataStream::MAV_DATA_STREAM_EXTRA3,
            req_message_rate: 10,
            start_stop: 1,
        }),
    );
    let n = run(&mut v, 100)
        .iter()
        .filter(|(_, m)| matches!(m, MavMessage::EKF_STATUS_REPORT(_)))
        .count();
    assert!(
        (9..=11).contains(&n),
        "{n} EKF_STATUS_REPORT in 1 s at 10 Hz"
    );
    assert_eq!(
        command(
            &mut v,
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            EKF_STATUS_REPORT_DATA::ID as f32,
            0.0
        ),
        MavResult::MAV_RESULT_ACCEPTED
    );
}

/// RC3_DZ 30, MOT_THR_MIN 10, MOT_SLEWRATE 100, 100 Hz steps, override ch3 1500 -> 1700.
///
/// Hand calculation from ArduPilot's formulas:
/// - `RC_Channel::pwm_to_angle_dz_trim`: trim_high = 1500 + 30 = 1530;
///   control_in = 100 * (1700 - 1530) / (1900 - 1530) = 17000 / 370 = 45 (integer division).
/// - `AP_MotorsUGV::slew_limit_throttle`: 100 %/s x 0.01 s = 1 % per step, so after k steps
///   the throttle is min(k, 45) %.
/// - `get_scaled_throttle` with MOT_THR_MIN 10: 10 + throttle x (100 - 10) / 100 = 10 + 0.9 k.
/// - `SRV_Channel::pwm_from_angle` (SERVO3 1100/1500/1900, high_out 100):
///   1500 + trunc((10 + 0.9 k) x 400 / 100):
///   k = 1 -> 1500 + trunc(43.6) = 1543; k = 2 -> 1547 (47.2); k = 5 -> 1558 (58.0);
///   k = 10 -> 1576 (76.0); k = 45 and on -> 1500 + trunc(202.0) = 1702.
/// - HOLD afterwards: throttle 0 slewed down 1 % per step: 44 % -> 10 + 39.6 = 49.6 ->
///   1500 + trunc(198.4) = 1698; ... 1 % -> 1543; 0 % -> no THR_MIN -> 1500 (45 steps).
/// - Steering ch1 1600 with RC1_DZ 30: 4500 x 70 / 370 = 851 -> SERVO1 1500 + trunc(851 x
///   400 / 4500 = 75.6) = 1575.
#[test]
fn manual_chain_matches_the_hand_calculation() {
    let mut v = Vehicle::new(&quiet());
    v.add_peer(PEER, &mut Vec::new());
    interval(&mut v, SERVO_OUTPUT_RAW_DATA::ID, 10_000.0);
    set_param(&mut v, "RC3_DZ", 30.0);
    set_param(&mut v, "MOT_THR_MIN", 10.0);
    set_param(&mut v, "MOT_SLEWRATE", 100.0);
    assert_eq!(
        command(&mut v, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
        MavResult::MAV_RESULT_ACCEPTED
    );
    run(&mut v, 10);
    let servo = |msgs: &[(f64, MavMessage)]| -> Vec<(u16, u16)> {
        msgs.iter()
            .filter_map(|(_, m)| match m {
                MavMessage::SERVO_OUTPUT_RAW(s) => Some((s.servo1_raw, s.servo3_raw)),
                _ => None,
            })
            .collect()
    };
    assert!(servo(&run(&mut v, 5)).iter().all(|s| *s == (1500, 1500)));
    let mut ch = RC_CHANNELS_OVERRIDE_DATA {
        target_system: 1,
        target_component: 1,
        chan1_raw: 1600,
        chan3_raw: 1700,
        ..Default::default()
    };
    for c in [
        &mut ch.chan2_raw,
        &mut ch.chan4_raw,
        &mut ch.chan5_raw,
        &mut ch.chan6_raw,
        &mut ch.chan7_raw,
        &mut ch.chan8_raw,
    ] {
        *c = u16::MAX;
    }
    send(&mut v, MavMessage::RC_CHANNELS_OVERRIDE(ch));
    let s = servo(&run(&mut v, 60));
    assert_eq!(s.len(), 60);
    let thr: Vec<u16> = s.iter().map(|x| x.1).collect();
    assert_eq!((thr[0], thr[1], thr[4], thr[9]), (1543, 1547, 1558, 1576));
    assert!(thr[44..].iter().all(|&x| x == 1702), "{thr:?}");
    for k in 1..=45usize {
        let expected = 1500 + ((10.0 + 0.9 * k as f64) * 4.0) as u16;
        assert_eq!(thr[k - 1], expected, "step {k}");
    }
    assert!(s.iter().all(|x| x.0 == 1575), "steering {s:?}");
    // HOLD: zero throttle through the same slew and THR_MIN.
    assert_eq!(
        command(&mut v, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 4.0),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let s = servo(&run(&mut v, 50));
    assert_eq!(s[0], (1500, 1698));
    assert_eq!(s[43].1, 1543);
    assert!(s[44..].iter().all(|x| *x == (1500, 1500)), "{s:?}");
}

/// The GPS error's slow part is first-order Gauss-Markov: its lag-one autocorrelation at the
/// fix period T gives back the time constant, tc = -T / ln(rho), and its spread the std.
#[test]
fn gps_wander_has_the_configured_correlation_time() {
    let mut c = quiet();
    c.sim.rate_hz = 10.0;
    c.sensors.gps_rate_hz = 5.0;
    c.sensors.gps_wander_m = 0.5;
    c.sensors.gps_wander_tc_s = 20.0;
    let mut p = Physics::new(&c);
    let mut err = Vec::new();
    let mut last_t = -1.0;
    for _ in 0..(10.0 * 20_000.0) as usize {
        p.step();
        let g = p.measurement().gps.unwrap();
        if g.t > last_t {
            last_t = g.t;
            err.push(g.north - p.truth().north());
        }
    }
    let n = err.len() as f64;
    let mean = err.iter().sum::<f64>() / n;
    let var = err.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n;
    let cov1 = err
        .windows(2)
        .map(|w| (w[0] - mean) * (w[1] - mean))
        .sum::<f64>()
        / (n - 1.0);
    let rho = cov1 / var;
    let tc = -0.2 / rho.ln();
    assert!(
        (tc - 20.0).abs() < 5.0,
        "correlation time {tc} s (rho {rho})"
    );
    assert!((var.sqrt() - 0.5).abs() < 0.1, "std {}", var.sqrt());
    // Without wander the error is zero (white noise off here).
    c.sensors.gps_wander_m = 0.0;
    let mut p = Physics::new(&c);
    p.run(100);
    assert_eq!(p.measurement().gps.unwrap().north, p.truth().north());
}
