//! LQR state feedback of eq (10)-(14).
//!
//! The Riccati equation printed under eq (14) lacks a transpose; the one solved here is
//! `A5^T P5 + P5 A5 - P5 B5 R^-1 B5^T P5 + Q5 = 0`.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::config::{non_negative, positive, ConfigError};
use crate::model::vessel::{c6, State, Tau, VesselParams};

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
pub enum LqrError {
    #[error("R must be symmetric positive definite")]
    RNotPositiveDefinite,
    #[error("(A5, B5) is not stabilisable with these weights: {0}")]
    NotStabilisable(String),
    #[error("Riccati solver did not converge")]
    NoConvergence,
}

/// The state-feedback gain of eq (12)/(14).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gain {
    /// `K5 = R^-1 B5^T P5`, 2x5 over `x5`.
    pub k5: SMatrix<f64, 2, 5>,
    /// The Riccati solution `P5`.
    pub p5: SMatrix<f64, 5, 5>,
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

/// Solve the continuous algebraic Riccati equation for the stabilising `P`.
pub fn care(
    a: &SMatrix<f64, 5, 5>,
    b: &SMatrix<f64, 5, 2>,
    q: &SMatrix<f64, 5, 5>,
    r: &SMatrix<f64, 2, 2>,
) -> Result<SMatrix<f64, 5, 5>, LqrError> {
    let r_inv = r.cholesky().ok_or(LqrError::RNotPositiveDefinite)?.inverse();
    let g = b * r_inv * b.transpose();
    // Hamiltonian [A, -G; -Q, -A^T]; its matrix sign function splits the stable subspace.
    let mut z = SMatrix::<f64, 10, 10>::zeros();
    z.fixed_view_mut::<5, 5>(0, 0).copy_from(a);
    z.fixed_view_mut::<5, 5>(0, 5).copy_from(&(-g));
    z.fixed_view_mut::<5, 5>(5, 0).copy_from(&(-q));
    z.fixed_view_mut::<5, 5>(5, 5).copy_from(&(-a.transpose()));
    let mut converged = false;
    for _ in 0..100 {
        let lu = z.lu();
        let det = lu.determinant();
        let inv = lu.try_inverse().ok_or_else(|| {
            LqrError::NotStabilisable("Hamiltonian has eigenvalues on the imaginary axis".into())
        })?;
        let c = det.abs().powf(-1.0 / 10.0);
        let c = if c.is_finite() && c > 0.0 { c } else { 1.0 };
        let next = (z * c + inv / c) * 0.5;
        let delta = (next - z).norm() / next.norm();
        z = next;
        if delta < 1e-13 {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(LqrError::NoConvergence);
    }
    let w11 = z.fixed_view::<5, 5>(0, 0);
    let w12 = z.fixed_view::<5, 5>(0, 5);
    let w21 = z.fixed_view::<5, 5>(5, 0);
    let w22 = z.fixed_view::<5, 5>(5, 5);
    let eye = SMatrix::<f64, 5, 5>::identity();
    let mut lhs = SMatrix::<f64, 10, 5>::zeros();
    lhs.fixed_view_mut::<5, 5>(0, 0).copy_from(&w12);
    lhs.fixed_view_mut::<5, 5>(5, 0).copy_from(&(w22 + eye));
    let mut rhs = SMatrix::<f64, 10, 5>::zeros();
    rhs.fixed_view_mut::<5, 5>(0, 0).copy_from(&(-(w11 + eye)));
    rhs.fixed_view_mut::<5, 5>(5, 0).copy_from(&(-w21));
    let p = (lhs.transpose() * lhs)
        .cholesky()
        .ok_or_else(|| LqrError::NotStabilisable("no stabilising solution".into()))?
        .solve(&(lhs.transpose() * rhs));
    let p = (p + p.transpose()) * 0.5;
    Ok(p)
}

/// The LQR gain for `vessel` with `weights` (eq 14).
pub fn lqr_gain(vessel: &VesselParams, weights: &LqrWeights) -> Result<Gain, LqrError> {
    let q = SMatrix::<f64, 5, 5>::from_diagonal(&SVector::from(weights.q));
    let r = SMatrix::<f64, 2, 2>::from_diagonal(&SVector::from(weights.r));
    let b5 = vessel.b5();
    let p5 = care(&vessel.a5(), &b5, &q, &r)?;
    let r_inv = r.cholesky().ok_or(LqrError::RNotPositiveDefinite)?.inverse();
    Ok(Gain {
        k5: r_inv * b5.transpose() * p5,
        p5,
    })
}
