//! Output error: the model of eq (1)-(2) simulated over windows from the measured `tau`, each
//! window starting at the measured (smoothed) state, against the measured body velocities;
//! Levenberg-Marquardt (Marquardt's diagonal scaling) with a forward-difference Jacobian.

use super::equation::inflation;
use super::series::savitzky_golay;
use super::weights::{SegmentWeights, Weights, Window};
use super::{
    active, disturbance_of, solve_normal, vessel_of, Covariance, Estimate, FitConfig, FitError,
    Series, Theta,
};
use crate::model::vessel::{State, VesselParams};
use crate::sim::rk4_plant;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// A window's simulation: `[east, north, psi, u, v, r]` at each of its samples, the first
/// being the measured start.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WindowSim {
    pub t: Vec<f64>,
    pub sim: Vec<[f64; 6]>,
}

/// The smoothed start state of `s` at sample `i`: `[east, north, psi, u, v, r]`.
fn start_state(s: &Series, i: usize, half: usize) -> [f64; 6] {
    let lo = i.saturating_sub(half);
    let hi = (i + half + 1).min(s.len());
    let pick = |f: &dyn Fn(usize) -> f64| {
        let x: Vec<f64> = (lo..hi).map(f).collect();
        savitzky_golay(&x, half).0[i - lo]
    };
    [
        pick(&|j| s.east[j]),
        pick(&|j| s.north[j]),
        pick(&|j| s.psi[j]),
        pick(&|j| s.nu[j][0]),
        pick(&|j| s.nu[j][1]),
        pick(&|j| s.nu[j][2]),
    ]
}

/// Simulate samples `[from, to)` of `s` from `x0` (RK4, one step per sample, `tau` held over
/// the step, the constant force rotated into the body at each stage); calls `each(i, x)` for
/// every sample after the first.
fn simulate(
    s: &Series,
    theta: &Theta,
    cfg: &FitConfig,
    from: usize,
    to: usize,
    x0: [f64; 6],
    mut each: impl FnMut(usize, &[f64; 6]),
) {
    let v = vessel_of(theta, cfg);
    let dist = disturbance_of(theta);
    let mut x = x0;
    for i in from..to.saturating_sub(1) {
        x = rk4_plant(&v, &dist, &x, &s.tau[i], s.dt);
        // A wild parameter set can blow up; cap it so the cost says "bad", not NaN.
        for x in &mut x[3..] {
            *x = if x.is_finite() {
                x.clamp(-50.0, 50.0)
            } else {
                50.0
            };
        }
        each(i + 1, &x);
    }
}

/// Half-width of the start-state smoothing (samples).
fn start_half(s: &Series) -> usize {
    ((0.5 / s.dt).round() as usize).max(1)
}

/// Simulate all of `s` from its (smoothed) first sample with the parameters `theta`.
pub fn simulate_window(s: &Series, theta: &Theta, cfg: &FitConfig) -> WindowSim {
    let mut out = WindowSim::default();
    if s.is_empty() {
        return out;
    }
    let x0 = start_state(s, 0, start_half(s));
    out.t.push(s.t[0]);
    out.sim.push(x0);
    simulate(s, theta, cfg, 0, s.len(), x0, |i, x| {
        out.t.push(s.t[i]);
        out.sim.push(*x);
    });
    out
}

/// A window ends where an error in its start state would have grown by this factor
/// ([`growth_rate`]): at speed the Coriolis and Munk terms of eq (7) make the sway and yaw of
/// the paper's kayak unstable (at 1.9 m/s the largest eigenvalue is +0.65 1/s, an error
/// doubling every second), and a simulation of 8 s or more from a start a few cm/s off then
/// diverges from the measurements whatever the parameters. The fit then prefers parameters
/// that damp the divergence: on 600 s drives of the coupled hull, 28-50 % off a11 and a22 with
/// the velocity noise of 0.05 m/s, 1-3 % without it (examples/identify_sweep.rs).
const MAX_GROWTH: f64 = 2.0;
/// The shortest window (s) the growth limit cuts.
const MIN_WINDOW_S: f64 = 2.0;

