//! The autopilot's MANUAL output chain, inverted: holdfast's actuator model gives the servo
//! PWM that makes the wanted thrust and azimuth; ArduPilot does not pass an RC override
//! straight to the servo but scales it (`RC_Channel::pwm_to_angle_dz_trim` with RCn_DZ), adds
//! MOT_THR_MIN and bends it by MOT_THST_EXPO (`AP_MotorsUGV::get_scaled_throttle`) and maps it
//! to SERVOn_MIN/TRIM/MAX (`SRV_Channel::pwm_from_angle`). [`ManualChain::rc_for_servo`]
//! returns the override that ends as the wanted servo PWM, so the tau holdfast commands is the
//! tau the boat gets. MOT_SLEWRATE is a rate limit and cannot be inverted; steering reversal
//! when backing up cancels out with PILOT_STEER_TYPE 0 (`ModeManual::update` reverses,
//! `output_regular` reverses back).
//!
//! Built from the pre-flight audit's values. An autopilot that reports none of them is taken
//! to pass overrides through (no dead zone, equal ranges): the identity. The same chain runs
//! forward ([`ManualChain::servo_for_rc`]) for logs with RC inputs but no servo outputs
//! (`identify`), built from the log's parameters with Rover's defaults for those it lacks.
//! [`param_names`] is the one list of the parameters the chain reads: the audit requests
//! them and the guided run's log carries them.

use super::audit::Audit;

/// One RC input and its servo output (us).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Channel {
    pub rc_min: f64,
    pub rc_trim: f64,
    pub rc_max: f64,
    pub rc_dz: f64,
    pub servo_min: f64,
    pub servo_trim: f64,
    pub servo_max: f64,
}

impl Default for Channel {
    /// Pass-through: no dead zone, the servo range equal to the RC range.
    fn default() -> Self {
        Channel {
            rc_dz: 0.0,
            ..Channel::ROVER
        }
    }
}

impl Channel {
    /// Rover's defaults: RCn 1100/1500/1900 with a 30 us dead zone (`Rover::init_rc_in`),
    /// SERVOn 1100/1500/1900.
    pub const ROVER: Channel = Channel {
        rc_min: 1100.0,
        rc_trim: 1500.0,
        rc_max: 1900.0,
        rc_dz: 30.0,
        servo_min: 1100.0,
        servo_trim: 1500.0,
        servo_max: 1900.0,
    };

    /// Channel `ch`'s parameters by `value`, `d`'s where one is missing; `d` itself if they are
    /// out of order.
    fn from_params(value: &dyn Fn(&str) -> Option<f64>, ch: u8, d: Channel) -> Channel {
        let get = |k: String, def: f64| value(&k).filter(|v| v.is_finite()).unwrap_or(def);
        let c = Channel {
            rc_min: get(format!("RC{ch}_MIN"), d.rc_min),
            rc_trim: get(format!("RC{ch}_TRIM"), d.rc_trim),
            rc_max: get(format!("RC{ch}_MAX"), d.rc_max),
            rc_dz: get(format!("RC{ch}_DZ"), d.rc_dz),
            servo_min: get(format!("SERVO{ch}_MIN"), d.servo_min),
            servo_trim: get(format!("SERVO{ch}_TRIM"), d.servo_trim),
            servo_max: get(format!("SERVO{ch}_MAX"), d.servo_max),
        };
        let ordered = c.rc_min <= c.rc_trim - c.rc_dz
            && c.rc_trim + c.rc_dz <= c.rc_max
            && c.servo_min < c.servo_trim
            && c.servo_trim < c.servo_max
            && c.rc_dz >= 0.0;
        if ordered {
            c
        } else {
            tracing::warn!("RC{ch}/SERVO{ch} ranges out of order; passing overrides through");
            d
        }
    }

    /// `RC_Channel::pwm_to_angle_dz_trim` exactly: whole units of `high_in` (C's integer
    /// division truncates towards zero).
    fn rc_angle(&self, pwm: f64, high_in: f64) -> f64 {
        let (high, low) = (self.rc_trim + self.rc_dz, self.rc_trim - self.rc_dz);
        let r = pwm.round().clamp(self.rc_min, self.rc_max);
        if r > high && self.rc_max > high {
            (high_in * (r - high) / (self.rc_max - high)).trunc()
        } else if r < low && low > self.rc_min {
            (high_in * (r - low) / (low - self.rc_min)).trunc()
        } else {
            0.0
        }
    }

