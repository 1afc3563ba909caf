//! What the paper's law leaves to the environment, given an estimate of it
//! ([`crate::estimator`]): feed-forward of the part of the external force one stern thruster
//! can hold, and integral action on the along-track error that remains.
//!
//! With one thruster the command reaches the body accelerations through `B` (eq 8): `tau_x`
//! along the boat (`b1`), `tau_y` sway and yaw together (`b2`, `b3`). A force along the boat is
//! cancelled by `tau_x = -F_u / (m11 b1)` and a yaw moment by `tau_y = -N / (m33 b3)`; a steady
//! force across the boat cannot be balanced at a fixed heading (its `tau_y` would turn the boat)
//! and is left to the predictor (Section 3.4) and the heading policy ([`super::heading`]).
//!
//! The integral term adds `-K_p1 / T_i * int z1 dt` to `tau_x` (the LQR's own along-track gain,
//! eq 12, over an integral time), which removes a steady offset the estimate leaves (a biased
//! estimate, a thrust model error the filter has not yet explained). The force estimate is an
//! integrator of its own (a disturbance observer): a fast `T_i` on top of it makes two
//! integrators in the loop and a slow along-track oscillation (measured: 20 s gave +-0.5 m at
//! a period of about a minute), hence the slow default. Anti-windup: it does not integrate
//! towards a saturated command, nor while `|z1|` is beyond `integral_range_m` (a weathervane
//! turn, a far MCC run: 8 m downwind for 20 s in a 15 N turn wound it to its limit, and the boat
//! then sat 0.4 m upwind for a minute and a half), and is clamped to `integral_limit`.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::config::{positive, ConfigError};
use crate::model::vessel::{ix, State, Tau, VesselParams};

use super::config::TauLimits;

/// `[compensation]`-style parameters (in the companion's `[estimator]` section).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CompensationParams {
    /// Feed-forward of the estimated force along the boat and of the yaw moment.
    pub feed_forward: bool,
    /// Integral time `T_i` of the along-track integral action (s).
    pub integral_time_s: f64,
    /// Largest integral contribution to `tau_x` (eq 8 units).
    pub integral_limit: f64,
    /// The integral holds still while the along-track error is beyond this (m).
    pub integral_range_m: f64,
}

impl Default for CompensationParams {
    fn default() -> Self {
        CompensationParams {
            feed_forward: true,
            integral_time_s: 100.0,
            integral_limit: 0.3,
            integral_range_m: 2.0,
        }
    }
}

impl CompensationParams {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        positive(&format!("{section}.integral_time_s"), self.integral_time_s)?;
        positive(&format!("{section}.integral_limit"), self.integral_limit)?;
        positive(
            &format!("{section}.integral_range_m"),
            self.integral_range_m,
        )?;
        Ok(())
    }
}

/// Feed-forward of a body-frame force `[F_u, F_v]` (N) and yaw moment `N` (N m): the along-boat
/// force through `tau_x`, the moment through `tau_y` (see the module documentation).
pub fn feed_forward(vessel: &VesselParams, force_body: &Vector2<f64>, moment: f64) -> Tau {
    let tau = Tau::new(
        -force_body[0] / (vessel.m11 * vessel.b1),
        -moment / (vessel.m33 * vessel.b3),
    );
    if tau.iter().all(|v| v.is_finite()) {
        tau
    } else {
        Tau::zeros()
    }
}

/// `tau_mc` scaled down (direction kept) to at most `max` in norm; zero if not finite. For
/// [`super::config::MccParams::near_max`].
pub fn cap(tau_mc: &Tau, max: f64) -> Tau {
    let n = tau_mc.norm();
    if !n.is_finite() {
        Tau::zeros()
    } else if n > max {
        tau_mc * (max / n)
    } else {
        *tau_mc
    }
}

/// The integral state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Integral {
    /// Its contribution to `tau_x`.
    pub tau_x: f64,
}

impl Integral {
    /// Integrate the along-track error `z1` of `x` over `dt`, with gain `k_p1 / T_i`; `last` is
    /// the command applied over that time (a saturated axis does not wind up, nor an error
    /// beyond `integral_range_m`).
    pub fn update(
        &mut self,
        p: &CompensationParams,
        k_p1: f64,
        x: &State,
        dt: f64,
        last: &Tau,
        limits: &TauLimits,
    ) -> f64 {
        let z1 = x[ix::Z1];
        if !(z1.is_finite() && dt.is_finite() && dt > 0.0) || z1.abs() > p.integral_range_m {
            return self.tau_x;
        }
        let d = -k_p1 / p.integral_time_s * z1 * dt.min(1.0);
        let at_max = last[0] >= limits.tau_x_max - 1e-9;
        let at_min = last[0] <= limits.tau_x_min + 1e-9;
        if (d > 0.0 && !at_max) || (d < 0.0 && !at_min) {
            self.tau_x = (self.tau_x + d).clamp(-p.integral_limit, p.integral_limit);
        }
        self.tau_x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feed_forward_cancels_a_force_along_the_boat_and_a_moment() {
        let v = VesselParams::paper();
        let tau = feed_forward(&v, &Vector2::new(5.0, 0.0), 2.0);
        let a = v.nu_dot(&nalgebra::Vector3::zeros(), &tau, &Vector2::new(5.0, 0.0));
        assert!(a[0].abs() < 1e-12, "surge {a:?}");
        // The moment's share: b3 tau_y = -N / m33.
        assert!((a[2] + 2.0 / v.m33).abs() < 1e-12, "yaw {a:?}");
        let bad = VesselParams {
            m11: f64::INFINITY,
            ..v
        };
        assert!(feed_forward(&bad, &Vector2::new(f64::NAN, 0.0), 0.0)
            .iter()
            .all(|t| t.is_finite()));
    }

    #[test]
    fn integral_pushes_against_the_offset_and_does_not_wind_up() {
        let p = CompensationParams::default();
        let limits = TauLimits::default();
        let mut i = Integral::default();
        let mut x = State::zeros();
        x[ix::Z1] = -1.0; // behind the goal: integrate forward thrust
        for _ in 0..10 {
            i.update(&p, 0.3, &x, 0.1, &Tau::zeros(), &limits);
        }
        assert!(i.tau_x > 0.0);
        let before = i.tau_x;
        // Saturated forward: no more forward integration, but it may unwind.
        i.update(&p, 0.3, &x, 0.1, &Tau::new(limits.tau_x_max, 0.0), &limits);
        assert_eq!(i.tau_x, before);
        for _ in 0..100_000 {
            i.update(&p, 0.3, &x, 0.1, &Tau::zeros(), &limits);
        }
        assert!((i.tau_x - p.integral_limit).abs() < 1e-12, "clamped");
        // Far behind (a turn, a far MCC run): it holds still either way.
        let mut far = Integral::default();
        x[ix::Z1] = -1.01 * p.integral_range_m;
        assert_eq!(far.update(&p, 0.3, &x, 0.1, &Tau::zeros(), &limits), 0.0);
        x[ix::Z1] = 1.01 * p.integral_range_m;
        assert_eq!(
            i.update(&p, 0.3, &x, 0.1, &Tau::zeros(), &limits),
            p.integral_limit
        );
        x[ix::Z1] = f64::NAN;
        let before = i.tau_x;
        assert_eq!(i.update(&p, 0.3, &x, 0.1, &Tau::zeros(), &limits), before);
        assert_eq!(i.tau_x, before, "a NaN state leaves the integral alone");
    }
}
