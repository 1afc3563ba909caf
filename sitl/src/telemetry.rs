//! Telemetry: the messages the SITL streams and how each is built from the autopilot's
//! estimate (not the truth), like ArduPilot's GCS_MAVLINK send_* functions. Which stream goes
//! out when, per channel, is [`crate::channels`].

use holdfast_core::model::frames::LocalFrame;
use mavlink::dialects::ardupilotmega::*;
use mavlink::MessageData;
use nalgebra::Vector3;

use holdfast_mav::RoverMode;

use crate::autopilot::{Autopilot, Nav};
use crate::ekf::Ekf;
use crate::sensors::GpsFix;

/// A message the SITL can stream or send on request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stream {
    Heartbeat,
    SysStatus,
    GpsRawInt,
    Attitude,
    LocalPositionNed,
    GlobalPositionInt,
    ServoOutputRaw,
    RcChannels,
    VfrHud,
    GpsGlobalOrigin,
    HomePosition,
    EkfStatusReport,
}

/// How many streams there are.
const N_STREAMS: usize = 12;

impl Stream {
    pub const ALL: [Stream; N_STREAMS] = [
        Stream::Heartbeat,
        Stream::SysStatus,
        Stream::GpsRawInt,
        Stream::Attitude,
        Stream::LocalPositionNed,
        Stream::GlobalPositionInt,
        Stream::ServoOutputRaw,
        Stream::RcChannels,
        Stream::VfrHud,
        Stream::GpsGlobalOrigin,
        Stream::HomePosition,
        Stream::EkfStatusReport,
    ];

    /// MAVLink message id.
    pub fn id(self) -> u32 {
        match self {
            Stream::Heartbeat => HEARTBEAT_DATA::ID,
            Stream::SysStatus => SYS_STATUS_DATA::ID,
            Stream::GpsRawInt => GPS_RAW_INT_DATA::ID,
            Stream::Attitude => ATTITUDE_DATA::ID,
            Stream::LocalPositionNed => LOCAL_POSITION_NED_DATA::ID,
            Stream::GlobalPositionInt => GLOBAL_POSITION_INT_DATA::ID,
            Stream::ServoOutputRaw => SERVO_OUTPUT_RAW_DATA::ID,
            Stream::GpsGlobalOrigin => GPS_GLOBAL_ORIGIN_DATA::ID,
            Stream::RcChannels => RC_CHANNELS_DATA::ID,
            Stream::VfrHud => VFR_HUD_DATA::ID,
            Stream::HomePosition => HOME_POSITION_DATA::ID,
            Stream::EkfStatusReport => EKF_STATUS_REPORT_DATA::ID,
        }
    }

    pub fn from_id(id: u32) -> Option<Stream> {
        Stream::ALL.into_iter().find(|s| s.id() == id)
    }
}

/// Everything a message builder needs.
pub struct Snapshot<'a> {
    pub time_us: u64,
    pub autopilot: &'a Autopilot,
    pub nav: &'a Nav,
    /// The estimator (EKF_STATUS_REPORT, SYS_STATUS AHRS health).
    pub ekf: &'a Ekf,
    /// The GPS receiver's latest fix, `None` without a fix (GPS_RAW_INT tells the truth).
    pub gps: Option<GpsFix>,
    pub frame: &'a LocalFrame,
}

/// HEARTBEAT of Rover in boat frame (GCS_MAVLINK_Rover::base_mode, vehicle_system_status).
pub fn heartbeat(a: &Autopilot) -> MavMessage {
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if a.mode().is_manual_input() {
        base |= MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
    }
    if matches!(a.mode(), RoverMode::Loiter | RoverMode::Guided) {
        base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
    }
    if a.armed() {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: a.mode().number(),
        mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: base,
        // CRITICAL while a failsafe is triggered (crate::failsafe, `vehicle_system_status`).
        system_status: if a.failsafe.critical() {
            MavState::MAV_STATE_CRITICAL
        } else if a.mode() == RoverMode::Hold {
            MavState::MAV_STATE_STANDBY
        } else {
            MavState::MAV_STATE_ACTIVE
        },
        mavlink_version: 3,
    })
}

fn cdeg(yaw: f64) -> u16 {
    ((yaw.to_degrees().rem_euclid(360.0) * 100.0).round() as u32 % 36000) as u16
}

