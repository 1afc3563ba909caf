//! The heading to hold: the captured or commanded one (the paper's behaviour), or bow into the
//! mean environmental force (weather-optimal heading), where one stern thruster can balance it.
//!
//! With one thruster a steady force across the boat cannot be held at a fixed heading (the
//! side force and the yaw moment of `tau_y` are tied by `b2`, `b3`, eq 8); bow into the force
//! it is along the boat, balanced by `tau_x`, and the paper's controller converges again.
//! The policy:
//! - `hold`: the captured (or commanded) heading, always;
//! - `weathervane`: bow into the mean of the converged force estimate, the aim moved only when
//!   it is off by more than `deadband_deg` (gusts do not swing it), the goal heading turned
//!   towards the aim at most `rate_deg_s`; once there the lean law ([`super::lean`]) holds the
//!   position across the force by small turns off the goal (weather-optimal positioning);
//! - `auto`: `hold` while the mean force across the held heading is below `auto_side_force_n`,
//!   weathervane once it is above, back to the held heading below half of it.
//!
//! In every mode a force along the goal heading makes the lean law hold the position across
//! it ([`HeadingPolicy::leaning`]), with a stiffer heading weight in `hold`.
//!
//! Nothing moves before the estimate has converged (the caller passes `None` until then).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::config::{non_negative, positive, ConfigError};
use crate::model::frames::wrap_pi;
use crate::sim::first_order_lag;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum HeadingMode {
    Hold,
    Weathervane,
    #[default]
    Auto,
}

impl HeadingMode {
    /// The GCS parameter's value (`HF_HDG_MODE`): 0 hold, 1 weathervane, 2 auto.
    pub fn number(self) -> f64 {
        match self {
            HeadingMode::Hold => 0.0,
            HeadingMode::Weathervane => 1.0,
            HeadingMode::Auto => 2.0,
        }
    }

    pub fn from_number(v: f64) -> Option<HeadingMode> {
        match v.round() as i64 {
            0 => Some(HeadingMode::Hold),
            1 => Some(HeadingMode::Weathervane),
            2 => Some(HeadingMode::Auto),
            _ => None,
        }
    }
}

/// `[heading]` of the companion's file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadingParams {
    pub mode: HeadingMode,
    /// `auto` weathervanes above this mean force across the held heading (N).
    pub auto_side_force_n: f64,
    /// Below this mean force (N) its direction means nothing: the aim stays.
    pub min_force_n: f64,
    /// The aim moves only when the force's direction is further from it than this (deg).
    /// Small by default: the aim stepping by 8 deg at a time swung the boat 1.5-2.5 m each
    /// time (measured on the 5 N holds); the mean's 30 s time constant keeps gusts out.
    pub deadband_deg: f64,
    /// Fastest turn of the goal heading (deg/s).
    pub rate_deg_s: f64,
    /// Time constant of the mean force (s).
    pub mean_time_s: f64,
    /// Nothing is decided before the estimate has been converged and steady this long (s):
    /// the first seconds of an engagement (the boat still coasting, the command saturated)
    /// give a biased force that the covariance does not show, and one weathervane turn on it
    /// costs metres. For a force stronger than `settle_force_n` it is shorter in proportion:
    /// the drift of waiting grows with the force (15 N across moves the boat 0.4 m/s).
    pub settle_s: f64,
    pub settle_force_n: f64,
    /// The lean law's weights of `z2` and of the heading error in its cost ([`super::lean`];
    /// `Q5`, `R` of `[lqr]` for the rest), the heading's in `hold`. `lean_q_z2 = 0`: no lean
    /// law, the paper's (the MCC closes the offsets across the goal).
    pub lean_q_z2: f64,
    pub lean_q_psi: f64,
    pub lean_q_psi_hold: f64,
    /// Steady: a short mean of the force (time constant [`FAST_MEAN_S`]) within this of the
    /// long one (N). Further apart, the long mean starts again from the short one and so does
    /// `settle_s`.
    pub steady_n: f64,
}

/// The lean law starts once the goal heading is this close to the aim (deg): during a
/// weathervane turn the boat is still across the force, and the law is linear about the goal.
pub const LEAN_TURNED_DEG: f64 = 10.0;
/// Nor below this mean force (N): in still water the estimate holds the model's errors
/// (an output chain's dead zone, a hull unlike the model), not a force to lean on.
pub const LEAN_MIN_FORCE_N: f64 = 2.0;
/// The lean law works within this distance of the target (m); further, the MCC's runs.
pub const LEAN_RANGE_M: f64 = 2.0;

/// Time constant of the short mean of [`HeadingParams::steady_n`] (s).
pub const FAST_MEAN_S: f64 = 3.0;

