//! Thruster mapping between the paper's command `tau` and an azimuthing thruster
//! (thrust `T`, azimuth `delta`: `tau_x = T cos delta`, `tau_y = T sin delta`) and between
//! those and RC PWM. Shared by the companion (which inverts it) and the SITL (which applies it).
//!
//! Conventions:
//! - Thrust `T` is in the paper's `tau` units (a scaled command, not newtons); `T < 0` is
//!   reverse thrust.
//! - Steering PWM above trim turns the boat right (clockwise), ArduPilot's convention. That is
//!   `delta > 0`, hence `tau_y > 0` for forward thrust, and with `b3 < 0` a clockwise yaw
//!   acceleration (`r_dot < 0`, paper's `r` being counter-clockwise).
//! - Throttle PWM: `pwm_trim` (1500) is zero thrust, `pwm_max` (1900) full forward, `pwm_min`
//!   (1100) full reverse (an ArduPilot boat with a reversible motor), with a deadband of
//!   `throttle_deadband_pwm` either side of trim where the ESC gives no thrust.
//!
//! Every function is pure and total: NaN or infinite input gives neutral output (trim PWM, zero
//! thrust), never a wild value, and PWM output always lies in `[pwm_min, pwm_max]`.

use serde::{Deserialize, Serialize};

use crate::config::{finite, non_negative, positive, ConfigError};
use crate::model::vessel::Tau;
use crate::sim::first_order_lag;

/// The `[actuator]` config section, used with the same keys by the SITL (applies the mapping)
/// and by the companion (inverts it).
///
/// Default rationale: the paper's controller is run with box limits `|tau_x| <= 1`,
/// `|tau_y| <= 1`. `thrust_forward_max = 1.2` makes the whole forward range reachable and
/// leaves margin so that `|tau_y| = 1` is reachable at `azimuth_max_deg = 60`
/// (`1.2 sin 60 deg = 1.04`, with `tau_x = 0.6`). Propellers give less thrust astern, hence
/// `thrust_reverse_max = 0.8`. An outboard or pod turns about +-60 deg at most; note that with
/// one stern thruster a pure side force (`tau_x = 0`, `tau_y != 0`) is impossible: the side
/// force always comes with `|tau_x| >= |tau_y| / tan(azimuth_max)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorParams {
    /// Lowest PWM (us): full reverse throttle, full left steering.
    pub pwm_min: f64,
    /// Trim PWM (us): zero thrust, centred steering.
    pub pwm_trim: f64,
    /// Highest PWM (us): full forward throttle, full right steering.
    pub pwm_max: f64,
    /// Half-width (us) of the throttle deadband around trim where the ESC gives no thrust.
    pub throttle_deadband_pwm: f64,
    /// Thrust at `pwm_max`, in tau units.
    pub thrust_forward_max: f64,
    /// Magnitude of the reverse thrust at `pwm_min`, in tau units.
    pub thrust_reverse_max: f64,
    /// First-order lag of the thrust (s), of [`ThrusterResponse`]; 0 means none.
    pub thrust_time_constant: f64,
    /// Azimuth at full steering deflection (deg).
    pub azimuth_max_deg: f64,
    /// Azimuth slew-rate limit (deg/s), of [`ThrusterResponse`].
    pub azimuth_rate_deg_s: f64,
    /// Hysteresis of the choice between forward and reverse thrust in
    /// [`ActuatorParams::tau_to_pwm_with_hysteresis`], as a fraction of `|tau|`: the branch
    /// changes only when the other one reproduces the command better by this fraction of it. Without it, a side-force command with
    /// `tau_x` near zero swings the steering from lock to lock at every sign change; with a
    /// threshold on `tau_x` alone instead, small reverse commands would keep the wrong sign.
    /// Companion only.
    pub reverse_hysteresis: f64,
}

impl Default for ActuatorParams {
    fn default() -> Self {
        ActuatorParams {
            pwm_min: 1100.0,
            pwm_trim: 1500.0,
            pwm_max: 1900.0,
            throttle_deadband_pwm: 20.0,
            thrust_forward_max: 1.2,
            thrust_reverse_max: 0.8,
            thrust_time_constant: 0.3,
            azimuth_max_deg: 60.0,
            azimuth_rate_deg_s: 90.0,
            reverse_hysteresis: 0.25,
        }
    }
}