fn sat_i16(x: f64) -> i16 {
    x.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16
}

/// Build one message.
pub fn build(s: Stream, snap: &Snapshot) -> MavMessage {
    let a = snap.autopilot;
    let n = snap.nav;
    let ms = (snap.time_us / 1000) as u32;
    let home = snap.frame.home();
    let (hlat, hlon, halt) = home.to_e7();
    let geo = snap.frame.from_ned(&Vector3::new(n.north, n.east, 0.0));
    let (lat, lon, _) = geo.to_e7();
    let out = a.outputs();
    let ground_speed = n.v_north.hypot(n.v_east);
    match s {
        Stream::Heartbeat => heartbeat(a),
        // GCS::update_sensor_status_flags for a healthy boat: gyro, accelerometer, compass,
        // AHRS, motor outputs and the pre-arm check present, enabled and healthy; GPS present
        // and enabled (the receiver talks) and healthy with a 3D fix; AHRS healthy while the
        // EKF is; PREARM_CHECK healthy when armed or when the checks would pass (here: a
        // position estimate). No RC receiver bit: none was ever seen (`has_ever_seen_rc_input`).
        Stream::SysStatus => {
            use MavSysStatusSensor as S;
            let sensors = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
                | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | S::MAV_SYS_STATUS_SENSOR_3D_MAG
                | S::MAV_SYS_STATUS_SENSOR_GPS
                | S::MAV_SYS_STATUS_AHRS
                | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                | S::MAV_SYS_STATUS_PREARM_CHECK;
            let mut health = sensors;
            if snap.gps.is_none() {
                health.remove(S::MAV_SYS_STATUS_SENSOR_GPS);
            }
            if !snap.ekf.flags().contains(EkfStatusFlags::EKF_ATTITUDE) {
                health.remove(S::MAV_SYS_STATUS_AHRS);
            }
            if !(a.armed() || snap.ekf.position_ok()) {
                health.remove(S::MAV_SYS_STATUS_PREARM_CHECK);
            }
            MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present: sensors,
                onboard_control_sensors_enabled: sensors,
                onboard_control_sensors_health: health,
                load: 100,
                voltage_battery: 12_600,
                current_battery: -1,
                battery_remaining: -1,
                ..Default::default()
            })
        }
        // GCS_MAVLINK::send_gps_raw / AP_GPS::send_mavlink_gps_raw: the receiver's own
        // solution, not the EKF's. Without a fix: NO_FIX, no position, no satellites.
        Stream::GpsRawInt => match snap.gps {
            Some(g) => {
                let (glat, glon, _) = snap
                    .frame
                    .from_ned(&Vector3::new(g.north, g.east, 0.0))
                    .to_e7();
                MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                    time_usec: (g.t * 1e6).round() as u64,
                    lat: glat,
                    lon: glon,
                    alt: halt,
                    eph: 121,
                    epv: 200,
                    vel: (g.v_north.hypot(g.v_east) * 100.0).round().min(65534.0) as u16,
                    cog: cdeg(g.v_east.atan2(g.v_north)),
                    fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                    satellites_visible: 10,
                    ..Default::default()
                })
            }
            None => MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                time_usec: snap.time_us,
                eph: u16::MAX,
                epv: u16::MAX,
                fix_type: GpsFixType::GPS_FIX_TYPE_NO_FIX,
                satellites_visible: 0,
                ..Default::default()
            }),
        },
        // NavEKF3_core::send_status_report.
        Stream::EkfStatusReport => {
            let v = snap.ekf.variances();
            MavMessage::EKF_STATUS_REPORT(EKF_STATUS_REPORT_DATA {
                flags: snap.ekf.flags(),
                velocity_variance: v.velocity as f32,
                pos_horiz_variance: v.pos_horiz as f32,
                pos_vert_variance: 0.0,
                compass_variance: v.compass as f32,
                terrain_alt_variance: 0.0,
                airspeed_variance: 0.0,
            })
        }
        Stream::Attitude => MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: ms,
            roll: 0.0,
            pitch: 0.0,
            yaw: n.yaw as f32,
            rollspeed: 0.0,
            pitchspeed: 0.0,
            yawspeed: n.yaw_rate as f32,
        }),
        Stream::LocalPositionNed => MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: ms,
            x: n.north as f32,
            y: n.east as f32,
            z: 0.0,
            vx: n.v_north as f32,
            vy: n.v_east as f32,
            vz: 0.0,
        }),
        Stream::GlobalPositionInt => MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: ms,
            lat,
            lon,
            alt: halt,
            relative_alt: 0,
            vx: sat_i16(n.v_north * 100.0),
            vy: sat_i16(n.v_east * 100.0),
            vz: 0,
            hdg: cdeg(n.yaw),
        }),
        Stream::ServoOutputRaw => MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            time_usec: snap.time_us as u32,
            servo1_raw: out.steering,
            servo3_raw: out.throttle,
            ..Default::default()
        }),
        Stream::RcChannels => {
            let t = snap.time_us as f64 * 1e-6;
            let c = |i: usize| a.rc_input(i, t);
            MavMessage::RC_CHANNELS(RC_CHANNELS_DATA {
                time_boot_ms: ms,
                chan1_raw: c(0),
                chan2_raw: c(1),
                chan3_raw: c(2),
                chan4_raw: c(3),
                chan5_raw: c(4),
                chan6_raw: c(5),
                chan7_raw: c(6),
                chan8_raw: c(7),
                chancount: a.rc_chancount(),
                rssi: 0,
                ..Default::default()
            })
        }
        Stream::VfrHud => MavMessage::VFR_HUD(VFR_HUD_DATA {
            airspeed: ground_speed as f32,
            groundspeed: ground_speed as f32,
            alt: home.alt_m as f32,
            climb: 0.0,
            heading: (cdeg(n.yaw) / 100) as i16,
            throttle: ((out.throttle as f64 - 1500.0).abs() / 4.0)
                .round()
                .min(100.0) as u16,
        }),
        Stream::GpsGlobalOrigin => MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
            latitude: hlat,
            longitude: hlon,
            altitude: halt,
            time_usec: snap.time_us,
        }),
        Stream::HomePosition => MavMessage::HOME_POSITION(HOME_POSITION_DATA {
            latitude: hlat,
            longitude: hlon,
            altitude: halt,
            q: [1.0, 0.0, 0.0, 0.0],
            time_usec: snap.time_us,
            ..Default::default()
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// GLOBAL_POSITION_INT goes through the shared WGS84 frame: a known NED offset comes back
    /// within degE7 quantisation (~1 cm), and NED velocity / heading keep their signs.
    #[test]
    fn global_position_uses_the_local_frame() {
        let frame = LocalFrame::new(holdfast_core::model::GeoPoint::new(42.3555, -71.088, 0.0));
        let a = Autopilot::new(Default::default());
        let ekf = Ekf::new(&crate::sensors::Measurement {
            gps: None,
            yaw: 0.0,
            yaw_rate: 0.0,
        });
        let nav = Nav {
            north: 1500.0,
            east: -800.0,
            v_north: 1.0,
            v_east: -0.5,
            yaw: 100f64.to_radians(),
            yaw_rate: 0.0,
            position_ok: true,
        };
        let snap = Snapshot {
            time_us: 1_234_000,
            autopilot: &a,
            nav: &nav,
            ekf: &ekf,
            gps: None,
            frame: &frame,
        };
        let MavMessage::GLOBAL_POSITION_INT(g) = build(Stream::GlobalPositionInt, &snap) else {
            panic!()
        };
        let back = frame.to_ned(&holdfast_core::model::GeoPoint::from_e7(g.lat, g.lon, 0));
        assert!(
            (back[0] - 1500.0).abs() < 0.02 && (back[1] + 800.0).abs() < 0.02,
            "{back:?}"
        );
        assert_eq!((g.vx, g.vy, g.hdg, g.time_boot_ms), (100, -50, 10000, 1234));
    }

    #[test]
    fn heartbeat_flags() {
        let mut a = Autopilot::new(Default::default());
        let MavMessage::HEARTBEAT(h) = heartbeat(&a) else {
            panic!()
        };
        assert_eq!(h.mavtype, MavType::MAV_TYPE_SURFACE_BOAT);
        assert_eq!(h.base_mode.bits(), 1 | 64);
        a.set_armed(true);
        let MavMessage::HEARTBEAT(h) = heartbeat(&a) else {
            panic!()
        };
        assert_eq!(h.base_mode.bits(), 1 | 64 | 128);
    }
}
