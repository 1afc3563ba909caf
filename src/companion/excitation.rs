//! The designed excitation of `holdfast identify --run` (issue 12): time and pose in,
//! (steering, throttle) servo PWM out, sans-IO like the control step.
//!
//! Every parameter of eq (7-8) needs its own excitation:
//! - `a11`, `b1`: surge steps forward and astern, with coasting between them (the decay alone
//!   gives `a11`, the step height `b1 / a11`);
//! - `b2`, `b3`, `a33`: steering steps (zig-zags, turns) give a side force and a yaw moment;
//! - `a22`, `a23`, `a32`: `v` and `r` must not be proportional, or the sway and yaw
//!   equations cannot tell `v` from `r`. A steady turn fixes `v / r`; the zig-zags at two speeds
//!   (the Coriolis term `-m11/m22 u r` drives `v` in proportion to the speed), the turns astern
//!   (the side force reverses against the yaw rate's sign) and the random steering at changing
//!   throttle (many frequencies) make them independent.
//!
//! The surge legs are short (`a11` and `b1` come out well from a minute of them); most of
//! the run steers. A heavy hull's sway (1.8x the paper's damping, 0.5x its `b2`) barely rose
//! above the GPS velocity noise with the earlier, surge-heavy plan (RMS `v` 0.052 m/s against
//! 0.050 m/s of noise, the fit's own standard deviation of `a22` 22 %); the longer random leg
//! with quicker steps (1-3 s, full steering) excites `v` at the frequencies where it is not
//! proportional to `r`.
//!
//! The run stays within `identify.radius_m` of its start: near the edge, moving outward, the
//! boat is steered back toward the start at forward throttle (a turn, itself excitation) until
//! it heads for the start again. Beyond 1.5 radius the run ends.

use std::path::PathBuf;

use holdfast_core::actuator::ActuatorParams;
use holdfast_core::config::{positive, ConfigError};
use std::f64::consts::{FRAC_PI_2, PI};

use holdfast_core::model::frames::{wrap_pi, Pose};
use serde::{Deserialize, Serialize};

/// `[identify]`: the guided run of `holdfast identify --run` (and MAV_CMD_USER_2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentifyConfig {
    /// Length of the run (s, autopilot time); the manoeuvre's legs are scaled to it.
    pub duration_s: f64,
    /// The run stays within this distance (m) of where it started.
    pub radius_m: f64,
    /// Highest throttle, as a fraction of the thruster's forward (or reverse) reach.
    pub throttle_max: f64,
    /// Progress STATUSTEXT every this many seconds.
    pub progress_s: f64,
    /// Where the fitted `[vessel]` is written.
    pub out: PathBuf,
    /// Seeds the random-steering leg (the same seed, the same manoeuvre).
    pub seed: u64,
}

impl Default for IdentifyConfig {
    fn default() -> Self {
        IdentifyConfig {
            duration_s: 300.0,
            radius_m: 50.0,
            throttle_max: 0.9,
            progress_s: 30.0,
            out: PathBuf::from("vessel-identified.toml"),
            seed: 1,
        }
    }
}

impl IdentifyConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("identify.duration_s", self.duration_s)?;
        if self.duration_s < 60.0 {
            return Err(ConfigError::invalid(
                "identify.duration_s",
                "at least 60 s: shorter runs do not excite every parameter",
            ));
        }
        positive("identify.radius_m", self.radius_m)?;
        if self.radius_m < 10.0 {
            return Err(ConfigError::invalid(
                "identify.radius_m",
                "at least 10 m: the boat needs room to turn",
            ));
        }
        if !(self.throttle_max > 0.0 && self.throttle_max <= 1.0) {
            return Err(ConfigError::invalid(
                "identify.throttle_max",
                "must be in (0, 1]",
            ));
        }
        positive("identify.progress_s", self.progress_s)?;
        if self.out.as_os_str().is_empty() {
            return Err(ConfigError::invalid("identify.out", "empty path"));
        }
        Ok(())
    }
}

