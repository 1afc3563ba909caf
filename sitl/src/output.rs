//! The output chain of ArduPilot Rover, from RC input to servo PWM, as ArduPilot runs it:
//!
//! 1. `RC_Channel::pwm_to_angle_dz_trim` (libraries/RC_Channel/RC_Channel.cpp): RC1 (steering)
//!    and RC3 (throttle) PWM to `control_in` with RCn_MIN/TRIM/MAX and the dead zone RCn_DZ.
//!    Rover sets both channels as angles (`Rover::set_control_channels`: steering +-4500,
//!    throttle +-100) and gives them a default dead zone of 30 us (`Rover::init_rc_in`,
//!    `set_default_dead_zone(30)`). Integer arithmetic, truncating like C.
//! 2. `Mode::get_pilot_input` and `Mode::get_pilot_desired_steering_and_throttle`
//!    (Rover/mode.cpp) for `ModeManual::update`: PILOT_STEER_TYPE, the steering sign flipped
//!    when backing up, then the slew-limited throttle (`AP_MotorsUGV::get_slew_limited_throttle`)
//!    with the steering flipped again when the slew keeps the output on the other side of zero.
//! 3. `AP_MotorsUGV::output` (libraries/AR_Motors/AP_MotorsUGV.cpp): `set_throttle` (only when
//!    armed, limited to MOT_THR_MAX), `slew_limit_throttle` (MOT_SLEWRATE %/s, every mode),
//!    `output_regular` (manual steering reversed when the throttle is negative; disarmed:
//!    throttle at trim, steering still moves), `get_scaled_throttle` (MOT_THR_MIN, MOT_THST_EXPO).
//! 4. `SRV_Channel::pwm_from_angle` (libraries/SRV_Channel/SRV_Channel.cpp): SERVO1 steering
//!    (+-4500) and SERVO3 throttle (+-100) to PWM with SERVOn_MIN/TRIM/MAX.
//!
//! Not modelled: RCn_REVERSED / SERVOn_REVERSED, MOT_SPD_SCA_BASE speed scaling (LOITER's
//! simplified controller reverses its own steering astern, standing in for `output_regular`'s
//! ground-speed reversal), MOT_REV_DELAY, MOT_SAFE_DISARM (always 0: trim when disarmed).

use holdfast_core::actuator::slew_toward;
use holdfast_core::config::ConfigError;
use serde::{Deserialize, Serialize};

/// `[output]`: the ArduPilot parameters of the output chain (MAVLink names in brackets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputParams {
    /// `RC1_MIN`, `RC1_TRIM`, `RC1_MAX`, `RC1_DZ`: steering input (us).
    pub rc1_min: u16,
    pub rc1_trim: u16,
    pub rc1_max: u16,
    pub rc1_dz: u16,
    /// `RC3_MIN`, `RC3_TRIM`, `RC3_MAX`, `RC3_DZ`: throttle input (us).
    pub rc3_min: u16,
    pub rc3_trim: u16,
    pub rc3_max: u16,
    pub rc3_dz: u16,
    /// `PILOT_STEER_TYPE` 0 default, 1 two paddles, 2 direction reversed when backing up,
    /// 3 direction unchanged when backing up.
    pub pilot_steer_type: u8,
    /// `MOT_THR_MIN` (%), `MOT_THR_MAX` (%).
    pub mot_thr_min: f64,
    pub mot_thr_max: f64,
    /// `MOT_SLEWRATE` (%/s of the full range; 0 = no limit).
    pub mot_slewrate: f64,
    /// `MOT_THST_EXPO` thrust curve (-1..1, 0 linear).
    pub mot_thst_expo: f64,
    /// `SERVO1_MIN`, `SERVO1_TRIM`, `SERVO1_MAX`: steering output (us).
    pub servo1_min: u16,
    pub servo1_trim: u16,
    pub servo1_max: u16,
    /// `SERVO3_MIN`, `SERVO3_TRIM`, `SERVO3_MAX`: throttle output (us).
    pub servo3_min: u16,
    pub servo3_trim: u16,
    pub servo3_max: u16,
}

