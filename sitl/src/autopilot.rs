//! The ArduPilot-Rover-like autopilot: modes, arming, pilot input (RC override and
//! MANUAL_CONTROL) and the boat LOITER controller. A pure state machine: time is passed in,
//! outputs are PWM for SERVO1 (steering) and SERVO3 (throttle).
//!
//! Checked against ArduPilot: Rover/mode.h (mode numbers), Rover/mode_loiter.cpp (loiter),
//! Rover/mode_hold.cpp (zero throttle, centred steering), libraries/RC_Channel/RC_Channel.cpp
//! (override timeout), libraries/GCS_MAVLink/GCS_Common.cpp (override and manual-control
//! handling, `_set_mode_common`: FAILED for a mode the vehicle refuses, DENIED without the
//! custom-mode flag).

use holdfast_core::model::frames::wrap_pi;
use holdfast_mav::dialect::MavModeFlag;
use holdfast_mav::RoverMode;

use crate::autopilot_params::AutopilotParams;
pub use crate::autopilot_params::{implemented, implemented_mode};
use crate::ekf::Variances;
use crate::failsafe::Failsafe;
use crate::radio::{Radio, TRIM_PWM};

/// Why a mode change was refused, mapped to a MAV_RESULT by the MAVLink face.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeRefusal {
    /// No custom-mode flag: ArduPilot answers DENIED.
    NotCustom,
    /// Unknown or unimplemented mode, or a mode that cannot be entered now: FAILED.
    Failed,
}

/// Position/velocity estimate from the sensors (dead-reckoned from the last GPS fix).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nav {
    pub north: f64,
    pub east: f64,
    pub v_north: f64,
    pub v_east: f64,
    pub yaw: f64,
    pub yaw_rate: f64,
    pub position_ok: bool,
}

impl Nav {
    /// Forward speed (m/s), signed.
    pub fn forward_speed(&self) -> f64 {
        self.v_north * self.yaw.cos() + self.v_east * self.yaw.sin()
    }
}

/// Loiter controller state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoiterState {
    /// Target (north, east) in metres from home.
    pub target: (f64, f64),
    pub desired_yaw: f64,
    pub desired_speed: f64,
    speed_i: f64,
    rate_i: f64,
}

pub use crate::output::Outputs;
use crate::output::{OutputChain, Steering};

/// The autopilot state machine.
#[derive(Debug, Clone)]
pub struct Autopilot {
    pub params: AutopilotParams,
    mode: RoverMode,
    armed: bool,
    /// RC receiver and channels (crate::radio).
    pub(crate) radio: Radio,
    /// Radio, GCS and EKF failsafes (crate::failsafe).
    pub failsafe: Failsafe,
    loiter: LoiterState,
    outputs: Outputs,
    /// RC scaling, AP_MotorsUGV and SRV_Channel output (`crate::output`).
    pub output: OutputChain,
}

impl Autopilot {
    pub fn new(params: AutopilotParams) -> Self {
        let mode = implemented_mode(params.initial_mode).unwrap_or(RoverMode::Manual);
        Autopilot {
            params,
            mode,
            armed: false,
            radio: Radio::default(),
            failsafe: Failsafe::default(),
            loiter: LoiterState::default(),
            outputs: Outputs {
                // Every output at trim until the first step.
                steering: TRIM_PWM,
                throttle: TRIM_PWM,
            },
            output: OutputChain::default(),
        }
    }

    /// With the output chain's parameters (`[output]`).
    pub fn with_output(mut self, params: crate::output::OutputParams) -> Self {
        self.output = OutputChain::new(params);
        self
    }

    pub fn mode(&self) -> RoverMode {
        self.mode
    }
    pub fn armed(&self) -> bool {
        self.armed
    }
    pub fn outputs(&self) -> Outputs {
        self.outputs
    }
    pub fn loiter(&self) -> &LoiterState {
        &self.loiter
    }

    /// `_set_mode_common`: `base_mode` must carry CUSTOM_MODE_ENABLED (1).
    pub fn set_mode(
        &mut self,
        base_mode: u32,
        custom_mode: u32,
        nav: &Nav,
    ) -> Result<(), ModeRefusal> {
        if base_mode & MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as u32 == 0 {
            return Err(ModeRefusal::NotCustom);
        }
        let mode = implemented_mode(custom_mode).ok_or(ModeRefusal::Failed)?;
        self.enter(mode, nav)
    }

