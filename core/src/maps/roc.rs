//! The region of convergence of the state-feedback law, Figure 2: from each start `x` the
//! closed loop (15) is simulated (the predictor of Section 3.4, with saturation and the known
//! force) and counts as converged when `x5` settles and `z2` stops drifting within the horizon
//! (the paper: "all of the x5 states had converged to the origin within a small tolerance and
//! z2 converged to a constant value", 200 s). Projected on `(v, z2)`: the fraction over the
//! sampled `(u, r, z1, psi)`.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::control::Predictor;
use crate::model::vessel::State;

use super::Axis;

/// The grid of Figure 2: the plotted `(v, z2)` cells and the sampled `(u, r, z1, psi)` of each.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RocGrid {
    /// Sway velocity, m/s (plot x axis).
    pub v: Axis,
    /// Transverse offset, m (plot y axis).
    pub z2: Axis,
    /// Surge velocity, m/s.
    pub u: Axis,
    /// Yaw rate, rad/s.
    pub r: Axis,
    /// Longitudinal offset, m.
    pub z1: Axis,
    /// Heading error, rad.
    pub psi: Axis,
}

impl Default for RocGrid {
    /// 41 x 41 cells over `|v| <= 3` m/s, `|z2| <= 200` m, with 3 values each of
    /// `|u| <= 2` m/s, `|r| <= 0.5` rad/s, `|z1| <= 20` m and `psi` in -120, 0, 120 deg.
    fn default() -> Self {
        RocGrid {
            v: Axis::new(-3.0, 3.0, 41),
            z2: Axis::new(-200.0, 200.0, 41),
            u: Axis::new(-2.0, 2.0, 3),
            r: Axis::new(-0.5, 0.5, 3),
            z1: Axis::new(-20.0, 20.0, 3),
            psi: Axis::new(
                -2.0 * std::f64::consts::FRAC_PI_3,
                2.0 * std::f64::consts::FRAC_PI_3,
                3,
            ),
        }
    }
}

impl RocGrid {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        for (name, a) in self.axes() {
            a.validate(&format!("{section}.{name}"))?;
        }
        Ok(())
    }

    fn axes(&self) -> [(&'static str, &Axis); 6] {
        [
            ("v", &self.v),
            ("z2", &self.z2),
            ("u", &self.u),
            ("r", &self.r),
            ("z1", &self.z1),
            ("psi", &self.psi),
        ]
    }

    /// The `(v, z2)` cells, `z2` fastest (row-major with `v` as the row).
    pub fn cells(&self) -> Vec<(f64, f64)> {
        let z2 = self.z2.values();
        self.v
            .values()
            .into_iter()
            .flat_map(|v| z2.iter().map(move |&z| (v, z)))
            .collect()
    }

    /// The sampled `(u, r, z1, psi)` of every cell.
    pub fn samples(&self) -> Vec<[f64; 4]> {
        let mut out = Vec::with_capacity(self.samples_per_cell());
        for u in self.u.values() {
            for r in self.r.values() {
                for z1 in self.z1.values() {
                    for psi in self.psi.values() {
                        out.push([u, r, z1, psi]);
                    }
                }
            }
        }
        out
    }

    pub fn samples_per_cell(&self) -> usize {
        self.u.n * self.r.n * self.z1.n * self.psi.n
    }

    /// Closed-loop runs of the whole map.
    pub fn runs(&self) -> usize {
        self.v.n * self.z2.n * self.samples_per_cell()
    }
}

/// The state of eq (5) for a cell and a sample.
pub fn state(v: f64, z2: f64, s: &[f64; 4]) -> State {
    State::from([s[0], v, s[1], s[2], z2, s[3]])
}

/// One cell of the map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RocCell {
    pub v: f64,
    pub z2: f64,
    pub converged: usize,
    pub total: usize,
}

impl RocCell {
    pub fn fraction(&self) -> f64 {
        if self.total == 0 {
            0.0
        } else {
            self.converged as f64 / self.total as f64
        }
    }
}

/// Whether the closed loop from `x` converges within the predictor's horizon.
pub fn converges(predictor: &Predictor, x: &State) -> bool {
    predictor.predict(x).is_ok()
}

/// Count the converging samples of the cell `(v, z2)`.
pub fn roc_cell(predictor: &Predictor, v: f64, z2: f64, samples: &[[f64; 4]]) -> RocCell {
    let converged = samples
        .iter()
        .filter(|s| converges(predictor, &state(v, z2, s)))
        .count();
    RocCell {
        v,
        z2,
        converged,
        total: samples.len(),
    }
}
