//! Rover's failsafes: radio (throttle), GCS and EKF, with their actions, STATUSTEXTs and the
//! state HEARTBEAT reports.
//!
//! Imitated from ArduPilot Rover (master):
//! - `Rover::read_radio` / `Rover::radio_failsafe_check` (Rover/radio.cpp): with
//!   FS_THR_ENABLE, failed = throttle `radio_in` < FS_THR_VALUE, or no valid RC input for
//!   RC_FS_TIMEOUT (`rc().get_fs_timeout_ms()`; older Rover had a fixed 500 ms). Run every
//!   loop.
//! - `Rover::gcs_failsafe_check` (Rover/Rover.cpp, 10 Hz): with FS_GCS_ENABLE, and once the
//!   GCS has been seen at all, failed = nothing from SYSID_MYGCS for FS_GCS_TIMEOUT.
//!   `sysid_mygcs_seen` is refreshed by a HEARTBEAT from SYSID_MYGCS
//!   (`GCS_MAVLINK::handle_heartbeat`), an accepted RC_CHANNELS_OVERRIDE
//!   (`GCS_MAVLINK::handle_rc_channels_override`) and an accepted MANUAL_CONTROL
//!   (`GCS_MAVLINK_Rover::handle_manual_control`).
//! - `Rover::failsafe_trigger` (Rover/failsafe.cpp): the event bits, the FS_TIMEOUT delay from
//!   the first bit, no action in RTL nor in HOLD (unless FS_OPTIONS bit 0), "`<type>` Failsafe"
//!   (WARNING), `RC_Channels::clear_overrides`, then FS_ACTION; "`<type>` Failsafe Cleared"
//!   (INFO) when the last bit clears. No armed check: a disarmed boat takes the action too.
//!   Recovery does not restore the previous mode.
//! - `Rover::ekf_check` (Rover/ekf_check.cpp, 10 Hz): armed only, FS_EKF_THRESH > 0, after the
//!   checks have passed once; 10 bad iterations (1 s) -> "EKF variance" (CRITICAL, at most
//!   every 30 s since boot) and `failsafe_ekf_event`: HOLD with FS_EKF_ACTION 1 (nothing with
//!   0, only the text with 2), "EKF failsafe" (CRITICAL), but only in a mode that requires a
//!   position; then 10 good iterations -> "EKF failsafe cleared" (CRITICAL).
//! - `GCS_MAVLINK_Rover::vehicle_system_status` (Rover/GCS_Mavlink.cpp): MAV_STATE_CRITICAL
//!   while `failsafe.triggered != 0 || failsafe.ekf`.
//!
//! This SITL has no RTL, SmartRTL nor AUTO: where FS_ACTION asks for RTL or SmartRTL,
//! `set_mode` fails here and the action falls through to HOLD, which is exactly ArduPilot's
//! own fallback when RTL cannot be entered. So RTL is stood in for by HOLD.

use holdfast_mav::dialect::MavSeverity;
use holdfast_mav::RoverMode;

use crate::autopilot::{Autopilot, Nav};
use crate::autopilot_params::AutopilotParams;
use crate::ekf::Variances;
use crate::radio::THROTTLE_CH;
use holdfast_core::config::{finite, ConfigError};

/// Rover/defines.h `FAILSAFE_EVENT_THROTTLE` (1<<0) and `FAILSAFE_EVENT_GCS` (1<<1).
pub const FAILSAFE_EVENT_THROTTLE: u8 = 1 << 0;
pub const FAILSAFE_EVENT_GCS: u8 = 1 << 1;

/// FS_ACTION values (Rover/Parameters.cpp @Values, `FailsafeAction`).
pub const FS_ACTION_NONE: u8 = 0;
pub const FS_ACTION_RTL: u8 = 1;
pub const FS_ACTION_HOLD: u8 = 2;
pub const FS_ACTION_SMARTRTL: u8 = 3;
pub const FS_ACTION_SMARTRTL_HOLD: u8 = 4;
pub const FS_ACTION_TERMINATE: u8 = 5;
pub const FS_ACTION_LOITER_HOLD: u8 = 6;

/// FS_EKF_ACTION values (Rover/defines.h `fs_ekf_action`).
pub const FS_EKF_DISABLE: u8 = 0;
pub const FS_EKF_HOLD: u8 = 1;
pub const FS_EKF_REPORT_ONLY: u8 = 2;

/// FS_OPTIONS bit 0, `Failsafe_Option_Active_In_Hold`.
pub const FS_OPTION_ACTIVE_IN_HOLD: u32 = 1 << 0;

