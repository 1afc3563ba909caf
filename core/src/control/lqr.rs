//! LQR state feedback of eq (10)-(14).
//!
//! Erratum: the Riccati equation printed under eq (14) reads `P5 B5 R^-1 B5 P5`, which is not
//! even dimensionally valid (`B5` is 5x2). The equation solved here is the standard one,
//! `A5^T P5 + P5 A5 - P5 B5 R^-1 B5^T P5 + Q5 = 0`.
//!
//! Method: the matrix sign function of the Hamiltonian (determinant-scaled Newton iteration)
//! gives the stable invariant subspace, one Newton-Kleinman step polishes `P`, and the result
//! is accepted only if it is finite, symmetric PSD, has a small relative residual and makes
//! `A - B K` Hurwitz. Before solving, PBH tests refuse an unstabilisable `(A, B)` and an `(A, Q)`
//! with an unobservable mode on the imaginary axis (the two cases where the Hamiltonian has
//! eigenvalues on the imaginary axis and no stabilising solution exists).

use nalgebra::{Complex, DMatrix, SMatrix, SVector, Schur, SymmetricEigen, SVD};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::config::{non_negative, positive, ConfigError};
use crate::model::vessel::{c6, Mat5 as M5, State, Tau, VesselParams};

type M52 = SMatrix<f64, 5, 2>;
type M2 = SMatrix<f64, 2, 2>;

/// Largest accepted relative residual, see [`relative_residual`].
pub const RESIDUAL_TOL: f64 = 1e-9;
const STATES: [&str; 5] = ["u", "v", "r", "z1", "psi"];

/// Diagonal weights of the cost (13): `q` over `[u, v, r, z1, psi]`, `r` over `[tau_x, tau_y]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LqrWeights {
    pub q: [f64; 5],
    pub r: [f64; 2],
}

impl LqrWeights {
    /// The paper's Section 5 weights: `Q5 = diag(1, 0, 1, 1, 10)`, `R = diag(10, 10)`.
    pub fn paper() -> Self {
        LqrWeights {
            q: [1.0, 0.0, 1.0, 1.0, 10.0],
            r: [10.0, 10.0],
        }
    }

    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        for (i, q) in self.q.iter().enumerate() {
            non_negative(&format!("{section}.q[{i}]"), *q)?;
        }
        for (i, r) in self.r.iter().enumerate() {
            positive(&format!("{section}.r[{i}]"), *r)?;
        }
        Ok(())
    }
}

#[derive(Debug, Error, Clone, PartialEq)]
/// Why [`care`] / [`lqr_gain`] gave no gain.
pub enum LqrError {
    /// `R` of the cost (13) is not symmetric positive definite.
    #[error("R must be symmetric positive definite")]
    RNotPositiveDefinite,
    /// `Q5` of the cost (13) is not symmetric positive semi-definite.
    #[error("Q must be symmetric positive semi-definite")]
    QNotPositiveSemiDefinite,
    /// NaN or infinity in the named matrix.
    #[error("non-finite (NaN or infinite) entry in {0}")]
    NonFinite(&'static str),
    /// A mode with `Re(lambda) >= 0` of `A5` is not reached by `B5` (eq 11), e.g. `b1 = 0`.
    #[error("(A5, B5) is not stabilisable: {0}")]
    NotStabilisable(String),
    /// A mode of `A5` on the imaginary axis is not seen by `Q5`, e.g. `q_z1 = 0`.
    #[error("(A5, Q5) is not detectable on the imaginary axis: {0}")]
    NotDetectable(String),
    /// The sign iteration met a (numerically) imaginary-axis Hamiltonian eigenvalue that the
    /// PBH tests did not catch.
    #[error("the Hamiltonian has eigenvalues on or near the imaginary axis: {0}")]
    ImaginaryAxis(String),
    /// An eigenvalue or SVD routine did not converge.
    #[error("Riccati solver did not converge")]
    NoConvergence,
    /// The computed `P` failed the final checks (residual, PSD, `A - B K` Hurwitz).
    #[error("Riccati solution rejected: {0}")]
    BadSolution(String),
}

/// The state-feedback gain of eq (12)/(14).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gain {
    /// `K5 = R^-1 B5^T P5`, 2x5 over `x5`.
    pub k5: SMatrix<f64, 2, 5>,
    /// The Riccati solution `P5`.
    pub p5: M5,
}

