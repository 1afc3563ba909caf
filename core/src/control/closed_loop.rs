//! The state-feedback closed loop of eq (15), `x_dot = f(x) + B sat(-K x) + d(x)`, with the
//! command saturation and a known constant disturbance force `d` (Section 3.4), and its
//! Jacobian for the forward sensitivity of the predictor. A constant `bias` is added to the
//! state feedback before the saturation: the feed-forward and integral action of
//! [`super::compensation`], so the predictor simulates the law that actually runs.

use nalgebra::{SMatrix, Vector2};

use crate::model::vessel::{ix, State, Tau, VesselParams};
use crate::model::Disturbance;

use super::config::TauLimits;
use super::lqr::Gain;

pub type Mat6 = SMatrix<f64, 6, 6>;

/// Box saturation of `tau`; also says which components are inside their limits (derivative 1).
#[inline]
pub fn saturate(limits: &TauLimits, tau: &Tau) -> (Tau, [bool; 2]) {
    let tx = tau[0].clamp(limits.tau_x_min, limits.tau_x_max);
    let ty = tau[1].clamp(-limits.tau_y_max, limits.tau_y_max);
    (
        Tau::new(tx, ty),
        [
            tau[0] > limits.tau_x_min && tau[0] < limits.tau_x_max,
            tau[1] > -limits.tau_y_max && tau[1] < limits.tau_y_max,
        ],
    )
}

/// The closed loop of eq (15) in goal coordinates.
#[derive(Debug, Clone, Copy)]
pub struct ClosedLoop {
    pub vessel: VesselParams,
    /// `K` of eq (14), 2x6 with a zero `z2` column.
    pub k: SMatrix<f64, 2, 6>,
    pub limits: TauLimits,
    /// The known force expressed in the goal frame (X along the goal heading).
    pub disturbance: Disturbance,
    /// Constant command added to `-K x` (feed-forward plus integral action), eq 8 units.
    pub bias: Tau,
}

impl ClosedLoop {
    pub fn new(
        vessel: VesselParams,
        gain: &Gain,
        limits: TauLimits,
        disturbance: Disturbance,
    ) -> Self {
        ClosedLoop {
            vessel,
            k: gain.k6(),
            limits,
            disturbance,
            bias: Tau::zeros(),
        }
    }

    /// `-K x` (eq 12) plus the bias.
    #[inline]
    pub fn tau_sf(&self, x: &State) -> Tau {
        self.bias - self.k * x
    }

    #[inline]
    fn body_force(&self, x: &State) -> Vector2<f64> {
        if self.disturbance.is_zero() {
            Vector2::zeros()
        } else {
            self.disturbance.body_force(x[ix::PSI])
        }
    }

    /// `x_dot` for an arbitrary command (used by the MCC for eq 20 and by plants).
    #[inline]
    pub fn x_dot_with(&self, x: &State, tau: &Tau) -> State {
        self.vessel.x_dot(x, tau, &self.body_force(x))
    }

    /// `f_cl(x)` of eq (15), saturated.
    #[inline]
    pub fn f_cl(&self, x: &State) -> State {
        let (tau, _) = saturate(&self.limits, &self.tau_sf(x));
        self.x_dot_with(x, &tau)
    }

    /// `f_cl(x)` and its Jacobian `d f_cl / dx` (saturated components contribute no feedback).
    #[inline]
    pub fn f_cl_jac(&self, x: &State) -> (State, Mat6) {
        let (tau, inside) = saturate(&self.limits, &self.tau_sf(x));
        let xd = self.x_dot_with(x, &tau);
        let mut j = self.vessel.jacobian(x);
        let b = [self.vessel.b1, self.vessel.b2, self.vessel.b3];
        for c in 0..6 {
            if inside[0] {
                j[(0, c)] -= b[0] * self.k[(0, c)];
            }
            if inside[1] {
                j[(1, c)] -= b[1] * self.k[(1, c)];
                j[(2, c)] -= b[2] * self.k[(1, c)];
            }
        }
        if !self.disturbance.is_zero() {
            // d/dpsi of the body-frame force: rotate by a further 90 degrees.
            let (s, c) = x[ix::PSI].sin_cos();
            let (fe, fn_) = (self.disturbance.force_east, self.disturbance.force_north);
            j[(0, ix::PSI)] += (-s * fe + c * fn_) / self.vessel.m11;
            j[(1, ix::PSI)] += (-c * fe - s * fn_) / self.vessel.m22;
        }
        (xd, j)
    }

    /// Whether the state-feedback command at `x` is inside the limits on both axes.
    #[inline]
    pub fn unsaturated(&self, x: &State) -> bool {
        let (_, inside) = saturate(&self.limits, &self.tau_sf(x));
        inside[0] && inside[1]
    }
}
