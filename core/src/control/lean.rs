//! The lean law: with a steady force along the goal heading the position across it is
//! controllable, and one LQR on all six states of eq (5) holds it (weather-optimal
//! positioning's use of the heading, Fossen & Strand 2001).
//!
//! With one stern thruster the thrust that balances a steady force `F` points along the boat:
//! turning the bow by `psi` turns the thrust too and gives a force `|F| sin(psi)` across `F` for
//! free. At that equilibrium (bow into the force, or its thrust reversed with the force from
//! astern) eq (7)-(8) linearised gain one entry, `v_dot += -f_a psi / m22` for the force `f_a`
//! along the goal, and `z2` of eq (5), which the paper's LQR cannot reach in still water (the
//! zero column of eq 14, the MCC's job), becomes controllable through the heading. The gain is
//! the discrete LQR of that six-state model at the control period: the lean and the heading
//! are traded by one cost (`Q6 = diag(Q5 over u, v, r, z1; q_z2; q_psi)`, `R` of eq 13).
//!
//! **Why it is slow.** The lean is made by the same `tau_y` that pushes the stern sideways
//! (`b2`, `b3` of eq 8 are tied): a turn by `psi` first moves the boat the wrong way, by
//! [`lean_sway_m_per_rad`] `psi` (1.8 m/rad on the paper's hull), while the lean's force needs
//! tens of seconds to win against the sway damping. The lateral loop therefore has a
//! right-half-plane zero ([`lean_zero`], 0.058 1/s at 5 N, 0.13 1/s at 15 N) whatever the
//! gain, and [`lateral_covariance`] says how well the best linear law holds against gusts:
//! `examples/lean_bound.rs` prints it.

use nalgebra::{SMatrix, SVector};

use crate::model::vessel::{ix, State, Tau, VesselParams};

use super::lqr::{LqrError, LqrWeights};

pub type Mat6 = SMatrix<f64, 6, 6>;
pub type Mat62 = SMatrix<f64, 6, 2>;
type Mat2 = SMatrix<f64, 2, 2>;

/// The sway (m, positive to the boat's left) that the heading loop's `tau_y` makes per radian of
/// counter-clockwise turn, once the turn is over: `int r dt = delta` takes `int tau_y dt =
/// -a33 delta / b3` (eq 8, r at rest before and after) and that gives `int v dt = -b2 / a22
/// int tau_y dt`; negative for a stern thruster (the stern is pushed out, the boat moves right).
/// Couplings `a23`, `a32` are neglected.
pub fn lean_sway_m_per_rad(v: &VesselParams) -> f64 {
    v.b2 * v.a33 / (v.a22 * v.b3)
}

/// The low-frequency right-half-plane zero (1/s) of the loop from the lean `delta` to the
/// position across a force of `force_n` N: `y(s)/delta(s) ~ |F| / (m22 s (s - a22)) + L`,
/// `L` = [`lean_sway_m_per_rad`], is zero at `s^2 - a22 s = |F| / (m22 |L|)`. The lateral
/// loop's bandwidth must stay below it. `None` when `L` is not negative (no wrong-way sway) or
/// the inputs are not finite and positive.
pub fn lean_zero(v: &VesselParams, force_n: f64) -> Option<f64> {
    let l = lean_sway_m_per_rad(v);
    let c = force_n / (v.m22 * -l);
    let z = 0.5 * (v.a22 + (v.a22 * v.a22 + 4.0 * c).sqrt());
    (l < 0.0 && force_n > 0.0 && z.is_finite() && z > 0.0).then_some(z)
}

/// `A6`, `B6` of eq (5)-(8) linearised at rest at the goal with the force `f_a` (N, along the
/// goal heading) acting, over `[u, v, r, z1, z2, psi]`: `A5`, `B5` of eq (11) with the `z2`
/// row (`z2_dot = v`) and the lean entry `v_dot += -f_a psi / m22`.
pub fn lean_model(v: &VesselParams, f_a: f64) -> (Mat6, Mat62) {
    // The states of x5 in x (eq 10 leaves out z2).
    const X5: [usize; 5] = [ix::U, ix::V, ix::R, ix::Z1, ix::PSI];
    let (a5, b5) = (v.a5(), v.b5());
    let mut a = Mat6::zeros();
    let mut b = Mat62::zeros();
    for (i, &xi) in X5.iter().enumerate() {
        for (j, &xj) in X5.iter().enumerate() {
            a[(xi, xj)] = a5[(i, j)];
        }
        b.set_row(xi, &b5.row(i));
    }
    a[(ix::Z2, ix::V)] = 1.0;
    a[(ix::V, ix::PSI)] = -f_a / v.m22;
    (a, b)
}