impl Gain {
    /// `K = K5 C6`, 2x6 over `x` with a zero `z2` column (eq 14).
    pub fn k6(&self) -> SMatrix<f64, 2, 6> {
        let mut k = SMatrix::<f64, 2, 6>::zeros();
        for i in 0..2 {
            for (j, col) in [0usize, 1, 2, 3, 5].iter().enumerate() {
                k[(i, *col)] = self.k5[(i, j)];
            }
        }
        k
    }

    /// `tau_SF = -K x` (eq 12), unsaturated.
    #[inline]
    pub fn tau_sf(&self, x: &State) -> Tau {
        -(self.k5 * c6(x))
    }
}

/// `||A^T P + P A - P B R^-1 B^T P + Q||_F` divided by the sum of the Frobenius norms of the
/// four terms (so 1e-16 is machine precision whatever the scaling). `R` must be invertible.
pub fn relative_residual(a: &M5, b: &M52, q: &M5, r: &M2, p: &M5) -> f64 {
    let g = b * r.try_inverse().unwrap_or(M2::from_element(f64::NAN)) * b.transpose();
    residual_g(a, &g, q, p)
}

fn residual_g(a: &M5, g: &M5, q: &M5, p: &M5) -> f64 {
    let (ap, pgp) = (a.transpose() * p, p * g * p);
    let res = (ap + ap.transpose() - pgp + q).norm();
    let scale = 2.0 * ap.norm() + pgp.norm() + q.norm();
    if scale == 0.0 {
        res
    } else {
        res / scale
    }
}

/// Solve the continuous algebraic Riccati equation under eq (14) (with the transpose restored)
/// for the stabilising `P`: `A^T P + P A - P B R^-1 B^T P + Q = 0`, `A - B R^-1 B^T P` Hurwitz.
pub fn care(a: &M5, b: &M52, q: &M5, r: &M2) -> Result<M5, LqrError> {
    let finite = [is_finite(a), is_finite(b), is_finite(q), is_finite(r)];
    if let Some(i) = finite.iter().position(|ok| !ok) {
        return Err(LqrError::NonFinite(["A", "B", "Q", "R"][i]));
    }
    if (r - r.transpose()).norm() > 1e-12 * r.norm() {
        return Err(LqrError::RNotPositiveDefinite);
    }
    let r_inv = r.cholesky().ok_or(LqrError::RNotPositiveDefinite)?;
    let r_inv = r_inv.inverse();
    if (q - q.transpose()).norm() > 1e-12 * q.norm() || min_eig(q)? < -1e-12 * q.norm() {
        return Err(LqrError::QNotPositiveSemiDefinite);
    }
    let tol = 1e-9 * (1.0 + a.norm());
    for &lam in eigenvalues(a)?.iter() {
        if lam.re >= -tol {
            if let Some(w) = pbh_null(a, &DMatrix::from_column_slice(5, 2, b.as_slice()), lam)? {
                return Err(LqrError::NotStabilisable(format!(
                    "the mode at lambda = {} (Re >= 0) of {w} has no input \
                     (PBH: rank [A5 - lambda I, B5] < 5)",
                    show(lam)
                )));
            }
        }
        if lam.re.abs() <= tol {
            if let Some(w) = pbh_null(
                &a.transpose(),
                &DMatrix::from_column_slice(5, 5, q.as_slice()),
                lam,
            )? {
                return Err(LqrError::NotDetectable(format!(
                    "the mode at lambda = {} of {w} has zero weight in Q5 \
                     (PBH: rank [A5 - lambda I; Q5] < 5), so no stabilising solution exists",
                    show(lam)
                )));
            }
        }
    }
    let g = b * r_inv * b.transpose();
    let p = newton_step(a, &g, q, &sign_solve(a, &g, q)?);
    verify(a, &g, q, &p)?;
    Ok(p)
}

fn is_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|x| x.is_finite())
}

