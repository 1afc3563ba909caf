//! Weather-optimal positioning's use of the heading (Fossen & Strand 2001): with one stern
//! thruster the thrust that balances a steady force `F` points along the boat, so turning the
//! bow by `delta` turns the thrust by `delta` too and gives a force `|F| sin(delta)` across
//! `F` for free. The lateral trim uses that to hold the position across the force: a PD law on
//! the offset and velocity across the force asks for a lateral force, and the heading is trimmed
//! by the angle that gives it. Without it the position across a force from ahead (or astern)
//! is the MCC's alone, which closes it by turning away and back (eq 24): a metre-scale
//! manoeuvre for each gust or each degree the mean force is misjudged.
//!
//! The rotation is the same whether the thruster pushes ahead (bow into the force) or astern
//! (force from behind): turning the bow counter-clockwise by `delta` turns `-F`, the thrust,
//! counter-clockwise by `delta`.
//!
//! **Why the trim is slow.** The lean is made by the same `tau_y` that pushes the stern
//! sideways (`b2`, `b3` of eq 8 are tied): a turn by `delta` first moves the boat the wrong way,
//! by [`lean_sway_m_per_rad`] `delta` (1.8 m/rad on the paper's hull), while the lean's force
//! `|F| sin(delta)` needs tens of seconds to win against the sway damping. The lateral loop
//! therefore has a right-half-plane zero ([`lean_zero`], 0.058 1/s at 5 N, 0.13 1/s at 15 N)
//! and no gain brings its bandwidth beyond it: pole placement at `m22 y'' + d y' = F_lat` with a
//! 10 s time constant (`kp` 2.1 N/m) made issue 11's 5 N holds worse (mean p95 0.85 -> 1.08 m,
//! seeds 1-3; 0.81 -> 1.04 m, seeds 4-8), as did every `kp` tried from `m22 z^2` (0.7 N/m at 5 N)
//! to 3.3 N/m.

use nalgebra::Vector2;

use crate::model::vessel::VesselParams;

/// The sway (m, positive to the boat's left) that the heading loop's `tau_y` makes per radian of
/// counter-clockwise turn, once the turn is over: `int r dt = delta` takes `int tau_y dt =
/// -a33 delta / b3` (eq 8, r at rest before and after) and that gives `int v dt = -b2 / a22
/// int tau_y dt`; negative for a stern thruster (the stern is pushed out, the boat moves right).
/// Couplings `a23`, `a32` are neglected.
pub fn lean_sway_m_per_rad(v: &VesselParams) -> f64 {
    v.b2 * v.a33 / (v.a22 * v.b3)
}

/// The low-frequency right-half-plane zero (1/s) of the lateral trim's loop from the lean
/// `delta` to the position across a force of `force_n` N: `y(s)/delta(s) ~ |F| / (m22 s (s -
/// a22)) + L`, `L` = [`lean_sway_m_per_rad`], is zero at `s^2 - a22 s = |F| / (m22 |L|)`. The
/// trim's bandwidth must stay below it. `None` when `L` is not negative (no wrong-way sway) or
/// the inputs are not finite and positive.
pub fn lean_zero(v: &VesselParams, force_n: f64) -> Option<f64> {
    let l = lean_sway_m_per_rad(v);
    let c = force_n / (v.m22 * -l);
    let z = 0.5 * (v.a22 + (v.a22 * v.a22 + 4.0 * c).sqrt());
    (l < 0.0 && force_n > 0.0 && z.is_finite() && z > 0.0).then_some(z)
}

/// The lateral trim's gains (`trim_*` of [`super::heading::HeadingParams`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrimParams {
    /// Lateral force asked per metre of offset across the force (N/m); 0 = no trim.
    pub kp_n_m: f64,
    /// Per m/s of velocity across the force (N s/m).
    pub kd_n_s_m: f64,
    /// Per metre-second of offset across the force (N/(m s)).
    pub ki_n_ms: f64,
    /// Largest trim (deg).
    pub max_deg: f64,
}

/// The lateral trim's state: the integral of the offset across the force.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LateralTrim {
    /// `k_i int e dt`, N.
    integral_n: f64,
}

