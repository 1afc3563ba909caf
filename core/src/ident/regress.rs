//! Eq (7) rows 1-3 as linear regressions, written once for both equation-error forms (a form
//! is the linear operator it applies: [`Ops`]), and their weighted least squares with
//! instrumental variables.
//!
//! The measured sway velocity `v` is small against its noise (GPS velocity noise rotated into
//! the body), and a noisy regressor biases least squares towards zero in its own coefficient
//! (`a22`), with the noise-free `r`, correlated with `v` in every turn, taking over (`a23`).
//! The instrument of `v` is the auxiliary model's sway (Young's refined instrumental
//! variables): row 2 of eq (7) simulated alone with the previous estimate, a stable
//! first-order system driven by the measured command, `u` and `r`. It follows the true `v`
//! but carries none of its measurement noise, so the estimate is consistent whatever the
//! previous estimate was ([`instruments`]).

use std::ops::Range;

use nalgebra::{SMatrix, SVector, Vector3};

use super::equation::inflation;
use super::{
    active, disturbance_of, solve_normal, vessel_of, EquationFit, Estimate, FitConfig, FitError,
    Series, Theta, N_PARAMS,
};

type Phi = SVector<f64, N_PARAMS>;

/// One regression row: regressors `phi`, instruments `z` (`phi` with the auxiliary model's
/// velocities in place of the measured ones), left-hand side, which equation (0 u, 1 v, 2 r).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Row {
    pub phi: Phi,
    pub z: Phi,
    pub y: f64,
    pub eq: usize,
}

/// A per-sample quantity, by sample index.
pub(crate) type Signal<'a> = &'a dyn Fn(usize) -> f64;
/// A form's linear operator on a per-sample quantity: one value per row position.
pub(crate) type Op<'a> = &'a dyn Fn(Signal) -> Vec<f64>;

/// How a form turns a series into rows: `state` applies to the velocities, their products and
/// the heading terms, `held` to the command (held over each step), `delta` to the
/// velocities for the left-hand side; `keep` the row positions used.
pub(crate) struct Ops<'a> {
    pub state: Op<'a>,
    pub held: Op<'a>,
    pub delta: Op<'a>,
    pub keep: Range<usize>,
}

/// The regressors of eq (7) rows 1-3 for velocities `(u, v, r)`, commands `(tx, ty)` and the
/// heading terms `(cos psi, sin psi)` (the constant force in the global frame, rotated into
/// the body).
fn regressors(nu: [f64; 3], tx: f64, ty: f64, cp: f64, sp: f64, cfg: &FitConfig) -> [Phi; 3] {
    let (m11, m22, _) = cfg.masses;
    let [u, v, r] = nu;
    let mut pu = Phi::zeros();
    pu[0] = u;
    pu[5] = tx;
    pu[8] = cp / m11;
    pu[9] = sp / m11;
    let mut pv = Phi::zeros();
    pv[1] = v;
    pv[2] = r;
    pv[6] = ty;
    pv[8] = -sp / m22;
    pv[9] = cp / m22;
    let mut pr = Phi::zeros();
    pr[3] = v;
    pr[4] = r;
    pr[7] = ty;
    [pu, pv, pr]
}

/// The rows of `s` under `ops`; `inst` the auxiliary model's velocities per sample (`None`:
/// the instruments are the regressors, plain least squares).
pub(crate) fn eq7_rows(
    s: &Series,
    cfg: &FitConfig,
    inst: Option<&[Vector3<f64>]>,
    ops: &Ops,
) -> Vec<Row> {
    let (m11, m22, m33) = cfg.masses;
    let c = if cfg.coriolis { 1.0 } else { 0.0 };
    let nu = |j: usize| (ops.state)(&|k| s.nu[k][j]);
    let (u, v, r) = (nu(0), nu(1), nu(2));
    let vr = (ops.state)(&|k| s.nu[k][1] * s.nu[k][2]);
    let ur = (ops.state)(&|k| s.nu[k][0] * s.nu[k][2]);
    let uv = (ops.state)(&|k| s.nu[k][0] * s.nu[k][1]);
    let tx = (ops.held)(&|k| s.tau[k][0]);
    let ty = (ops.held)(&|k| s.tau[k][1]);
    let cp = (ops.state)(&|k| s.psi[k].cos());
    let sp = (ops.state)(&|k| s.psi[k].sin());
    let d: [Vec<f64>; 3] = [0, 1, 2].map(|j| (ops.delta)(&|k| s.nu[k][j]));
    let zi = inst.map(|x| [0, 1, 2].map(|j| (ops.state)(&|k| x[k][j])));
    let mut out = Vec::with_capacity(3 * ops.keep.len());
    for i in ops.keep.clone() {
        let phi = regressors([u[i], v[i], r[i]], tx[i], ty[i], cp[i], sp[i], cfg);
        let z = zi.as_ref().map_or(phi, |z| {
            regressors([z[0][i], z[1][i], z[2][i]], tx[i], ty[i], cp[i], sp[i], cfg)
        });
        let y = [
            d[0][i] - c * m22 / m11 * vr[i],
            d[1][i] + c * m11 / m22 * ur[i],
            d[2][i] - c * (m11 - m22) / m33 * uv[i],
        ];
        for eq in 0..3 {
            out.push(Row {
                phi: phi[eq],
                z: z[eq],
                y: y[eq],
                eq,
            });
        }
    }
    out
}