/// The windows `(segment, from, to, start state)` of `window_s` over the segments, each
/// shortened where a start-state error grows by [`MAX_GROWTH`] sooner under `v` (the initial
/// estimate: the windows stay fixed while the parameters move); a segment's last short piece
/// joins its last window.
fn windows(segments: &[Series], window_s: f64, v: &VesselParams) -> Vec<Window> {
    let mut w = Vec::new();
    let ln_max = MAX_GROWTH.ln();
    for (k, s) in segments.iter().enumerate() {
        let len = ((window_s / s.dt).round() as usize).max(10);
        let min_len = ((MIN_WINDOW_S / s.dt).round() as usize).clamp(10, len);
        let n = s.len();
        if n < len / 2 {
            continue;
        }
        let growth: Vec<f64> =
            s.nu.iter()
                .map(|nu| growth_rate(v, nu).max(0.0) * s.dt)
                .collect();
        let mut from = 0;
        while from < n {
            let mut to = (from + len).min(n);
            let mut rest = len / 2;
            let mut g = 0.0;
            for (i, gi) in growth.iter().enumerate().take(to).skip(from) {
                g += gi;
                if g > ln_max && i + 1 >= from + min_len {
                    (to, rest) = (i + 1, min_len / 2);
                    break;
                }
            }
            if n - to < rest {
                to = n;
            }
            w.push((k, from, to, start_state(s, from, start_half(s))));
            from = to;
        }
    }
    w
}