impl LateralTrim {
    /// The heading trim (rad, counter-clockwise) that turns the thrust balancing the mean force
    /// `force` (earth frame, N) enough to push the boat back across it: `offset` is the
    /// position minus the target, `velocity` the earth-frame velocity (m, m/s), `dt` the time
    /// since the last call (s). A PID law on the offset across the force asks for a lateral
    /// force; the integral (clamped to what `max_deg` can give, not wound up beyond it) takes
    /// out a steady side force the mean misses (a misjudged direction). Zero, and the integral
    /// forgotten, for a force weaker than `min_force`; zero for anything not finite.
    pub fn update(
        &mut self,
        p: &TrimParams,
        force: &Vector2<f64>,
        offset: &Vector2<f64>,
        velocity: &Vector2<f64>,
        min_force: f64,
        dt: f64,
    ) -> f64 {
        let f = force.norm();
        if !(f.is_finite() && f >= min_force && f > 0.0) {
            self.integral_n = 0.0;
            return 0.0;
        }
        // Left of the thrust direction -F: where a counter-clockwise turn pushes.
        let thrust = -force / f;
        let left = Vector2::new(-thrust[1], thrust[0]);
        let (e, v) = (offset.dot(&left), velocity.dot(&left));
        if !(e.is_finite() && v.is_finite()) {
            return 0.0;
        }
        let max = p.max_deg.to_radians();
        let reach = f * max.sin();
        if dt.is_finite() && dt > 0.0 {
            self.integral_n = (self.integral_n + p.ki_n_ms * e * dt.min(1.0)).clamp(-reach, reach);
        }
        let want = -(p.kp_n_m * e + p.kd_n_s_m * v + self.integral_n);
        let delta = (want / f).clamp(-1.0, 1.0).asin().clamp(-max, max);
        if delta.is_finite() {
            delta
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::closed_loop::ClosedLoop;
    use crate::control::config::ControllerConfig;
    use crate::control::lqr::lqr_gain;
    use crate::control::predictor::rk4;
    use crate::model::vessel::{ix, Disturbance, State};

    #[test]
    fn a_lean_made_by_the_heading_loop_first_moves_the_boat_the_wrong_way() {
        let cfg = ControllerConfig::paper();
        let gain = lqr_gain(&cfg.vessel, &cfg.lqr).unwrap();
        let cl = ClosedLoop::new(cfg.vessel, &gain, cfg.limits, Disturbance::default());
        // The goal heading turned 2 deg counter-clockwise: psi - goal = -2 deg, at rest.
        let delta = 2f64.to_radians();
        let mut x = State::zeros();
        x[ix::PSI] = -delta;
        let (dt, mut sway, mut worst) = (0.01, 0.0, 0.0f64);
        for _ in 0..12_000 {
            x = rk4(|x| cl.f_cl(x), &x, cl.f_cl(&x), dt);
            sway += x[ix::V] * dt;
            worst = worst.min(sway);
        }
        let want = lean_sway_m_per_rad(&cfg.vessel) * delta;
        assert!(x[ix::PSI].abs() < 1e-4, "the turn is over: {}", x[ix::PSI]);
        assert!(want < 0.0, "a stern thruster pushes the boat right: {want}");
        assert!((sway - want).abs() < 0.02 * want.abs(), "{sway} {want}");
        assert!(
            worst >= 1.05 * want,
            "no overshoot beyond it: {worst} {want}"
        );
    }

    #[test]
    fn the_lean_zero_grows_with_the_force_and_needs_the_wrong_way_sway() {
        let v = VesselParams::paper();
        let z5 = lean_zero(&v, 5.0).unwrap();
        let z15 = lean_zero(&v, 15.0).unwrap();
        assert!(z5 > 0.05 && z5 < 0.07 && z15 > 2.0 * z5, "{z5} {z15}");
        // At the zero, the lean's force and the wrong-way sway cancel.
        let l = lean_sway_m_per_rad(&v);
        let balance = 5.0 / (v.m22 * z5 * (z5 - v.a22)) + l;
        assert!(balance.abs() < 1e-9, "{balance}");
        assert_eq!(lean_zero(&v, 0.0), None);
        assert_eq!(lean_zero(&v, f64::NAN), None);
        assert_eq!(lean_zero(&VesselParams { b2: 0.0, ..v }, 5.0), None);
    }

    const P: TrimParams = TrimParams {
        kp_n_m: 2.0,
        kd_n_s_m: 10.0,
        ki_n_ms: 0.0,
        max_deg: 15.0,
    };

    fn lateral_trim(
        p: &TrimParams,
        force: &Vector2<f64>,
        offset: &Vector2<f64>,
        velocity: &Vector2<f64>,
        min_force: f64,
    ) -> f64 {
        LateralTrim::default().update(p, force, offset, velocity, min_force, 0.1)
    }

    #[test]
    fn the_trim_turns_the_thrust_towards_the_target() {
        // 5 N from the north (pushing south): bow north, thrust north. The boat is 0.5 m east
        // of the target: the thrust must lean west, the bow turns counter-clockwise.
        let f = Vector2::new(0.0, -5.0);
        let d = lateral_trim(&P, &f, &Vector2::new(0.5, 0.0), &Vector2::zeros(), 1.0);
        assert!((d - (1.0f64 / 5.0).asin()).abs() < 1e-12, "{d}");
        // Moving west towards it fast enough: no more lean.
        let v = Vector2::new(-0.1, 0.0);
        let d = lateral_trim(&P, &f, &Vector2::new(0.5, 0.0), &v, 1.0);
        assert!(d.abs() < 1e-12, "{d}");
        // Along the force: nothing to do across it.
        assert_eq!(
            lateral_trim(&P, &f, &Vector2::new(0.0, 3.0), &Vector2::zeros(), 1.0),
            0.0
        );
    }

    #[test]
    fn weak_or_bad_input_gives_no_trim_and_the_trim_is_bounded() {
        let off = Vector2::new(100.0, 0.0);
        let z = Vector2::zeros();
        assert_eq!(
            lateral_trim(&P, &Vector2::new(0.0, -0.5), &off, &z, 1.0),
            0.0
        );
        let nan = Vector2::new(f64::NAN, 1.0);
        assert_eq!(lateral_trim(&P, &nan, &off, &z, 1.0), 0.0);
        assert_eq!(
            lateral_trim(&P, &Vector2::new(0.0, -5.0), &nan, &z, 1.0),
            0.0
        );
        let d = lateral_trim(&P, &Vector2::new(0.0, -5.0), &off, &z, 1.0);
        assert!((d - 15f64.to_radians()).abs() < 1e-12, "{d}");
    }

    #[test]
    fn the_integral_takes_out_a_steady_offset_and_does_not_wind_up() {
        let p = TrimParams {
            kp_n_m: 0.0,
            kd_n_s_m: 0.0,
            ki_n_ms: 0.1,
            ..P
        };
        let f = Vector2::new(0.0, -5.0);
        let mut t = LateralTrim::default();
        let off = Vector2::new(0.2, 0.0);
        let first = t.update(&p, &f, &off, &Vector2::zeros(), 1.0, 0.1);
        let later = (0..100)
            .map(|_| t.update(&p, &f, &off, &Vector2::zeros(), 1.0, 0.1))
            .last()
            .unwrap();
        assert!(first > 0.0 && later > 10.0 * first, "{first} {later}");
        for _ in 0..100_000 {
            t.update(&p, &f, &off, &Vector2::zeros(), 1.0, 0.1);
        }
        let max = 15f64.to_radians();
        assert!((t.update(&p, &f, &off, &Vector2::zeros(), 1.0, 0.1) - max).abs() < 1e-9);
        // Back across: it unwinds at once (no integral beyond the reach).
        let back = Vector2::new(-0.2, 0.0);
        assert!(t.update(&p, &f, &back, &Vector2::zeros(), 1.0, 0.1) < max);
        // The force gone: forgotten.
        t.update(&p, &Vector2::zeros(), &off, &Vector2::zeros(), 1.0, 0.1);
        assert_eq!(t, LateralTrim::default());
    }
}