    /// Enter a mode (as from a mode switch), refusing position modes without a position.
    pub fn enter(&mut self, mode: RoverMode, nav: &Nav) -> Result<(), ModeRefusal> {
        if !implemented(mode) {
            return Err(ModeRefusal::Failed);
        }
        if mode.requires_position() && !nav.position_ok {
            return Err(ModeRefusal::Failed);
        }
        if mode == self.mode {
            return Ok(());
        }
        if matches!(mode, RoverMode::Loiter | RoverMode::Guided) {
            self.loiter = LoiterState {
                target: stopping_point(nav, self.params.atc_decel_max),
                desired_yaw: nav.yaw,
                desired_speed: nav.forward_speed(),
                speed_i: 0.0,
                rate_i: 0.0,
            };
        }
        tracing::info!(%mode, "mode change");
        self.mode = mode;
        Ok(())
    }

    /// Arm (`true`) or disarm. Arming needs no checks here (the SITL has no failing sensor
    /// at boot); returns whether the request was carried out.
    pub fn set_armed(&mut self, arm: bool) -> bool {
        if self.armed != arm {
            tracing::info!(arm, "arming change");
        }
        self.armed = arm;
        true
    }

    /// RC_CHANNELS_OVERRIDE channels 1-8 from `sysid` at time `t`: 65535 leaves a channel
    /// alone, 0 releases it, anything else overrides it. Ignored unless from SYSID_MYGCS;
    /// an accepted one counts as GCS traffic (`handle_rc_channels_override`).
    pub fn rc_override(&mut self, sysid: u8, chans: [u16; 8], t: f64) {
        if sysid != self.params.sysid_mygcs {
            return;
        }
        for (ch, &v) in chans.iter().enumerate() {
            if v != u16::MAX {
                self.radio.set_override(ch, v, t);
            }
        }
        self.failsafe.gcs_seen(t);
    }

    /// A HEARTBEAT from `sysid`: from SYSID_MYGCS it refreshes `sysid_mygcs_seen`
    /// (`GCS_MAVLINK::handle_heartbeat`).
    pub fn heartbeat_from(&mut self, sysid: u8, t: f64) {
        if sysid == self.params.sysid_mygcs {
            self.failsafe.gcs_seen(t);
        }
    }

    /// MANUAL_CONTROL (Rover: y steering, z throttle, -1000..1000, INT16_MAX releases),
    /// mapped onto the RC range 1100..1900 as GCS_MAVLINK::manual_override does.
    pub fn manual_control(&mut self, sysid: u8, target: u8, y: i16, z: i16, t: f64) {
        if sysid != self.params.sysid_mygcs || target != self.params.sysid {
            return;
        }
        // INT16_MAX sets a 0 override, i.e. releases (`GCS_MAVLINK::manual_override`).
        let map = |v: i16| -> u16 {
            if v == i16::MAX {
                0
            } else {
                let v = (v as f64).clamp(-1000.0, 1000.0);
                (1100.0 + 800.0 * (v + 1000.0) / 2000.0).round() as u16
            }
        };
        self.radio.set_override(0, map(y), t);
        self.radio.set_override(2, map(z), t);
        // "a manual control message is considered to be a 'heartbeat'" (Rover).
        self.failsafe.gcs_seen(t);
    }

    /// RC input channel `ch` (0-based) at time `t` (`radio_in`): its live override, else the
    /// receiver, else what it last held (0 if it never had input) - see crate::radio.
    pub fn rc_input(&self, ch: usize, t: f64) -> u16 {
        self.radio.peek(ch, t, &self.params)
    }

    /// Whether channel `ch` currently has a live override.
    pub fn has_override(&self, ch: usize, t: f64) -> bool {
        self.radio.has_override(ch, t, self.params.rc_override_time)
    }

    /// RC_CHANNELS.chancount: the receiver's channels, 0 without a receiver.
    pub fn rc_chancount(&self) -> u8 {
        Radio::chancount(&self.params)
    }

