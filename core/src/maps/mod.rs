//! The maps of the paper's Sections 3.3-3.4 as pure sweeps: grid in, one result per cell out,
//! deterministic and single-threaded (the CLI `holdfast maps` runs the cells in parallel).
//!
//! - [`roc`]: the region of convergence of the state-feedback law (Figure 2), projected on
//!   `(v, z2)`: per cell, how many of the sampled `(u, r, z1, psi)` converge within the horizon;
//! - [`contraction`]: where the contraction condition (16) holds with a constant metric, on the
//!   same cells;
//! - [`manifold`]: `z2_inf` over `(X, Y)` at rest for slices of `psi` (Figure 3).
//!
//! All sweeps use the closed loop of eq (15) with the configured saturation and known
//! disturbance (Section 3.4), as the controller's predictor does.

pub mod contraction;
pub mod manifold;
pub mod roc;

use serde::{Deserialize, Serialize};

use crate::config::{finite, ConfigError};

/// Most points one axis may have (a typo such as `n = 1e9` is refused, not attempted).
pub const MAX_POINTS: usize = 100_000;

/// `n` evenly spaced values from `min` to `max` inclusive (`n = 1`: just `min`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    pub min: f64,
    pub max: f64,
    pub n: usize,
}

impl Axis {
    pub const fn new(min: f64, max: f64, n: usize) -> Self {
        Axis { min, max, n }
    }

    /// A single value.
    pub const fn point(v: f64) -> Self {
        Axis {
            min: v,
            max: v,
            n: 1,
        }
    }

    pub fn validate(&self, key: &str) -> Result<(), ConfigError> {
        finite(&format!("{key}.min"), self.min)?;
        finite(&format!("{key}.max"), self.max)?;
        if self.n == 0 || self.n > MAX_POINTS {
            return Err(ConfigError::invalid(
                format!("{key}.n"),
                format!("must be 1 to {MAX_POINTS} points, got {}", self.n),
            ));
        }
        if self.max < self.min {
            return Err(ConfigError::invalid(
                format!("{key}.max"),
                format!("must be >= min ({}), got {}", self.min, self.max),
            ));
        }
        if self.n > 1 && self.max == self.min {
            return Err(ConfigError::invalid(
                format!("{key}.max"),
                format!("{} points need max > min", self.n),
            ));
        }
        Ok(())
    }

    pub fn value(&self, i: usize) -> f64 {
        if self.n <= 1 {
            self.min
        } else {
            self.min + (self.max - self.min) * i as f64 / (self.n - 1) as f64
        }
    }

    pub fn values(&self) -> Vec<f64> {
        (0..self.n).map(|i| self.value(i)).collect()
    }

    /// Half the spacing between values (the half-width of a cell in a plot), or 0.5 for one point.
    pub fn half_step(&self) -> f64 {
        if self.n <= 1 {
            0.5
        } else {
            0.5 * (self.max - self.min) / (self.n - 1) as f64
        }
    }
}