impl Default for OutputParams {
    /// ArduPilot's defaults: RCn 1100/1500/1900 with Rover's dead zone 30, PILOT_STEER_TYPE 0,
    /// MOT_THR_MIN 0, MOT_THR_MAX 100, MOT_SLEWRATE 100, MOT_THST_EXPO 0, SERVOn 1100/1500/1900.
    fn default() -> Self {
        OutputParams {
            rc1_min: 1100,
            rc1_trim: 1500,
            rc1_max: 1900,
            rc1_dz: 30,
            rc3_min: 1100,
            rc3_trim: 1500,
            rc3_max: 1900,
            rc3_dz: 30,
            pilot_steer_type: 0,
            mot_thr_min: 0.0,
            mot_thr_max: 100.0,
            mot_slewrate: 100.0,
            mot_thst_expo: 0.0,
            servo1_min: 1100,
            servo1_trim: 1500,
            servo1_max: 1900,
            servo3_min: 1100,
            servo3_trim: 1500,
            servo3_max: 1900,
        }
    }
}

impl OutputParams {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        let k = |n: &str| format!("{section}.{n}");
        for (n, lo, tr, hi) in [
            ("rc1", self.rc1_min, self.rc1_trim, self.rc1_max),
            ("rc3", self.rc3_min, self.rc3_trim, self.rc3_max),
            ("servo1", self.servo1_min, self.servo1_trim, self.servo1_max),
            ("servo3", self.servo3_min, self.servo3_trim, self.servo3_max),
        ] {
            if !(lo <= tr && tr <= hi && lo >= 500 && hi <= 2200) {
                return Err(ConfigError::invalid(
                    k(&format!("{n}_trim")),
                    format!("need 500 <= {n}_min <= {n}_trim <= {n}_max <= 2200"),
                ));
            }
        }
        for (n, v) in [("rc1_dz", self.rc1_dz), ("rc3_dz", self.rc3_dz)] {
            if v > 200 {
                return Err(ConfigError::invalid(k(n), "must be 0..200"));
            }
        }
        if self.pilot_steer_type > 3 {
            return Err(ConfigError::invalid(k("pilot_steer_type"), "must be 0..3"));
        }
        let range = |n: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(ConfigError::invalid(k(n), format!("must be {lo}..{hi}")))
            }
        };
        range("mot_thr_min", self.mot_thr_min, 0.0, 20.0)?;
        range("mot_thr_max", self.mot_thr_max, 5.0, 100.0)?;
        range("mot_slewrate", self.mot_slewrate, 0.0, 1000.0)?;
        range("mot_thst_expo", self.mot_thst_expo, -1.0, 1.0)?;
        Ok(())
    }
}

/// `RC_Channel::pwm_to_angle_dz_trim`: PWM to -high_in..high_in with a dead zone around trim.
pub fn pwm_to_angle_dz_trim(pwm: u16, min: u16, trim: u16, max: u16, dz: u16, high_in: i32) -> i32 {
    let (min, trim, max, dz) = (min as i32, trim as i32, max as i32, dz as i32);
    let high = trim + dz;
    let low = trim - dz;
    let r = (pwm as i32).clamp(min.min(max), max.max(min));
    if r > high && max != high {
        high_in * (r - high) / (max - high)
    } else if r < low && low != min {
        high_in * (r - low) / (low - min)
    } else {
        0
    }
}

/// `RC_Channel::norm_input`: -1..1 around trim, no dead zone (two-paddle steering).
pub fn norm_input(pwm: u16, min: u16, trim: u16, max: u16) -> f64 {
    let (p, min, trim, max) = (pwm as f64, min as f64, trim as f64, max as f64);
    let r = if p < trim {
        if min >= trim {
            return 0.0;
        }
        (p - trim) / (trim - min)
    } else {
        if max <= trim {
            return 0.0;
        }
        (p - trim) / (max - trim)
    };
    r.clamp(-1.0, 1.0)
}

/// `SRV_Channel::pwm_from_angle`: -high_out..high_out to PWM around SERVOn_TRIM (truncating).
pub fn pwm_from_angle(scaled: f64, min: u16, trim: u16, max: u16, high_out: f64) -> u16 {
    if high_out == 0.0 || !scaled.is_finite() {
        return trim;
    }
    let s = scaled.clamp(-high_out, high_out);
    if s > 0.0 {
        trim + (s * (max as f64 - trim as f64) / high_out) as u16
    } else {
        trim - (-s * (trim as f64 - min as f64) / high_out) as u16
    }
}

