//! The parameter table served over the MAVLink parameter protocol: ArduPilot names, types,
//! ranges and units for the autopilot settings this SITL honours, and `SIM_` parameters for
//! the simulated world and fault injection (set at run time, e.g. from MAVProxy or a test).
//!
//! Ranges and units are ArduPilot's `@Range`/`@Units` (or `@Values`), from:
//! - Rover/Parameters.cpp: SYSID_THISMAV, SYSID_MYGCS (1 255), INITIAL_MODE (values),
//!   CRUISE_SPEED (0 100 m/s), CRUISE_THROTTLE (0 100 %), FRAME_CLASS (0:Undefined .. 3),
//!   LOIT_TYPE (0, 1, 2), LOIT_RADIUS (0 20 m), LOIT_SPEED_GAIN (0 5);
//! - libraries/RC_Channel/RC_Channels_VarInfo.h: RC_OVERRIDE_TIME (0 120 s; the description
//!   adds -1 = never time out);
//! - libraries/APM_Control/AR_AttitudeControl.cpp: ATC_SPEED_P (0.01 2), ATC_SPEED_I (0 2),
//!   ATC_STR_ANG_P (1 10), ATC_STR_RAT_MAX (0 1000 deg/s), ATC_STR_RAT_FF (0 3),
//!   ATC_STR_RAT_P (0 2), ATC_STR_RAT_I (0 2), ATC_DECEL_MAX (0 10 m/s/s);
//! - libraries/AR_WPNav/AR_WPNav.cpp: WP_SPEED (0 100 m/s).
//!
//! Where ArduPilot gives 0 a special meaning this SITL does not model (ATC_DECEL_MAX 0 = use
//! ATC_ACCEL_MAX, ATC_STR_RAT_MAX 0 = no limit) or divides by the value (CRUISE_SPEED,
//! WP_SPEED), the lower bound is raised above 0. `SIM_` ranges are physical bounds for the
//! paper's kayak. FRAME_CLASS, SYSID_THISMAV and SCHED_LOOP_RATE (the simulation's step
//! rate; libraries/AP_Scheduler/AP_Scheduler.cpp, @Range 50 2000 Hz, AP_Int16) are read-only
//! here.
//!
//! Types are the AP_Param types of Rover/Parameters.h: FRAME_CLASS, INITIAL_MODE, LOIT_TYPE and
//! CRUISE_THROTTLE are AP_Int8, SYSID_THISMAV and SYSID_MYGCS AP_Int16, the rest AP_Float.

use holdfast_mav::dialect::MavParamType::{
    self, MAV_PARAM_TYPE_INT16 as INT16, MAV_PARAM_TYPE_INT32 as INT32,
    MAV_PARAM_TYPE_INT8 as INT8, MAV_PARAM_TYPE_REAL32 as REAL32,
};
use holdfast_mav::param::{ParamError, ParamTable};

use crate::autopilot_params::{implemented_mode, AutopilotParams};
use crate::config::{EnvironmentConfig, LinkConfig, SensorConfig, SitlConfig};
use crate::output::OutputParams;

/// Link fault settings, runtime-settable through `SIM_` parameters.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Faults {
    pub tcp_loss: f64,
    pub tcp_latency_ms: f64,
    pub udp_loss: f64,
    pub udp_latency_ms: f64,
}

impl From<&LinkConfig> for Faults {
    fn from(l: &LinkConfig) -> Self {
        Faults {
            tcp_loss: l.tcp_loss,
            tcp_latency_ms: l.tcp_latency_ms,
            udp_loss: l.udp_loss,
            udp_latency_ms: l.udp_latency_ms,
        }
    }
}

/// Everything the parameter table reads and writes, gathered from the vehicle (see
/// `Vehicle::settings` and `Vehicle::apply_settings`).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub autopilot: AutopilotParams,
    pub environment: EnvironmentConfig,
    pub sensors: SensorConfig,
    pub faults: Faults,
    /// Seconds of telemetry stall left (SIM_TLM_STALL).
    pub tlm_stall_s: f64,
    /// The output chain (RCn_, PILOT_STEER_TYPE, MOT_, SERVOn_).
    pub output: OutputParams,
    /// The autopilot's loop rate (Hz): the simulation's step rate (`sim.rate_hz`).
    pub loop_rate_hz: f64,
}

