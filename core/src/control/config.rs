//! Controller configuration: the `[vessel]`, `[lqr]`, `[mcc]`, `[limits]`, `[predictor]` and
//! `[disturbance]` sections shared by `holdfast simulate`, `holdfast run` and the benchmarks.

use serde::{Deserialize, Serialize};

use crate::config::{positive, ConfigError};
use crate::model::vessel::{Disturbance, VesselParams};

use super::lqr::LqrWeights;

/// MCC parameters of Section 4: time constant `T_V` of `c_v = -V/T_V` and the hysteresis
/// thresholds of Figure 4 (off below `z2_tol1`, on above `z2_tol2`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MccParams {
    pub t_v: f64,
    pub z2_tol1: f64,
    pub z2_tol2: f64,
}

impl MccParams {
    pub fn paper() -> Self {
        MccParams {
            t_v: 5.0,
            z2_tol1: 0.1,
            z2_tol2: 0.2,
        }
    }

    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        positive(&format!("{section}.t_v"), self.t_v)?;
        positive(&format!("{section}.z2_tol1"), self.z2_tol1)?;
        positive(&format!("{section}.z2_tol2"), self.z2_tol2)?;
        if self.z2_tol2 < self.z2_tol1 {
            return Err(ConfigError::invalid(
                format!("{section}.z2_tol2"),
                format!("must be >= z2_tol1 ({})", self.z2_tol1),
            ));
        }
        Ok(())
    }
}

/// Saturation of the command, in the units of `tau` (eq 8). The paper gives none; these
/// defaults reproduce its Figures 5-7 (see the README).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TauLimits {
    pub tau_x_max: f64,
    pub tau_x_min: f64,
    pub tau_y_max: f64,
}

impl Default for TauLimits {
    fn default() -> Self {
        TauLimits {
            tau_x_max: 1.0,
            tau_x_min: -1.0,
            tau_y_max: 1.0,
        }
    }
}

impl TauLimits {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        positive(&format!("{section}.tau_x_max"), self.tau_x_max)?;
        positive(&format!("{section}.tau_y_max"), self.tau_y_max)?;
        crate::config::finite(&format!("{section}.tau_x_min"), self.tau_x_min)?;
        if self.tau_x_min > 0.0 {
            return Err(ConfigError::invalid(
                format!("{section}.tau_x_min"),
                "must be <= 0 (0 means no reverse thrust)",
            ));
        }
        Ok(())
    }
}

/// Forward simulation settings of the `z2_inf` predictor (Section 3.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictorParams {
    /// Integration step, s.
    pub dt: f64,
    /// Hard cap on simulated time, s; past it the prediction is "did not converge".
    pub horizon: f64,
    /// Convergence tolerance on the regulated rates `|x5_dot|` before the linear tail is used.
    pub tol: f64,
}

impl Default for PredictorParams {
    fn default() -> Self {
        PredictorParams {
            dt: 0.5,
            horizon: 200.0,
            tol: 3e-3,
        }
    }
}

impl PredictorParams {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        positive(&format!("{section}.dt"), self.dt)?;
        positive(&format!("{section}.horizon"), self.horizon)?;
        positive(&format!("{section}.tol"), self.tol)?;
        if self.horizon < self.dt {
            return Err(ConfigError::invalid(
                format!("{section}.horizon"),
                "must be >= dt",
            ));
        }
        Ok(())
    }
}

/// Everything the DP controller needs. Missing optional sections take their defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    pub vessel: VesselParams,
    pub lqr: LqrWeights,
    pub mcc: MccParams,
    #[serde(default)]
    pub limits: TauLimits,
    #[serde(default)]
    pub predictor: PredictorParams,
    /// The known constant disturbance force the predictor includes (Section 3.4).
    #[serde(default)]
    pub disturbance: Disturbance,
}

impl ControllerConfig {
    pub fn paper() -> Self {
        ControllerConfig {
            vessel: VesselParams::paper(),
            lqr: LqrWeights::paper(),
            mcc: MccParams::paper(),
            limits: TauLimits::default(),
            predictor: PredictorParams::default(),
            disturbance: Disturbance::default(),
        }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.vessel.validate("vessel")?;
        self.lqr.validate("lqr")?;
        self.mcc.validate("mcc")?;
        self.limits.validate("limits")?;
        self.predictor.validate("predictor")?;
        self.disturbance.validate("disturbance")?;
        Ok(())
    }
}