/// How the steering demand reaches `output_regular` (`AP_MotorsUGV::set_steering`'s
/// `apply_scaling`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Steering {
    /// Manual modes (`apply_scaling` false): reversed when the throttle is negative.
    Manual,
    /// Autopilot modes: the demand is used as given (speed scaling not modelled; see the
    /// module documentation).
    Autopilot,
}

/// PWM outputs: SERVO1 steering and SERVO3 throttle (us).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outputs {
    pub steering: u16,
    pub throttle: u16,
}

/// The output chain with its one piece of state, the slew limiter's previous throttle.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputChain {
    pub params: OutputParams,
    /// `AP_MotorsUGV::_throttle_prev` (-100..100).
    throttle_prev: f64,
    /// The last throttle and steering demands after slew (for tests and VFR_HUD).
    throttle: f64,
    steering: f64,
}

impl OutputChain {
    pub fn new(params: OutputParams) -> Self {
        OutputChain {
            params,
            throttle_prev: 0.0,
            throttle: 0.0,
            steering: 0.0,
        }
    }

    /// Throttle after the slew limit (-100..100), as `AP_MotorsUGV::get_throttle`.
    pub fn throttle(&self) -> f64 {
        self.throttle
    }

    /// Steering demand (-4500..4500) as sent to `output_regular`.
    pub fn steering(&self) -> f64 {
        self.steering
    }

    /// `get_slew_limited_throttle`: MOT_SLEWRATE %/s from the previous output.
    fn slew_limited(&self, throttle: f64, dt: f64) -> f64 {
        slew_toward(self.throttle_prev, throttle, self.params.mot_slewrate, dt)
    }

    /// `Mode::get_pilot_input` then `get_pilot_desired_steering_and_throttle`: RC PWM of
    /// channel 1 and 3 to (steering -4500..4500, throttle -100..100) for `ModeManual::update`.
    pub fn pilot_steering_and_throttle(&self, rc1: u16, rc3: u16, dt: f64) -> (f64, f64) {
        let p = &self.params;
        let steer_in =
            pwm_to_angle_dz_trim(rc1, p.rc1_min, p.rc1_trim, p.rc1_max, p.rc1_dz, 4500) as f64;
        let thr_in =
            pwm_to_angle_dz_trim(rc3, p.rc3_min, p.rc3_trim, p.rc3_max, p.rc3_dz, 100) as f64;
        let (mut steering, throttle) = match p.pilot_steer_type {
            1 => {
                let left = norm_input(rc1, p.rc1_min, p.rc1_trim, p.rc1_max);
                let right = norm_input(rc3, p.rc3_min, p.rc3_trim, p.rc3_max);
                ((left - right) * 0.5 * 4500.0, 0.5 * (left + right) * 100.0)
            }
            3 => (steer_in, thr_in),
            // 0 and 2: "regular vehicles reverse their rotation direction when backing up".
            _ => (if thr_in < 0.0 { -steer_in } else { steer_in }, thr_in),
        };
        let limited = self.slew_limited(throttle, dt);
        if (throttle < 0.0) != (limited < 0.0) && matches!(p.pilot_steer_type, 0 | 2) {
            steering = -steering;
        }
        (steering, limited)
    }

    /// `AP_MotorsUGV::get_scaled_throttle`: MOT_THR_MIN offset, then the MOT_THST_EXPO curve.
    pub fn scaled_throttle(&self, throttle: f64) -> f64 {
        if throttle == 0.0 {
            return 0.0;
        }
        let p = &self.params;
        let mut t = throttle;
        if p.mot_thr_min > 0.0 {
            let k = (100.0 - p.mot_thr_min) * 0.01;
            t = if t < 0.0 {
                -p.mot_thr_min + t * k
            } else {
                p.mot_thr_min + t * k
            };
        }
        let e = p.mot_thst_expo;
        if e == 0.0 || !(-1.0..=1.0).contains(&e) {
            return t;
        }
        let sign = if t < 0.0 { -1.0 } else { 1.0 };
        let x = (t.clamp(-100.0, 100.0) * 0.01).abs();
        let root = ((1.0 - e) * (1.0 - e) + 4.0 * e * x).max(0.0).sqrt();
        100.0 * sign * ((e - 1.0) + root) / (2.0 * e)
    }