/// An eigenvalue rounded to 4 decimals, e.g. `0` or `-0.1+0.3i`.
fn show(l: Complex<f64>) -> String {
    let r = |x: f64| (x * 1e4).round() / 1e4 + 0.0;
    match r(l.im) {
        0.0 => format!("{}", r(l.re)),
        im => format!("{}{im:+}i", r(l.re)),
    }
}

fn min_eig(m: &M5) -> Result<f64, LqrError> {
    let e = SymmetricEigen::try_new(*m, f64::EPSILON, 10_000).ok_or(LqrError::NoConvergence)?;
    Ok(e.eigenvalues.min())
}

fn eigenvalues(m: &M5) -> Result<SVector<Complex<f64>, 5>, LqrError> {
    Schur::try_new(*m, f64::EPSILON, 10_000)
        .map(|s| s.complex_eigenvalues())
        .ok_or(LqrError::NoConvergence)
}

/// PBH test: is `rank [M - lambda I, N] < 5`? Works on the real 10x(2(5+c)) form of the complex
/// matrix. Returns the states spanned by a left null vector, e.g. `"u, z1"`, if rank-deficient.
fn pbh_null(m: &M5, n: &DMatrix<f64>, lam: Complex<f64>) -> Result<Option<String>, LqrError> {
    let c = 5 + n.ncols();
    let mut y = DMatrix::<f64>::zeros(10, 2 * c);
    for i in 0..5 {
        for j in 0..c {
            let (re, im) = if j < 5 {
                let d = if i == j { lam } else { Complex::new(0.0, 0.0) };
                (m[(i, j)] - d.re, -d.im)
            } else {
                (n[(i, j - 5)], 0.0)
            };
            (y[(i, j)], y[(i + 5, j + c)], y[(i, j + c)], y[(i + 5, j)]) = (re, re, -im, im);
        }
    }
    let scale = 1.0 + y.norm();
    let svd = SVD::try_new(y, true, false, f64::EPSILON, 10_000).ok_or(LqrError::NoConvergence)?;
    if svd.singular_values[9] > 1e-9 * scale {
        return Ok(None);
    }
    let u = svd.u.ok_or(LqrError::NoConvergence)?;
    let w: Vec<&str> = (0..5)
        .filter(|&k| u[(k, 9)].hypot(u[(k + 5, 9)]) > 1e-6)
        .map(|k| STATES[k])
        .collect();
    Ok(Some(w.join(", ")))
}

/// Stabilising `P` from the sign of the Hamiltonian `H = [A, -G; -Q, -A^T]`, `G = B R^-1 B^T`:
/// `sign(H) + I` annihilates the stable subspace `[I; P]`, so
/// `[W12; W22 + I] P = -[W11 + I; W21]`, solved in the least-squares sense.
fn sign_solve(a: &M5, g: &M5, q: &M5) -> Result<M5, LqrError> {
    let h = [[*a, -g], [-q, -a.transpose()]];
    let mut z = SMatrix::<f64, 10, 10>::from_fn(|i, j| h[i / 5][j / 5][(i % 5, j % 5)]);
    let axis = |why: &str| Err(LqrError::ImaginaryAxis(why.to_string()));
    let mut prev = f64::INFINITY;
    for iter in 0.. {
        let lu = z.lu();
        let c = lu.determinant().abs().powf(-0.1);
        let c = if c.is_finite() && c > 0.0 { c } else { 1.0 };
        let Some(inv) = lu.try_inverse() else {
            return axis("singular sign iterate");
        };
        let next = (z * c + inv / c) * 0.5;
        let delta = (next - z).norm() / next.norm();
        z = next;
        if !delta.is_finite() {
            return axis("sign iteration diverged");
        }
        // Converged, or stagnating at rounding level (the Newton step polishes P after).
        if delta < 1e-13 || (delta < 1e-9 && delta >= prev) {
            break;
        }
        if iter == 100 {
            return axis("sign iteration did not converge");
        }
        prev = delta;
    }
    let w = |i: usize, j: usize| M5::from_fn(|r, c| z[(5 * i + r, 5 * j + c)]);
    let eye = M5::identity();
    let stack = |t: M5, b: M5| SMatrix::<f64, 10, 5>::from_fn(|i, j| [t, b][i / 5][(i % 5, j)]);
    let svd = SVD::try_new(
        stack(w(0, 1), w(1, 1) + eye),
        true,
        true,
        f64::EPSILON,
        10_000,
    )
    .ok_or(LqrError::NoConvergence)?;
    if svd.singular_values.min() <= 1e-12 * svd.singular_values.max() {
        return axis("the stable invariant subspace is not of the form [I; P]");
    }
    let rhs = -stack(w(0, 0) + eye, w(1, 0));
    let p = svd.solve(&rhs, 0.0).map_err(|_| LqrError::NoConvergence)?;
    Ok((p + p.transpose()) * 0.5)
}