/// How the steering moves during a leg.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Steer {
    Fixed(f64),
    /// +-amplitude, switching every `half_period` s.
    ZigZag {
        amplitude: f64,
        half_period: f64,
    },
    /// +-amplitude and throttle from `THROTTLES`, held for 1.5-4 s at random.
    Random {
        amplitude: f64,
    },
}

/// One leg of the manoeuvre: a phase name (for progress), its nominal length (s, scaled to
/// `duration_s`), throttle fraction (negative astern) and steering.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Leg {
    phase: &'static str,
    seconds: f64,
    throttle: f64,
    steer: Steer,
}

const fn leg(phase: &'static str, seconds: f64, throttle: f64, steer: Steer) -> Leg {
    Leg {
        phase,
        seconds,
        throttle,
        steer,
    }
}

const SURGE: &str = "surge steps";
const ZIGZAG: &str = "zig-zag";
const TURNS: &str = "turns";
const RANDOM: &str = "random steering";
const BACK: &str = "steering back";

/// The nominal manoeuvre (300 s).
const LEGS: [Leg; 18] = [
    leg(SURGE, 8.0, 0.4, Steer::Fixed(0.0)),
    leg(SURGE, 12.0, 1.0, Steer::Fixed(0.0)),
    leg(SURGE, 8.0, 0.0, Steer::Fixed(0.0)),
    leg(SURGE, 10.0, -0.8, Steer::Fixed(0.0)),
    leg(SURGE, 6.0, 0.0, Steer::Fixed(0.0)),
    leg(SURGE, 6.0, 0.7, Steer::Fixed(0.0)),
    leg(SURGE, 8.0, -0.5, Steer::Fixed(0.0)),
    leg(SURGE, 4.0, 0.0, Steer::Fixed(0.0)),
    leg(
        ZIGZAG,
        42.0,
        0.8,
        Steer::ZigZag {
            amplitude: 0.5,
            half_period: 6.0,
        },
    ),
    leg(
        ZIGZAG,
        36.0,
        0.3,
        Steer::ZigZag {
            amplitude: 1.0,
            half_period: 4.5,
        },
    ),
    leg(TURNS, 16.0, 0.6, Steer::Fixed(1.0)),
    leg(TURNS, 16.0, 0.6, Steer::Fixed(-1.0)),
    leg(TURNS, 5.0, 0.0, Steer::Fixed(0.0)),
    leg(TURNS, 12.0, -0.7, Steer::Fixed(0.8)),
    leg(TURNS, 12.0, -0.7, Steer::Fixed(-0.8)),
    leg(TURNS, 5.0, 0.0, Steer::Fixed(0.0)),
    leg(RANDOM, 79.0, 0.0, Steer::Random { amplitude: 1.0 }),
    leg(RANDOM, 5.0, 0.0, Steer::Fixed(0.0)),
];

/// Throttle fractions of the random leg.
const THROTTLES: [f64; 4] = [0.3, 0.6, 0.9, -0.5];

/// Steer back beyond this fraction of the radius while moving outward; resume the manoeuvre
/// inside `BACK_INNER` of the radius, or inside `BACK_OUTER` moving toward the start.
const BACK_OUTER: f64 = 0.7;
const BACK_INNER: f64 = 0.4;
const BACK_THROTTLE: f64 = 0.5;
/// Steering back: astern once the start is this far (rad) behind the beam, ahead again once
/// it is this far before it.
const BACK_HYSTERESIS_RAD: f64 = 0.35;
/// Beyond this multiple of the radius the run ends.
pub const ABORT_RADIUS: f64 = 1.5;

/// What the excitation asks for now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// (steering, throttle) servo PWM, and the phase for progress.
    Pwm((u16, u16), &'static str),
    /// The manoeuvre is complete.
    Done,
    /// The boat is further than [`ABORT_RADIUS`] radius from the start.
    OutOfBounds(f64),
}