impl From<&SitlConfig> for Settings {
    /// The settings a vehicle built from `c` starts with.
    fn from(c: &SitlConfig) -> Self {
        Settings {
            autopilot: c.autopilot.clone(),
            environment: c.environment.clone(),
            sensors: c.sensors.clone(),
            faults: Faults::from(&c.links),
            tlm_stall_s: 0.0,
            output: c.output.clone(),
            loop_rate_hz: c.sim.rate_hz,
        }
    }
}

/// Parameters a PARAM_SET may not change here.
pub const READ_ONLY: &[&str] = &["FRAME_CLASS", "SYSID_THISMAV", "SCHED_LOOP_RATE"];

/// FRAME_CLASS Boat (Rover/Parameters.cpp @Values 2:Boat).
const FRAME_CLASS_BOAT: f64 = 2.0;

macro_rules! p {
    ($($def:tt)*) => {
        holdfast_mav::param_def!(Settings; $($def)*)
    };
}

/// The table, in PARAM_VALUE index order (names and types as MAVProxy fetches them).
#[rustfmt::skip]
pub static TABLE: ParamTable<Settings> = ParamTable(&[
    p!("FRAME_CLASS", INT8, 0.0, 3.0, "", "frame class (2 = boat; read-only)", |_s| FRAME_CLASS_BOAT, |_s, _v| {}),
    p!("SYSID_THISMAV", INT16, 1.0, 255.0, "", "our system id (read-only)", |s| s.autopilot.sysid as f64, |_s, _v| {}),
    p!("SYSID_MYGCS", INT16, 1.0, 255.0, "", "the only sysid whose RC overrides are obeyed", |s| s.autopilot.sysid_mygcs as f64, |s, v| s.autopilot.sysid_mygcs = v as u8),
    p!("RC_OVERRIDE_TIME", REAL32, -1.0, 120.0, "s", "override lapse after the last one; 0 disables overrides, -1 never lapses", |s| s.autopilot.rc_override_time, |s, v| s.autopilot.rc_override_time = v),
    p!("INITIAL_MODE", INT8, 0.0, 15.0, "", "mode at boot (0, 4, 5 or 15 here)", |s| s.autopilot.initial_mode as f64, |s, v| s.autopilot.initial_mode = v as u32),
    p!("LOIT_RADIUS", REAL32, 0.0, 20.0, "m", "LOITER drift zone", |s| s.autopilot.loit_radius, |s, v| s.autopilot.loit_radius = v),
    p!("LOIT_TYPE", INT8, 0.0, 2.0, "", "0 forward or reverse, 1 bow to target, 2 stern to target", |s| s.autopilot.loit_type as f64, |s, v| s.autopilot.loit_type = v as u8),
    p!("LOIT_SPEED_GAIN", REAL32, 0.0, 5.0, "", "LOITER speed per metre outside the radius", |s| s.autopilot.loit_speed_gain, |s, v| s.autopilot.loit_speed_gain = v),
    p!("WP_SPEED", REAL32, 0.1, 100.0, "m/s", "LOITER speed cap", |s| s.autopilot.wp_speed, |s, v| s.autopilot.wp_speed = v),
    p!("ATC_DECEL_MAX", REAL32, 0.1, 10.0, "m/s/s", "deceleration for the stopping point", |s| s.autopilot.atc_decel_max, |s, v| s.autopilot.atc_decel_max = v),
    p!("CRUISE_SPEED", REAL32, 0.1, 100.0, "m/s", "speed at CRUISE_THROTTLE", |s| s.autopilot.cruise_speed, |s, v| s.autopilot.cruise_speed = v),
    p!("CRUISE_THROTTLE", INT8, 0.0, 100.0, "%", "throttle feed-forward at CRUISE_SPEED", |s| s.autopilot.cruise_throttle, |s, v| s.autopilot.cruise_throttle = v),
    p!("ATC_SPEED_P", REAL32, 0.01, 2.0, "", "speed P (throttle per m/s)", |s| s.autopilot.atc_speed_p, |s, v| s.autopilot.atc_speed_p = v),
    p!("ATC_SPEED_I", REAL32, 0.0, 2.0, "", "speed I", |s| s.autopilot.atc_speed_i, |s, v| s.autopilot.atc_speed_i = v),
    p!("ATC_STR_ANG_P", REAL32, 1.0, 10.0, "", "turn rate per rad of heading error", |s| s.autopilot.atc_str_ang_p, |s, v| s.autopilot.atc_str_ang_p = v),
    p!("ATC_STR_RAT_MAX", REAL32, 1.0, 1000.0, "deg/s", "turn rate limit", |s| s.autopilot.atc_str_rat_max, |s, v| s.autopilot.atc_str_rat_max = v),
    p!("ATC_STR_RAT_FF", REAL32, 0.0, 3.0, "", "turn rate feed-forward (steering per rad/s)", |s| s.autopilot.atc_str_rat_ff, |s, v| s.autopilot.atc_str_rat_ff = v),
    p!("ATC_STR_RAT_P", REAL32, 0.0, 2.0, "", "turn rate P", |s| s.autopilot.atc_str_rat_p, |s, v| s.autopilot.atc_str_rat_p = v),
    p!("ATC_STR_RAT_I", REAL32, 0.0, 2.0, "", "turn rate I", |s| s.autopilot.atc_str_rat_i, |s, v| s.autopilot.atc_str_rat_i = v),
    p!("SIM_DIST_FORCE", REAL32, 0.0, 1000.0, "N", "constant wind + current force", |s| s.environment.force_n, |s, v| s.environment.force_n = v),
    p!("SIM_DIST_DIR", REAL32, -360.0, 360.0, "deg", "direction the force comes from", |s| s.environment.from_deg, |s, v| s.environment.from_deg = v),
    p!("SIM_GUST_STD", REAL32, 0.0, 500.0, "N", "gust force std per axis", |s| s.environment.gust_std_n, |s, v| s.environment.gust_std_n = v),
    p!("SIM_GUST_TC", REAL32, 0.01, 3600.0, "s", "gust correlation time", |s| s.environment.gust_time_constant_s, |s, v| s.environment.gust_time_constant_s = v),
    p!("SIM_GPS_RATE", REAL32, 0.1, 100.0, "Hz", "GPS fix rate", |s| s.sensors.gps_rate_hz, |s, v| s.sensors.gps_rate_hz = v),
    p!("SIM_GPS_NOISE", REAL32, 0.0, 100.0, "m", "GPS position noise std per axis", |s| s.sensors.gps_noise_m, |s, v| s.sensors.gps_noise_m = v),
    p!("SIM_GPS_VNOISE", REAL32, 0.0, 10.0, "m/s", "GPS velocity noise std per axis", |s| s.sensors.gps_vel_noise_m_s, |s, v| s.sensors.gps_vel_noise_m_s = v),
    p!("SIM_GPS_DISABLE", INT8, 0.0, 1.0, "", "1 = no GPS fix", |s| s.sensors.gps_dropout as u8 as f64, |s, v| s.sensors.gps_dropout = v == 1.0),
    p!("SIM_MAG_NOISE", REAL32, 0.0, 180.0, "deg", "compass noise std", |s| s.sensors.compass_noise_deg, |s, v| s.sensors.compass_noise_deg = v),
    p!("SIM_TLM_STALL", REAL32, 0.0, 3600.0, "s", "stop telemetry for this long from now", |s| s.tlm_stall_s, |s, v| s.tlm_stall_s = v),
    p!("SIM_TCP_LOSS", REAL32, 0.0, 1.0, "", "TCP frame loss probability", |s| s.faults.tcp_loss, |s, v| s.faults.tcp_loss = v),
    p!("SIM_TCP_LAT_MS", REAL32, 0.0, 60_000.0, "ms", "TCP latency (simulated time)", |s| s.faults.tcp_latency_ms, |s, v| s.faults.tcp_latency_ms = v),
    p!("SIM_UDP_LOSS", REAL32, 0.0, 1.0, "", "UDP frame loss probability", |s| s.faults.udp_loss, |s, v| s.faults.udp_loss = v),
    p!("SIM_UDP_LAT_MS", REAL32, 0.0, 60_000.0, "ms", "UDP latency (simulated time)", |s| s.faults.udp_latency_ms, |s, v| s.faults.udp_latency_ms = v),
    // Failsafes (crate::failsafe): Rover/Parameters.cpp, RC_Channels_VarInfo.h (RC_FS_TIMEOUT),
    // libraries/SITL/SITL.cpp (SIM_RC_FAIL).
    p!("FS_ACTION", INT8, 0.0, 6.0, "", "0 nothing, 1 RTL, 2 HOLD, 3 SmartRTL/RTL, 4 SmartRTL/HOLD, 5 terminate, 6 LOITER/HOLD", |s| s.autopilot.fs_action as f64, |s, v| s.autopilot.fs_action = v as u8),
    p!("FS_TIMEOUT", REAL32, 1.0, 100.0, "s", "how long a failsafe condition lasts before the action", |s| s.autopilot.fs_timeout, |s, v| s.autopilot.fs_timeout = v),
    p!("FS_THR_ENABLE", INT8, 0.0, 2.0, "", "radio failsafe: 0 off, 1 on, 2 on, continue in AUTO", |s| s.autopilot.fs_thr_enable as f64, |s, v| s.autopilot.fs_thr_enable = v as u8),
    p!("FS_THR_VALUE", INT16, 910.0, 1100.0, "PWM", "throttle PWM below which the radio failsafe triggers", |s| s.autopilot.fs_thr_value as f64, |s, v| s.autopilot.fs_thr_value = v as u16),
    p!("FS_GCS_ENABLE", INT8, 0.0, 2.0, "", "GCS failsafe: 0 off, 1 on, 2 on, continue in AUTO", |s| s.autopilot.fs_gcs_enable as f64, |s, v| s.autopilot.fs_gcs_enable = v as u8),
    p!("FS_GCS_TIMEOUT", REAL32, 2.0, 120.0, "s", "time without the GCS before the GCS failsafe", |s| s.autopilot.fs_gcs_timeout, |s, v| s.autopilot.fs_gcs_timeout = v),
    p!("FS_EKF_ACTION", INT8, 0.0, 2.0, "", "EKF failsafe: 0 disabled, 1 HOLD, 2 report only", |s| s.autopilot.fs_ekf_action as f64, |s, v| s.autopilot.fs_ekf_action = v as u8),
    p!("FS_EKF_THRESH", REAL32, 0.0, 1.0, "", "EKF variance threshold (0.6 strict, 0.8 default, 1.0 relaxed); 0 disables", |s| s.autopilot.fs_ekf_thresh, |s, v| s.autopilot.fs_ekf_thresh = v),
    p!("FS_OPTIONS", INT32, 0.0, 1.0, "", "bit 0: failsafe enabled in HOLD", |s| s.autopilot.fs_options as f64, |s, v| s.autopilot.fs_options = v as u32),
    p!("RC_FS_TIMEOUT", REAL32, 0.1, 10.0, "s", "time without valid RC input before the radio failsafe", |s| s.autopilot.rc_fs_timeout, |s, v| s.autopilot.rc_fs_timeout = v),
    p!("SIM_RC_FAIL", INT8, 0.0, 2.0, "", "0 none, 1 no RC pulses, 2 all channels neutral except throttle 950 us", |s| s.autopilot.sim_rc_fail as f64, |s, v| s.autopilot.sim_rc_fail = v as u8),
    p!("RC1_MIN", INT16, 800.0, 2200.0, "PWM", "RC1 (steering) minimum input", |s| s.output.rc1_min as f64, |s, v| s.output.rc1_min = v as u16),
    p!("RC1_TRIM", INT16, 800.0, 2200.0, "PWM", "RC1 (steering) trim (centre)", |s| s.output.rc1_trim as f64, |s, v| s.output.rc1_trim = v as u16),
    p!("RC1_MAX", INT16, 800.0, 2200.0, "PWM", "RC1 (steering) maximum input", |s| s.output.rc1_max as f64, |s, v| s.output.rc1_max = v as u16),
    p!("RC1_DZ", INT16, 0.0, 200.0, "PWM", "RC1 (steering) dead zone around trim", |s| s.output.rc1_dz as f64, |s, v| s.output.rc1_dz = v as u16),
    p!("RC3_MIN", INT16, 800.0, 2200.0, "PWM", "RC3 (throttle) minimum input", |s| s.output.rc3_min as f64, |s, v| s.output.rc3_min = v as u16),
    p!("RC3_TRIM", INT16, 800.0, 2200.0, "PWM", "RC3 (throttle) trim (centre)", |s| s.output.rc3_trim as f64, |s, v| s.output.rc3_trim = v as u16),
    p!("RC3_MAX", INT16, 800.0, 2200.0, "PWM", "RC3 (throttle) maximum input", |s| s.output.rc3_max as f64, |s, v| s.output.rc3_max = v as u16),
    p!("RC3_DZ", INT16, 0.0, 200.0, "PWM", "RC3 (throttle) dead zone around trim", |s| s.output.rc3_dz as f64, |s, v| s.output.rc3_dz = v as u16),
    p!("PILOT_STEER_TYPE", INT8, 0.0, 3.0, "", "0 default, 1 two paddles, 2 reversed, 3 unchanged when backing up", |s| s.output.pilot_steer_type as f64, |s, v| s.output.pilot_steer_type = v as u8),
    p!("MOT_THR_MIN", INT16, 0.0, 20.0, "%", "throttle minimum added to any non-zero throttle", |s| s.output.mot_thr_min, |s, v| s.output.mot_thr_min = v),
    p!("MOT_THR_MAX", INT16, 5.0, 100.0, "%", "throttle maximum", |s| s.output.mot_thr_max, |s, v| s.output.mot_thr_max = v),
    p!("MOT_SLEWRATE", INT16, 0.0, 1000.0, "%/s", "throttle slew rate (0 = no limit)", |s| s.output.mot_slewrate, |s, v| s.output.mot_slewrate = v),
    p!("MOT_THST_EXPO", REAL32, -1.0, 1.0, "", "thrust curve exponent (0 linear)", |s| s.output.mot_thst_expo, |s, v| s.output.mot_thst_expo = v),
    p!("SERVO1_MIN", INT16, 500.0, 2200.0, "PWM", "SERVO1 (steering) minimum output", |s| s.output.servo1_min as f64, |s, v| s.output.servo1_min = v as u16),
    p!("SERVO1_TRIM", INT16, 500.0, 2200.0, "PWM", "SERVO1 (steering) trim output", |s| s.output.servo1_trim as f64, |s, v| s.output.servo1_trim = v as u16),
    p!("SERVO1_MAX", INT16, 800.0, 2200.0, "PWM", "SERVO1 (steering) maximum output", |s| s.output.servo1_max as f64, |s, v| s.output.servo1_max = v as u16),
    p!("SERVO3_MIN", INT16, 500.0, 2200.0, "PWM", "SERVO3 (throttle) minimum output", |s| s.output.servo3_min as f64, |s, v| s.output.servo3_min = v as u16),
    p!("SERVO3_TRIM", INT16, 500.0, 2200.0, "PWM", "SERVO3 (throttle) trim output", |s| s.output.servo3_trim as f64, |s, v| s.output.servo3_trim = v as u16),
    p!("SERVO3_MAX", INT16, 800.0, 2200.0, "PWM", "SERVO3 (throttle) maximum output", |s| s.output.servo3_max as f64, |s, v| s.output.servo3_max = v as u16),
    p!("SIM_GPS_WANDER", REAL32, 0.0, 100.0, "m", "slow GPS error std per axis (Gauss-Markov)", |s| s.sensors.gps_wander_m, |s, v| s.sensors.gps_wander_m = v),
    p!("SIM_GPS_WAND_TC", REAL32, 1.0, 86_400.0, "s", "slow GPS error correlation time", |s| s.sensors.gps_wander_tc_s, |s, v| s.sensors.gps_wander_tc_s = v),
    // libraries/AP_Scheduler/AP_Scheduler.cpp (AP_Int16, @Range 50 2000 Hz).
    p!("SCHED_LOOP_RATE", INT16, 50.0, 2000.0, "Hz", "main loop rate: the simulation's step rate (read-only)", |s| s.loop_rate_hz, |_s, _v| {}),
]);

