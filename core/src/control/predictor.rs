//! The `z2_inf` predictor of Section 3.4: the final transverse offset `z2(t -> inf)` reached by
//! the state-feedback closed loop (15) from a state `x`, by forward simulation with the
//! saturation and the known disturbance, and its gradient `d z2_inf / dx` for the MCC (eq 20).
//!
//! The simulation is RK4 at a fixed step. It stops once the regulated rates have settled
//! (`|x5_dot|_inf < tol`, command unsaturated) and closes the remaining, linear part in closed
//! form (the *tail*): near the equilibrium `x5*` the closed loop is `d(x5 - x5*)/dt = M (x5 - x5*)`
//! with `M` the `x5` block of the closed-loop Jacobian, so `x5 - x5* = M^-1 x5_dot` and
//! `z2_inf = z2 + int e^T (x5 - x5*) dt = z2 - e^T M^-2 x5_dot`, where `e^T` is the `x5` row of
//! `d z2_dot / dx`. If the equilibrium drifts in `z2` (a known force across the goal heading,
//! which one thruster cannot hold) or the state leaves the region of convergence (Figure 2), the
//! result is [`PredictError::NotConverged`].
//!
//! The gradient is computed two ways that must agree:
//! - [`Predictor::gradient_fd`]: forward differences, one nominal and six perturbed runs, as in
//!   the paper, all run for the nominal number of steps with the nominal tail;
//! - [`Predictor::predict_with_gradient`]: forward sensitivity `S = dx(t)/dx(0)`, the variational
//!   equation `S_dot = J_cl(x) S` integrated by the same RK4 steps (so it is the exact derivative
//!   of the discrete map), then `d z2_inf/dx0 = (e_z2 - c^T J5) S(T)` with `c^T = e^T M^-2`.

use nalgebra::{SMatrix, SVector};
use thiserror::Error;

use crate::model::vessel::{ix, Mat5, State};

use super::closed_loop::{ClosedLoop, Mat6};
use super::config::PredictorParams;

type Row5 = SMatrix<f64, 1, 5>;
const X5: [usize; 5] = [ix::U, ix::V, ix::R, ix::Z1, ix::PSI];
/// A state this far from the goal (norm of x) is treated as diverged.
const DIVERGED: f64 = 1e4;

#[derive(Debug, Error, Clone, Copy, PartialEq)]
pub enum PredictError {
    /// `x5` did not settle (or `z2` kept drifting) within the horizon: the state is outside the
    /// region of convergence of the state-feedback law, or the known force cannot be held.
    #[error("z2_inf did not converge within {horizon} s (|x5_dot| = {residual:.3e})")]
    NotConverged { horizon: f64, residual: f64 },
    #[error("the closed loop diverged after {t:.1} s")]
    Diverged { t: f64 },
    #[error("non-finite state")]
    NonFinite,
}

/// A converged prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    pub z2_inf: f64,
    /// Simulated time before the tail, s.
    pub t_settle: f64,
    pub steps: usize,
    /// The tail's contribution `-e^T M^-2 x5_dot` at the stop, m.
    pub tail: f64,
}

/// The tail of a run: `z2_inf = z2 - c^T x5_dot(x)`.
#[derive(Debug, Clone, Copy)]
struct Tail {
    c: Row5,
}

impl Tail {
    fn value(&self, x: &State, xd: &State) -> f64 {
        x[ix::Z2] - self.c.dot(&x5_of(xd))
    }
}

fn x5_of(x: &State) -> Row5 {
    Row5::from_iterator(X5.iter().map(|&i| x[i]))
}

/// Forward simulation of the closed loop (15) to predict `z2_inf`.
#[derive(Debug, Clone, Copy)]
pub struct Predictor {
    pub cl: ClosedLoop,
    pub params: PredictorParams,
}

/// One RK4 step of `h` of `x_dot = f(x)` from `x`, with `k1 = f(x)` already known.
#[inline]
pub fn rk4(f: impl Fn(&State) -> State, x: &State, k1: State, h: f64) -> State {
    let k2 = f(&(x + k1 * (0.5 * h)));
    let k3 = f(&(x + k2 * (0.5 * h)));
    let k4 = f(&(x + k3 * h));
    x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}

