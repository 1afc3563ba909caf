//! Least squares on the equation error of eq (7) in integral form: over short windows the
//! change of `u`, `v`, `r` against the integrals of the right-hand side's regressors. No
//! differentiation: the measured velocities enter only through their end points and
//! integrals, so their noise is not amplified, and the lag of a smoothing filter does not
//! smear the fast yaw dynamics of a heavy hull (the differential form's bias on `a33`).

use nalgebra::SVector;

use super::equation::{weighted_least_squares, Row};
use super::{Estimate, FitConfig, FitError, Series, N_PARAMS};

/// Window length (s); consecutive windows overlap by half.
const WINDOW_S: f64 = 1.0;

fn rows(s: &Series, cfg: &FitConfig) -> Vec<Row> {
    let w = ((WINDOW_S / s.dt).round() as usize).max(2);
    let n = s.len();
    if n <= w {
        return Vec::new();
    }
    let (m11, m22, m33) = cfg.masses;
    let c = if cfg.coriolis { 1.0 } else { 0.0 };
    let dt = s.dt;
    // Trapezoid over samples [i, i + w] of a sampled quantity.
    let trap = |i: usize, f: &dyn Fn(usize) -> f64| -> f64 {
        let inner: f64 = (i + 1..i + w).map(f).sum();
        (0.5 * (f(i) + f(i + w)) + inner) * dt
    };
    // The command is held over each step: exact rectangle sum.
    let held = |i: usize, j: usize| -> f64 { (i..i + w).map(|k| s.tau[k][j]).sum::<f64>() * dt };
    let nu = |k: usize, j: usize| s.nu[k][j];
    let mut out = Vec::with_capacity(3 * (2 * n / w + 1));
    let mut i = 0;
    while i + w < n {
        let iu = trap(i, &|k| nu(k, 0));
        let iv = trap(i, &|k| nu(k, 1));
        let ir = trap(i, &|k| nu(k, 2));
        let ivr = trap(i, &|k| nu(k, 1) * nu(k, 2));
        let iur = trap(i, &|k| nu(k, 0) * nu(k, 2));
        let iuv = trap(i, &|k| nu(k, 0) * nu(k, 1));
        let ic = trap(i, &|k| s.psi[k].cos());
        let is = trap(i, &|k| s.psi[k].sin());
        let (itx, ity) = (held(i, 0), held(i, 1));
        let d = |j: usize| nu(i + w, j) - nu(i, j);

        let mut pu = SVector::<f64, N_PARAMS>::zeros();
        pu[0] = iu;
        pu[5] = itx;
        pu[8] = ic / m11;
        pu[9] = is / m11;
        out.push((pu, d(0) - c * m22 / m11 * ivr, 0));
        let mut pv = SVector::<f64, N_PARAMS>::zeros();
        pv[1] = iv;
        pv[2] = ir;
        pv[6] = ity;
        pv[8] = -is / m22;
        pv[9] = ic / m22;
        out.push((pv, d(1) + c * m11 / m22 * iur, 1));
        let mut pr = SVector::<f64, N_PARAMS>::zeros();
        pr[3] = iv;
        pr[4] = ir;
        pr[7] = ity;
        out.push((pr, d(2) - c * (m11 - m22) / m33 * iuv, 2));
        i += w / 2;
    }
    out
}

/// Least squares of eq (7) rows 1-3 integrated over overlapping 1 s windows of all
/// segments, weighted per equation by the inverse residual variance of a first pass.
pub fn integral_equation_error(segments: &[Series], cfg: &FitConfig) -> Result<Estimate, FitError> {
    let mut all = Vec::new();
    for s in segments {
        s.check()?;
        all.extend(rows(s, cfg));
    }
    // Half-overlapping windows: a row's residual shares its noise with its neighbours'.
    weighted_least_squares(&all, cfg, 4)
}
