//! The manifold `z2_inf = 0` of Figure 3: `z2_inf` at rest (`u = v = r = 0`) over global
//! `(X, Y)` for slices of `psi`, goal at the origin heading 0 (X along the goal heading).
//!
//! **The trivial line.** At rest on the goal's axis with the goal heading, `(X, 0, 0)`, the state
//! feedback only surges back along X (`z2 = 0`, no sway or yaw is commanded), so `z2_inf = 0`
//! trivially: this is the line the manifold contains for any gains. The paper's caption calls it
//! `(0, Y, 0)`; taken literally in eq (3)'s frame that start has `z1 = psi = 0`, nothing for the
//! state feedback to do, and `z2_inf = Y` (the sideways start of issue 13), so the caption must
//! name the axes the other way round; [`TRIVIAL_LINE`] is `(X, 0, 0)` here.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::{finite, ConfigError};
use crate::control::Predictor;
use crate::model::frames::relative_state;
use crate::model::Pose;

use super::Axis;

/// The line `(X, Y, psi) = (t, 0, 0)` on which `z2_inf = 0` trivially (see the module doc):
/// `Y` and `psi` of its points.
pub const TRIVIAL_LINE: (f64, f64) = (0.0, 0.0);

/// The slices of Figure 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifoldGrid {
    /// Global X (east), m.
    pub x: Axis,
    /// Global Y (north), m.
    pub y: Axis,
    /// Headings of the slices, rad.
    pub psi: Vec<f64>,
}

impl Default for ManifoldGrid {
    /// 61 x 61 points over 30 m either way, slices at -120, -60, 0, 60, 120 and 180 deg.
    fn default() -> Self {
        ManifoldGrid {
            x: Axis::new(-30.0, 30.0, 61),
            y: Axis::new(-30.0, 30.0, 61),
            psi: [-120.0f64, -60.0, 0.0, 60.0, 120.0, 180.0]
                .iter()
                .map(|d| d.to_radians())
                .collect(),
        }
    }
}

impl ManifoldGrid {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        self.x.validate(&format!("{section}.x"))?;
        self.y.validate(&format!("{section}.y"))?;
        if self.psi.is_empty() || self.psi.len() > 64 {
            return Err(ConfigError::invalid(
                format!("{section}.psi"),
                format!("needs 1 to 64 slices, got {}", self.psi.len()),
            ));
        }
        for (i, p) in self.psi.iter().enumerate() {
            finite(&format!("{section}.psi[{i}]"), *p)?;
        }
        Ok(())
    }

    /// Every point `(psi, X, Y)`, slice by slice, `X` fastest.
    pub fn points(&self) -> Vec<(f64, f64, f64)> {
        let (xs, ys) = (self.x.values(), self.y.values());
        let mut out = Vec::with_capacity(self.psi.len() * xs.len() * ys.len());
        for &psi in &self.psi {
            for &y in &ys {
                for &x in &xs {
                    out.push((psi, x, y));
                }
            }
        }
        out
    }
}

/// `z2_inf` from rest at the global pose `(x, y, psi)` (goal: origin, heading 0), or `None`
/// where the state feedback does not converge.
pub fn z2_inf_at_rest(predictor: &Predictor, x: f64, y: f64, psi: f64) -> Option<f64> {
    let s = relative_state(
        &Pose::new(x, y, psi),
        &Vector3::zeros(),
        &Pose::new(0.0, 0.0, 0.0),
    );
    predictor.predict(&s).ok().map(|p| p.z2_inf)
}

/// A segment of a contour line, two `(X, Y)` points.
pub type Segment = [(f64, f64); 2];

/// The zero contour of `values` (row-major over `y` then `x`, `X` fastest, `None` where the
/// prediction failed) by marching squares with linear interpolation along the cell edges. Cells
/// with a missing corner are skipped; a saddle cell (four crossings) is split by its centre's
/// sign.
pub fn zero_contour(x: &Axis, y: &Axis, values: &[Option<f64>]) -> Vec<Segment> {
    let (xs, ys) = (x.values(), y.values());
    let mut out = Vec::new();
    if values.len() != xs.len() * ys.len() {
        return out;
    }
    let at = |i: usize, j: usize| values[j * xs.len() + i];
    for j in 0..ys.len().saturating_sub(1) {
        for i in 0..xs.len().saturating_sub(1) {
            let corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
            let Some(v) = corners
                .iter()
                .map(|&(a, b)| at(a, b))
                .collect::<Option<Vec<f64>>>()
            else {
                continue;
            };
            let p = |k: usize| (xs[corners[k].0], ys[corners[k].1]);
            let mut hits = Vec::with_capacity(4);
            for k in 0..4 {
                let (a, b) = (v[k], v[(k + 1) % 4]);
                if (a < 0.0) != (b < 0.0) {
                    let t = a / (a - b);
                    let (pa, pb) = (p(k), p((k + 1) % 4));
                    hits.push((pa.0 + t * (pb.0 - pa.0), pa.1 + t * (pb.1 - pa.1)));
                }
            }
            match hits.len() {
                2 => out.push([hits[0], hits[1]]),
                4 => {
                    // Edges 0-1, 1-2, 2-3, 3-0; the centre's sign decides which corners join.
                    let centre = v.iter().sum::<f64>() / 4.0;
                    if (centre < 0.0) == (v[0] < 0.0) {
                        out.push([hits[0], hits[1]]);
                        out.push([hits[2], hits[3]]);
                    } else {
                        out.push([hits[3], hits[0]]);
                        out.push([hits[1], hits[2]]);
                    }
                }
                _ => {}
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_contour_of_a_plane_is_its_zero_line() {
        let (x, y) = (Axis::new(-2.0, 2.0, 5), Axis::new(-2.0, 2.0, 5));
        let values: Vec<Option<f64>> = y
            .values()
            .iter()
            .flat_map(|&yy| {
                x.values()
                    .into_iter()
                    .map(move |xx| Some(xx - 0.5 * yy + 0.25))
            })
            .collect();
        let segs = zero_contour(&x, &y, &values);
        assert!(!segs.is_empty());
        for s in &segs {
            for (px, py) in s {
                assert!(
                    (px - 0.5 * py + 0.25).abs() < 1e-12,
                    "({px}, {py}) off the line"
                );
            }
        }
        // X = Y/2 - 1/4 runs from -1.25 to 0.75: 4 rows of cells plus 2 crossings of the
        // columns at X = -1 and X = 0.
        assert_eq!(segs.len(), 6, "one segment per cell the line crosses");
    }

    #[test]
    fn missing_corners_are_skipped() {
        let a = Axis::new(0.0, 1.0, 2);
        assert!(zero_contour(&a, &a, &[Some(-1.0), Some(1.0), None, Some(1.0)]).is_empty());
        assert!(
            zero_contour(&a, &a, &[Some(-1.0)]).is_empty(),
            "wrong length"
        );
    }
}