/// One Newton-Kleinman step from `p`: solve the Lyapunov equation
/// `Ac^T X + X Ac = -(Q + P G P)`, `Ac = A - G P`. Keeps `p` if the step does not lower the
/// residual.
fn newton_step(a: &M5, g: &M5, q: &M5, p: &M5) -> M5 {
    match lyapunov(&(a - g * p), &-(q + p * g * p)) {
        Some(x) if residual_g(a, g, q, &x) < residual_g(a, g, q, p) => (x + x.transpose()) * 0.5,
        _ => *p,
    }
}

/// The `X` of the Lyapunov equation `A^T X + X A = C` through its 25x25 Kronecker form
/// (column-major `vec`: `(I (x) A^T + A^T (x) I) vec(X) = vec(C)`), not symmetrised; `None`
/// if `A` has eigenvalues with `l_i + l_j = 0`.
pub fn lyapunov(a: &M5, c: &M5) -> Option<M5> {
    let mut l = SMatrix::<f64, 25, 25>::zeros();
    for i in 0..5 {
        for j in 0..5 {
            for k in 0..5 {
                l[(i + 5 * j, k + 5 * j)] += a[(k, i)];
                l[(i + 5 * j, i + 5 * k)] += a[(k, j)];
            }
        }
    }
    l.lu()
        .solve(&SVector::<f64, 25>::from_column_slice(c.as_slice()))
        .map(|x| M5::from_column_slice(x.as_slice()))
}

/// Accept `p` only if finite, PSD, with relative residual below [`RESIDUAL_TOL`], and with
/// `A - G P` Hurwitz (the stabilising solution).
fn verify(a: &M5, g: &M5, q: &M5, p: &M5) -> Result<(), LqrError> {
    let bad = |s: String| Err(LqrError::BadSolution(s));
    if !is_finite(p) {
        return bad("non-finite P".into());
    }
    let p_min = min_eig(p)?;
    if p_min < -1e-9 * p.norm() {
        return bad(format!(
            "P is not positive semi-definite (eigenvalue {p_min:e})"
        ));
    }
    let res = residual_g(a, g, q, p);
    if res.is_nan() || res >= RESIDUAL_TOL {
        return bad(format!("relative residual {res:e} >= {RESIDUAL_TOL:e}"));
    }
    let re_max = eigenvalues(&(a - g * p))?
        .iter()
        .map(|l| l.re)
        .fold(f64::MIN, f64::max);
    if re_max.is_nan() || re_max >= 0.0 {
        return bad(format!(
            "A - B K is not Hurwitz (max Re eigenvalue {re_max:e})"
        ));
    }
    Ok(())
}

/// The LQR gain for `vessel` with `weights`: `K5 = R^-1 B5^T P5` (eq 14) with `P5` from
/// [`care`] on `A5`, `B5` of eq (11) and `Q5`, `R` of the cost (13).
pub fn lqr_gain(vessel: &VesselParams, weights: &LqrWeights) -> Result<Gain, LqrError> {
    let q = M5::from_diagonal(&SVector::from(weights.q));
    let r = M2::from_diagonal(&SVector::from(weights.r));
    let b5 = vessel.b5();
    let p5 = care(&vessel.a5(), &b5, &q, &r)?;
    let chol = r.cholesky().ok_or(LqrError::RNotPositiveDefinite)?;
    Ok(Gain {
        k5: chol.solve(&(b5.transpose() * p5)),
        p5,
    })
}
