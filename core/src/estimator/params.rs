//! The estimator's noise model and thresholds (`[estimator]` of the companion's file).

use serde::{Deserialize, Serialize};

use crate::config::{positive, ConfigError};

/// Measurement noise (standard deviations per sample), process noise (per square root of a
/// second) and the thresholds of [`super::Estimator`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorParams {
    /// Position per sample (m). GLOBAL_POSITION_INT at 10 Hz repeats each 5 Hz GPS fix
    /// dead-reckoned, so the per-sample figure is larger than the receiver's; the default
    /// covers a 0.7 m receiver (with a better one the filter is merely a little slow).
    pub position_noise_m: f64,
    /// Ground velocity per sample (m/s).
    pub velocity_noise_m_s: f64,
    /// Heading per sample (deg).
    pub heading_noise_deg: f64,
    /// Yaw rate per sample (deg/s).
    pub yaw_rate_noise_deg_s: f64,
    /// Unmodelled surge/sway acceleration (m/s^2 per sqrt s): waves, gusts faster than the
    /// force's random walk.
    pub accel_noise_m_s2: f64,
    /// Unmodelled yaw acceleration (deg/s^2 per sqrt s).
    pub yaw_accel_noise_deg_s2: f64,
    /// Random walk of the position and heading beyond the kinematics (m, deg per sqrt s).
    pub position_walk_m: f64,
    pub heading_walk_deg: f64,
    /// Random walk of the external force (N per sqrt s) and yaw moment (N m per sqrt s): how
    /// fast the wind and current may change.
    pub force_walk_n: f64,
    pub moment_walk_nm: f64,
    /// Prior standard deviation of the force (N) and moment (N m) at a start.
    pub force_prior_n: f64,
    pub moment_prior_nm: f64,
    /// The force estimate is used once its standard deviation is below this (N).
    pub converged_std_n: f64,
    /// Innovation gate (standard deviations).
    pub gate_sigma: f64,
    /// A measurement at most this much older than the filter is fused at the filter's time (s).
    pub max_lag_s: f64,
}

impl Default for EstimatorParams {
    fn default() -> Self {
        EstimatorParams {
            position_noise_m: 0.7,
            velocity_noise_m_s: 0.07,
            heading_noise_deg: 3.0,
            yaw_rate_noise_deg_s: 0.5,
            accel_noise_m_s2: 0.01,
            yaw_accel_noise_deg_s2: 0.5,
            position_walk_m: 0.01,
            heading_walk_deg: 0.05,
            force_walk_n: 0.2,
            moment_walk_nm: 0.5,
            force_prior_n: 30.0,
            moment_prior_nm: 30.0,
            converged_std_n: 1.5,
            gate_sigma: 5.0,
            max_lag_s: 0.2,
        }
    }
}

impl EstimatorParams {
    /// Every value must be positive; errors name `section.key`.
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        for (k, v) in [
            ("position_noise_m", self.position_noise_m),
            ("velocity_noise_m_s", self.velocity_noise_m_s),
            ("heading_noise_deg", self.heading_noise_deg),
            ("yaw_rate_noise_deg_s", self.yaw_rate_noise_deg_s),
            ("accel_noise_m_s2", self.accel_noise_m_s2),
            ("yaw_accel_noise_deg_s2", self.yaw_accel_noise_deg_s2),
            ("position_walk_m", self.position_walk_m),
            ("heading_walk_deg", self.heading_walk_deg),
            ("force_walk_n", self.force_walk_n),
            ("moment_walk_nm", self.moment_walk_nm),
            ("force_prior_n", self.force_prior_n),
            ("moment_prior_nm", self.moment_prior_nm),
            ("converged_std_n", self.converged_std_n),
            ("gate_sigma", self.gate_sigma),
            ("max_lag_s", self.max_lag_s),
        ] {
            positive(&format!("{section}.{k}"), v)?;
        }
        Ok(())
    }
}