/// Zero-order-hold discretisation of `(a, b)` over `dt`: `exp([[A, B], [0, 0]] dt)`.
pub fn discretise(a: &Mat6, b: &Mat62, dt: f64) -> (Mat6, Mat62) {
    let mut m = SMatrix::<f64, 8, 8>::zeros();
    m.fixed_view_mut::<6, 6>(0, 0).copy_from(&(a * dt));
    m.fixed_view_mut::<6, 2>(0, 6).copy_from(&(b * dt));
    let e = m.exp();
    (
        e.fixed_view::<6, 6>(0, 0).into_owned(),
        e.fixed_view::<6, 2>(0, 6).into_owned(),
    )
}

/// The lean law's gain for one force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeanGain {
    /// `tau = -K x`, 2x6 over `[u, v, r, z1, z2, psi]`.
    pub k: SMatrix<f64, 2, 6>,
    /// The force along the goal it was solved for (N).
    pub f_a: f64,
    /// The control period it was solved for (s).
    pub dt: f64,
}

impl LeanGain {
    /// `-K x`, unsaturated.
    #[inline]
    pub fn tau(&self, x: &State) -> Tau {
        -(self.k * x)
    }
}

/// Weights of the lean law: `Q5` and `R` of eq 13 (`q` over u, v, r, z1 taken from it), plus
/// the weights of `z2` and of the heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeanWeights {
    pub lqr: LqrWeights,
    pub q_z2: f64,
    pub q_psi: f64,
}

impl LeanWeights {
    fn q6(&self) -> Mat6 {
        let q = &self.lqr.q;
        Mat6::from_diagonal(&SVector::from([
            q[0], q[1], q[2], q[3], self.q_z2, self.q_psi,
        ]))
    }
}

/// The discrete LQR of [`lean_model`] at period `dt`, cost `sum (x' Q6 x + tau' R tau) dt`,
/// by the structure-preserving doubling algorithm (Chu, Fan, Lin 2005) for the discrete
/// Riccati equation. Refused (not a gain that would not hold) when the force along the goal is
/// too weak to make `z2` controllable or the result fails its checks (finite, closed loop inside
/// the unit circle, small residual).
pub fn lean_gain(
    v: &VesselParams,
    w: &LeanWeights,
    f_a: f64,
    dt: f64,
) -> Result<LeanGain, LqrError> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(LqrError::NonFinite("dt"));
    }
    if !f_a.is_finite() {
        return Err(LqrError::NonFinite("force"));
    }
    if !(w.q_z2 > 0.0 && w.q_psi >= 0.0) {
        return Err(LqrError::QNotPositiveSemiDefinite);
    }
    let (ac, bc) = lean_model(v, f_a);
    let (a, b) = discretise(&ac, &bc, dt);
    let q = w.q6() * dt;
    let r = Mat2::from_diagonal(&SVector::from(w.lqr.r)) * dt;
    let r_inv = r.try_inverse().ok_or(LqrError::RNotPositiveDefinite)?;
    let (mut ak, mut gk, mut hk) = (a, b * r_inv * b.transpose(), q);
    let mut converged = false;
    for _ in 0..60 {
        let w_inv = (Mat6::identity() + gk * hk)
            .try_inverse()
            .ok_or(LqrError::NoConvergence)?;
        let a_next = ak * w_inv * ak;
        let g_next = gk + ak * w_inv * gk * ak.transpose();
        let h_next = hk + ak.transpose() * hk * w_inv * ak;
        let step = (h_next - hk).norm();
        (ak, gk, hk) = (a_next, g_next, h_next);
        if !hk.iter().all(|x| x.is_finite()) {
            return Err(LqrError::NonFinite("P"));
        }
        if step <= 1e-12 * hk.norm().max(1.0) {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(LqrError::NoConvergence);
    }
    let p = 0.5 * (hk + hk.transpose());
    let k = (r + b.transpose() * p * b)
        .try_inverse()
        .ok_or(LqrError::NoConvergence)?
        * b.transpose()
        * p
        * a;
    let residual = (a.transpose() * p * a - a.transpose() * p * b * k + q - p).norm();
    if residual > 1e-8 * p.norm().max(1.0) {
        return Err(LqrError::BadSolution(format!(
            "discrete Riccati residual {residual:e}"
        )));
    }
    let radius = (a - b * k)
        .complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max);
    if radius.is_nan() || radius >= 1.0 - 1e-9 {
        return Err(LqrError::BadSolution(format!(
            "A - B K not stable (spectral radius {radius})"
        )));
    }
    Ok(LeanGain { k, f_a, dt })
}

