//! Least squares on the equation error of eq (7) in integral form: over short windows the
//! change of `u`, `v`, `r` against the integrals of the right-hand side's regressors. No
//! differentiation: the measured velocities enter only through their end points and
//! integrals, so their noise is not amplified, and the lag of a smoothing filter does not
//! smear the fast yaw dynamics of a heavy hull (the differential form's bias on `a33`).

use super::regress::{eq7_rows, fit_rows, Ops, Row};
use super::{EquationFit, FitConfig, FitError, Series};

/// Window length (s); consecutive windows overlap by half.
const WINDOW_S: f64 = 1.0;

fn rows(s: &Series, cfg: &FitConfig, inst: Option<&[nalgebra::Vector3<f64>]>) -> Vec<Row> {
    let w = ((WINDOW_S / s.dt).round() as usize).max(2);
    let n = s.len();
    if n <= w {
        return Vec::new();
    }
    let dt = s.dt;
    let starts: Vec<usize> = (0..)
        .map(|k| k * (w / 2))
        .take_while(|i| i + w < n)
        .collect();
    let each = |g: &dyn Fn(usize) -> f64| starts.iter().map(|&i| g(i)).collect::<Vec<_>>();
    let ops = Ops {
        // Trapezoid over samples [i, i + w] of a sampled quantity.
        state: &|f| each(&|i| (0.5 * (f(i) + f(i + w)) + (i + 1..i + w).map(f).sum::<f64>()) * dt),
        // The command is held over each step: exact rectangle sum.
        held: &|f| each(&|i| (i..i + w).map(f).sum::<f64>() * dt),
        delta: &|f| each(&|i| f(i + w) - f(i)),
        keep: 0..starts.len(),
    };
    eq7_rows(s, cfg, inst, &ops)
}

/// Least squares of eq (7) rows 1-3 integrated over overlapping 1 s windows of all
/// segments, weighted per equation by the inverse residual variance of the pass before, and
/// from it `cfg.iv_passes` instrumental-variable passes (the auxiliary model's sway).
pub fn integral_equation_error(
    segments: &[Series],
    cfg: &FitConfig,
) -> Result<EquationFit, FitError> {
    // Half-overlapping windows: a row's residual shares its noise with its neighbours'.
    fit_rows(segments, cfg, 4, &|s, inst| rows(s, cfg, inst))
}