/// Neutral PWM pair `(steering, throttle)` for a params set.
fn neutral(p: &ActuatorParams) -> (u16, u16) {
    let t = p.pwm_trim.round() as u16;
    (t, t)
}

impl ActuatorParams {
    /// Check every value; `section` prefixes the key in the error (e.g. `actuator`).
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        let k = |name: &str| format!("{section}.{name}");
        for (name, v) in [
            ("pwm_min", self.pwm_min),
            ("pwm_trim", self.pwm_trim),
            ("pwm_max", self.pwm_max),
        ] {
            finite(&k(name), v)?;
            if !(500.0..=2500.0).contains(&v) {
                return Err(ConfigError::invalid(
                    k(name),
                    format!("must be within 500..2500 us, got {v}"),
                ));
            }
        }
        if self.pwm_min >= self.pwm_trim {
            return Err(ConfigError::invalid(k("pwm_min"), "must be below pwm_trim"));
        }
        if self.pwm_max <= self.pwm_trim {
            return Err(ConfigError::invalid(k("pwm_max"), "must be above pwm_trim"));
        }
        non_negative(&k("throttle_deadband_pwm"), self.throttle_deadband_pwm)?;
        let span = (self.pwm_max - self.pwm_trim).min(self.pwm_trim - self.pwm_min);
        if self.throttle_deadband_pwm >= span - 1.0 {
            return Err(ConfigError::invalid(
                k("throttle_deadband_pwm"),
                format!("must leave room to pwm_min/pwm_max (< {})", span - 1.0),
            ));
        }
        positive(&k("thrust_forward_max"), self.thrust_forward_max)?;
        positive(&k("thrust_reverse_max"), self.thrust_reverse_max)?;
        non_negative(&k("thrust_time_constant"), self.thrust_time_constant)?;
        positive(&k("azimuth_max_deg"), self.azimuth_max_deg)?;
        if self.azimuth_max_deg > 90.0 {
            return Err(ConfigError::invalid(k("azimuth_max_deg"), "must be <= 90"));
        }
        positive(&k("azimuth_rate_deg_s"), self.azimuth_rate_deg_s)?;
        non_negative(&k("reverse_hysteresis"), self.reverse_hysteresis)?;
        if self.reverse_hysteresis >= 1.0 {
            return Err(ConfigError::invalid(
                k("reverse_hysteresis"),
                "must be below 1 (a fraction of |tau|)",
            ));
        }
        Ok(())
    }

    fn azimuth_max(&self) -> f64 {
        self.azimuth_max_deg.to_radians()
    }

    fn clamp_pwm(&self, pwm: f64) -> u16 {
        pwm.clamp(self.pwm_min, self.pwm_max).round() as u16
    }

    /// Thrust (tau units) produced at a throttle PWM (us). Out-of-range PWM is clamped;
    /// NaN gives 0.
    pub fn throttle_pwm_to_thrust(&self, pwm: f64) -> f64 {
        if !pwm.is_finite() {
            return 0.0;
        }
        let pwm = pwm.clamp(self.pwm_min, self.pwm_max);
        let d = pwm - self.pwm_trim;
        let db = self.throttle_deadband_pwm;
        if d.abs() <= db {
            0.0
        } else if d > 0.0 {
            self.thrust_forward_max * (d - db) / (self.pwm_max - self.pwm_trim - db)
        } else {
            -self.thrust_reverse_max * (-d - db) / (self.pwm_trim - self.pwm_min - db)
        }
    }

    /// Throttle PWM (us) for a demanded thrust, compensating the deadband: any non-zero thrust
    /// maps at least one microsecond outside it. Thrust beyond the limits saturates.
    pub fn thrust_to_throttle_pwm(&self, thrust: f64) -> u16 {
        if !thrust.is_finite() || thrust == 0.0 {
            return neutral(self).1;
        }
        let db = self.throttle_deadband_pwm;
        let pwm = if thrust > 0.0 {
            let frac = (thrust / self.thrust_forward_max).min(1.0);
            let off = (frac * (self.pwm_max - self.pwm_trim - db))
                .round()
                .max(1.0);
            self.pwm_trim + db + off
        } else {
            let frac = (-thrust / self.thrust_reverse_max).min(1.0);
            let off = (frac * (self.pwm_trim - self.pwm_min - db))
                .round()
                .max(1.0);
            self.pwm_trim - db - off
        };
        self.clamp_pwm(pwm)
    }

    /// Azimuth (rad, positive = turn right) at a steering PWM (us). NaN gives 0.
    pub fn steering_pwm_to_azimuth(&self, pwm: f64) -> f64 {
        if !pwm.is_finite() {
            return 0.0;
        }
        let pwm = pwm.clamp(self.pwm_min, self.pwm_max);
        let d = pwm - self.pwm_trim;
        let frac = if d >= 0.0 {
            d / (self.pwm_max - self.pwm_trim)
        } else {
            d / (self.pwm_trim - self.pwm_min)
        };
        frac * self.azimuth_max()
    }

    /// Steering PWM (us) for an azimuth (rad), saturating at `azimuth_max_deg`.
    pub fn azimuth_to_steering_pwm(&self, delta: f64) -> u16 {
        if !delta.is_finite() {
            return neutral(self).0;
        }
        let frac = (delta / self.azimuth_max()).clamp(-1.0, 1.0);
        let pwm = if frac >= 0.0 {
            self.pwm_trim + frac * (self.pwm_max - self.pwm_trim)
        } else {
            self.pwm_trim + frac * (self.pwm_trim - self.pwm_min)
        };
        self.clamp_pwm(pwm)
    }

    /// Split `tau` into thrust and azimuth `(T, delta)`: the branch with `|delta| <= 90 deg`
    /// (reverse thrust when `tau_x < 0`), `delta` clamped to `azimuth_max_deg`, and `T` the
    /// projection of `tau` on the thrust direction clamped to the thrust limits (the least-
    /// squares best thrust once the azimuth is clamped). NaN in gives `(0, 0)`.
    pub fn tau_to_thrust_azimuth(&self, tau: &Tau) -> (f64, f64) {
        self.tau_to_thrust_azimuth_on(tau, tau[0] < 0.0)
    }

    /// As [`ActuatorParams::tau_to_thrust_azimuth`] on a given branch: `reverse` points the
    /// thruster for reverse thrust (the azimuth that best aligns `-tau`).
    fn tau_to_thrust_azimuth_on(&self, tau: &Tau, reverse: bool) -> (f64, f64) {
        let (tx, ty) = (tau[0], tau[1]);
        if !tx.is_finite() || !ty.is_finite() {
            return (0.0, 0.0);
        }
        if tx == 0.0 && ty == 0.0 {
            return (0.0, 0.0);
        }
        let delta = if !reverse {
            ty.atan2(tx)
        } else {
            (-ty).atan2(-tx)
        };
        let dmax = self.azimuth_max();
        let delta = delta.clamp(-dmax, dmax);
        let (s, c) = delta.sin_cos();
        let thrust = (tx * c + ty * s).clamp(-self.thrust_reverse_max, self.thrust_forward_max);
        (thrust, delta)
    }

    /// `tau = [T cos delta, T sin delta]`.
    pub fn thrust_azimuth_to_tau(&self, thrust: f64, delta: f64) -> Tau {
        if !thrust.is_finite() || !delta.is_finite() {
            return Tau::zeros();
        }
        let (s, c) = delta.sin_cos();
        Tau::new(thrust * c, thrust * s)
    }

    /// PWM `(steering, throttle)` for a command `tau`; neutral (trim, trim) for NaN input.
    pub fn tau_to_pwm(&self, tau: &Tau) -> (u16, u16) {
        if !tau[0].is_finite() || !tau[1].is_finite() {
            return neutral(self);
        }
        self.thrust_azimuth_to_pwm(self.tau_to_thrust_azimuth(tau))
    }

    /// [`ActuatorParams::tau_to_pwm`] with hysteresis on the forward/reverse branch: `reverse`
    /// is the branch of the previous command; it changes when the other branch's `tau` is
    /// closer to the command by more than `reverse_hysteresis * |tau|`.
    pub fn tau_to_pwm_with_hysteresis(&self, tau: &Tau, reverse: &mut bool) -> (u16, u16) {
        if !tau[0].is_finite() || !tau[1].is_finite() {
            return neutral(self);
        }
        let err = |rev: bool| {
            let (t, d) = self.tau_to_thrust_azimuth_on(tau, rev);
            (self.thrust_azimuth_to_tau(t, d) - tau).norm()
        };
        if err(!*reverse) < err(*reverse) - self.reverse_hysteresis * tau.norm() {
            *reverse = !*reverse;
        }
        let (_, delta) = self.tau_to_thrust_azimuth_on(tau, *reverse);
        // The direction of a command near zero is noise: fade the azimuth towards centre below
        // 2.5 % of full thrust instead of slewing lock to lock on it.
        let small = 0.025 * self.thrust_forward_max;
        let delta = delta * (tau.norm() / small).min(1.0);
        let (s, c) = delta.sin_cos();
        let thrust =
            (tau[0] * c + tau[1] * s).clamp(-self.thrust_reverse_max, self.thrust_forward_max);
        self.thrust_azimuth_to_pwm((thrust, delta))
    }

    fn thrust_azimuth_to_pwm(&self, (thrust, delta): (f64, f64)) -> (u16, u16) {
        let throttle = self.thrust_to_throttle_pwm(thrust);
        // With no thrust the azimuth is irrelevant to tau: centre the steering.
        let steering = if throttle == neutral(self).1 {
            neutral(self).0
        } else {
            self.azimuth_to_steering_pwm(delta)
        };
        (steering, throttle)
    }

    /// Static `tau` for PWM `(steering, throttle)` (no lag, no rate limit).
    pub fn pwm_to_tau(&self, steering_pwm: f64, throttle_pwm: f64) -> Tau {
        let thrust = self.throttle_pwm_to_thrust(throttle_pwm);
        let delta = self.steering_pwm_to_azimuth(steering_pwm);
        self.thrust_azimuth_to_tau(thrust, delta)
    }
}