/// The stationary covariance of `[u, v, r, z1, z2, psi]` under the lean law `gain` when the
/// force has Gauss-Markov gusts of `gust_std_n` per axis with correlation time `gust_tc_s` (as
/// the SITL's `[environment]` has them), the state known exactly: the best the law can do.
/// `None` if the discrete Lyapunov iteration does not settle.
pub fn lateral_covariance(
    v: &VesselParams,
    gain: &LeanGain,
    gust_std_n: f64,
    gust_tc_s: f64,
) -> Option<Mat6> {
    let (ac, bc) = lean_model(v, gain.f_a);
    // Augmented with the two gust states, which push u and v through 1/m11, 1/m22.
    let mut m = SMatrix::<f64, 8, 8>::zeros();
    m.fixed_view_mut::<6, 6>(0, 0)
        .copy_from(&(ac - bc * gain.k));
    m[(ix::U, 6)] = 1.0 / v.m11;
    m[(ix::V, 7)] = 1.0 / v.m22;
    m[(6, 6)] = -1.0 / gust_tc_s;
    m[(7, 7)] = -1.0 / gust_tc_s;
    let phi = (m * gain.dt).exp();
    let mut w = SMatrix::<f64, 8, 8>::zeros();
    let q = gust_std_n * gust_std_n * (1.0 - (-2.0 * gain.dt / gust_tc_s).exp());
    w[(6, 6)] = q;
    w[(7, 7)] = q;
    // Doubling for S = Phi S Phi' + W.
    let (mut s, mut p) = (w, phi);
    for _ in 0..40 {
        s += p * s * p.transpose();
        p *= p;
        if p.norm() < 1e-14 {
            let c = s.fixed_view::<6, 6>(0, 0).into_owned();
            return c.iter().all(|x| x.is_finite()).then_some(c);
        }
    }
    None
}

/// The lean law's discrete closed loop on [`lean_model`], pushed by Gauss-Markov gusts held
/// over each step (as the SITL's are over its own): the Monte Carlo counterpart of
/// [`lateral_covariance`], for tests and `examples/lean_bound.rs`.
#[derive(Debug, Clone)]
pub struct GustedLoop {
    a: Mat6,
    b: Mat62,
    gain: LeanGain,
    /// Gust decay per step and innovation std (N).
    phi: f64,
    q: f64,
    push: [f64; 2],
    pub x: State,
    gust: [f64; 2],
}

impl GustedLoop {
    pub fn new(v: &VesselParams, gain: &LeanGain, gust_std_n: f64, gust_tc_s: f64) -> Self {
        let (a, b) = lean_model(v, gain.f_a);
        let (a, b) = discretise(&a, &b, gain.dt);
        let phi = (-gain.dt / gust_tc_s).exp();
        GustedLoop {
            a,
            b,
            gain: *gain,
            phi,
            q: gust_std_n * (1.0 - phi * phi).sqrt(),
            push: [gain.dt / v.m11, gain.dt / v.m22],
            x: State::zeros(),
            gust: [0.0; 2],
        }
    }

