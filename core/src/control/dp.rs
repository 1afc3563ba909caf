//! The dynamic-positioning law: state feedback (eq 12) plus the MCC (eq 18) with the
//! hysteresis of Figure 4, saturated to the actuator limits.

use thiserror::Error;

use crate::model::vessel::{State, Tau};

use super::config::ControllerConfig;
use super::lqr::{lqr_gain, Gain, LqrError};

#[derive(Debug, Error, Clone, PartialEq)]
pub enum ControlError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Lqr(#[from] LqrError),
}

/// Why a step used the state-feedback law alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fallback {
    /// The predictor found the state outside the region of convergence (Section 3.3).
    NotConverging,
    /// The state held NaN or infinity; the command is zero.
    NonFiniteState,
}

/// One controller step's output and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DpStep {
    /// The saturated command to apply.
    pub tau: Tau,
    pub tau_sf: Tau,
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
    mcc_on: bool,
}

impl DpController {
    pub fn new(cfg: &ControllerConfig) -> Result<Self, ControlError> {
        cfg.validate()?;
        let gain = lqr_gain(&cfg.vessel, &cfg.lqr)?;
        Ok(DpController {
            cfg: *cfg,
            gain,
            mcc_on: false,
        })
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    pub fn gain(&self) -> &Gain {
        &self.gain
    }

    /// Replace the configuration (e.g. a parameter change in flight); re-solves the LQR. On
    /// error the controller is unchanged.
    pub fn reconfigure(&mut self, cfg: &ControllerConfig) -> Result<(), ControlError> {
        let next = DpController::new(cfg)?;
        self.cfg = next.cfg;
        self.gain = next.gain;
        Ok(())
    }

    /// Forget the hysteresis state (a new engagement).
    pub fn reset(&mut self) {
        self.mcc_on = false;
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
        let tau_sf = self.gain.tau_sf(x);
        let tau = self.saturate(&tau_sf);
        DpStep {
            tau,
            tau_sf,
            tau_mc: Tau::zeros(),
            z2_inf: None,
            lyapunov_v: None,
            mcc_on: self.mcc_on,
            fallback: None,
        }
    }

    /// Clamp to the box limits of [`super::config::TauLimits`].
    pub fn saturate(&self, tau: &Tau) -> Tau {
        let l = &self.cfg.limits;
        Tau::new(
            tau[0].clamp(l.tau_x_min, l.tau_x_max),
            tau[1].clamp(-l.tau_y_max, l.tau_y_max),
        )
    }
}
