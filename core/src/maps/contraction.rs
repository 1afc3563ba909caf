//! The contraction condition (16) on a grid (Section 3.3): with a constant metric `M` (the
//! Demidovich condition of the paper's reference \[9\]) the closed loop contracts at `x` when
//! `M J + J^T M < 0`, `J = d f_cl / dx`.
//!
//! The paper leaves `M` open. The obvious candidate, the Riccati solution `P5` of eq (14), is
//! only semi-definite for the paper's weights: `Q5` puts no weight on `v`, and with
//! `a23 = a32 = 0` nothing else depends on `v`, so `P5` (and `K5`) have a zero `v` row and
//! `A_cl^T P5 + P5 A_cl = -(Q5 + K5^T R K5)` is singular: (16) fails by a zero eigenvalue at the
//! goal itself. Here `M` is the Lyapunov metric of the linearised closed loop `A_cl = A5 - B5 K5`
//! (eq 11, 14): `A_cl^T M + M A_cl = -I`, positive definite because `A_cl` is Hurwitz, so (16)
//! holds at the goal and the map shows how far that certificate reaches. The condition is taken on the `x5` block of `J`: `z2` is unregulated (a zero eigenvalue, eq 17),
//! so no metric on all six states can contract, but `z2` still enters the `x5` block through
//! `z1_dot = u + z2 r` (eq 4), which is why the region depends on `z2` (Figure 2). The Jacobian is
//! the saturated one of [`ClosedLoop::f_cl_jac`] (a saturated axis gives no feedback).

use nalgebra::SymmetricEigen;

use crate::control::closed_loop::ClosedLoop;
use crate::control::lqr::lyapunov;
use crate::control::Gain;
use crate::model::vessel::{ix, Mat5, State, VesselParams};

use super::roc::state;

const X5: [usize; 5] = [ix::U, ix::V, ix::R, ix::Z1, ix::PSI];

/// The metric `M`: `A_cl^T M + M A_cl = -I` with `A_cl = A5 - B5 K5` (see the module
/// documentation), or `None` if `A_cl` has eigenvalues `l_i + l_j = 0` (not Hurwitz).
pub fn lyapunov_metric(vessel: &VesselParams, gain: &Gain) -> Option<Mat5> {
    let m = lyapunov(&(vessel.a5() - vessel.b5() * gain.k5), &-Mat5::identity())?;
    Some(0.5 * (m + m.transpose()))
}

/// The largest eigenvalue of `M J5 + J5^T M` at `x`: the condition (16) holds where it is < 0.
pub fn contraction_margin(cl: &ClosedLoop, metric: &Mat5, x: &State) -> f64 {
    let (_, j) = cl.f_cl_jac(x);
    let j5 = Mat5::from_fn(|a, b| j[(X5[a], X5[b])]);
    let s = metric * j5 + j5.transpose() * metric;
    let e = SymmetricEigen::new(0.5 * (s + s.transpose())).eigenvalues;
    if e.iter().all(|v| v.is_finite()) {
        e.max()
    } else {
        f64::INFINITY
    }
}

/// One `(v, z2)` cell: over the sampled `(u, r, z1, psi)`, how many satisfy (16).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContractionCell {
    pub v: f64,
    pub z2: f64,
    pub holds: usize,
    pub total: usize,
}

impl ContractionCell {
    pub fn fraction(&self) -> f64 {
        if self.total == 0 {
            0.0
        } else {
            self.holds as f64 / self.total as f64
        }
    }
}

pub fn contraction_cell(
    cl: &ClosedLoop,
    metric: &Mat5,
    v: f64,
    z2: f64,
    samples: &[[f64; 4]],
) -> ContractionCell {
    let holds = samples
        .iter()
        .filter(|s| contraction_margin(cl, metric, &state(v, z2, s)) < 0.0)
        .count();
    ContractionCell {
        v,
        z2,
        holds,
        total: samples.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{ControllerConfig, DpController};

    #[test]
    fn the_condition_holds_at_the_goal_and_fails_far_across_it() {
        let dp = DpController::new(&ControllerConfig::paper()).unwrap();
        let cl = dp.predictor().cl;
        let m = lyapunov_metric(&cl.vessel, dp.gain()).unwrap();
        let a = cl.vessel.a5() - cl.vessel.b5() * dp.gain().k5;
        let res = a.transpose() * m + m * a + Mat5::identity();
        assert!(res.amax() < 1e-9, "Lyapunov residual {}", res.amax());
        assert!(
            SymmetricEigen::new(m).eigenvalues.min() > 0.0,
            "M must be positive definite"
        );
        let at = |v: f64, z2: f64| contraction_margin(&cl, &m, &state(v, z2, &[0.0; 4]));
        assert!(
            (at(0.0, 0.0) + 1.0).abs() < 1e-9,
            "at the goal M J + J^T M = -I: {}",
            at(0.0, 0.0)
        );
        assert!(
            at(0.0, 100.0) > 0.0,
            "z1_dot = u + z2 r couples r into z1 at large z2"
        );
        assert!(
            gain_p5_is_singular(dp.gain()),
            "why P5 is not used: its v row is zero for the paper's weights"
        );
    }

    fn gain_p5_is_singular(g: &Gain) -> bool {
        SymmetricEigen::new(g.p5).eigenvalues.min().abs() < 1e-9
    }
}