    /// One control step; `normal` draws standard normal numbers.
    pub fn step(&mut self, mut normal: impl FnMut() -> f64) -> &State {
        for g in &mut self.gust {
            *g = self.phi * *g + self.q * normal();
        }
        let mut f = State::zeros();
        f[ix::U] = self.gust[0] * self.push[0];
        f[ix::V] = self.gust[1] * self.push[1];
        self.x = self.a * self.x + self.b * self.gain.tau(&self.x) + f;
        &self.x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::closed_loop::ClosedLoop;
    use crate::control::config::ControllerConfig;
    use crate::control::lqr::lqr_gain;
    use crate::control::predictor::rk4;
    use crate::model::vessel::Disturbance;

    fn weights() -> LeanWeights {
        LeanWeights {
            lqr: LqrWeights::paper(),
            q_z2: 10.0,
            q_psi: 100.0,
        }
    }

    #[test]
    fn a_force_from_ahead_makes_the_lateral_offset_controllable_and_the_law_closes_it() {
        let v = VesselParams::paper();
        let g = lean_gain(&v, &weights(), -5.0, 0.1).unwrap();
        assert!(g.k[(1, ix::Z2)].abs() > 1e-3, "{}", g.k);
        // Simulated on the linear model: an offset of 1 m across decays, the heading comes back.
        let (a, b) = lean_model(&v, -5.0);
        let (a, b) = discretise(&a, &b, 0.1);
        let mut x = State::zeros();
        x[ix::Z2] = 1.0;
        let mut worst_psi: f64 = 0.0;
        for _ in 0..3000 {
            x = a * x + b * g.tau(&x);
            worst_psi = worst_psi.max(x[ix::PSI].abs());
        }
        assert!(x.norm() < 0.01, "after 300 s {x}");
        assert!(worst_psi > 0.01 && worst_psi < 0.5, "leans {worst_psi} rad");
    }

    #[test]
    fn no_force_along_the_goal_no_gain() {
        let v = VesselParams::paper();
        assert!(lean_gain(&v, &weights(), 0.0, 0.1).is_err());
        assert!(lean_gain(&v, &weights(), f64::NAN, 0.1).is_err());
        assert!(lean_gain(&v, &weights(), -5.0, 0.0).is_err());
        let none = LeanWeights {
            q_z2: 0.0,
            ..weights()
        };
        assert!(lean_gain(&v, &none, -5.0, 0.1).is_err());
    }

    #[test]
    fn extreme_forces_steps_and_hulls_give_a_stable_gain_or_an_error_never_a_panic() {
        let v = VesselParams::paper();
        let odd = VesselParams {
            a22: 0.0,
            b2: 1e-9,
            ..v
        };
        for hull in [v, odd] {
            for f_a in [-1e6, -50.0, -2.0, 2.0, 50.0, 1e6, f64::INFINITY] {
                for dt in [1e-3, 0.1, 10.0] {
                    if let Ok(g) = lean_gain(&hull, &weights(), f_a, dt) {
                        assert!(g.k.iter().all(|k| k.is_finite()), "{f_a} {dt}: {}", g.k);
                        let (a, b) = lean_model(&hull, f_a);
                        let (a, b) = discretise(&a, &b, dt);
                        let radius = (a - b * g.k)
                            .complex_eigenvalues()
                            .iter()
                            .map(|l| l.norm())
                            .fold(0.0, f64::max);
                        assert!(radius < 1.0, "{f_a} {dt}: spectral radius {radius}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_covariance_matches_a_monte_carlo_of_the_same_loop() {
        let v = VesselParams::paper();
        let g = lean_gain(&v, &weights(), -5.0, 0.1).unwrap();
        let c = lateral_covariance(&v, &g, 1.0, 5.0).unwrap();
        let mut rng = crate::sim::Noise(0x9e37_79b9_7f4a_7c15);
        let mut sim = GustedLoop::new(&v, &g, 1.0, 5.0);
        let (mut sum, mut n) = (0.0, 0.0);
        for i in 0..400_000 {
            let z2 = sim.step(|| rng.normal())[ix::Z2];
            if i > 5000 {
                sum += z2 * z2;
                n += 1.0;
            }
        }
        let mc = (sum / n).sqrt();
        let model = c[(ix::Z2, ix::Z2)].sqrt();
        assert!(
            (mc / model - 1.0).abs() < 0.15,
            "z2 std: Monte Carlo {mc}, covariance {model}"
        );
        // The right-half-plane zero bounds it: the lateral std is not below what a loop
        // with a bandwidth of the zero would leave of a 1 N gust.
        let z = lean_zero(&v, 5.0).unwrap();
        assert!(model > 0.1 && z < 0.1, "{model} {z}");
    }

    #[test]
    fn a_lean_made_by_the_heading_loop_first_moves_the_boat_the_wrong_way() {
        let cfg = ControllerConfig::paper();
        let gain = lqr_gain(&cfg.vessel, &cfg.lqr).unwrap();
        let cl = ClosedLoop::new(cfg.vessel, &gain, cfg.limits, Disturbance::default());
        // The goal heading turned 2 deg counter-clockwise: psi - goal = -2 deg, at rest.
        let delta = 2f64.to_radians();
        let mut x = State::zeros();
        x[ix::PSI] = -delta;
        let (dt, mut sway, mut worst) = (0.01, 0.0, 0.0f64);
        for _ in 0..12_000 {
            x = rk4(|x| cl.f_cl(x), &x, cl.f_cl(&x), dt);
            sway += x[ix::V] * dt;
            worst = worst.min(sway);
        }
        let want = lean_sway_m_per_rad(&cfg.vessel) * delta;
        assert!(x[ix::PSI].abs() < 1e-4, "the turn is over: {}", x[ix::PSI]);
        assert!(want < 0.0, "a stern thruster pushes the boat right: {want}");
        assert!((sway - want).abs() < 0.02 * want.abs(), "{sway} {want}");
        assert!(
            worst >= 1.05 * want,
            "no overshoot beyond it: {worst} {want}"
        );
    }

    #[test]
    fn the_lean_zero_grows_with_the_force_and_needs_the_wrong_way_sway() {
        let v = VesselParams::paper();
        let z5 = lean_zero(&v, 5.0).unwrap();
        let z15 = lean_zero(&v, 15.0).unwrap();
        assert!(z5 > 0.05 && z5 < 0.07 && z15 > 2.0 * z5, "{z5} {z15}");
        // At the zero, the lean's force and the wrong-way sway cancel.
        let l = lean_sway_m_per_rad(&v);
        let balance = 5.0 / (v.m22 * z5 * (z5 - v.a22)) + l;
        assert!(balance.abs() < 1e-9, "{balance}");
        assert_eq!(lean_zero(&v, 0.0), None);
        assert_eq!(lean_zero(&v, f64::NAN), None);
        assert_eq!(lean_zero(&VesselParams { b2: 0.0, ..v }, 5.0), None);
    }
}
