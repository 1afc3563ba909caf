//! The parameter table served over the MAVLink parameter protocol: ArduPilot names for the
//! autopilot settings this SITL honours, and `SIM_` parameters for the simulated world and
//! fault injection (set at run time, e.g. from MAVProxy or a test).

use mavlink::dialects::ardupilotmega::MavParamType;

use crate::vehicle::Vehicle;

/// Parameter names with their MAVLink types, in PARAM_VALUE index order.
pub const PARAMS: &[(&str, MavParamType)] = &[
    ("FRAME_CLASS", MavParamType::MAV_PARAM_TYPE_INT8),
    ("SYSID_THISMAV", MavParamType::MAV_PARAM_TYPE_INT16),
    ("SYSID_MYGCS", MavParamType::MAV_PARAM_TYPE_INT16),
    ("RC_OVERRIDE_TIME", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("INITIAL_MODE", MavParamType::MAV_PARAM_TYPE_INT8),
    ("LOIT_RADIUS", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("LOIT_TYPE", MavParamType::MAV_PARAM_TYPE_INT8),
    ("LOIT_SPEED_GAIN", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("WP_SPEED", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("ATC_DECEL_MAX", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("CRUISE_SPEED", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("CRUISE_THROTTLE", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("ATC_SPEED_P", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("ATC_SPEED_I", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("ATC_STR_ANG_P", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("ATC_STR_RAT_MAX", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("ATC_STR_RAT_FF", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("ATC_STR_RAT_P", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("ATC_STR_RAT_I", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_DIST_FORCE", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_DIST_DIR", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_GUST_STD", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_GUST_TC", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_GPS_RATE", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_GPS_NOISE", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_GPS_VNOISE", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_GPS_DISABLE", MavParamType::MAV_PARAM_TYPE_INT8),
    ("SIM_MAG_NOISE", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_TLM_STALL", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_TCP_LOSS", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_TCP_LAT_MS", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_UDP_LOSS", MavParamType::MAV_PARAM_TYPE_REAL32),
    ("SIM_UDP_LAT_MS", MavParamType::MAV_PARAM_TYPE_REAL32),
];

/// Index of a parameter name.
pub fn index_of(name: &str) -> Option<usize> {
    PARAMS.iter().position(|(n, _)| *n == name)
}

/// Current value of a parameter.
pub fn get(v: &Vehicle, name: &str) -> Option<f64> {
    let a = &v.autopilot.params;
    let p = &v.physics;
    Some(match name {
        "FRAME_CLASS" => 2.0,
        "SYSID_THISMAV" => a.sysid as f64,
        "SYSID_MYGCS" => a.sysid_mygcs as f64,
        "RC_OVERRIDE_TIME" => a.rc_override_time,
        "INITIAL_MODE" => a.initial_mode as f64,
        "LOIT_RADIUS" => a.loit_radius,
        "LOIT_TYPE" => a.loit_type as f64,
        "LOIT_SPEED_GAIN" => a.loit_speed_gain,
        "WP_SPEED" => a.wp_speed,
        "ATC_DECEL_MAX" => a.atc_decel_max,
        "CRUISE_SPEED" => a.cruise_speed,
        "CRUISE_THROTTLE" => a.cruise_throttle,
        "ATC_SPEED_P" => a.atc_speed_p,
        "ATC_SPEED_I" => a.atc_speed_i,
        "ATC_STR_ANG_P" => a.atc_str_ang_p,
        "ATC_STR_RAT_MAX" => a.atc_str_rat_max,
        "ATC_STR_RAT_FF" => a.atc_str_rat_ff,
        "ATC_STR_RAT_P" => a.atc_str_rat_p,
        "ATC_STR_RAT_I" => a.atc_str_rat_i,
        "SIM_DIST_FORCE" => p.disturbance.force_n,
        "SIM_DIST_DIR" => p.disturbance.from_deg,
        "SIM_GUST_STD" => p.disturbance.gust_std_n,
        "SIM_GUST_TC" => p.disturbance.gust_time_constant_s,
        "SIM_GPS_RATE" => p.sensors.gps_rate_hz,
        "SIM_GPS_NOISE" => p.sensors.gps_noise_m,
        "SIM_GPS_VNOISE" => p.sensors.gps_vel_noise_m_s,
        "SIM_GPS_DISABLE" => p.sensors.gps_dropout as u8 as f64,
        "SIM_MAG_NOISE" => p.sensors.compass_noise_deg,
        "SIM_TLM_STALL" => v.stall_remaining(),
        "SIM_TCP_LOSS" => v.faults.tcp_loss,
        "SIM_TCP_LAT_MS" => v.faults.tcp_latency_ms,
        "SIM_UDP_LOSS" => v.faults.udp_loss,
        "SIM_UDP_LAT_MS" => v.faults.udp_latency_ms,
        _ => return None,
    })
}

/// Why a PARAM_SET was not applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetError {
    Unknown,
    /// Non-finite, out of range, or read-only.
    Rejected,
}

/// Set a parameter; the value must be finite and in range, else nothing changes.
pub fn set(v: &mut Vehicle, name: &str, x: f64) -> Result<(), SetError> {
    index_of(name).ok_or(SetError::Unknown)?;
    if !x.is_finite() {
        return Err(SetError::Rejected);
    }
    let rej = SetError::Rejected;
    let nonneg = |x: f64| if x >= 0.0 { Ok(x) } else { Err(rej) };
    let pos = |x: f64| if x > 0.0 { Ok(x) } else { Err(rej) };
    let prob = |x: f64| {
        if (0.0..=1.0).contains(&x) {
            Ok(x)
        } else {
            Err(rej)
        }
    };
    let int = |x: f64, lo: f64, hi: f64| {
        if x.fract() == 0.0 && x >= lo && x <= hi {
            Ok(x)
        } else {
            Err(rej)
        }
    };
    let t = v.physics.time();
    let a = &mut v.autopilot.params;
    let p = &mut v.physics;
    match name {
        "FRAME_CLASS" | "SYSID_THISMAV" => return Err(rej),
        "SYSID_MYGCS" => a.sysid_mygcs = int(x, 1.0, 255.0)? as u8,
        "RC_OVERRIDE_TIME" => a.rc_override_time = x,
        "INITIAL_MODE" => {
            let m = int(x, 0.0, 255.0)? as u32;
            crate::autopilot::Mode::from_number(m).ok_or(rej)?;
            a.initial_mode = m;
        }
        "LOIT_RADIUS" => a.loit_radius = nonneg(x)?,
        "LOIT_TYPE" => a.loit_type = int(x, 0.0, 2.0)? as u8,
        "LOIT_SPEED_GAIN" => a.loit_speed_gain = pos(x)?,
        "WP_SPEED" => a.wp_speed = pos(x)?,
        "ATC_DECEL_MAX" => a.atc_decel_max = pos(x)?,
        "CRUISE_SPEED" => a.cruise_speed = pos(x)?,
        "CRUISE_THROTTLE" => a.cruise_throttle = int(x.round(), 0.0, 100.0).and(Ok(x))?,
        "ATC_SPEED_P" => a.atc_speed_p = nonneg(x)?,
        "ATC_SPEED_I" => a.atc_speed_i = nonneg(x)?,
        "ATC_STR_ANG_P" => a.atc_str_ang_p = nonneg(x)?,
        "ATC_STR_RAT_MAX" => a.atc_str_rat_max = pos(x)?,
        "ATC_STR_RAT_FF" => a.atc_str_rat_ff = nonneg(x)?,
        "ATC_STR_RAT_P" => a.atc_str_rat_p = nonneg(x)?,
        "ATC_STR_RAT_I" => a.atc_str_rat_i = nonneg(x)?,
        "SIM_DIST_FORCE" => p.disturbance.force_n = nonneg(x)?,
        "SIM_DIST_DIR" => p.disturbance.from_deg = x,
        "SIM_GUST_STD" => p.disturbance.gust_std_n = nonneg(x)?,
        "SIM_GUST_TC" => p.disturbance.gust_time_constant_s = pos(x)?,
        "SIM_GPS_RATE" => {
            p.sensors.gps_rate_hz = if (0.1..=100.0).contains(&x) {
                x
            } else {
                return Err(rej);
            }
        }
        "SIM_GPS_NOISE" => p.sensors.gps_noise_m = nonneg(x)?,
        "SIM_GPS_VNOISE" => p.sensors.gps_vel_noise_m_s = nonneg(x)?,
        "SIM_GPS_DISABLE" => p.sensors.gps_dropout = int(x, 0.0, 1.0)? == 1.0,
        "SIM_MAG_NOISE" => p.sensors.compass_noise_deg = nonneg(x)?,
        "SIM_TLM_STALL" => v.stall_until = t + nonneg(x)?,
        "SIM_TCP_LOSS" => v.faults.tcp_loss = prob(x)?,
        "SIM_TCP_LAT_MS" => v.faults.tcp_latency_ms = nonneg(x)?,
        "SIM_UDP_LOSS" => v.faults.udp_loss = prob(x)?,
        "SIM_UDP_LAT_MS" => v.faults.udp_latency_ms = nonneg(x)?,
        _ => return Err(SetError::Unknown),
    }
    Ok(())
}