/// The excitation from its start (autopilot time) and start position.
#[derive(Debug, Clone)]
pub struct Excitation {
    cfg: IdentifyConfig,
    actuator: ActuatorParams,
    t0: f64,
    start: (f64, f64),
    scale: f64,
    back: bool,
    /// Steering back astern (the start behind the beam).
    back_astern: bool,
    /// The random leg: (until, steering, throttle) of the current hold.
    random: (f64, f64, f64),
    rng: u64,
    /// Throttle PWM change allowed per second (below the autopilot's MOT_SLEWRATE), and the
    /// last (time, throttle PWM) sent.
    slew_pwm_s: f64,
    last_throttle: Option<(f64, f64)>,
}

/// The excitation ramps its throttle at this fraction of the autopilot's MOT_SLEWRATE, so the
/// autopilot's slew limiter (`AP_MotorsUGV::slew_limit_throttle`) never acts and the servo
/// output is the PWM recorded (nor does Rover flip the steering while the slew holds the
/// output on the other side of zero).
const SLEW_MARGIN: f64 = 0.8;

impl Excitation {
    pub fn new(cfg: &IdentifyConfig, actuator: &ActuatorParams, t0: f64, start: &Pose) -> Self {
        let nominal: f64 = LEGS.iter().map(|l| l.seconds).sum();
        Excitation {
            scale: cfg.duration_s / nominal,
            cfg: cfg.clone(),
            actuator: *actuator,
            t0,
            start: (start.x, start.y),
            back: false,
            back_astern: false,
            random: (f64::NEG_INFINITY, 0.0, 0.0),
            rng: cfg.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            slew_pwm_s: f64::INFINITY,
            last_throttle: None,
        }
    }

    /// The autopilot's MOT_SLEWRATE (%/s of full throttle per second; 0 = no limit).
    pub fn set_slew_rate(&mut self, pct_per_s: f64) {
        let half_range = self.actuator.pwm_max - self.actuator.pwm_trim;
        self.slew_pwm_s = if pct_per_s > 0.0 && pct_per_s.is_finite() {
            SLEW_MARGIN * pct_per_s / 100.0 * half_range
        } else {
            f64::INFINITY
        };
    }

    fn ramp(&mut self, t: f64, throttle_pwm: u16) -> u16 {
        let want = throttle_pwm as f64;
        // The run starts from HOLD, where the autopilot's throttle is at trim.
        let (t_prev, prev) = self.last_throttle.unwrap_or((t, self.actuator.pwm_trim));
        let out = if self.slew_pwm_s.is_finite() {
            let step = self.slew_pwm_s * (t - t_prev).max(0.0);
            want.clamp(prev - step, prev + step)
        } else {
            want
        };
        self.last_throttle = Some((t, out));
        out.round() as u16
    }

    /// Fraction done (0..1) and the phase at autopilot time `t`.
    pub fn progress(&self, t: f64) -> (f64, &'static str) {
        let frac = ((t - self.t0) / self.cfg.duration_s).clamp(0.0, 1.0);
        let phase = if self.back {
            BACK
        } else {
            self.leg_at(t).map_or("done", |(l, _)| l.phase)
        };
        (frac, phase)
    }

    /// The leg at `t` and the time into it.
    fn leg_at(&self, t: f64) -> Option<(&'static Leg, f64)> {
        let mut into = t - self.t0;
        for l in LEGS.iter() {
            let len = l.seconds * self.scale;
            if into < len {
                return Some((l, into));
            }
            into -= len;
        }
        None
    }