impl Predictor {
    pub fn new(cl: ClosedLoop, params: PredictorParams) -> Self {
        Predictor { cl, params }
    }

    fn max_steps(&self) -> usize {
        (self.params.horizon / self.params.dt).ceil() as usize
    }

    /// One RK4 step from `x`, with `k1 = f_cl(x)` already known.
    #[inline]
    fn rk4(&self, x: &State, k1: State) -> State {
        rk4(|x| self.cl.f_cl(x), x, k1, self.params.dt)
    }

    /// One RK4 step of `x` and of the sensitivities `S = dx/dx0 * D` along the columns of
    /// some directions `D`: the variational equation `S_dot = J_cl(x) S` at the same stages.
    #[inline]
    fn rk4_sens<const C: usize>(
        &self,
        x: &State,
        (k1, j1): (State, Mat6),
        s: &SMatrix<f64, 6, C>,
    ) -> (State, SMatrix<f64, 6, C>) {
        let h = self.params.dt;
        let s1 = j1 * s;
        let (k2, j2) = self.cl.f_cl_jac(&(x + k1 * (0.5 * h)));
        let s2 = j2 * (s + s1 * (0.5 * h));
        let (k3, j3) = self.cl.f_cl_jac(&(x + k2 * (0.5 * h)));
        let s3 = j3 * (s + s2 * (0.5 * h));
        let (k4, j4) = self.cl.f_cl_jac(&(x + k3 * h));
        let s4 = j4 * (s + s3 * h);
        (
            x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0),
            s + (s1 + (s2 + s3) * 2.0 + s4) * (h / 6.0),
        )
    }

    /// Whether the regulated rates `x5_dot` have settled and the command is unsaturated at `x`.
    #[inline]
    fn settled(&self, x: &State, xd: &State) -> bool {
        x5_of(xd).amax() < self.params.tol && self.cl.unsaturated(x)
    }

    /// At a settled `x` (with `xd = f_cl(x)` and Jacobian `j`), the tail, or the drift of `z2`
    /// if the equilibrium is not fixed.
    fn try_tail(&self, xd: &State, j: &Mat6) -> Option<Result<Tail, f64>> {
        let x5d = x5_of(xd);
        let mut m = Mat5::zeros();
        let mut e = Row5::zeros();
        for (a, &ia) in X5.iter().enumerate() {
            e[a] = j[(ix::Z2, ia)];
            for (b, &ib) in X5.iter().enumerate() {
                m[(a, b)] = j[(ia, ib)];
            }
        }
        let m_inv = m.try_inverse()?;
        // The equilibrium drift of z2: z2_dot - e^T M^-1 x5_dot must vanish.
        let drift = xd[ix::Z2] - (e * m_inv * x5d.transpose())[0];
        if drift.abs() >= self.params.tol {
            return Some(Err(drift.abs()));
        }
        Some(Ok(Tail {
            c: e * m_inv * m_inv,
        }))
    }

    fn check_start(x0: &State) -> Result<(), PredictError> {
        if x0.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(PredictError::NonFinite)
        }
    }

    fn diverged(&self, x: &State, step: usize) -> Option<PredictError> {
        let n = x.amax();
        if !n.is_finite() || n > DIVERGED {
            Some(PredictError::Diverged {
                t: step as f64 * self.params.dt,
            })
        } else {
            None
        }
    }

    /// The one integration loop: RK4 of `x` and, for `C > 0`, of the sensitivities along the
    /// columns of `dirs`, until the stop of [`Predictor::settled`]. Returns the prediction, its
    /// tail and `(d z2_inf / dx0) dirs`. With `C = 0` no Jacobian is formed before the stop.
    fn integrate<const C: usize>(
        &self,
        x0: &State,
        dirs: &SMatrix<f64, 6, C>,
    ) -> Result<(Prediction, Tail, SMatrix<f64, 1, C>), PredictError> {
        Self::check_start(x0)?;
        let mut x = *x0;
        let mut s = *dirs;
        let mut residual = f64::INFINITY;
        for step in 0..=self.max_steps() {
            let (xd, jac) = if C == 0 {
                (self.cl.f_cl(&x), None)
            } else {
                let (xd, j) = self.cl.f_cl_jac(&x);
                (xd, Some(j))
            };
            let stop = if self.settled(&x, &xd) {
                let j = jac.unwrap_or_else(|| self.cl.f_cl_jac(&x).1);
                self.try_tail(&xd, &j).map(|r| r.map(|tail| (tail, j)))
            } else {
                None
            };
            match stop {
                Some(Ok((tail, j))) => {
                    let z2_inf = tail.value(&x, &xd);
                    // d z2_inf / dx(T) = e_z2 - c^T J5(x(T)).
                    let mut w = SMatrix::<f64, 1, 6>::zeros();
                    w[ix::Z2] = 1.0;
                    for (a, &ia) in X5.iter().enumerate() {
                        w -= j.row(ia) * tail.c[a];
                    }
                    let p = Prediction {
                        z2_inf,
                        t_settle: step as f64 * self.params.dt,
                        steps: step,
                        tail: z2_inf - x[ix::Z2],
                    };
                    return Ok((p, tail, w * s));
                }
                Some(Err(drift)) => residual = drift,
                None => residual = x5_of(&xd).amax(),
            }
            if step == self.max_steps() {
                break;
            }
            match jac {
                Some(j) => (x, s) = self.rk4_sens(&x, (xd, j), &s),
                None => x = self.rk4(&x, xd),
            }
            if let Some(e) = self.diverged(&x, step + 1) {
                return Err(e);
            }
        }
        Err(PredictError::NotConverged {
            horizon: self.params.horizon,
            residual,
        })
    }

    /// The nominal simulation without sensitivities: the prediction and its tail.
    fn run(&self, x0: &State) -> Result<(Prediction, Tail), PredictError> {
        self.integrate(x0, &SMatrix::<f64, 6, 0>::zeros())
            .map(|(p, tail, _)| (p, tail))
    }

    /// `z2_inf(x0)` (Section 3.4).
    pub fn predict(&self, x0: &State) -> Result<Prediction, PredictError> {
        self.run(x0).map(|(p, _)| p)
    }

    /// Run exactly `steps` RK4 steps and apply a given tail: the map whose derivative both
    /// gradient methods compute.
    fn run_fixed(&self, x0: &State, steps: usize, tail: &Tail) -> f64 {
        let mut x = *x0;
        for _ in 0..steps {
            x = self.rk4(&x, self.cl.f_cl(&x));
        }
        tail.value(&x, &self.cl.f_cl(&x))
    }

    /// `z2_inf` and `d z2_inf / dx` by forward differences with step `h` (the paper's seven
    /// simulations).
    pub fn gradient_fd(
        &self,
        x0: &State,
        h: f64,
    ) -> Result<(Prediction, SVector<f64, 6>), PredictError> {
        let (p, tail) = self.run(x0)?;
        let base = self.run_fixed(x0, p.steps, &tail);
        let mut g = SVector::<f64, 6>::zeros();
        for k in 0..6 {
            let mut xp = *x0;
            xp[k] += h;
            g[k] = (self.run_fixed(&xp, p.steps, &tail) - base) / h;
        }
        Ok((p, g))
    }

    /// `z2_inf` and `d z2_inf / dx` by forward sensitivity in one integration.
    pub fn predict_with_gradient(
        &self,
        x0: &State,
    ) -> Result<(Prediction, SVector<f64, 6>), PredictError> {
        let (p, g) = self.predict_with_directional(x0, &Mat6::identity())?;
        Ok((p, g.transpose()))
    }

    /// `z2_inf` and its directional derivatives `(d z2_inf / dx) D` along the columns of `D`,
    /// by forward sensitivity. The MCC needs only three directions (the two columns of `B` and
    /// `f_SF(x)`, eq 24), which halves the work of the full gradient.
    pub fn predict_with_directional<const C: usize>(
        &self,
        x0: &State,
        dirs: &SMatrix<f64, 6, C>,
    ) -> Result<(Prediction, SMatrix<f64, 1, C>), PredictError> {
        self.integrate(x0, dirs).map(|(p, _, g)| (p, g))
    }
}
