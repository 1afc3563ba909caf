//! `[autopilot]`: the ArduPilot parameters this SITL honours, as a configuration section. A
//! module of its own so the configuration, the autopilot and the parameter table can all use
//! it without importing each other.

use holdfast_core::config::{finite, non_negative, positive, ConfigError};
use holdfast_mav::RoverMode;
use serde::{Deserialize, Serialize};

/// The Rover modes this SITL implements (MANUAL, HOLD, LOITER, GUIDED); DO_SET_MODE to any
/// other Rover mode is refused with FAILED, as ArduPilot refuses a mode it cannot enter
/// (`Rover::set_mode` returning false, GCS_Common.cpp `_set_mode_common`).
pub fn implemented(mode: RoverMode) -> bool {
    matches!(
        mode,
        RoverMode::Manual | RoverMode::Hold | RoverMode::Loiter | RoverMode::Guided
    )
}

/// The implemented mode of a `custom_mode` number.
pub fn implemented_mode(n: u32) -> Option<RoverMode> {
    RoverMode::from_number(n).filter(|m| implemented(*m))
}

/// `[autopilot]`: the ArduPilot parameters this SITL honours (MAVLink names in brackets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutopilotParams {
    /// `SYSID_THISMAV` our system id.
    pub sysid: u8,
    /// Our component id (MAV_COMP_ID_AUTOPILOT1).
    pub compid: u8,
    /// `SYSID_MYGCS` the only sysid whose RC_CHANNELS_OVERRIDE / MANUAL_CONTROL is obeyed.
    pub sysid_mygcs: u8,
    /// `RC_OVERRIDE_TIME` seconds an override lasts after the last one; 0 disables
    /// overrides, negative never lapses.
    pub rc_override_time: f64,
    /// Mode at boot (Rover INITIAL_MODE, default MANUAL).
    pub initial_mode: u32,
    /// `LOIT_RADIUS` drift zone (m).
    pub loit_radius: f64,
    /// `LOIT_TYPE` 0 forward or reverse, 1 bow toward target, 2 stern toward target.
    pub loit_type: u8,
    /// `LOIT_SPEED_GAIN` speed per metre outside the radius (1/s).
    pub loit_speed_gain: f64,
    /// `WP_SPEED` speed cap (m/s).
    pub wp_speed: f64,
    /// `ATC_DECEL_MAX` deceleration used to project the stopping point (m/s^2).
    pub atc_decel_max: f64,
    /// `CRUISE_SPEED` and `CRUISE_THROTTLE` (percent): the throttle feed-forward.
    pub cruise_speed: f64,
    pub cruise_throttle: f64,
    /// `ATC_SPEED_P`, `ATC_SPEED_I`: speed PI (throttle fraction per m/s).
    pub atc_speed_p: f64,
    pub atc_speed_i: f64,
    /// `ATC_STR_ANG_P`: desired turn rate per rad of heading error (1/s).
    pub atc_str_ang_p: f64,
    /// `ATC_STR_RAT_MAX` (deg/s).
    pub atc_str_rat_max: f64,
    /// `ATC_STR_RAT_FF`, `ATC_STR_RAT_P`, `ATC_STR_RAT_I`: turn-rate controller (steering
    /// fraction per rad/s). Tuned for the paper's kayak, not ArduPilot's rover defaults.
    pub atc_str_rat_ff: f64,
    pub atc_str_rat_p: f64,
    pub atc_str_rat_i: f64,
    // Failsafes and the RC receiver (crate::failsafe, crate::radio).
    /// The boat has an RC receiver whose sticks are centred (not an ArduPilot parameter).
    pub rc_receiver: bool,
    /// `SIM_RC_FAIL` 0 none, 1 no pulses, 2 all channels neutral except throttle 950 us.
    pub sim_rc_fail: u8,
    /// `RC_FS_TIMEOUT` seconds without valid RC input before the radio failsafe (s).
    pub rc_fs_timeout: f64,
    /// `FS_ACTION` 0 nothing, 1 RTL, 2 HOLD, 3 SmartRTL or RTL, 4 SmartRTL or HOLD,
    /// 5 terminate (disarm), 6 LOITER or HOLD (RTL / SmartRTL: HOLD here).
    pub fs_action: u8,
    /// `FS_TIMEOUT` seconds a failsafe condition must last before the action (s).
    pub fs_timeout: f64,
    /// `FS_THR_ENABLE` radio (throttle) failsafe: 0 off, 1 on, 2 on (continue AUTO).
    pub fs_thr_enable: u8,
    /// `FS_THR_VALUE` throttle PWM below which the radio failsafe triggers (us).
    pub fs_thr_value: u16,
    /// `FS_GCS_ENABLE` GCS failsafe: 0 off, 1 on, 2 on (continue AUTO).
    pub fs_gcs_enable: u8,
    /// `FS_GCS_TIMEOUT` seconds without the GCS before the GCS failsafe (s).
    pub fs_gcs_timeout: f64,
    /// `FS_EKF_ACTION` 0 disabled, 1 HOLD, 2 report only.
    pub fs_ekf_action: u8,
    /// `FS_EKF_THRESH` EKF variance threshold; 0 disables the EKF check.
    pub fs_ekf_thresh: f64,
    /// `FS_OPTIONS` bit 0: failsafe enabled in HOLD.
    pub fs_options: u32,
}