    fn next_random(&mut self) -> f64 {
        // xorshift64*: a fixed manoeuvre per seed, no dependency.
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        (self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The command at autopilot time `t` with the boat at `pose` moving at ground velocity
    /// `vel` (east, north).
    pub fn step(&mut self, t: f64, pose: &Pose, vel: (f64, f64)) -> Drive {
        let Some((leg, into)) = self.leg_at(t) else {
            return Drive::Done;
        };
        let (dx, dy) = (self.start.0 - pose.x, self.start.1 - pose.y);
        let dist = dx.hypot(dy);
        let r = self.cfg.radius_m;
        if !dist.is_finite() || dist > ABORT_RADIUS * r {
            return Drive::OutOfBounds(dist);
        }
        let inward = vel.0 * dx + vel.1 * dy;
        if !self.back && dist > BACK_OUTER * r && inward < 0.0 {
            self.back = true;
        } else if self.back && (dist < BACK_INNER * r || (dist < BACK_OUTER * r && inward > 0.0)) {
            self.back = false;
        }
        let (steer, throttle, phase) = if self.back {
            let (s, th) = self.toward(dy.atan2(dx) - pose.psi);
            (s, th, BACK)
        } else {
            let (s, th) = match leg.steer {
                Steer::Fixed(s) => (s, leg.throttle),
                Steer::ZigZag {
                    amplitude,
                    half_period,
                } => {
                    let n = (into / (half_period * self.scale)).floor() as i64;
                    let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
                    (sign * amplitude, leg.throttle)
                }
                Steer::Random { amplitude } => {
                    if t >= self.random.0 {
                        let hold = 1.0 + 2.0 * self.next_random();
                        let s = amplitude * (2.0 * self.next_random() - 1.0);
                        let i = (self.next_random() * THROTTLES.len() as f64) as usize;
                        let th = THROTTLES[i.min(THROTTLES.len() - 1)];
                        self.random = (t + hold * self.scale.max(0.5), s, th);
                    }
                    (self.random.1, self.random.2)
                }
            };
            (s, th, leg.phase)
        };
        let (st, th) = self.pwm(steer, throttle * self.cfg.throttle_max);
        Drive::Pwm((st, self.ramp(t, th)), phase)
    }

    /// Steering and throttle that push the boat toward a point at body angle `phi` (rad,
    /// counter-clockwise from the bow): the thrust of azimuth `delta` pushes along `delta`
    /// forward (steering right gives a force to port, `tau_y > 0`) and along `delta + pi`
    /// astern. Pushing rather than turning to a heading brings back any hull, also one that
    /// slides sideways more than it turns.
    fn toward(&mut self, phi: f64) -> (f64, f64) {
        let phi = wrap_pi(phi);
        let max = self.actuator.azimuth_max_deg.to_radians();
        let limit = if self.back_astern {
            FRAC_PI_2 - BACK_HYSTERESIS_RAD
        } else {
            FRAC_PI_2 + BACK_HYSTERESIS_RAD
        };
        self.back_astern = phi.abs() > limit;
        if self.back_astern {
            let delta = wrap_pi(phi - PI);
            ((delta / max).clamp(-1.0, 1.0), -BACK_THROTTLE)
        } else {
            ((phi / max).clamp(-1.0, 1.0), BACK_THROTTLE)
        }
    }

    /// Fractions of full steering (positive right) and thrust (negative astern) as servo PWM
    /// through the actuator model.
    fn pwm(&self, steer: f64, throttle: f64) -> (u16, u16) {
        let a = &self.actuator;
        let delta = steer.clamp(-1.0, 1.0) * a.azimuth_max_deg.to_radians();
        let th = throttle.clamp(-1.0, 1.0);
        let thrust = if th >= 0.0 {
            th * a.thrust_forward_max
        } else {
            th * a.thrust_reverse_max
        };
        (
            a.azimuth_to_steering_pwm(delta),
            a.thrust_to_throttle_pwm(thrust),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exc(duration: f64) -> Excitation {
        let cfg = IdentifyConfig {
            duration_s: duration,
            ..IdentifyConfig::default()
        };
        Excitation::new(
            &cfg,
            &ActuatorParams::default(),
            10.0,
            &Pose::new(0.0, 0.0, 0.0),
        )
    }

    #[test]
    fn the_manoeuvre_covers_every_excitation_and_ends_on_time() {
        let mut e = exc(300.0);
        let here = Pose::new(0.0, 0.0, 0.0);
        let (mut astern, mut fwd, mut left, mut right, mut phases) = (0, 0, 0, 0, vec![]);
        let mut t = 10.0;
        while let Drive::Pwm((st, th), phase) = e.step(t, &here, (0.0, 0.0)) {
            assert!((1100..=1900).contains(&st) && (1100..=1900).contains(&th));
            astern += (th < 1450) as u32;
            fwd += (th > 1550) as u32;
            left += (st < 1400) as u32;
            right += (st > 1600) as u32;
            if phases.last() != Some(&phase) {
                phases.push(phase);
            }
            t += 0.1;
        }
        assert!((t - 310.0).abs() < 0.2, "ended at {t}");
        assert!(astern > 200 && fwd > 800 && left > 300 && right > 300);
        assert_eq!(phases, [SURGE, ZIGZAG, TURNS, RANDOM]);
        assert_eq!(e.step(t + 1.0, &here, (0.0, 0.0)), Drive::Done);
    }

    #[test]
    fn near_the_edge_moving_outward_it_pushes_back_toward_the_start() {
        let mut e = exc(300.0);
        let pwm = |d: Drive| match d {
            Drive::Pwm(p, phase) => (p, phase),
            d => panic!("{d:?}"),
        };
        // 40 m east of the start (radius 50), heading east, moving east: the start is astern,
        // back toward it straight.
        let ((st, th), phase) = pwm(e.step(11.0, &Pose::new(40.0, 0.0, 0.0), (1.0, 0.0)));
        assert_eq!(phase, BACK);
        assert!(th < 1500 && st == 1500, "{st} {th}");
        // Heading north, the start to the west, i.e. to port: forward with a force to port
        // (steering right), which holds until the start is well behind the beam.
        e.back_astern = false;
        let north = Pose::new(40.0, 0.0, FRAC_PI_2);
        let ((st, th), _) = pwm(e.step(11.1, &north, (1.0, 0.0)));
        assert!(th > 1500 && st > 1800, "{st} {th}");
        // Outside 0.4 radius, moving toward the start: still steering back at 0.72 radius,
        // the manoeuvre again at 0.68.
        let (_, phase) = pwm(e.step(11.2, &Pose::new(36.0, 0.0, PI), (-1.0, 0.0)));
        assert_eq!(phase, BACK);
        let (_, phase) = pwm(e.step(11.25, &Pose::new(34.0, 0.0, PI), (-1.0, 0.0)));
        assert_eq!(phase, SURGE);
        assert!(matches!(
            e.step(11.3, &Pose::new(80.0, 0.0, 0.0), (0.0, 0.0)),
            Drive::OutOfBounds(d) if d == 80.0
        ));
        assert!(matches!(
            e.step(11.3, &Pose::new(f64::NAN, 0.0, 0.0), (0.0, 0.0)),
            Drive::OutOfBounds(_)
        ));
    }

    #[test]
    fn the_throttle_ramps_below_the_autopilots_slew_rate() {
        let mut e = exc(300.0);
        e.set_slew_rate(100.0);
        let here = Pose::new(0.0, 0.0, 0.0);
        let (mut t, mut prev, mut max_rate) = (10.0, None::<u16>, 0.0f64);
        while let Drive::Pwm((_, th), _) = e.step(t, &here, (0.0, 0.0)) {
            if let Some(p) = prev {
                max_rate = max_rate.max((th as f64 - p as f64).abs() / 0.1);
            }
            prev = Some(th);
            t += 0.1;
        }
        // 100 %/s of 400 us is 400 us/s; the excitation keeps to 80 % of it.
        assert!(max_rate <= 320.0 + 10.0 && max_rate > 250.0, "{max_rate}");
    }

    #[test]
    fn progress_and_validation() {
        let e = exc(120.0);
        assert_eq!(e.progress(10.0), (0.0, SURGE));
        let (f, p) = e.progress(70.0);
        assert!((f - 0.5).abs() < 1e-9 && p == TURNS, "{f} {p}");
        let bad = |f: fn(&mut IdentifyConfig), key: &str| {
            let mut c = IdentifyConfig::default();
            f(&mut c);
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(key), "{e}");
        };
        bad(|c| c.duration_s = 10.0, "identify.duration_s");
        bad(|c| c.radius_m = f64::NAN, "identify.radius_m");
        bad(|c| c.throttle_max = 1.5, "identify.throttle_max");
        bad(|c| c.out = PathBuf::new(), "identify.out");
        IdentifyConfig::default().validate().unwrap();
    }
}