/// The instruments over `s`: the measured `u` and `r` (the surge speed is large against the
/// GPS velocity noise, the yaw rate is the gyro's), and for `v` the auxiliary model's sway,
/// row 2 of eq (7) with `theta` integrated alone (exactly, its input held over each step)
/// from the first measured sample, driven by the command and the measured `u` and `r`. A
/// sway coefficient that is not damping is taken as a weak damping so that it stays bounded.
/// (Instrumenting `u` and `r` too, with their rows simulated alike, made the tlog fit of
/// tests/identify_sitl.rs's hull 2 worse: a33 12.7 % off against 7.7 %.)
pub(crate) fn instruments(s: &Series, theta: &Theta, cfg: &FitConfig) -> Vec<Vector3<f64>> {
    let vessel = vessel_of(theta, cfg);
    let dist = disturbance_of(theta);
    let a = vessel.a22.min(-0.01);
    let phi = (a * s.dt).exp();
    let gain = (phi - 1.0) / a;
    let mut v = s.nu.first().map_or(0.0, |n| n[1]);
    let mut out = Vec::with_capacity(s.len());
    for i in 0..s.len() {
        let n = s.nu[i];
        out.push(Vector3::new(n[0], v, n[2]));
        // Row 2 of eq (7) without its a22 v term (integrated exactly through phi).
        let free = Vector3::new(n[0], 0.0, n[2]);
        let g = vessel.nu_dot(&free, &s.tau[i], &dist.body_force(s.psi[i]))[1];
        v = phi * v + gain * g;
        if !v.is_finite() {
            v = n[1];
        }
    }
    out
}

/// Rows of every segment, with the instruments of `theta` (or none).
pub(crate) type Build<'a> = &'a dyn Fn(&Series, Option<&[Vector3<f64>]>) -> Vec<Row>;

/// Weighted least squares on the rows `build` makes of `segments`, then `cfg.iv_passes`
/// instrumental-variable passes with the auxiliary model of the previous pass. Each pass
/// weights each equation by the inverse residual variance of the one before; the covariance,
/// `s^2 A^-1 (Z^T W Z) A^-T` with `A = Z^T W Phi`, is inflated by [`inflation`] over
/// `max_lag` rows.
pub(crate) fn fit_rows(
    segments: &[Series],
    cfg: &FitConfig,
    max_lag: usize,
    build: Build,
) -> Result<EquationFit, FitError> {
    let act = active(cfg);
    let mut all: Vec<Row> = Vec::new();
    for s in segments {
        s.check()?;
        all.extend(build(s, None));
    }
    if all.len() < 3 * 4 * act.len() {
        return Err(FitError::Series(super::SeriesError::TooShort {
            have: all.len() / 3,
            need: 4 * act.len(),
        }));
    }
    // Two passes: the second weighted by the first's residual variances.
    let first = solve_rows(&all, &act, &[1.0; 3], max_lag)?;
    let least_squares = solve_rows(&all, &act, &weights(&first), max_lag)?;
    let instrumental = (cfg.iv_passes > 0).then(|| {
        let mut est = least_squares.clone();
        for _ in 0..cfg.iv_passes {
            all.clear();
            for s in segments {
                all.extend(build(s, Some(&instruments(s, &est.theta, cfg))));
            }
            est = solve_rows(&all, &act, &weights(&est), max_lag)?;
        }
        Ok(est)
    });
    Ok(EquationFit {
        least_squares,
        instrumental,
    })
}

/// Per-equation weights: the inverse residual variances of `e`.
fn weights(e: &Estimate) -> [f64; 3] {
    [e.rms.0, e.rms.1, e.rms.2].map(|x| 1.0 / x.max(1e-9).powi(2))
}

/// One weighted (instrumental-variable) solve of `rows` on the `act` parameters.
fn solve_rows(
    rows: &[Row],
    act: &[usize],
    w: &[f64; 3],
    max_lag: usize,
) -> Result<Estimate, FitError> {
    let mut a = SMatrix::<f64, N_PARAMS, N_PARAMS>::zeros();
    let mut zz = SMatrix::<f64, N_PARAMS, N_PARAMS>::zeros();
    let mut b = Phi::zeros();
    for row in rows {
        let wk = w[row.eq];
        a += row.z * row.phi.transpose() * wk;
        zz += row.z * row.z.transpose() * wk;
        b += row.z * (row.y * wk);
    }
    let (theta, inv) = solve_normal(&a, &b, act)?;
    let mut res: [Vec<f64>; 3] = Default::default();
    for row in rows {
        res[row.eq].push(row.y - row.phi.dot(&theta));
    }
    let rms = res
        .clone()
        .map(|e| (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt());
    let chi2: f64 = (0..3)
        .map(|k| res[k].iter().map(|x| x * x).sum::<f64>() * w[k])
        .sum();
    let dof = (rows.len() - act.len()).max(1) as f64;
    let inflate = (0..3).map(|k| inflation(&res[k], max_lag)).sum::<f64>() / 3.0;
    Ok(Estimate {
        theta,
        covariance: inv * zz * inv.transpose() * (chi2 / dof * inflate),
        rms: (rms[0], rms[1], rms[2]),
        iterations: 0,
    })
}