    /// The pilot's input for MANUAL: a channel that never had input reads as its RCn_TRIM
    /// (ArduPilot's `control_in` stays 0 until `RC_Channel::update` runs); anything else goes
    /// to the chain, which clamps it to RCn_MIN..RCn_MAX (`pwm_to_angle_dz_trim`).
    fn pilot_pwm(&self, ch: usize, t: f64) -> u16 {
        let p = &self.output.params;
        match (self.rc_input(ch, t), ch) {
            (0, 0) => p.rc1_trim,
            (0, _) => p.rc3_trim,
            (pwm, _) => pwm,
        }
    }

    /// Run the current mode for one step of `dt` at time `t`; returns the new outputs. Every
    /// mode's demand goes through the same output chain (`crate::output`: AP_MotorsUGV slew,
    /// MOT_THR_MIN, SRV_Channel scaling), as `Rover::set_servos` calls `motors.output` after
    /// any mode's update.
    ///
    /// The EKF failsafe sees only `nav.position_ok` here (test ratios 0); the vehicle calls
    /// [`Autopilot::update_with_variances`] with its estimator's.
    pub fn update(&mut self, t: f64, dt: f64, nav: &Nav) -> Outputs {
        self.update_with_variances(t, dt, nav, Variances::default())
    }

    /// [`Autopilot::update`] with the estimator's test ratios (EKF_STATUS_REPORT variances):
    /// `ekf_check` reads `ekf_over_threshold` of them against FS_EKF_THRESH, and
    /// `nav.position_ok` (`Ekf::position_ok`, `Rover::ekf_position_ok`).
    pub fn update_with_variances(
        &mut self,
        t: f64,
        dt: f64,
        nav: &Nav,
        variances: Variances,
    ) -> Outputs {
        // Rover's read_radio and failsafe checks.
        let ekf_bad = crate::failsafe::ekf_over_threshold(
            &variances,
            nav.position_ok,
            self.params.fs_ekf_thresh,
        );
        crate::failsafe::run(self, t, nav, ekf_bad);
        let (steering, throttle, how) = match self.mode {
            // ModeManual::update: pilot input through RC_Channel scaling.
            RoverMode::Manual => {
                let (s, th) = self.output.pilot_steering_and_throttle(
                    self.pilot_pwm(0, t),
                    self.pilot_pwm(2, t),
                    dt,
                );
                (s, th, Steering::Manual)
            }
            RoverMode::Loiter | RoverMode::Guided if nav.position_ok => {
                let (s, th) = self.loiter_update(dt, nav);
                (s * 4500.0, th * 100.0, Steering::Autopilot)
            }
            // HOLD (and LOITER/GUIDED without a position, and, unreachably, any mode not
            // implemented): zero throttle, centred steering (Rover/mode_hold.cpp).
            _ => (0.0, 0.0, Steering::Autopilot),
        };
        // Disarmed outside MANUAL: steering centred (the autopilot controllers do not run).
        let steering = if self.armed || self.mode == RoverMode::Manual {
            steering
        } else {
            0.0
        };
        self.outputs = self.output.output(self.armed, steering, throttle, how, dt);
        self.outputs
    }

