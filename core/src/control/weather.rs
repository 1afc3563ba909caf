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

use nalgebra::Vector2;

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