impl Default for HeadingParams {
    fn default() -> Self {
        HeadingParams {
            mode: HeadingMode::Auto,
            auto_side_force_n: 1.5,
            min_force_n: 1.0,
            deadband_deg: 1.0,
            rate_deg_s: 4.0,
            mean_time_s: 30.0,
            settle_s: 7.0,
            settle_force_n: 5.0,
            lean_q_z2: 10.0,
            lean_q_psi: 100.0,
            lean_q_psi_hold: 1000.0,
            steady_n: 1.5,
        }
    }
}

impl HeadingParams {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        for (k, v) in [
            ("auto_side_force_n", self.auto_side_force_n),
            ("min_force_n", self.min_force_n),
            ("deadband_deg", self.deadband_deg),
            ("rate_deg_s", self.rate_deg_s),
            ("mean_time_s", self.mean_time_s),
            ("settle_s", self.settle_s),
            ("settle_force_n", self.settle_force_n),
            ("steady_n", self.steady_n),
        ] {
            positive(&format!("{section}.{k}"), v)?;
        }
        non_negative(&format!("{section}.lean_q_z2"), self.lean_q_z2)?;
        non_negative(&format!("{section}.lean_q_psi"), self.lean_q_psi)?;
        non_negative(&format!("{section}.lean_q_psi_hold"), self.lean_q_psi_hold)?;
        Ok(())
    }
}

/// A change the operator is told about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HeadingChange {
    /// Started weathervaning into the mean force `(east, north)` N.
    Weathervaning(Vector2<f64>),
    /// Back to the held heading.
    Holding,
}

/// The policy's state over one engagement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingPolicy {
    pub params: HeadingParams,
    /// The mode of this engagement (a DO_REPOSITION with a heading asks for `hold`).
    mode: HeadingMode,
    /// The captured or commanded heading (paper psi).
    held: f64,
    /// The goal heading now.
    goal: f64,
    /// Where the goal turns to.
    aim: f64,
    mean: Option<Vector2<f64>>,
    fast: Option<Vector2<f64>>,
    /// How long the estimate has been converged and steady (s).
    converged_for: f64,
    weathervaning: bool,
    /// The boat's distance from the target at the last [`HeadingPolicy::set_offset`] (m).
    offset_m: f64,
}

impl HeadingPolicy {
    pub fn new(params: HeadingParams) -> Self {
        HeadingPolicy {
            params,
            mode: params.mode,
            held: 0.0,
            goal: 0.0,
            aim: 0.0,
            mean: None,
            fast: None,
            converged_for: 0.0,
            weathervaning: false,
            offset_m: 0.0,
        }
    }

    /// A new engagement about heading `held`; `hold` forces the paper's behaviour for it.
    pub fn start(&mut self, held: f64, hold: bool) {
        *self = HeadingPolicy {
            mode: if hold {
                HeadingMode::Hold
            } else {
                self.params.mode
            },
            held,
            goal: held,
            aim: held,
            ..HeadingPolicy::new(self.params)
        };
    }

    /// New parameters (a GCS parameter); the engagement's mode follows unless it was forced.
    pub fn set_params(&mut self, params: HeadingParams) {
        if self.mode == self.params.mode {
            self.mode = params.mode;
        }
        self.params = params;
    }

    pub fn mode(&self) -> HeadingMode {
        self.mode
    }

    pub fn goal(&self) -> f64 {
        self.goal
    }

    pub fn weathervaning(&self) -> bool {
        self.weathervaning
    }

    /// The boat's `offset` from the target (earth frame, m), for [`HeadingPolicy::leaning`].
    pub fn set_offset(&mut self, offset: &Vector2<f64>) {
        self.offset_m = if offset.norm().is_finite() {
            offset.norm()
        } else {
            f64::INFINITY
        };
    }

    /// The lean law holds the position across the goal: `lean_q_z2` set, a mean force of
    /// `min_force_n` (and [`LEAN_MIN_FORCE_N`]) settled as for a weathervane turn, the goal
    /// within [`LEAN_TURNED_DEG`] of the aim (a weathervane turn is over) and the boat within
    /// [`LEAN_RANGE_M`] of the target. Beyond any of them the MCC closes the offset (eq 18).
    pub fn leaning(&self) -> bool {
        let p = &self.params;
        p.lean_q_z2 > 0.0
            && self.mean.is_some_and(|m| {
                m.norm() >= p.min_force_n.max(LEAN_MIN_FORCE_N) && self.settled(&m)
            })
            && wrap_pi(self.aim - self.goal).abs() <= LEAN_TURNED_DEG.to_radians()
            && self.offset_m <= LEAN_RANGE_M
    }

    /// The lean law's heading weight in this engagement's mode.
    pub fn lean_q_psi(&self) -> f64 {
        if self.mode == HeadingMode::Hold {
            self.params.lean_q_psi_hold
        } else {
            self.params.lean_q_psi
        }
    }