/// The thruster's dynamic response to the PWM it is sent: the thrust follows
/// [`ActuatorParams::throttle_pwm_to_thrust`] with the first-order lag `thrust_time_constant`
/// (exact for a command held over the step), the azimuth follows
/// [`ActuatorParams::steering_pwm_to_azimuth`] at most `azimuth_rate_deg_s`. The SITL's
/// physics is this; the companion's estimator and the identification replay it to know the
/// force the boat felt. MOT_SLEWRATE comes before it, in the autopilot: [`slew_toward`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThrusterResponse {
    /// Thrust (tau units) after the lag.
    pub thrust: f64,
    /// Azimuth (rad, positive = turn right) after the rate limit.
    pub azimuth: f64,
}

impl ThrusterResponse {
    /// Advance `dt` s with the PWM `(steering, throttle)` held; returns the `tau` at the end.
    /// A time constant of 0 (or an azimuth rate of 0) means no lag (no limit). A `dt` that is
    /// not finite and positive leaves the state as it is; a non-finite PWM is trim.
    #[inline]
    pub fn step(
        &mut self,
        a: &ActuatorParams,
        steering_pwm: f64,
        throttle_pwm: f64,
        dt: f64,
    ) -> Tau {
        if dt.is_finite() && dt > 0.0 {
            let thrust = a.throttle_pwm_to_thrust(throttle_pwm);
            self.thrust = first_order_lag(self.thrust, thrust, dt, a.thrust_time_constant);
            let azimuth = a.steering_pwm_to_azimuth(steering_pwm);
            self.azimuth =
                slew_toward(self.azimuth, azimuth, a.azimuth_rate_deg_s.to_radians(), dt);
        }
        self.tau(a)
    }

