//! The dynamic-positioning law: state feedback (eq 12) plus the MCC (eq 18, 24) switched by the
//! hysteresis of Figure 4, saturated to the actuator limits.

use thiserror::Error;

use crate::model::vessel::{Disturbance, State, Tau};

use super::closed_loop::{saturate, ClosedLoop};
use super::config::{ControllerConfig, MccParams};
use super::lqr::{lqr_gain, Gain, LqrError};
use super::mcc::{mcc_directions, mcc_move, Hysteresis, MccMove};
use super::predictor::{PredictError, Predictor};

#[derive(Debug, Error, Clone, PartialEq)]
pub enum ControlError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Lqr(#[from] LqrError),
}

/// The predictor's RK4 step must resolve the fastest mode of the linearised closed loop
/// `A5 - B5 K5` (eq 11, 14): `|lambda| dt <= 1` keeps it accurate (RK4 is stable to 2.8). A
/// faster vessel or stiffer weights than the paper's need a smaller `predictor.dt`; without
/// this check the predictor would diverge and the MCC silently never run.
fn check_predictor_step(cfg: &ControllerConfig, gain: &Gain) -> Result<(), ControlError> {
    let a_cl = cfg.vessel.a5() - cfg.vessel.b5() * gain.k5;
    let fastest = a_cl
        .complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max);
    let dt = cfg.predictor.dt;
    if fastest * dt > 1.0 {
        return Err(crate::config::ConfigError::invalid(
            "predictor.dt",
            format!(
                "{dt} s is too long for this closed loop (fastest mode {fastest:.2} 1/s): use at most {:.3} s",
                1.0 / fastest
            ),
        )
        .into());
    }
    Ok(())
}

/// Why a step used the state-feedback law alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fallback {
    /// The predictor found the state outside the region of convergence (Section 3.3).
    NotConverging(PredictError),
    /// The state held NaN or infinity; the command is zero.
    NonFiniteState,
}

/// One controller step's output and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DpStep {
    /// The saturated command to apply: `sat(tau_SF + tau_MC)` (eq 18), saturated keeping the
    /// MCC's rate ([`super::mcc::saturate_keeping_rate`]).
    pub tau: Tau,
    /// `-K x` plus the bias of [`DpController::set_environment`].
    pub tau_sf: Tau,
    /// The MCC's part of the applied command, `tau - tau_SF` (zero when it is off or yields).
    pub tau_mc: Tau,
    pub z2_inf: Option<f64>,
    /// `V = z2_inf^2 / 2` (eq 19).
    pub lyapunov_v: Option<f64>,
    pub mcc_on: bool,
    pub fallback: Option<Fallback>,
}

/// The DP controller. Stateless apart from the MCC hysteresis.
#[derive(Debug, Clone)]
pub struct DpController {
    cfg: ControllerConfig,
    gain: Gain,
    goal_heading: f64,
    predictor: Predictor,
    hysteresis: Hysteresis,
}

impl DpController {
    /// Validate `cfg` and solve the LQR. The known disturbance of `cfg` is in the global frame
    /// (east, north); [`DpController::set_goal_heading`] rotates it into the goal frame.
    pub fn new(cfg: &ControllerConfig) -> Result<Self, ControlError> {
        cfg.validate()?;
        let gain = lqr_gain(&cfg.vessel, &cfg.lqr)?;
        check_predictor_step(cfg, &gain)?;
        let mut dp = DpController {
            cfg: *cfg,
            gain,
            goal_heading: 0.0,
            predictor: Predictor::new(
                ClosedLoop::new(cfg.vessel, &gain, cfg.limits, cfg.disturbance),
                cfg.predictor,
            ),
            hysteresis: Hysteresis::default(),
        };
        dp.set_goal_heading(0.0);
        Ok(dp)
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    pub fn gain(&self) -> &Gain {
        &self.gain
    }

    pub fn predictor(&self) -> &Predictor {
        &self.predictor
    }

    /// The goal's heading in the paper's global frame, rad: the known force is seen in the goal
    /// frame by the predictor.
    pub fn set_goal_heading(&mut self, psi_goal: f64) {
        self.goal_heading = psi_goal;
        self.predictor.cl.disturbance = self.cfg.disturbance.rotated(psi_goal);
    }

    /// The environment the law works in, from an estimate: the force (goal frame, N) the
    /// predictor includes (Section 3.4) and the constant command added to the state feedback
    /// (feed-forward and integral action, [`super::compensation`]). The configured known
    /// disturbance is replaced until the next [`DpController::set_goal_heading`].
    pub fn set_environment(&mut self, force_goal_frame: Disturbance, bias: Tau) {
        self.predictor.cl.disturbance = force_goal_frame;
        self.predictor.cl.bias = if bias.iter().all(|v| v.is_finite()) {
            bias
        } else {
            Tau::zeros()
        };
    }

    /// Replace the configuration (e.g. a parameter change in flight); re-solves the LQR. On
    /// error the controller is unchanged.
    pub fn reconfigure(&mut self, cfg: &ControllerConfig) -> Result<(), ControlError> {
        let mut next = DpController::new(cfg)?;
        next.hysteresis = self.hysteresis;
        next.set_goal_heading(self.goal_heading);
        *self = next;
        Ok(())
    }

    /// Forget the hysteresis state (a new engagement).
    pub fn reset(&mut self) {
        self.hysteresis = Hysteresis::default();
    }

    /// One control step at state `x` (eq 5, relative to the goal).
    pub fn step(&mut self, x: &State) -> DpStep {
        if !x.iter().all(|v| v.is_finite()) {
            return DpStep {
                tau: Tau::zeros(),
                tau_sf: Tau::zeros(),
                tau_mc: Tau::zeros(),
                z2_inf: None,
                lyapunov_v: None,
                mcc_on: false,
                fallback: Some(Fallback::NonFiniteState),
            };
        }
        let cl = &self.predictor.cl;
        let tau_sf = cl.tau_sf(x);
        let dirs = mcc_directions(cl, x);
        let limits = &self.cfg.limits;
        let (z2_inf, mv, fallback) = match self.predictor.predict_with_directional(x, &dirs) {
            Ok((p, g_dirs)) => {
                let m = &self.cfg.mcc;
                let mv = if self.hysteresis.update(p.z2_inf, m.z2_tol1, m.z2_tol2) {
                    // T_V shortened for large offsets (Section 4 allows a varying T_V).
                    let m = MccParams {
                        t_v: m.t_v_at(p.z2_inf),
                        ..*m
                    };
                    mcc_move(&self.predictor, x, p.z2_inf, &g_dirs, &m)
                } else {
                    MccMove::Yield
                };
                if mv == MccMove::Yield {
                    self.hysteresis.on = false;
                }
                (Some(p.z2_inf), mv, None)
            }
            Err(e) => {
                self.hysteresis.on = false;
                (None, MccMove::Yield, Some(Fallback::NotConverging(e)))
            }
        };
        let tau = mv.command(limits, &tau_sf);
        let tau_mc = if mv == MccMove::Yield {
            Tau::zeros()
        } else {
            tau - tau_sf
        };
        DpStep {
            tau,
            tau_sf,
            tau_mc,
            z2_inf,
            lyapunov_v: z2_inf.map(|z| 0.5 * z * z),
            mcc_on: self.hysteresis.on,
            fallback,
        }
    }

    /// Clamp to the box limits of [`super::config::TauLimits`].
    pub fn saturate(&self, tau: &Tau) -> Tau {
        saturate(&self.cfg.limits, tau).0
    }
}