impl Default for AutopilotParams {
    fn default() -> Self {
        AutopilotParams {
            sysid: 1,
            compid: 1,
            sysid_mygcs: 255,
            rc_override_time: 3.0,
            initial_mode: 0,
            loit_radius: 2.0,
            loit_type: 0,
            loit_speed_gain: 0.5,
            wp_speed: 2.0,
            atc_decel_max: 1.0,
            cruise_speed: 1.1,
            cruise_throttle: 50.0,
            atc_speed_p: 0.2,
            atc_speed_i: 0.2,
            atc_str_ang_p: 2.0,
            atc_str_rat_max: 20.0,
            atc_str_rat_ff: 3.0,
            atc_str_rat_p: 1.0,
            atc_str_rat_i: 0.3,
            // Rover/Parameters.cpp and RC_Channels_VarInfo.h defaults.
            rc_receiver: true,
            sim_rc_fail: 0,
            rc_fs_timeout: 1.0,
            fs_action: 2,
            fs_timeout: 1.5,
            fs_thr_enable: 1,
            fs_thr_value: 910,
            fs_gcs_enable: 0,
            fs_gcs_timeout: 5.0,
            fs_ekf_action: 1,
            fs_ekf_thresh: 0.8,
            fs_options: 0,
        }
    }
}

impl AutopilotParams {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        let k = |n: &str| format!("{section}.{n}");
        if self.sysid == 0 {
            return Err(ConfigError::invalid(k("sysid"), "must be 1..255"));
        }
        if self.sysid_mygcs == 0 {
            return Err(ConfigError::invalid(k("sysid_mygcs"), "must be 1..255"));
        }
        finite(&k("rc_override_time"), self.rc_override_time)?;
        if implemented_mode(self.initial_mode).is_none() {
            return Err(ConfigError::invalid(
                k("initial_mode"),
                "must be 0, 4, 5 or 15",
            ));
        }
        non_negative(&k("loit_radius"), self.loit_radius)?;
        if self.loit_type > 2 {
            return Err(ConfigError::invalid(k("loit_type"), "must be 0, 1 or 2"));
        }
        positive(&k("loit_speed_gain"), self.loit_speed_gain)?;
        positive(&k("wp_speed"), self.wp_speed)?;
        positive(&k("atc_decel_max"), self.atc_decel_max)?;
        positive(&k("cruise_speed"), self.cruise_speed)?;
        non_negative(&k("cruise_throttle"), self.cruise_throttle)?;
        for (n, v) in [
            ("atc_speed_p", self.atc_speed_p),
            ("atc_speed_i", self.atc_speed_i),
            ("atc_str_ang_p", self.atc_str_ang_p),
            ("atc_str_rat_ff", self.atc_str_rat_ff),
            ("atc_str_rat_p", self.atc_str_rat_p),
            ("atc_str_rat_i", self.atc_str_rat_i),
        ] {
            non_negative(&k(n), v)?;
        }
        positive(&k("atc_str_rat_max"), self.atc_str_rat_max)?;
        crate::failsafe::validate(self, section)?;
        Ok(())
    }
}