    /// ModeLoiter::update for a boat, then simple speed and heading controllers standing in
    /// for AR_AttitudeControl. Returns (steering, throttle) as fractions in [-1, 1].
    fn loiter_update(&mut self, dt: f64, nav: &Nav) -> (f64, f64) {
        let p = &self.params;
        let l = &mut self.loiter;
        let (dn, de) = (l.target.0 - nav.north, l.target.1 - nav.east);
        let dist = dn.hypot(de);
        if dist <= p.loit_radius {
            // Slew the desired speed to zero at ATC_DECEL_MAX; keep the desired heading.
            let step = p.atc_decel_max * dt;
            l.desired_speed -= l.desired_speed.clamp(-step, step);
        } else {
            let mut speed = ((dist - p.loit_radius) * p.loit_speed_gain).min(p.wp_speed);
            let mut yaw = de.atan2(dn);
            let mut err = wrap_pi(yaw - nav.yaw);
            if (err.abs() > std::f64::consts::FRAC_PI_2 && p.loit_type == 0) || p.loit_type == 2 {
                yaw = wrap_pi(yaw + std::f64::consts::PI);
                err = wrap_pi(yaw - nav.yaw);
                speed = -speed;
            }
            // 45 deg of error gives 75 % speed, 90 deg gives 50 %.
            speed *= 1.0 - (err.abs() / std::f64::consts::FRAC_PI_2).clamp(0.0, 1.0) * 0.5;
            l.desired_yaw = yaw;
            l.desired_speed = speed;
        }

        // Speed: cruise feed-forward plus PI, throttle fraction in [-1, 1].
        let speed = nav.forward_speed();
        let speed_err = l.desired_speed - speed;
        let ff = p.cruise_throttle / 100.0 * l.desired_speed / p.cruise_speed;
        l.speed_i = (l.speed_i + p.atc_speed_i * speed_err * dt).clamp(-0.5, 0.5);
        if l.desired_speed == 0.0 && dist <= p.loit_radius {
            l.speed_i *= (1.0 - dt).max(0.0);
        }
        let throttle = (ff + p.atc_speed_p * speed_err + l.speed_i).clamp(-1.0, 1.0);

        // Heading: angle P to a rate, then rate FF + PI (NED rates, clockwise positive).
        let rate_max = p.atc_str_rat_max.to_radians();
        let rate_des =
            (p.atc_str_ang_p * wrap_pi(l.desired_yaw - nav.yaw)).clamp(-rate_max, rate_max);
        let rate_err = rate_des - nav.yaw_rate;
        l.rate_i = (l.rate_i + p.atc_str_rat_i * rate_err * dt).clamp(-0.5, 0.5);
        let mut steering =
            (p.atc_str_rat_ff * rate_des + p.atc_str_rat_p * rate_err + l.rate_i).clamp(-1.0, 1.0);
        // A stern thruster going astern turns the other way.
        if throttle < 0.0 {
            steering = -steering;
        }
        (steering, throttle)
    }
}