/// The MAVLink type of parameter `i`.
pub fn type_of(i: usize) -> Option<MavParamType> {
    TABLE.defs().get(i).map(|p| p.ty)
}

/// Set `name` to `value` after the table's range and type check and this SITL's own rules
/// (read-only parameters, INITIAL_MODE must be a mode implemented here). On error nothing
/// changes. Returns the parameter's index.
pub fn set(s: &mut Settings, name: &str, value: f64) -> Result<usize, ParamError> {
    let def = TABLE.def(name)?;
    if READ_ONLY.contains(&name) {
        return Err(ParamError::Invalid {
            name: def.name,
            reason: "read-only".into(),
        });
    }
    if name == "INITIAL_MODE" && value.fract() == 0.0 && implemented_mode(value as u32).is_none() {
        return Err(ParamError::Invalid {
            name: def.name,
            reason: format!("mode {value} is not implemented here"),
        });
    }
    TABLE.set(s, name, value)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> Settings {
        Settings::from(&SitlConfig::default())
    }

    #[test]
    fn table_is_well_formed_and_defaults_are_in_range() {
        TABLE.check_table().unwrap();
        assert_eq!(TABLE.len(), 33 + 11 + 19 + 3);
        let s = settings();
        for p in TABLE.defs() {
            let v = (p.get)(&s);
            assert!(
                p.check(v).is_ok(),
                "{} default {v} outside its range",
                p.name
            );
        }
        assert_eq!(type_of(0), Some(INT8));
        assert_eq!(TABLE.index_of("SIM_UDP_LAT_MS"), Some(32));
    }

    #[test]
    fn refusals_leave_values_unchanged() {
        let mut s = settings();
        let before = s.clone();
        for (name, v) in [
            ("LOIT_TYPE", 7.0),
            ("LOIT_TYPE", 1.5),
            ("LOIT_RADIUS", 21.0),
            ("RC_OVERRIDE_TIME", -2.0),
            ("WP_SPEED", f64::NAN),
            ("WP_SPEED", 0.0),
            ("SYSID_MYGCS", 0.0),
            ("SIM_TCP_LOSS", 1.5),
            ("SIM_GPS_RATE", 0.0),
            ("INITIAL_MODE", 10.0),
            ("FRAME_CLASS", 2.0),
            ("SYSID_THISMAV", 2.0),
            ("SCHED_LOOP_RATE", 400.0),
        ] {
            assert!(set(&mut s, name, v).is_err(), "{name} = {v} accepted");
        }
        assert_eq!(s, before);
        assert!(matches!(
            set(&mut s, "NOPE", 1.0),
            Err(ParamError::Unknown(_))
        ));
        assert_eq!(set(&mut s, "RC_OVERRIDE_TIME", -1.0), Ok(3));
        assert_eq!(set(&mut s, "INITIAL_MODE", 4.0), Ok(4));
        assert_eq!(s.autopilot.initial_mode, 4);
        assert_eq!(set(&mut s, "SIM_GPS_DISABLE", 1.0), Ok(26));
        assert!(s.sensors.gps_dropout);
    }
}