    /// Advance by `dt` with the converged force estimate (earth frame `(east, north)`, N), or
    /// `None` while it has not converged. Returns the goal heading and a change to report.
    pub fn update(&mut self, dt: f64, force: Option<Vector2<f64>>) -> (f64, Option<HeadingChange>) {
        let dt = if dt.is_finite() {
            dt.clamp(0.0, 1.0)
        } else {
            0.0
        };
        if let Some(f) = force.filter(|f| f.iter().all(|v| v.is_finite())) {
            let mean = |m: Option<Vector2<f64>>, tc: f64| match m {
                Some(m) => first_order_lag(m, f, dt, tc),
                None => f,
            };
            let fast = mean(self.fast, FAST_MEAN_S);
            let slow = mean(self.mean, self.params.mean_time_s);
            self.fast = Some(fast);
            if (fast - slow).norm() > self.params.steady_n {
                self.mean = Some(fast);
                self.converged_for = 0.0;
            } else {
                self.mean = Some(slow);
                self.converged_for += dt;
            }
        }
        let mut change = None;
        let want = self.wants_weathervane();
        if want != self.weathervaning {
            self.weathervaning = want;
            change = Some(match (want, self.mean) {
                (true, Some(m)) => HeadingChange::Weathervaning(m),
                _ => HeadingChange::Holding,
            });
            if !want {
                self.aim = self.held;
            }
        }
        if self.weathervaning {
            if let Some(m) = self.mean.filter(|m| m.norm() >= self.params.min_force_n) {
                // Bow into the force: the heading of the vector it comes from.
                let into = (-m[1]).atan2(-m[0]);
                if wrap_pi(into - self.aim).abs() > self.params.deadband_deg.to_radians() {
                    self.aim = into;
                }
            }
        }
        let step = self.params.rate_deg_s.to_radians() * dt;
        let off = wrap_pi(self.aim - self.goal);
        self.goal = wrap_pi(self.goal + off.clamp(-step, step));
        (self.goal, change)
    }

    /// The estimate has been converged and steady for `settle_s` (shorter for a strong
    /// force `m`).
    fn settled(&self, m: &Vector2<f64>) -> bool {
        let p = &self.params;
        self.converged_for >= p.settle_s * (p.settle_force_n / m.norm()).min(1.0)
    }