/// ekf_check.cpp `EKF_CHECK_ITERATIONS_MAX` (at 10 Hz) and `EKF_CHECK_WARNING_TIME`.
const EKF_CHECK_ITERATIONS_MAX: u8 = 10;
const EKF_CHECK_WARNING_TIME_S: f64 = 30.0;
/// Rover's scheduler runs `gcs_failsafe_check` and `ekf_check` at 10 Hz.
const SLOW_CHECK_PERIOD_S: f64 = 0.1;

/// What `failsafe_trigger` asks the vehicle to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// FS_ACTION 0: nothing (the overrides are still cleared).
    Nothing,
    /// FS_ACTION 1-4: RTL / SmartRTL are not modelled, so each falls through to HOLD.
    Hold,
    /// FS_ACTION 6: LOITER, else HOLD.
    LoiterElseHold,
    /// FS_ACTION 5: disarm.
    Disarm,
}

/// `ekf_check_state` of ekf_check.cpp.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct EkfCheckState {
    fail_count: u8,
    bad_variance: bool,
    has_ever_passed: bool,
    /// 0 at boot, as ArduPilot's: no "EKF variance" in the first 30 s.
    last_warn_time: f64,
}

/// Rover's `failsafe` structure and the checks that drive it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Failsafe {
    bits: u8,
    triggered: u8,
    start_time: f64,
    /// `failsafe.ekf`.
    ekf: bool,
    ekf_state: EkfCheckState,
    /// `sysid_mygcs_last_seen_time_ms`; `None` = never seen.
    gcs_last_seen: Option<f64>,
    next_slow_check: f64,
    texts: Vec<(MavSeverity, String)>,
}

impl Failsafe {
    /// `failsafe.bits`: the events present now.
    pub fn bits(&self) -> u8 {
        self.bits
    }
    /// `failsafe.triggered`: the events whose action has been taken.
    pub fn triggered(&self) -> u8 {
        self.triggered
    }
    /// `failsafe.ekf`.
    pub fn ekf(&self) -> bool {
        self.ekf
    }
    /// HEARTBEAT system_status is CRITICAL (`vehicle_system_status`).
    pub fn critical(&self) -> bool {
        self.triggered != 0 || self.ekf
    }
    /// STATUSTEXTs raised since the last call.
    pub fn take_texts(&mut self) -> Vec<(MavSeverity, String)> {
        std::mem::take(&mut self.texts)
    }

    fn text(&mut self, sev: MavSeverity, s: String) {
        tracing::info!(text = %s, "failsafe");
        self.texts.push((sev, s));
    }

    /// `GCS::sysid_mygcs_seen`: traffic from the GCS at `t`.
    pub fn gcs_seen(&mut self, t: f64) {
        self.gcs_last_seen = Some(t);
    }

    /// `Rover::failsafe_trigger`. Returns the action to take, if this call triggers one.
    pub fn trigger(
        &mut self,
        event: u8,
        type_str: &str,
        on: bool,
        t: f64,
        mode: RoverMode,
        p: &AutopilotParams,
    ) -> Option<Action> {
        let old_bits = self.bits;
        if on {
            self.bits |= event;
        } else {
            self.bits &= !event;
        }
        if old_bits == 0 && self.bits != 0 {
            self.start_time = t;
        }
        if self.triggered != 0 && self.bits == 0 {
            self.text(
                MavSeverity::MAV_SEVERITY_INFO,
                format!("{type_str} Failsafe Cleared"),
            );
        }
        self.triggered &= self.bits;
        let hold_ok = mode != RoverMode::Hold || p.fs_options & FS_OPTION_ACTIVE_IN_HOLD != 0;
        if self.triggered == 0
            && self.bits != 0
            && t - self.start_time > p.fs_timeout
            && mode != RoverMode::Rtl
            && hold_ok
        {
            self.triggered = self.bits;
            // ArduPilot's text; with FS_ACTION RTL this SITL then goes to HOLD (no RTL mode).
            self.text(
                MavSeverity::MAV_SEVERITY_WARNING,
                format!("{type_str} Failsafe"),
            );
            // (FS_THR_ENABLE / FS_GCS_ENABLE 2 continue a mission in AUTO: no AUTO here.)
            return match p.fs_action {
                FS_ACTION_NONE => Some(Action::Nothing),
                FS_ACTION_TERMINATE => Some(Action::Disarm),
                FS_ACTION_LOITER_HOLD => Some(Action::LoiterElseHold),
                _ => Some(Action::Hold),
            };
        }
        None
    }

    /// `Rover::radio_failsafe_check` with the throttle channel's `radio_in` and the time of
    /// the last valid RC input.
    pub fn radio_check(
        &mut self,
        throttle_pwm: u16,
        last_valid_rc: f64,
        t: f64,
        mode: RoverMode,
        p: &AutopilotParams,
    ) -> Option<Action> {
        if p.fs_thr_enable == 0 {
            return None;
        }
        let failed = throttle_pwm < p.fs_thr_value || t - last_valid_rc > p.rc_fs_timeout;
        self.trigger(FAILSAFE_EVENT_THROTTLE, "Radio", failed, t, mode, p)
    }