/// The largest real part of the eigenvalues of eq (7)'s Jacobian in `(u, v, r)` at `nu`
/// (1/s): how fast an error in the velocities grows (positive) or decays there.
fn growth_rate(v: &VesselParams, nu: &Vector3<f64>) -> f64 {
    let x = State::from([nu[0], nu[1], nu[2], 0.0, 0.0, 0.0]);
    let j: Matrix3<f64> = v.jacobian(&x).fixed_view::<3, 3>(0, 0).into_owned();
    j.complex_eigenvalues()
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Outputs compared per sample: `u, v, r` (the measured body velocities) and, with
/// `FitConfig::positions`, `east, north` (the measured positions).
fn outputs(cfg: &FitConfig) -> usize {
    if cfg.positions {
        5
    } else {
        3
    }
}

/// The start-state components fitted per window: `u0, v0, r0` and, with positions, `psi0`,
/// `east0`, `north0`.
const START: [usize; 6] = [3, 4, 5, 2, 0, 1];

/// A window's fitted start state and the sensitivities of its weighted residuals to the
/// start state (one row per residual) with the inverse of their normal matrix: what
/// [`projected_column`] needs.
struct WindowLin {
    x0: [f64; 6],
    g: Vec<Vector6<f64>>,
    a_inv: Matrix6<f64>,
}

/// The weighted residuals of samples `[from, to)` of `s` simulated from `x0`, appended to `e`.
fn window_residuals(
    s: &Series,
    theta: &Theta,
    cfg: &FitConfig,
    (from, to): (usize, usize),
    x0: [f64; 6],
    w: SegmentWeights<'_>,
    e: &mut Vec<f64>,
) {
    let positions = outputs(cfg) == 5;
    simulate(s, theta, cfg, from, to, x0, |i, x| {
        let w = w.at(i);
        for j in 0..3 {
            e.push((x[3 + j] - s.nu[i][j]) * w[j]);
        }
        if positions {
            e.push((x[0] - s.east[i]) * w[3]);
            e.push((x[1] - s.north[i]) * w[4]);
        }
    });
}

/// The weighted residuals of every window. Each window's start state is fitted too (one
/// Gauss-Newton step on `[u0, v0, r0]`, and `psi0, east0, north0` when positions are
/// compared, which the residuals are nearly linear in): the measured
/// start is noisy, and an error in it decays with the damping being fitted, which would bias
/// the damping (variable projection: the outer Jacobian sees the start states already
/// optimised). Fitting the start position also takes out the slow GPS error (wander) of each
/// window, so that the positions inform the fit with their white noise only.
/// With `lin`, each window's fitted start and sensitivities are kept for
/// [`projected_column`].
fn residuals(
    segments: &[Series],
    wins: &[Window],
    theta: &Theta,
    cfg: &FitConfig,
    w: &Weights,
    out: &mut Vec<f64>,
    mut lin: Option<&mut Vec<WindowLin>>,
) {
    out.clear();
    if let Some(l) = lin.as_deref_mut() {
        l.clear();
    }
    let k = outputs(cfg);
    let ns = if cfg.positions { 6 } else { 3 };
    let mut base = Vec::new();
    let mut sens: [Vec<f64>; 6] = Default::default();
    for (seg, from, to, x0) in wins {
        let s = &segments[*seg];
        let ws = w.of(*seg);
        let run = |x0: [f64; 6], e: &mut Vec<f64>| {
            e.clear();
            window_residuals(s, theta, cfg, (*from, *to), x0, ws, e);
        };
        run(*x0, &mut base);
        // The start position only shifts the simulated positions (nothing in eq (1)-(2)
        // depends on it): its sensitivities are the position weights themselves, not simulated.
        let h = 1e-4;
        let simulated = ns.min(4);
        for (j, e) in sens.iter_mut().enumerate().take(simulated) {
            let mut xp = *x0;
            xp[START[j]] += h;
            run(xp, e);
        }
        // On the stack: this runs for every window at every residual evaluation. Components
        // not fitted (ns = 3) keep a unit diagonal and a zero right-hand side.
        let mut a = Matrix6::<f64>::zeros();
        let mut b = Vector6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        let mut rows = Vec::new();
        for i in 0..base.len() {
            for j in 0..simulated {
                g[j] = (sens[j][i] - base[i]) / h;
            }
            for j in simulated..ns {
                // east0, north0 (states 0, 1) shift outputs 3, 4 (east, north).
                let out = 3 + START[j];
                g[j] = if i % k == out {
                    ws.at(from + 1 + i / k)[out]
                } else {
                    0.0
                };
            }
            a += g * g.transpose();
            b -= g * base[i];
            if lin.is_some() {
                rows.push(g);
            }
        }
        let ridge = 1e-9 * a.trace().max(1e-12);
        for j in 0..6 {
            a[(j, j)] += if j < ns { ridge } else { 1.0 };
        }
        let step = a
            .lu()
            .solve(&b)
            .filter(|d| d.iter().take(3).all(|x| x.is_finite() && x.abs() < 5.0))
            .filter(|d| d.iter().skip(3).all(|x| x.is_finite() && x.abs() < 50.0));
        let mut x = *x0;
        if let Some(d) = step {
            for j in 0..ns {
                x[START[j]] += d[j];
            }
            run(x, &mut base);
        }
        out.extend_from_slice(&base);
        if let Some(l) = lin.as_deref_mut() {
            l.push(WindowLin {
                x0: x,
                g: rows,
                a_inv: a.try_inverse().unwrap_or_else(Matrix6::zeros),
            });
        }
    }
}

/// The Jacobian column of the residuals `r` (at the parameters whose linearisation is `lin`)
/// for the parameters `theta_p`, a step `h` away in one of them: each window simulated from
/// its fitted start, its difference from `r` projected off the window's start-state
/// sensitivities. Kaufman's approximation of the variable-projection Jacobian: one
/// simulation per window instead of the start-state fit's five (and the same minimum, since
/// the residuals themselves are exact).
fn projected_column(
    segments: &[Series],
    wins: &[Window],
    theta_p: &Theta,
    cfg: &FitConfig,
    w: &Weights,
    (lin, r): (&[WindowLin], &[f64]),
    h: f64,
) -> Vec<f64> {
    let mut col = Vec::with_capacity(r.len());
    for ((seg, from, to, _), l) in wins.iter().zip(lin) {
        let start = col.len();
        window_residuals(
            &segments[*seg],
            theta_p,
            cfg,
            (*from, *to),
            l.x0,
            w.of(*seg),
            &mut col,
        );
        let d = &mut col[start..];
        for (c, r0) in d.iter_mut().zip(&r[start..]) {
            *c = (*c - r0) / h;
        }
        let gt: Vector6<f64> = d.iter().zip(&l.g).map(|(c, g)| g * *c).sum();
        let coef = l.a_inv * gt;
        for (c, g) in d.iter_mut().zip(&l.g) {
            *c -= g.dot(&coef);
        }
    }
    col
}

fn cost(r: &[f64]) -> f64 {
    r.iter().map(|x| x * x).sum()
}

/// Re-weighting rounds at most: each ends with Levenberg-Marquardt converged under its
/// weights; the next starts from there with every output weighted by its residual RMS.
const MAX_ROUNDS: usize = 8;
/// Rounds end once no output's weight changes by more than this fraction.
const WEIGHT_TOLERANCE: f64 = 0.05;

/// Levenberg-Marquardt from `init` on the output error over windows of `cfg.window_s`.
///
/// Each output is weighted by the inverse of its residual RMS, re-estimated at the solution
/// until the weights settle (`MAX_ROUNDS`, `WEIGHT_TOLERANCE`): the least squares of
/// outputs with unknown, different noise levels, which is their maximum likelihood. Weights
/// taken once at `init` are those of the initial model's errors, not of the noise: the yaw
/// rate (a gyro, far less noisy than the GPS velocity) then counted 50 times too little.
/// Weighted by its noise, it tells the sway through the Munk moment `(m11 - m22) u v` of
/// eq (7), and on the heavy hull of examples/identify_sweep.rs (guided drives, seeds 1-16,
/// 16 s windows) the spread of `a22` fell from 13.3 % to 3.9 %. The weights are per class
/// of samples (`ident::weights`): within 3 s of a command change, where the log's sampling
/// hides when the command changed, and the others; the yaw rate's residual RMS differs
/// between them by 10 times on the SITL. `iterations` counts all rounds together, within
/// `cfg.max_iterations`.
pub fn output_error(
    segments: &[Series],
    cfg: &FitConfig,
    init: &Estimate,
) -> Result<Estimate, FitError> {
    for s in segments {
        s.check()?;
    }
    let wins = windows(segments, cfg.window_s, &vessel_of(&init.theta, cfg));
    let act = active(cfg);
    let mut theta = init.theta;
    let k = outputs(cfg);
    let mut w = Weights::new(segments, &wins, k);
    let mut r = Vec::new();
    residuals(segments, &wins, &theta, cfg, &w, &mut r, None);
    if r.len() < k * 4 * act.len() {
        return Err(FitError::Series(super::SeriesError::TooShort {
            have: r.len() / k,
            need: 4 * act.len(),
        }));
    }
    w.w = w.reweighted(&r);
    let mut iterations = 0;
    let mut round = 0;
    let (jtj, r, c) = loop {
        round += 1;
        let (jtj, r, c) = levenberg_marquardt(
            &mut theta,
            &act,
            cfg.max_iterations,
            &mut iterations,
            |t: &Theta, out: &mut Vec<f64>, lin: &mut Vec<WindowLin>| {
                residuals(segments, &wins, t, cfg, &w, out, Some(lin))
            },
            |t: &Theta, lin: &[WindowLin], r: &[f64], h: f64| {
                projected_column(segments, &wins, t, cfg, &w, (lin, r), h)
            },
        )?;
        let next = w.reweighted(&r);
        let change = w.change(&next);
        if round >= MAX_ROUNDS || change < WEIGHT_TOLERANCE || iterations >= cfg.max_iterations {
            break (jtj, r, c);
        }
        w.w = next;
    };
    if theta.iter().any(|x| !x.is_finite()) {
        return Err(FitError::Diverged("non-finite parameters".into()));
    }
    // Covariance: residual variance (weighted, so ~1 per output) times (J^T J)^-1, inflated
    // for the residuals' correlation along each window.
    let (_, inv) = solve_normal(&jtj, &Theta::zeros(), &act)?;
    let dof = (r.len() - act.len()).max(1) as f64;
    let lags = segments
        .first()
        .map_or(50, |s| ((cfg.window_s / s.dt) as usize).max(2));
    let inflate = (0..k)
        .map(|j| {
            inflation(
                &r.iter().skip(j).step_by(k).copied().collect::<Vec<_>>(),
                lags,
            )
        })
        .sum::<f64>()
        / k as f64;
    let unweighted = |j: usize| w.unweighted_rms(&r, j);
    Ok(Estimate {
        theta,
        covariance: inv * (c / dof * inflate),
        rms: (unweighted(0), unweighted(1), unweighted(2)),
        iterations,
    })
}

/// Levenberg-Marquardt (Marquardt's diagonal scaling, forward-difference Jacobian) of the
/// residuals `eval` over the parameters `act` of `theta`, from `theta` until a step gains
/// less than 1e-7 of the cost or `iterations` reaches `max_iterations`; `column` gives a
/// Jacobian column from the linearisation `eval` left. Returns `J^T J` at the final
/// parameters (for the covariance), their residuals and cost.
fn levenberg_marquardt(
    theta: &mut Theta,
    act: &[usize],
    max_iterations: usize,
    iterations: &mut usize,
    eval: impl Fn(&Theta, &mut Vec<f64>, &mut Vec<WindowLin>),
    column: impl Fn(&Theta, &[WindowLin], &[f64], f64) -> Vec<f64>,
) -> Result<(Covariance, Vec<f64>, f64), FitError> {
    let (mut r, mut lin) = (Vec::new(), Vec::new());
    eval(theta, &mut r, &mut lin);
    let mut c = cost(&r);
    let mut lambda = 1e-3;
    let mut jac: Vec<Vec<f64>> = vec![Vec::new(); act.len()];
    let (mut rp, mut lin_p) = (Vec::new(), Vec::new());
    loop {
        for (col, &p) in act.iter().enumerate() {
            let h = 1e-6 * theta[p].abs().max(if p >= 8 { 1.0 } else { 1e-2 });
            let mut tp = *theta;
            tp[p] += h;
            jac[col] = column(&tp, &lin, &r, h);
        }
        let mut jtj = Covariance::zeros();
        let mut jtr = Theta::zeros();
        for (a, &pa) in act.iter().enumerate() {
            jtr[pa] = jac[a].iter().zip(&r).map(|(x, y)| x * y).sum();
            for (b, &pb) in act.iter().enumerate().skip(a) {
                let v: f64 = jac[a].iter().zip(&jac[b]).map(|(x, y)| x * y).sum();
                jtj[(pa, pb)] = v;
                jtj[(pb, pa)] = v;
            }
        }
        if *iterations >= max_iterations {
            return Ok((jtj, r, c));
        }
        *iterations += 1;
        let mut improved = false;
        for _ in 0..10 {
            let mut damped = jtj;
            for &p in act {
                damped[(p, p)] *= 1.0 + lambda;
            }
            let (step, _) = solve_normal(&damped, &(-jtr), act)?;
            let trial = *theta + step;
            eval(&trial, &mut rp, &mut lin_p);
            let ct = cost(&rp);
            if ct.is_finite() && ct < c {
                let rel = (c - ct) / c.max(1e-300);
                *theta = trial;
                std::mem::swap(&mut r, &mut rp);
                std::mem::swap(&mut lin, &mut lin_p);
                c = ct;
                lambda = (lambda / 3.0).max(1e-9);
                improved = rel > 1e-7;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            return Ok((jtj, r, c));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::vessel::Tau;

    /// The paper's kayak: stable at rest, course-unstable at speed (eq (7)'s Coriolis and
    /// Munk terms), as `a22 a33 < (m22 - m11) m11 / (m22 m33) u^2` says.
    #[test]
    fn the_growth_rate_turns_positive_at_speed() {
        let v = VesselParams::paper();
        assert!(growth_rate(&v, &Vector3::zeros()) < 0.0);
        let u_crit = (v.a22 * v.a33 * v.m22 * v.m33 / ((v.m22 - v.m11) * v.m11)).sqrt();
        assert!(growth_rate(&v, &Vector3::new(0.9 * u_crit, 0.0, 0.0)) < 0.0);
        assert!(growth_rate(&v, &Vector3::new(1.1 * u_crit, 0.0, 0.0)) > 0.0);
        let g = growth_rate(&v, &Vector3::new(1.9, 0.0, 0.0));
        assert!((g - 0.65).abs() < 0.05, "{g}");
    }

    /// Windows are `window_s` long at rest and cut (not below `MIN_WINDOW_S`) at speed; they
    /// cover the series without gaps.
    #[test]
    fn windows_are_cut_where_an_error_would_double() {
        let v = VesselParams::paper();
        let n = 600;
        let s = Series {
            dt: 0.1,
            t: (0..n).map(|i| i as f64 * 0.1).collect(),
            east: vec![0.0; n],
            north: vec![0.0; n],
            psi: vec![0.0; n],
            // 30 s at rest, then 30 s at 1.9 m/s.
            nu: (0..n)
                .map(|i| Vector3::new(if i < 300 { 0.0 } else { 1.9 }, 0.0, 0.0))
                .collect(),
            tau: vec![Tau::zeros(); n],
        };
        let w = windows(std::slice::from_ref(&s), 8.0, &v);
        assert!(w.iter().filter(|x| x.1 >= 300).count() >= 10, "{w:?}");
        let mut next = 0;
        for &(_, from, to, _) in &w {
            assert_eq!(from, next);
            next = to;
            let len = to - from;
            if to <= 300 {
                assert_eq!(len, 80, "{from}..{to}");
            } else if from >= 300 {
                // ln 2 / 0.65 = 1.07 s, raised to the 2 s minimum.
                assert!((20..30).contains(&len), "{from}..{to}");
            }
        }
        assert_eq!(next, n);
    }
}