    /// The `tau` of the present thrust and azimuth.
    #[inline]
    pub fn tau(&self, a: &ActuatorParams) -> Tau {
        a.thrust_azimuth_to_tau(self.thrust, self.azimuth)
    }
}

/// One step of a slew-rate limit (`AP_MotorsUGV::slew_limit_throttle`, MOT_SLEWRATE): from
/// `prev` towards `target` by at most `rate_per_s * dt`. A rate that is not positive (0 is
/// ArduPilot's "no limit") or a non-finite `prev` gives `target`; a `dt` that is not finite
/// and positive gives `prev`.
pub fn slew_toward(prev: f64, target: f64, rate_per_s: f64, dt: f64) -> f64 {
    if rate_per_s.is_nan() || rate_per_s <= 0.0 || !prev.is_finite() {
        return target;
    }
    let step = if dt.is_finite() && dt > 0.0 {
        rate_per_s * dt
    } else {
        0.0
    };
    target.clamp(prev - step, prev + step)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn p() -> ActuatorParams {
        ActuatorParams::default()
    }

    #[test]
    fn defaults_validate_and_bad_keys_are_named() {
        p().validate("actuator").unwrap();
        let bad = ActuatorParams {
            pwm_max: 1400.0,
            ..p()
        };
        assert!(bad
            .validate("actuator")
            .unwrap_err()
            .to_string()
            .contains("actuator.pwm_max"));
        let bad = ActuatorParams {
            thrust_forward_max: f64::NAN,
            ..p()
        };
        assert!(bad
            .validate("actuator")
            .unwrap_err()
            .to_string()
            .contains("actuator.thrust_forward_max"));
        let bad = ActuatorParams {
            throttle_deadband_pwm: 500.0,
            ..p()
        };
        assert!(bad
            .validate("actuator")
            .unwrap_err()
            .to_string()
            .contains("throttle_deadband_pwm"));
        let bad = ActuatorParams {
            azimuth_max_deg: 120.0,
            ..p()
        };
        assert!(bad
            .validate("actuator")
            .unwrap_err()
            .to_string()
            .contains("azimuth_max_deg"));
    }

    #[test]
    fn unknown_key_is_refused() {
        let e = crate::config::parse_toml::<ActuatorParams>("pwm_trimm = 1500").unwrap_err();
        let e = crate::config::with_sources(&e);
        assert!(e.contains("pwm_trimm"), "{e}");
    }

    #[test]
    fn throttle_end_points_and_deadband() {
        let a = p();
        assert_eq!(a.throttle_pwm_to_thrust(1500.0), 0.0);
        assert_eq!(a.throttle_pwm_to_thrust(1519.0), 0.0);
        assert_eq!(a.throttle_pwm_to_thrust(1481.0), 0.0);
        assert!((a.throttle_pwm_to_thrust(1900.0) - 1.2).abs() < 1e-12);
        assert!((a.throttle_pwm_to_thrust(1100.0) + 0.8).abs() < 1e-12);
        assert!((a.throttle_pwm_to_thrust(2500.0) - 1.2).abs() < 1e-12);
        assert!(a.throttle_pwm_to_thrust(1521.0) > 0.0);
        // Tiny non-zero demand lands just outside the deadband.
        assert_eq!(a.thrust_to_throttle_pwm(1e-6), 1521);
        assert_eq!(a.thrust_to_throttle_pwm(-1e-6), 1479);
        assert_eq!(a.thrust_to_throttle_pwm(0.0), 1500);
        assert_eq!(a.thrust_to_throttle_pwm(5.0), 1900);
        assert_eq!(a.thrust_to_throttle_pwm(-5.0), 1100);
    }

    #[test]
    fn steering_sign_is_ardupilot_right_turn() {
        let a = p();
        // Steering above trim = delta > 0 = tau_y > 0 with forward thrust.
        let tau = a.pwm_to_tau(1700.0, 1800.0);
        assert!(tau[0] > 0.0 && tau[1] > 0.0, "{tau:?}");
        assert!((a.steering_pwm_to_azimuth(1900.0) - 60f64.to_radians()).abs() < 1e-12);
        assert!((a.steering_pwm_to_azimuth(1100.0) + 60f64.to_radians()).abs() < 1e-12);
        // With b3 < 0, tau_y > 0 gives a clockwise (negative r) yaw acceleration.
        let v = crate::model::VesselParams::paper();
        let nd = v.nu_dot(
            &nalgebra::Vector3::zeros(),
            &tau,
            &nalgebra::Vector2::zeros(),
        );
        assert!(nd[2] < 0.0);
    }

    #[test]
    fn reverse_branch_and_clamps() {
        let a = p();
        let (t, d) = a.tau_to_thrust_azimuth(&Tau::new(-0.5, 0.0));
        assert!((t + 0.5).abs() < 1e-12 && d.abs() < 1e-12);
        let (t, d) = a.tau_to_thrust_azimuth(&Tau::new(-0.5, 0.2));
        assert!(
            t < 0.0 && d < 0.0,
            "reverse thrust with tau_y > 0 needs delta < 0"
        );
        let tau = a.thrust_azimuth_to_tau(t, d);
        assert!((tau[0] + 0.5).abs() < 1e-9 && (tau[1] - 0.2).abs() < 1e-9);
        // Pure side force is clamped to azimuth_max.
        let (_, d) = a.tau_to_thrust_azimuth(&Tau::new(0.0, 1.0));
        assert!((d - 60f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn nan_is_neutral() {
        let a = p();
        assert_eq!(a.tau_to_pwm(&Tau::new(f64::NAN, 0.3)), (1500, 1500));
        assert_eq!(a.tau_to_pwm(&Tau::new(0.2, f64::INFINITY)), (1500, 1500));
        assert_eq!(a.pwm_to_tau(f64::NAN, f64::NAN), Tau::zeros());
        assert_eq!(a.tau_to_pwm(&Tau::zeros()), (1500, 1500));
    }

    proptest! {
        #[test]
        fn pwm_always_in_range(tx in -1e6f64..1e6, ty in -1e6f64..1e6) {
            let a = p();
            let (s, t) = a.tau_to_pwm(&Tau::new(tx, ty));
            prop_assert!((1100..=1900).contains(&s) && (1100..=1900).contains(&t));
        }

        /// Inside the reachable set, tau -> pwm -> tau is exact up to PWM quantisation.
        #[test]
        fn round_trip_inside_limits(thrust in -0.8f64..1.2, delta_deg in -60.0f64..60.0) {
            let a = p();
            let tau = a.thrust_azimuth_to_tau(thrust, delta_deg.to_radians());
            let (s, t) = a.tau_to_pwm(&tau);
            let back = a.pwm_to_tau(s as f64, t as f64);
            // One us of throttle is <= 1.2/380 thrust; one us of steering <= 60/400 deg.
            let tol = 1.2 / 380.0 + 1.2 * (0.15f64).to_radians() + 1e-9;
            prop_assert!((back - tau).norm() <= tol * 1.5, "{tau:?} -> ({s},{t}) -> {back:?}");
        }

        #[test]
        fn pwm_round_trip(s in 1100u16..=1900, t in 1100u16..=1900) {
            let a = p();
            let tau = a.pwm_to_tau(s as f64, t as f64);
            let (s2, t2) = a.tau_to_pwm(&tau);
            let thrust = a.throttle_pwm_to_thrust(t as f64);
            if thrust == 0.0 {
                prop_assert_eq!((s2, t2), (1500, 1500));
            } else {
                prop_assert!((s2 as i32 - s as i32).abs() <= 1 && (t2 as i32 - t as i32).abs() <= 1,
                    "({s},{t}) -> ({s2},{t2})");
            }
        }
    }
}

#[cfg(test)]
mod hysteresis_tests {
    use super::*;

    /// A side-force command whose `tau_x` dithers around zero: without hysteresis the steering
    /// swings lock to lock; with it the branch (and the steering side) holds.
    #[test]
    fn reverse_hysteresis_stops_lock_to_lock_steering() {
        let a = ActuatorParams::default();
        let cmds: Vec<Tau> = (0..20)
            .map(|k| Tau::new(if k % 2 == 0 { 0.03 } else { -0.03 }, 0.5))
            .collect();
        let plain: Vec<u16> = cmds.iter().map(|t| a.tau_to_pwm(t).0).collect();
        assert!(
            plain.iter().any(|&p| p > 1800) && plain.iter().any(|&p| p < 1200),
            "{plain:?}"
        );
        let mut reverse = false;
        let held: Vec<u16> = cmds
            .iter()
            .map(|t| a.tau_to_pwm_with_hysteresis(t, &mut reverse).0)
            .collect();
        assert!(
            held.iter().all(|&p| p == held[0]) && held[0] > 1500,
            "{held:?}"
        );
        // A clear reverse command still switches, and a clear forward one switches back.
        let back = a.tau_to_pwm_with_hysteresis(&Tau::new(-0.5, 0.0), &mut reverse);
        assert!(reverse && back.1 < 1500);
        a.tau_to_pwm_with_hysteresis(&Tau::new(0.5, 0.0), &mut reverse);
        assert!(!reverse);
        // A small reverse command with a side force, which the forward branch would render
        // with the wrong sign of tau_x, switches too.
        let cmd = Tau::new(-0.09, 0.37);
        let pwm = a.tau_to_pwm_with_hysteresis(&cmd, &mut reverse);
        assert!(reverse, "stayed forward");
        let applied = a.pwm_to_tau(pwm.0 as f64, pwm.1 as f64);
        assert!(applied[0] < 0.0 && applied[1] > 0.0, "{applied:?}");
        // And a small forward command after it does not stay on the reverse branch (the
        // margin scales with the command, so small commands are not stuck on a bad branch).
        let pwm = a.tau_to_pwm_with_hysteresis(&Tau::new(0.055, 0.017), &mut reverse);
        assert!(!reverse && pwm.0 > 1500 && pwm.1 > 1500, "{pwm:?}");
        a.tau_to_pwm_with_hysteresis(&Tau::new(0.5, 0.0), &mut reverse);
        assert!(!reverse);
        // Outputs stay in range and NaN is neutral.
        let n = a.tau_to_pwm_with_hysteresis(&Tau::new(f64::NAN, 0.0), &mut reverse);
        assert_eq!(n, (1500, 1500));
        // Tiny commands of random direction keep the steering near centre, not at the locks.
        for k in 0..16 {
            let ang = k as f64 * 0.7;
            let (st, _) = a.tau_to_pwm_with_hysteresis(
                &Tau::new(0.004 * ang.cos(), 0.004 * ang.sin()),
                &mut reverse,
            );
            assert!(
                (1430..=1570).contains(&st),
                "steering {st} for a 0.004 command"
            );
        }
    }
}

#[cfg(test)]
mod response_tests {
    use super::*;

    #[test]
    fn thrust_lags_by_its_time_constant_and_azimuth_moves_at_its_rate() {
        let a = ActuatorParams::default();
        let mut r = ThrusterResponse::default();
        let dt = 0.01;
        let steps = (a.thrust_time_constant / dt).round() as usize;
        for _ in 0..steps {
            r.step(&a, a.pwm_max, a.pwm_max, dt);
        }
        // One time constant: 1 - 1/e of the step.
        let want = a.thrust_forward_max * (1.0 - (-1.0f64).exp());
        assert!((r.thrust - want).abs() < 1e-9, "{} vs {want}", r.thrust);
        let moved = a.azimuth_rate_deg_s.to_radians() * a.thrust_time_constant;
        assert!(moved < a.azimuth_max(), "the rate limit is what binds here");
        assert!((r.azimuth - moved).abs() < 1e-9, "{} vs {moved}", r.azimuth);
        for _ in 0..1000 {
            r.step(&a, a.pwm_max, a.pwm_max, dt);
        }
        assert!((r.thrust - a.thrust_forward_max).abs() < 1e-6);
        assert!((r.azimuth - a.azimuth_max()).abs() < 1e-12);
        let tau = r.tau(&a);
        assert!((tau - a.pwm_to_tau(a.pwm_max, a.pwm_max)).norm() < 1e-6);
    }

    #[test]
    fn zero_lag_and_zero_rate_follow_the_command_at_once() {
        let a = ActuatorParams {
            thrust_time_constant: 0.0,
            azimuth_rate_deg_s: 0.0,
            ..Default::default()
        };
        let mut r = ThrusterResponse::default();
        let tau = r.step(&a, a.pwm_min, 1700.0, 0.01);
        assert_eq!(tau, a.pwm_to_tau(a.pwm_min, 1700.0));
    }

    #[test]
    fn bad_input_is_neutral_and_bad_steps_change_nothing() {
        let a = ActuatorParams::default();
        let mut r = ThrusterResponse::default();
        r.step(&a, 1800.0, 1800.0, 0.5);
        let before = r;
        for dt in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            r.step(&a, a.pwm_max, a.pwm_max, dt);
            assert_eq!(r, before, "dt {dt}");
        }
        for _ in 0..500 {
            r.step(&a, f64::NAN, f64::INFINITY, 0.01);
        }
        assert!(r.thrust.abs() < 1e-6 && r.azimuth.abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn slew_limits_each_step_and_zero_means_none() {
        assert_eq!(slew_toward(1500.0, 1900.0, 400.0, 0.01), 1504.0);
        assert_eq!(slew_toward(1500.0, 1100.0, 400.0, 0.01), 1496.0);
        assert_eq!(slew_toward(1500.0, 1502.0, 400.0, 0.01), 1502.0);
        assert_eq!(slew_toward(1500.0, 1900.0, 0.0, 0.01), 1900.0);
        assert_eq!(slew_toward(1500.0, 1900.0, f64::NAN, 0.01), 1900.0);
        assert_eq!(slew_toward(f64::NAN, 1900.0, 400.0, 0.01), 1900.0);
        for dt in [0.0, -1.0, f64::NAN] {
            assert_eq!(slew_toward(1500.0, 1900.0, 400.0, dt), 1500.0, "dt {dt}");
        }
        assert_eq!(slew_toward(1500.0, 1900.0, f64::INFINITY, 0.01), 1900.0);
    }
}