    /// `Rover::gcs_failsafe_check`.
    pub fn gcs_check(&mut self, t: f64, mode: RoverMode, p: &AutopilotParams) -> Option<Action> {
        if p.fs_gcs_enable == 0 {
            return None;
        }
        let last = self.gcs_last_seen?;
        let failed = t - last >= p.fs_gcs_timeout;
        self.trigger(FAILSAFE_EVENT_GCS, "GCS", failed, t, mode, p)
    }

    /// `Rover::ekf_check`, one 10 Hz iteration, on whether the estimate is bad now
    /// ([`ekf_over_threshold`], which includes `!ekf_position_ok()`). Returns `true` when the EKF failsafe
    /// asks for HOLD.
    pub fn ekf_check(
        &mut self,
        t: f64,
        armed: bool,
        mode: RoverMode,
        ekf_bad: bool,
        p: &AutopilotParams,
    ) -> bool {
        if !armed || p.fs_ekf_thresh <= 0.0 {
            self.ekf_state.fail_count = 0;
            self.ekf_state.bad_variance = false;
            self.ekf_off_event();
            return false;
        }
        let s = &mut self.ekf_state;
        s.has_ever_passed |= !ekf_bad;
        if !s.has_ever_passed {
            return false;
        }
        let mut hold = false;
        if ekf_bad {
            if !s.bad_variance {
                s.fail_count += 1;
                if s.fail_count >= EKF_CHECK_ITERATIONS_MAX {
                    s.fail_count = EKF_CHECK_ITERATIONS_MAX;
                    s.bad_variance = true;
                    if t - s.last_warn_time > EKF_CHECK_WARNING_TIME_S {
                        s.last_warn_time = t;
                        self.text(MavSeverity::MAV_SEVERITY_CRITICAL, "EKF variance".into());
                    }
                    hold = self.ekf_event(mode, p);
                }
            }
        } else if s.fail_count > 0 {
            s.fail_count -= 1;
            if s.bad_variance && s.fail_count == 0 {
                s.bad_variance = false;
                self.ekf_off_event();
            }
        }
        hold
    }

    /// `Rover::failsafe_ekf_event`.
    fn ekf_event(&mut self, mode: RoverMode, p: &AutopilotParams) -> bool {
        if self.ekf {
            return false;
        }
        self.ekf = true;
        if !mode.requires_position() {
            return false;
        }
        let hold = match p.fs_ekf_action {
            FS_EKF_DISABLE => return false,
            FS_EKF_REPORT_ONLY => false,
            _ => true,
        };
        self.text(MavSeverity::MAV_SEVERITY_CRITICAL, "EKF failsafe".into());
        hold
    }

    /// `Rover::failsafe_ekf_off_event`.
    fn ekf_off_event(&mut self) {
        if !self.ekf {
            return;
        }
        self.ekf = false;
        self.text(
            MavSeverity::MAV_SEVERITY_CRITICAL,
            "EKF failsafe cleared".into(),
        );
    }

    /// Whether the 10 Hz checks are due at `t` (advancing their schedule).
    fn slow_check_due(&mut self, t: f64) -> bool {
        if t + 1e-9 < self.next_slow_check {
            return false;
        }
        self.next_slow_check = if t - self.next_slow_check >= SLOW_CHECK_PERIOD_S {
            t + SLOW_CHECK_PERIOD_S
        } else {
            self.next_slow_check + SLOW_CHECK_PERIOD_S
        };
        true
    }
}

/// `Rover::ekf_over_threshold` (Rover/ekf_check.cpp): two of the compass, velocity and
/// position test ratios at or over FS_EKF_THRESH, or no `ekf_position_ok`. As ArduPilot's,
/// the velocity ratio is counted twice (once with the others, and again, as 2 when it is at
/// twice the threshold, in the branch for a vehicle without optical flow), so the velocity
/// ratio alone at the threshold is enough. FS_EKF_THRESH 0 disables the check (false).
pub fn ekf_over_threshold(v: &Variances, position_ok: bool, fs_ekf_thresh: f64) -> bool {
    if fs_ekf_thresh <= 0.0 {
        return false;
    }
    let mut over = 0;
    // mag_variance.length(): the stand-in has one compass ratio.
    over += u8::from(v.compass >= fs_ekf_thresh);
    over += u8::from(v.velocity >= fs_ekf_thresh);
    over += u8::from(v.pos_horiz >= fs_ekf_thresh);
    // No optical flow on this boat.
    if v.velocity >= 2.0 * fs_ekf_thresh {
        over += 2;
    } else if v.velocity >= fs_ekf_thresh {
        over += 1;
    }
    over >= 2 || !position_ok
}