/// Stopping point: where the boat stops decelerating at `decel` along its velocity.
pub fn stopping_point(nav: &Nav, decel: f64) -> (f64, f64) {
    let v = nav.v_north.hypot(nav.v_east);
    if v < 1e-6 {
        return (nav.north, nav.east);
    }
    let d = v * v / (2.0 * decel);
    (
        nav.north + nav.v_north / v * d,
        nav.east + nav.v_east / v * d,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nav_at(north: f64, east: f64, yaw: f64) -> Nav {
        Nav {
            north,
            east,
            v_north: 0.0,
            v_east: 0.0,
            yaw,
            yaw_rate: 0.0,
            position_ok: true,
        }
    }

    /// An output chain without dead zone or slew: RC PWM comes out unchanged.
    fn pass_through() -> OutputChain {
        let mut c = OutputChain::default();
        c.params.rc1_dz = 0;
        c.params.rc3_dz = 0;
        c.params.mot_slewrate = 0.0;
        c
    }

    #[test]
    fn mode_numbers_and_refusals() {
        let mut a = Autopilot::new(AutopilotParams::default());
        let n = nav_at(0.0, 0.0, 0.0);
        assert_eq!(a.mode(), RoverMode::Manual);
        assert_eq!(
            a.set_mode(1, 10, &n),
            Err(ModeRefusal::Failed),
            "AUTO is not implemented"
        );
        assert_eq!(a.set_mode(0, 4, &n), Err(ModeRefusal::NotCustom));
        assert_eq!(a.set_mode(1, 4, &n), Ok(()));
        assert_eq!(a.mode(), RoverMode::Hold);
        let lost = Nav {
            position_ok: false,
            ..n
        };
        assert_eq!(a.set_mode(1, 5, &lost), Err(ModeRefusal::Failed));
        assert_eq!(a.set_mode(1, 5, &n), Ok(()));
        assert_eq!(a.set_mode(1, 15, &n), Ok(()));
    }

    /// (steering, throttle) PWM.
    fn pwm(o: Outputs) -> (u16, u16) {
        (o.steering, o.throttle)
    }

    #[test]
    fn override_rules() {
        let mut a = Autopilot::new(AutopilotParams::default());
        a.output = pass_through();
        let n = nav_at(0.0, 0.0, 0.0);
        a.set_armed(true);
        let mut ch = [u16::MAX; 8];
        ch[0] = 1700;
        ch[2] = 1800;
        a.rc_override(200, ch, 0.0); // not the GCS
        assert_eq!(pwm(a.update(0.0, 0.01, &n)), (1500, 1500));
        a.rc_override(255, ch, 0.0);
        assert_eq!(pwm(a.update(0.1, 0.01, &n)), (1700, 1800));
        // 65535 leaves alone, 0 releases.
        let mut ch2 = [u16::MAX; 8];
        ch2[0] = 0;
        a.rc_override(255, ch2, 1.0);
        assert_eq!(pwm(a.update(1.0, 0.01, &n)), (1500, 1800));
        // Lapse after RC_OVERRIDE_TIME from the last override of that channel.
        assert_eq!(a.update(2.9, 0.01, &n).throttle, 1800);
        assert_eq!(a.update(3.1, 0.01, &n).throttle, 1500);
        // HOLD ignores pilot input.
        a.rc_override(255, ch, 4.0);
        a.set_mode(1, 4, &n).unwrap();
        assert_eq!(pwm(a.update(4.0, 0.01, &n)), (1500, 1500));
        // Disarmed: throttle at trim even in MANUAL.
        a.set_mode(1, 0, &n).unwrap();
        a.set_armed(false);
        assert_eq!(a.update(4.1, 0.01, &n).throttle, 1500);
    }

    #[test]
    fn override_time_zero_and_negative() {
        let mut p = AutopilotParams {
            rc_override_time: 0.0,
            ..Default::default()
        };
        let mut a = Autopilot::new(p.clone());
        a.rc_override(255, [1600; 8], 0.0);
        assert_eq!(a.rc_input(0, 0.0), 1500, "0 disables overrides");
        p.rc_override_time = -1.0;
        let mut a = Autopilot::new(p);
        a.rc_override(255, [1600; 8], 0.0);
        assert_eq!(a.rc_input(0, 1e6), 1600, "-1 never lapses");
    }

    #[test]
    fn manual_control_maps_like_ardupilot() {
        let mut a = Autopilot::new(AutopilotParams::default());
        a.manual_control(255, 1, 1000, -1000, 0.0);
        assert_eq!((a.rc_input(0, 0.0), a.rc_input(2, 0.0)), (1900, 1100));
        a.manual_control(255, 1, 0, 500, 0.0);
        assert_eq!((a.rc_input(0, 0.0), a.rc_input(2, 0.0)), (1500, 1700));
        a.manual_control(255, 1, i16::MAX, i16::MAX, 0.0);
        assert_eq!((a.rc_input(0, 0.0), a.rc_input(2, 0.0)), (1500, 1500));
        a.manual_control(255, 9, 1000, 1000, 0.0); // wrong target
        assert_eq!(a.rc_input(0, 0.0), 1500);
    }

    #[test]
    fn loiter_drifts_inside_radius_and_drives_back_outside() {
        let mut a = Autopilot::new(AutopilotParams::default());
        // The controller's sign logic, without MOT_SLEWRATE between the steps.
        a.output = pass_through();
        a.set_armed(true);
        a.set_mode(1, 5, &nav_at(0.0, 0.0, 0.0)).unwrap();
        // Inside the radius: no throttle.
        let o = a.update(0.0, 0.01, &nav_at(1.0, 0.0, 0.0));
        assert_eq!(o.throttle, 1500);
        // 5 m north of the target, facing north: target behind, LOIT_TYPE 0 reverses.
        let o = a.update(0.01, 0.01, &nav_at(5.0, 0.0, 0.0));
        assert!(o.throttle < 1500, "{o:?}");
        assert!((a.loiter().desired_speed + 1.5).abs() < 1e-9);
        // 5 m south, facing north: target ahead, forward.
        let o = a.update(0.02, 0.01, &nav_at(-5.0, 0.0, 0.0));
        assert!(o.throttle > 1500, "{o:?}");
        // Target to the east: turn right (steering > trim).
        let o = a.update(0.03, 0.01, &nav_at(0.0, -5.0, 0.0));
        assert!(o.steering > 1500, "{o:?}");
    }

    #[test]
    fn stopping_point_projects_along_velocity() {
        let n = Nav {
            v_north: 2.0,
            ..nav_at(0.0, 0.0, 0.0)
        };
        let (sn, se) = stopping_point(&n, 1.0);
        assert!((sn - 2.0).abs() < 1e-12 && se.abs() < 1e-12);
    }
}
