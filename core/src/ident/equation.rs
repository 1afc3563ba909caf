//! Least squares on the equation error of eq (7): each row of `nu_dot = a(nu) nu + b tau +
//! F_body / m` is linear in the parameters once the accelerations are known. Over each
//! sample step the mean acceleration is the forward difference of the velocities, the command
//! is the one held over the step and the other terms are taken at the step's midpoint; then
//! everything goes through the same Hann smoothing, so the smoothed equation holds as the raw
//! one does (the filter is linear and commutes with the difference).

use nalgebra::SVector;

use super::series::hann_smooth;
use super::{active, solve_normal, Estimate, FitConfig, FitError, Series, Theta, N_PARAMS};

/// Half-width of the smoothing window (s).
const SMOOTH_HALF_S: f64 = 1.0;

/// One regression row: regressors, left-hand side, which equation (0 u, 1 v, 2 r).
pub(crate) type Row = (SVector<f64, N_PARAMS>, f64, usize);

fn rows(s: &Series, cfg: &FitConfig) -> Vec<Row> {
    let n = s.len();
    let m = ((SMOOTH_HALF_S / s.dt).round() as usize).max(1);
    if n < 2 * m + 3 {
        return Vec::new();
    }
    let (m11, m22, m33) = cfg.masses;
    let c = if cfg.coriolis { 1.0 } else { 0.0 };
    // Per step i -> i + 1 (n - 1 of them).
    let steps = n - 1;
    let mid = |f: &dyn Fn(usize) -> f64| -> Vec<f64> {
        hann_smooth(
            &(0..steps)
                .map(|i| 0.5 * (f(i) + f(i + 1)))
                .collect::<Vec<_>>(),
            m,
        )
    };
    let held = |f: &dyn Fn(usize) -> f64| -> Vec<f64> {
        hann_smooth(&(0..steps).map(f).collect::<Vec<_>>(), m)
    };
    let diff = |j: usize| -> Vec<f64> {
        hann_smooth(
            &(0..steps)
                .map(|i| (s.nu[i + 1][j] - s.nu[i][j]) / s.dt)
                .collect::<Vec<_>>(),
            m,
        )
    };
    let nu = |i: usize, j: usize| s.nu[i][j];
    let (ud, vd, rd) = (diff(0), diff(1), diff(2));
    let us = mid(&|i| nu(i, 0));
    let vs = mid(&|i| nu(i, 1));
    let rs = mid(&|i| nu(i, 2));
    let vr = mid(&|i| nu(i, 1) * nu(i, 2));
    let ur = mid(&|i| nu(i, 0) * nu(i, 2));
    let uv = mid(&|i| nu(i, 0) * nu(i, 1));
    let tx = held(&|i| s.tau[i][0]);
    let ty = held(&|i| s.tau[i][1]);
    let cp = mid(&|i| s.psi[i].cos());
    let sp = mid(&|i| s.psi[i].sin());
    let mut out = Vec::with_capacity(3 * steps);
    for i in m..steps - m {
        let mut pu = SVector::<f64, N_PARAMS>::zeros();
        pu[0] = us[i];
        pu[5] = tx[i];
        pu[8] = cp[i] / m11;
        pu[9] = sp[i] / m11;
        out.push((pu, ud[i] - c * m22 / m11 * vr[i], 0));
        let mut pv = SVector::<f64, N_PARAMS>::zeros();
        pv[1] = vs[i];
        pv[2] = rs[i];
        pv[6] = ty[i];
        pv[8] = -sp[i] / m22;
        pv[9] = cp[i] / m22;
        out.push((pv, vd[i] + c * m11 / m22 * ur[i], 1));
        let mut pr = SVector::<f64, N_PARAMS>::zeros();
        pr[3] = vs[i];
        pr[4] = rs[i];
        pr[7] = ty[i];
        out.push((pr, rd[i] - c * (m11 - m22) / m33 * uv[i], 2));
    }
    out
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
/// all segments, weighted per row by the inverse residual variance of a first pass.
pub fn equation_error(segments: &[Series], cfg: &FitConfig) -> Result<Estimate, FitError> {
    let mut all = Vec::new();
    for s in segments {
        s.check()?;
        all.extend(rows(s, cfg));
    }
    let m = ((SMOOTH_HALF_S / segments.first().map_or(0.1, |s| s.dt)).round() as usize).max(1);
    weighted_least_squares(&all, cfg, 4 * m)
}

/// Two-pass least squares on `rows` (regressors, left-hand side, equation 0 u / 1 v / 2 r):
/// the second pass weights each equation by the inverse residual variance of the first. The
/// covariance is inflated by [`inflation`] over `max_lag` rows.
pub(crate) fn weighted_least_squares(
    all: &[Row],
    cfg: &FitConfig,
    max_lag: usize,
) -> Result<Estimate, FitError> {
    let act = active(cfg);
    if all.len() < 3 * 4 * act.len() {
        return Err(FitError::Series(super::SeriesError::TooShort {
            have: all.len() / 3,
            need: 4 * act.len(),
        }));
    }
    let mut w = [1.0; 3];
    let mut est = None;
    for _pass in 0..2 {
        let mut jtj = nalgebra::SMatrix::<f64, N_PARAMS, N_PARAMS>::zeros();
        let mut jty = SVector::<f64, N_PARAMS>::zeros();
        for (phi, y, k) in all {
            jtj += phi * phi.transpose() * w[*k];
            jty += phi * (*y * w[*k]);
        }
        let (theta, inv) = solve_normal(&jtj, &jty, &act)?;
        let mut res: [Vec<f64>; 3] = Default::default();
        for (phi, y, k) in all {
            res[*k].push(y - phi.dot(&theta));
        }
        let rms = res
            .clone()
            .map(|e| (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt());
        let chi2: f64 = (0..3)
            .map(|k| res[k].iter().map(|x| x * x).sum::<f64>() * w[k])
            .sum();
        let dof = (all.len() - act.len()).max(1) as f64;
        let inflate = (0..3).map(|k| inflation(&res[k], max_lag)).sum::<f64>() / 3.0;
        est = Some(Estimate {
            theta: Theta::from(theta),
            covariance: inv * (chi2 / dof * inflate),
            rms: (rms[0], rms[1], rms[2]),
            iterations: 0,
        });
        w = rms.map(|x| 1.0 / x.max(1e-9).powi(2));
    }
    est.ok_or_else(|| FitError::Singular("no pass".into()))
}