    fn wants_weathervane(&self) -> bool {
        let Some(m) = self.mean.filter(|m| self.settled(m)) else {
            return self.weathervaning;
        };
        match self.mode {
            HeadingMode::Hold => false,
            HeadingMode::Weathervane => true,
            HeadingMode::Auto => {
                let (s, c) = self.held.sin_cos();
                let side = |f: &Vector2<f64>| (-s * f[0] + c * f[1]).abs();
                let limit = self.params.auto_side_force_n;
                if self.weathervaning {
                    side(&m) >= 0.5 * limit
                } else {
                    // Both means across: a force dying away (the long mean still remembers it)
                    // starts no turn.
                    let fast = self.fast.map_or(0.0, |f| side(&f));
                    side(&m).min(fast) > limit
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn settle(p: &mut HeadingPolicy, f: Vector2<f64>, secs: f64) -> Vec<HeadingChange> {
        let mut changes = Vec::new();
        for _ in 0..(secs * 10.0) as usize {
            if let (_, Some(c)) = p.update(0.1, Some(f)) {
                changes.push(c);
            }
        }
        changes
    }

    #[test]
    fn auto_holds_a_head_on_force_and_weathervanes_a_side_force() {
        let mut p = HeadingPolicy::new(HeadingParams {
            settle_s: 10.0,
            ..HeadingParams::default()
        });
        p.start(0.0, false);
        // Nothing before convergence.
        assert_eq!(p.update(0.1, None), (0.0, None));
        // 5 N from ahead (the boat faces east: the force pushes west).
        assert!(settle(&mut p, Vector2::new(-5.0, 0.0), 60.0).is_empty());
        assert_eq!(p.goal(), 0.0);
        // 5 N from the north (across): after settle_s, weathervane to face north, at most
        // 4 deg/s, said once.
        p.start(0.0, false);
        let early = settle(&mut p, Vector2::new(0.0, -5.0), 9.5);
        assert!(
            early.is_empty() && p.goal() == 0.0,
            "nothing before settle_s"
        );
        let c = settle(&mut p, Vector2::new(0.0, -5.0), 1.0);
        assert!(matches!(c[..], [HeadingChange::Weathervaning(_)]), "{c:?}");
        let g = p.goal();
        assert!(g > 0.0 && g <= 0.4f64.to_radians() * 5.0 + 1e-12, "{g}");
        let changes = settle(&mut p, Vector2::new(0.0, -5.0), 60.0);
        assert!((p.goal() - FRAC_PI_2).abs() < 1e-9, "{}", p.goal());
        assert!(changes.is_empty(), "said once");
        // The force eases to 0.5 N across the held heading: back to it.
        let c = settle(&mut p, Vector2::new(-2.0, -0.5), 120.0);
        assert_eq!(c, vec![HeadingChange::Holding]);
        assert!(p.goal().abs() < 1e-9);
    }

    #[test]
    fn a_force_still_settling_decides_nothing() {
        let mut p = HeadingPolicy::new(HeadingParams::default());
        p.start(0.0, false);
        // An estimate decaying from 9 N across to nothing (a transient): no turn.
        for k in 0..400 {
            let f = 9.0 * (-(k as f64) * 0.1 / 4.0).exp();
            assert_eq!(p.update(0.1, Some(Vector2::new(0.0, -f))).1, None, "at {k}");
        }
        assert_eq!(p.goal(), 0.0);
    }

    #[test]
    fn gusts_inside_the_deadband_do_not_move_the_aim() {
        let mut p = HeadingPolicy::new(HeadingParams {
            mode: HeadingMode::Weathervane,
            deadband_deg: 8.0,
            ..HeadingParams::default()
        });
        p.start(0.0, false);
        settle(&mut p, Vector2::new(0.0, -5.0), 60.0);
        let before = p.goal();
        // 3 deg off: stays; 20 deg off: follows.
        let f3 = Vector2::new(5.0 * 3f64.to_radians().sin(), -5.0);
        settle(&mut p, f3, 60.0);
        assert_eq!(p.goal(), before);
        let f20 = Vector2::new(5.0 * 20f64.to_radians().sin(), -5.0);
        settle(&mut p, f20, 60.0);
        assert!(wrap_pi(p.goal() - before).abs() > 10f64.to_radians());
    }

    #[test]
    fn the_lean_law_waits_for_the_turn_a_force_and_the_target_near() {
        let mut h = HeadingPolicy::new(HeadingParams::default());
        h.start(0.0, false);
        h.set_offset(&Vector2::new(0.5, 0.0));
        assert!(!h.leaning(), "no force yet");
        // 5 N from the north: weathervane to face north; not during the turn.
        let mut turning = false;
        for _ in 0..600 {
            h.update(0.1, Some(Vector2::new(0.0, -5.0)));
            turning |= h.weathervaning() && (h.goal() - FRAC_PI_2).abs() > 0.2 && h.leaning();
        }
        assert!(!turning, "leaned during the turn");
        assert!((h.goal() - FRAC_PI_2).abs() < 1e-9 && h.leaning());
        assert_eq!(h.lean_q_psi(), HeadingParams::default().lean_q_psi);
        h.set_offset(&Vector2::new(5.0, 0.0));
        assert!(!h.leaning(), "far: the MCC's");
        h.set_offset(&Vector2::new(f64::NAN, 0.0));
        assert!(!h.leaning());
        // In hold, along a head-on force, with the heading weighted harder; none in still water
        // or with the law switched off.
        let mut hold = HeadingPolicy::new(HeadingParams {
            mode: HeadingMode::Hold,
            ..HeadingParams::default()
        });
        hold.start(0.0, false);
        settle(&mut hold, Vector2::new(-5.0, 0.0), 60.0);
        assert!(hold.leaning() && hold.goal() == 0.0);
        assert_eq!(hold.lean_q_psi(), HeadingParams::default().lean_q_psi_hold);
        settle(&mut hold, Vector2::new(-1.0, 0.0), 120.0);
        assert!(!hold.leaning(), "1 N");
        let mut off = HeadingPolicy::new(HeadingParams {
            lean_q_z2: 0.0,
            ..HeadingParams::default()
        });
        off.start(0.0, false);
        settle(&mut off, Vector2::new(-5.0, 0.0), 60.0);
        assert!(!off.leaning());
    }

    #[test]
    fn a_commanded_heading_is_held_whatever_the_force() {
        let mut p = HeadingPolicy::new(HeadingParams::default());
        p.start(1.0, true);
        assert_eq!(p.mode(), HeadingMode::Hold);
        assert!(settle(&mut p, Vector2::new(0.0, -15.0), 60.0).is_empty());
        assert_eq!(p.goal(), 1.0);
        assert_eq!(p.update(f64::NAN, Some(Vector2::new(f64::NAN, 0.0))).0, 1.0);
        for m in [
            HeadingMode::Hold,
            HeadingMode::Weathervane,
            HeadingMode::Auto,
        ] {
            assert_eq!(HeadingMode::from_number(m.number()), Some(m));
        }
        assert_eq!(HeadingMode::from_number(3.0), None);
    }
}