/// One autopilot loop of Rover's input and failsafe handling, before the mode runs:
/// `read_radio` (RC input, radio failsafe) every loop, `gcs_failsafe_check` and `ekf_check`
/// at 10 Hz. `ekf_bad` is the estimator's verdict, [`ekf_over_threshold`] of its variances
/// and `ekf_position_ok` (`Autopilot::update_with_variances`).
pub fn run(a: &mut Autopilot, t: f64, nav: &Nav, ekf_bad: bool) {
    let p = a.params.clone();
    a.radio.read_input(t, &p);
    let thr = a.radio.radio_in(THROTTLE_CH);
    let last_valid = a.radio.last_valid_rc();
    let act = a.failsafe.radio_check(thr, last_valid, t, a.mode(), &p);
    apply(a, act, nav);
    if a.failsafe.slow_check_due(t) {
        let act = a.failsafe.gcs_check(t, a.mode(), &p);
        apply(a, act, nav);
        let armed = a.armed();
        if a.failsafe.ekf_check(t, armed, a.mode(), ekf_bad, &p) {
            let _ = a.enter(RoverMode::Hold, nav);
        }
    }
}

/// The tail of `failsafe_trigger`: clear the overrides, then the FS_ACTION.
fn apply(a: &mut Autopilot, act: Option<Action>, nav: &Nav) {
    let Some(act) = act else {
        return;
    };
    a.radio.clear_overrides();
    match act {
        Action::Nothing => {}
        Action::Hold => {
            let _ = a.enter(RoverMode::Hold, nav);
        }
        Action::LoiterElseHold => {
            if a.enter(RoverMode::Loiter, nav).is_err() {
                let _ = a.enter(RoverMode::Hold, nav);
            }
        }
        Action::Disarm => {
            a.set_armed(false);
        }
    }
}

/// Check the failsafe and receiver keys of `[autopilot]` (ArduPilot's @Range / @Values).
pub fn validate(p: &AutopilotParams, section: &str) -> Result<(), ConfigError> {
    let k = |n: &str| format!("{section}.{n}");
    let int = |n: &str, v: f64, lo: f64, hi: f64| {
        if v < lo || v > hi {
            Err(ConfigError::invalid(k(n), format!("must be {lo}..{hi}")))
        } else {
            Ok(())
        }
    };
    int("sim_rc_fail", p.sim_rc_fail as f64, 0.0, 2.0)?;
    int("fs_action", p.fs_action as f64, 0.0, 6.0)?;
    int("fs_thr_enable", p.fs_thr_enable as f64, 0.0, 2.0)?;
    int("fs_thr_value", p.fs_thr_value as f64, 910.0, 1100.0)?;
    int("fs_gcs_enable", p.fs_gcs_enable as f64, 0.0, 2.0)?;
    int("fs_ekf_action", p.fs_ekf_action as f64, 0.0, 2.0)?;
    int("fs_options", p.fs_options as f64, 0.0, 1.0)?;
    finite(&k("rc_fs_timeout"), p.rc_fs_timeout)?;
    int("rc_fs_timeout", p.rc_fs_timeout, 0.1, 10.0)?;
    finite(&k("fs_timeout"), p.fs_timeout)?;
    int("fs_timeout", p.fs_timeout, 1.0, 100.0)?;
    finite(&k("fs_gcs_timeout"), p.fs_gcs_timeout)?;
    int("fs_gcs_timeout", p.fs_gcs_timeout, 2.0, 120.0)?;
    finite(&k("fs_ekf_thresh"), p.fs_ekf_thresh)?;
    int("fs_ekf_thresh", p.fs_ekf_thresh, 0.0, 1.0)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ekf_over_threshold_as_rover() {
        let v = |velocity, pos_horiz, compass| Variances {
            velocity,
            pos_horiz,
            compass,
        };
        assert!(!ekf_over_threshold(&v(0.0, 0.0, 0.0), true, 0.8));
        assert!(
            ekf_over_threshold(&v(0.0, 0.0, 0.0), false, 0.8),
            "no position"
        );
        // Velocity alone at the threshold counts twice (the optical-flow branch).
        assert!(ekf_over_threshold(&v(0.8, 0.0, 0.0), true, 0.8));
        assert!(!ekf_over_threshold(&v(0.79, 0.79, 0.0), true, 0.8));
        // Position or compass alone is one count; both are two.
        assert!(!ekf_over_threshold(&v(0.0, 5.0, 0.0), true, 0.8));
        assert!(!ekf_over_threshold(&v(0.0, 0.0, 5.0), true, 0.8));
        assert!(ekf_over_threshold(&v(0.0, 0.8, 0.8), true, 0.8));
        // FS_EKF_THRESH 0: disabled.
        assert!(!ekf_over_threshold(&v(9.0, 9.0, 9.0), false, 0.0));
    }
}