    /// `AP_MotorsUGV::set_throttle` + `set_steering` + `output`: one step of `dt` with the
    /// mode's demands (throttle -100..100, steering -4500..4500). Returns the servo PWM.
    pub fn output(
        &mut self,
        armed: bool,
        steering: f64,
        throttle: f64,
        how: Steering,
        dt: f64,
    ) -> Outputs {
        let p = &self.params;
        let throttle = if armed && throttle.is_finite() {
            throttle.clamp(-p.mot_thr_max, p.mot_thr_max)
        } else {
            // set_throttle is ignored and output() zeroes the throttle when disarmed.
            0.0
        };
        let mut steering = if steering.is_finite() { steering } else { 0.0 };
        // slew_limit_throttle (every mode).
        let throttle = self.slew_limited(throttle, dt);
        self.throttle_prev = throttle;
        self.throttle = throttle;
        let thr_pwm = if armed {
            if how == Steering::Manual && throttle < 0.0 {
                // output_regular: "reverse steering direction when backing up".
                steering = -steering;
            }
            let t = self.scaled_throttle(throttle);
            pwm_from_angle(t, p.servo3_min, p.servo3_trim, p.servo3_max, 100.0)
        } else {
            // MOT_SAFE_DISARM 0: SRV_Channel::Limit::TRIM.
            p.servo3_trim
        };
        let steering = steering.clamp(-4500.0, 4500.0);
        self.steering = steering;
        Outputs {
            // "always allow steering to move"
            steering: pwm_from_angle(steering, p.servo1_min, p.servo1_trim, p.servo1_max, 4500.0),
            throttle: thr_pwm,
        }
    }
}

impl Default for OutputChain {
    fn default() -> Self {
        OutputChain::new(OutputParams::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rc_scaling_with_dead_zone_truncates_like_c() {
        // (1600 - 1530) * 4500 / (1900 - 1530) = 851.35 -> 851
        assert_eq!(pwm_to_angle_dz_trim(1600, 1100, 1500, 1900, 30, 4500), 851);
        assert_eq!(pwm_to_angle_dz_trim(1530, 1100, 1500, 1900, 30, 100), 0);
        assert_eq!(pwm_to_angle_dz_trim(1470, 1100, 1500, 1900, 30, 100), 0);
        // (1300 - 1470) * 100 / (1470 - 1100) = -45.9 -> -45
        assert_eq!(pwm_to_angle_dz_trim(1300, 1100, 1500, 1900, 30, 100), -45);
        assert_eq!(pwm_to_angle_dz_trim(2100, 1100, 1500, 1900, 30, 100), 100);
        assert_eq!(pwm_from_angle(851.0, 1100, 1500, 1900, 4500.0), 1575);
        assert_eq!(pwm_from_angle(-45.0, 1100, 1500, 1900, 100.0), 1320);
        assert_eq!(pwm_from_angle(0.0, 1100, 1500, 1900, 100.0), 1500);
    }

    #[test]
    fn thr_min_and_expo_follow_get_scaled_throttle() {
        let mut c = OutputChain::default();
        c.params.mot_thr_min = 10.0;
        assert_eq!(c.scaled_throttle(0.0), 0.0);
        assert!((c.scaled_throttle(50.0) - 55.0).abs() < 1e-9);
        assert!((c.scaled_throttle(-50.0) + 55.0).abs() < 1e-9);
        c.params.mot_thr_min = 0.0;
        c.params.mot_thst_expo = 0.5;
        // 100 * ((0.5 - 1) + sqrt(0.25 + 2 * 0.25)) / 1 = 36.6
        assert!((c.scaled_throttle(25.0) - 36.602540378).abs() < 1e-6);
        assert!((c.scaled_throttle(100.0) - 100.0).abs() < 1e-9);
    }

    #[test]
    fn manual_reversal_cancels_and_disarmed_is_trim() {
        let mut c = OutputChain::default();
        c.params.mot_slewrate = 0.0;
        // Astern with right stick: get_pilot_input flips, output_regular flips back.
        let (s, t) = c.pilot_steering_and_throttle(1700, 1300, 0.01);
        assert!(s < 0.0 && t < 0.0);
        let o = c.output(true, s, t, Steering::Manual, 0.01);
        assert!(o.steering > 1500 && o.throttle < 1500, "{o:?}");
        let o = c.output(false, s, t, Steering::Manual, 0.01);
        assert_eq!(o.throttle, 1500);
        assert!(
            o.steering < 1500,
            "disarmed: no throttle, so no second flip"
        );
    }
}