    /// `SRV_Channel::pwm_from_angle` exactly: the servo PWM of `angle` of `high_out`, whole
    /// microseconds truncated towards trim.
    fn servo_pwm(&self, angle: f64, high_out: f64) -> f64 {
        let s = angle.clamp(-high_out, high_out);
        if s >= 0.0 {
            self.servo_trim + (s * (self.servo_max - self.servo_trim) / high_out).trunc()
        } else {
            self.servo_trim - (-s * (self.servo_trim - self.servo_min) / high_out).trunc()
        }
    }

    /// The servo PWM as a fraction -1..1 of its range (`pwm_from_angle` inverted).
    fn servo_fraction(&self, servo: f64) -> f64 {
        if servo >= self.servo_trim {
            (servo - self.servo_trim) / (self.servo_max - self.servo_trim)
        } else {
            (servo - self.servo_trim) / (self.servo_trim - self.servo_min)
        }
        .clamp(-1.0, 1.0)
    }

    /// The RC PWM whose `pwm_to_angle_dz_trim` is `fraction` (-1..1) of full scale; C's
    /// integer division truncates towards zero, so round away from trim.
    fn rc_for_fraction(&self, fraction: f64, high_in: f64) -> u16 {
        let f = fraction.clamp(-1.0, 1.0);
        let pwm = if f > 0.0 {
            let high = self.rc_trim + self.rc_dz;
            high + ((f * high_in).ceil() / high_in * (self.rc_max - high)).ceil()
        } else if f < 0.0 {
            let low = self.rc_trim - self.rc_dz;
            low + ((f * high_in).floor() / high_in * (low - self.rc_min)).floor()
        } else {
            self.rc_trim
        };
        pwm.clamp(self.rc_min, self.rc_max).round() as u16
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManualChain {
    pub steering: Channel,
    pub throttle: Channel,
    /// MOT_THR_MIN (%), MOT_THR_MAX (%) and MOT_THST_EXPO.
    pub thr_min: f64,
    pub thr_max: f64,
    pub thst_expo: f64,
}

/// The autopilot parameters of the MANUAL chain for `steering` and `throttle` channels (with
/// MOT_SLEWRATE and PILOT_STEER_TYPE, which it cannot invert but the audit checks).
pub fn param_names(steering: u8, throttle: u8) -> Vec<String> {
    let mut names: Vec<String> = [
        "MOT_SLEWRATE",
        "MOT_THR_MIN",
        "MOT_THR_MAX",
        "MOT_THST_EXPO",
        "PILOT_STEER_TYPE",
    ]
    .map(String::from)
    .to_vec();
    for ch in [steering, throttle] {
        for k in ["MIN", "TRIM", "MAX", "DZ"] {
            names.push(format!("RC{ch}_{k}"));
        }
        for k in ["MIN", "TRIM", "MAX"] {
            names.push(format!("SERVO{ch}_{k}"));
        }
    }
    names
}

impl Default for ManualChain {
    fn default() -> Self {
        ManualChain {
            steering: Channel::default(),
            throttle: Channel::default(),
            thr_min: 0.0,
            thr_max: 100.0,
            thst_expo: 0.0,
        }
    }
}

impl ManualChain {
    pub fn from_audit(a: &Audit, steering: u8, throttle: u8) -> Self {
        Self::from_params(&|k| a.value(k), steering, throttle, Channel::default())
    }

    /// The chain from parameters by name (`value`), `defaults` for a channel's missing ones.
    pub fn from_params(
        value: &dyn Fn(&str) -> Option<f64>,
        steering: u8,
        throttle: u8,
        defaults: Channel,
    ) -> Self {
        let v = |k: &str, def: f64, lo: f64, hi: f64| {
            value(k).filter(|v| (lo..=hi).contains(v)).unwrap_or(def)
        };
        ManualChain {
            steering: Channel::from_params(value, steering, defaults),
            throttle: Channel::from_params(value, throttle, defaults),
            thr_min: v("MOT_THR_MIN", 0.0, 0.0, 20.0),
            thr_max: v("MOT_THR_MAX", 100.0, 5.0, 100.0),
            thst_expo: v("MOT_THST_EXPO", 0.0, -1.0, 1.0),
        }
    }

    /// `get_scaled_throttle` of a demand -1..1 limited to MOT_THR_MAX (`set_throttle`).
    fn scale_throttle(&self, demand: f64) -> f64 {
        let lim = self.thr_max * 0.01;
        let th = demand.clamp(-lim, lim);
        if th == 0.0 {
            return 0.0;
        }
        let m = self.thr_min * 0.01;
        let y = m + th.abs() * (1.0 - m);
        let e = self.thst_expo;
        let y = if e == 0.0 {
            y
        } else {
            let x = y.min(1.0);
            ((e - 1.0) + ((1.0 - e) * (1.0 - e) + 4.0 * e * x).max(0.0).sqrt()) / (2.0 * e)
        };
        th.signum() * y
    }

    /// The servo PWM `(steering, throttle)` the autopilot outputs in MANUAL for the RC inputs
    /// `rc`: the chain forward, to the microsecond (the steering in 4500 steps, the throttle
    /// in whole percent, as Rover's integer arithmetic has them).
    pub fn servo_for_rc(&self, rc: (f64, f64)) -> (f64, f64) {
        self.servo_for_demand(self.manual_demand(rc))
    }

    /// MANUAL's demands for the RC inputs `rc`: steering -4500..4500 and throttle -100..100
    /// limited to MOT_THR_MAX (`set_throttle`), as `slew_limit_throttle` takes them.
    pub fn manual_demand(&self, rc: (f64, f64)) -> (f64, f64) {
        let st = self.steering.rc_angle(rc.0, 4500.0);
        let th = self.throttle.rc_angle(rc.1, 100.0);
        (st, th.clamp(-self.thr_max, self.thr_max))
    }

    /// The servo PWM of the demands `(steering, throttle)` after the slew limit
    /// (`get_scaled_throttle`, `pwm_from_angle`).
    pub fn servo_for_demand(&self, (st, th): (f64, f64)) -> (f64, f64) {
        let th = self.scale_throttle(th * 0.01);
        (
            self.steering.servo_pwm(st, 4500.0),
            self.throttle.servo_pwm(th * 100.0, 100.0),
        )
    }

    /// The servo PWM the override `rc` (from [`ManualChain::rc_for_servo`]) ends as: what a
    /// guided run records. The identity chain passes it through.
    pub fn servo_for_override(&self, rc: (u16, u16)) -> (u16, u16) {
        if *self == ManualChain::default() {
            return rc;
        }
        let (st, th) = self.servo_for_rc((rc.0 as f64, rc.1 as f64));
        (st.round() as u16, th.round() as u16)
    }

    /// The throttle demand (-1..1) whose `get_scaled_throttle` is `scaled` (-1..1).
    fn unscale_throttle(&self, scaled: f64) -> f64 {
        if scaled == 0.0 {
            return 0.0;
        }
        let (sign, y) = (scaled.signum(), scaled.abs());
        // MOT_THST_EXPO: the forward curve gives y from x; x = (1 - e) y + e y^2.
        let e = self.thst_expo;
        let x = if e == 0.0 {
            y
        } else {
            (1.0 - e) * y + e * y * y
        };
        // MOT_THR_MIN: y = m + x (1 - m) for any non-zero demand; below m, the nearer of 0 and m.
        let m = self.thr_min * 0.01;
        let u = if x >= m {
            (x - m) / (1.0 - m)
        } else if x >= m / 2.0 {
            1e-3
        } else {
            0.0
        };
        sign * u.clamp(0.0, 1.0)
    }

    /// The (steering, throttle) override that the autopilot turns into the servo PWM
    /// `servo` in MANUAL.
    pub fn rc_for_servo(&self, servo: (u16, u16)) -> (u16, u16) {
        if *self == ManualChain::default() {
            return servo;
        }
        let st = self.steering.servo_fraction(servo.0 as f64);
        let th = self.unscale_throttle(self.throttle.servo_fraction(servo.1 as f64));
        (
            self.steering.rc_for_fraction(st, 4500.0),
            self.throttle.rc_for_fraction(th, 100.0),
        )
    }

    /// The RC trims: neutral for a release.
    pub fn rc_trim(&self) -> (u16, u16) {
        (
            self.steering.rc_trim.round() as u16,
            self.throttle.rc_trim.round() as u16,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ArduPilot's forward chain: the SITL's own functions (`holdfast_sitl::output`), with
    /// `c`'s parameters.
    #[cfg(feature = "sim")]
    fn forward(c: &ManualChain, rc: (u16, u16)) -> (u16, u16) {
        use holdfast_sitl::output::{
            pwm_from_angle, pwm_to_angle_dz_trim, OutputChain, OutputParams,
        };
        let us = |v: f64| v.round() as u16;
        let (st, th) = (&c.steering, &c.throttle);
        let chain = OutputChain::new(OutputParams {
            mot_thr_min: c.thr_min,
            mot_thst_expo: c.thst_expo,
            ..OutputParams::default()
        });
        let steer = pwm_to_angle_dz_trim(
            rc.0,
            us(st.rc_min),
            us(st.rc_trim),
            us(st.rc_max),
            us(st.rc_dz),
            4500,
        );
        let thr = pwm_to_angle_dz_trim(
            rc.1,
            us(th.rc_min),
            us(th.rc_trim),
            us(th.rc_max),
            us(th.rc_dz),
            100,
        );
        (
            pwm_from_angle(
                steer as f64,
                us(st.servo_min),
                us(st.servo_trim),
                us(st.servo_max),
                4500.0,
            ),
            pwm_from_angle(
                chain.scaled_throttle(thr as f64),
                us(th.servo_min),
                us(th.servo_trim),
                us(th.servo_max),
                100.0,
            ),
        )
    }

    #[test]
    #[cfg(feature = "sim")]
    fn the_override_ends_as_the_wanted_servo_pwm() {
        let rover = ManualChain {
            steering: Channel::ROVER,
            throttle: Channel::ROVER,
            ..Default::default()
        };
        let chains = [
            ManualChain::default(),
            rover,
            ManualChain {
                thr_min: 10.0,
                ..rover
            },
            ManualChain {
                thst_expo: 0.4,
                ..rover
            },
        ];
        for c in chains {
            for want in [
                1100u16, 1250, 1480, 1499, 1500, 1501, 1540, 1620, 1777, 1900,
            ] {
                let rc = c.rc_for_servo((want, want));
                let got = forward(&c, rc);
                // Steering: exact to the chain's resolution (4500 steps over 400 us).
                assert!(
                    got.0.abs_diff(want) <= 1,
                    "{c:?} steering {want} -> {rc:?} -> {got:?}"
                );
                // Throttle: 100 steps over 400 us (4 us each); within MOT_THR_MIN nothing finer.
                let tol = if c.thr_min > 0.0 && want.abs_diff(1500) < 45 && want != 1500 {
                    45
                } else {
                    5
                };
                assert!(
                    got.1.abs_diff(want) <= tol,
                    "{c:?} throttle {want} -> {rc:?} -> {got:?}"
                );
            }
        }
        // The identity for an autopilot that passes overrides through.
        assert_eq!(
            ManualChain::default().rc_for_servo((1234, 1777)),
            (1234, 1777)
        );
        // Without the inversion the dead zone eats small commands: 1520 us would give nothing.
        let c = rover;
        assert_eq!(forward(&c, (1520, 1520)), (1500, 1500));
        assert_ne!(forward(&c, c.rc_for_servo((1520, 1520))).1, 1500);
    }

    /// The chain forward agrees with the SITL's (ArduPilot's functions,
    /// `holdfast_sitl::output`) with a dead zone, MOT_THR_MIN, MOT_THR_MAX and an expo, from
    /// a log's parameters with Rover's defaults for the rest.
    #[test]
    #[cfg(feature = "sim")]
    fn the_chain_forward_matches_the_sitls() {
        use holdfast_sitl::output::{OutputChain, OutputParams, Steering};
        let params: std::collections::BTreeMap<&str, f64> = [
            ("RC1_DZ", 40.0),
            ("MOT_THR_MIN", 8.0),
            ("MOT_THR_MAX", 80.0),
            ("MOT_THST_EXPO", 0.3),
        ]
        .into();
        let f = ManualChain::from_params(&|k| params.get(k).copied(), 1, 3, Channel::ROVER);
        let mut chain = OutputChain::new(OutputParams {
            rc1_dz: 40,
            mot_thr_min: 8.0,
            mot_thr_max: 80.0,
            mot_thst_expo: 0.3,
            mot_slewrate: 0.0,
            ..OutputParams::default()
        });
        for rc1 in (1100u16..=1900).step_by(13) {
            for rc3 in (1100u16..=1900).step_by(7) {
                let (s, t) = chain.pilot_steering_and_throttle(rc1, rc3, 0.01);
                let o = chain.output(true, s, t, Steering::Manual, 0.01);
                let (fs, ft) = f.servo_for_rc((rc1 as f64, rc3 as f64));
                // To the microsecond: the truncations are Rover's.
                assert_eq!(
                    (fs, ft),
                    (o.steering as f64, o.throttle as f64),
                    "{rc1} {rc3}"
                );
            }
        }
    }
}
