//! Least squares on the equation error of eq (7): each row of `nu_dot = a(nu) nu + b tau +
//! F_body / m` is linear in the parameters once the accelerations are known. Over each
//! sample step the mean acceleration is the forward difference of the velocities, the command
//! is the one held over the step and the other terms are taken at the step's midpoint; then
//! everything goes through the same Hann smoothing, so the smoothed equation holds as the raw
//! one does (the filter is linear and commutes with the difference).

use super::regress::{eq7_rows, fit_rows, Ops, Row};
use super::series::hann_smooth;
use super::{EquationFit, FitConfig, FitError, Series};

/// Half-width of the smoothing window (s).
const SMOOTH_HALF_S: f64 = 1.0;

fn rows(s: &Series, cfg: &FitConfig, inst: Option<&[nalgebra::Vector3<f64>]>) -> Vec<Row> {
    let n = s.len();
    let m = ((SMOOTH_HALF_S / s.dt).round() as usize).max(1);
    if n < 2 * m + 3 {
        return Vec::new();
    }
    // Per step i -> i + 1 (n - 1 of them).
    let steps = n - 1;
    let smooth = |g: &dyn Fn(usize) -> f64| hann_smooth(&(0..steps).map(g).collect::<Vec<_>>(), m);
    let ops = Ops {
        state: &|f| smooth(&|i| 0.5 * (f(i) + f(i + 1))),
        held: &|f| smooth(f),
        delta: &|f| smooth(&|i| (f(i + 1) - f(i)) / s.dt),
        keep: m..steps - m,
    };
    eq7_rows(s, cfg, inst, &ops)
}

/// Variance inflation for correlated residuals: `1 + 2 sum_{k=1..max_lag} rho_k` (the
/// autocorrelations, Bartlett-truncated), at least 1. The smoothing (equation error) and the
/// windows (output error) make neighbouring residuals far from independent; the covariance
/// `s^2 (J^T J)^-1` alone would be too small by this factor.
pub(crate) fn inflation(e: &[f64], max_lag: usize) -> f64 {
    let n = e.len();
    if n < 3 {
        return 1.0;
    }
    let mean = e.iter().sum::<f64>() / n as f64;
    let var: f64 = e.iter().map(|x| (x - mean).powi(2)).sum();
    if var <= 0.0 {
        return 1.0;
    }
    let mut f = 1.0;
    for k in 1..max_lag.min(n - 1) {
        let c: f64 = (0..n - k).map(|i| (e[i] - mean) * (e[i + k] - mean)).sum();
        f += 2.0 * (1.0 - k as f64 / max_lag as f64) * c / var;
    }
    f.max(1.0)
}

/// Least squares of eq (7) rows 1-3 on accelerations from smoothed differentiation over
/// all segments, weighted per equation by the inverse residual variance of the pass before,
/// and from it `cfg.iv_passes` instrumental-variable passes (the auxiliary model's sway).
pub fn equation_error(segments: &[Series], cfg: &FitConfig) -> Result<EquationFit, FitError> {
    let m = ((SMOOTH_HALF_S / segments.first().map_or(0.1, |s| s.dt)).round() as usize).max(1);
    fit_rows(segments, cfg, 4 * m, &|s, inst| rows(s, cfg, inst))
}
