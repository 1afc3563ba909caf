//! Vessel dynamics of the paper's Section 2: equations (1)-(2) in the global frame and the
//! state-space form (5)-(8) in rotated coordinates.
//!
//! Conventions (paper frame): X east, Y north, psi from the X axis counter-clockwise; body u
//! forward, v to port, r counter-clockwise. `tau = [tau_x, tau_y]` is the scaled command of
//! eq (8): `b_i` are not `1/m_ii`, so tau is not in newtons. External forces (wind, current) are
//! in newtons and enter as `F / m_ii`.

use nalgebra::{Matrix2x1, SMatrix, SVector, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::{finite, non_zero, positive, ConfigError};

/// The state of eq (5): `x = [u, v, r, z1, z2, psi]`.
pub type State = SVector<f64, 6>;
/// The regulated states of eq (10): `x5 = [u, v, r, z1, psi]`.
pub type State5 = SVector<f64, 5>;
/// A 5x5 matrix over `x5` (eq 11), e.g. `A5`, `Q5`, `P5`.
pub type Mat5 = SMatrix<f64, 5, 5>;
/// The command `tau = [tau_x, tau_y]` of eq (6).
pub type Tau = Vector2<f64>;

/// Indices into [`State`].
pub mod ix {
    pub const U: usize = 0;
    pub const V: usize = 1;
    pub const R: usize = 2;
    pub const Z1: usize = 3;
    pub const Z2: usize = 4;
    pub const PSI: usize = 5;
}

/// `x5 = C6 x` (eq 11): drop `z2`.
pub fn c6(x: &State) -> State5 {
    State5::new(x[0], x[1], x[2], x[3], x[5])
}

/// Vessel parameters, named as in eq (7)-(8). `a_ij` in 1/s, `b1`, `b2` in 1/kg, `b3` in
/// 1/(kg m), `m11`, `m22` in kg, `m33` in kg m^2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VesselParams {
    pub a11: f64,
    pub a22: f64,
    pub a23: f64,
    pub a32: f64,
    pub a33: f64,
    pub b1: f64,
    pub b2: f64,
    pub b3: f64,
    pub m11: f64,
    pub m22: f64,
    pub m33: f64,
    /// Include the Coriolis/centripetal products of eq (7) (`m22/m11 v r`, ...). The paper's
    /// Section 5 simulation used "a linear plant model"; the experiments a nonlinear one.
    #[serde(default = "default_true")]
    pub coriolis: bool,
}

fn default_true() -> bool {
    true
}

impl VesselParams {
    /// The paper's 3.71 m kayak (Section 5), with the Coriolis terms on.
    pub fn paper() -> Self {
        VesselParams {
            a11: -0.10,
            a22: -0.17,
            a23: 0.0,
            a32: 0.0,
            a33: -0.50,
            b1: 0.20,
            b2: 0.11,
            b3: -0.18,
            m11: 145.0,
            m22: 209.0,
            m33: 163.0,
            coriolis: true,
        }
    }

    /// The paper's kayak with its damping `a11, a22, a33` and thrust gains `b1, b2, b3` (eq
    /// 7-8) scaled by `k`, in that order: a hull unlike the model, for tests and sweeps.
    pub fn paper_scaled(k: [f64; 6]) -> Self {
        let p = VesselParams::paper();
        VesselParams {
            a11: k[0] * p.a11,
            a22: k[1] * p.a22,
            a33: k[2] * p.a33,
            b1: k[3] * p.b1,
            b2: k[4] * p.b2,
            b3: k[5] * p.b3,
            ..p
        }
    }

    /// Check every value; `section` prefixes the key in the error (e.g. `vessel`).
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        let k = |name: &str| format!("{section}.{name}");
        for (name, v) in [
            ("a11", self.a11),
            ("a22", self.a22),
            ("a23", self.a23),
            ("a32", self.a32),
            ("a33", self.a33),
            ("b2", self.b2),
        ] {
            finite(&k(name), v)?;
        }
        non_zero(&k("b1"), self.b1)?;
        non_zero(&k("b3"), self.b3)?;
        positive(&k("m11"), self.m11)?;
        positive(&k("m22"), self.m22)?;
        positive(&k("m33"), self.m33)?;
        Ok(())
    }

    /// Body accelerations `nu_dot = a(nu) nu + b tau + F_body / m` of eq (1), rows 1-3 of eq (7).
    /// `force_body` is an external force `[F_u, F_v]` in newtons in the body frame.
    #[inline]
    pub fn nu_dot(&self, nu: &Vector3<f64>, tau: &Tau, force_body: &Vector2<f64>) -> Vector3<f64> {
        let (u, v, r) = (nu[0], nu[1], nu[2]);
        let c = if self.coriolis { 1.0 } else { 0.0 };
        Vector3::new(
            self.a11 * u
                + c * self.m22 / self.m11 * v * r
                + self.b1 * tau[0]
                + force_body[0] / self.m11,
            self.a22 * v + self.a23 * r - c * self.m11 / self.m22 * u * r
                + self.b2 * tau[1]
                + force_body[1] / self.m22,
            c * (self.m11 - self.m22) / self.m33 * u * v
                + self.a32 * v
                + self.a33 * r
                + self.b3 * tau[1],
        )
    }

    /// `x_dot = f(x) + B tau` of eq (6), with an external body-frame force in newtons.
    #[inline]
    pub fn x_dot(&self, x: &State, tau: &Tau, force_body: &Vector2<f64>) -> State {
        let nu = Vector3::new(x[0], x[1], x[2]);
        let a = self.nu_dot(&nu, tau, force_body);
        let (u, v, r, z1, z2) = (x[0], x[1], x[2], x[3], x[4]);
        State::from([a[0], a[1], a[2], u + z2 * r, v - z1 * r, r])
    }

    /// Jacobian `df/dx` of the drift `f(x)` of eq (7) (the input and force terms are constant
    /// in `x` except through the body-frame rotation of the force, handled by the caller).
    pub fn jacobian(&self, x: &State) -> SMatrix<f64, 6, 6> {
        let (u, v, r, z1, z2) = (x[0], x[1], x[2], x[3], x[4]);
        let c = if self.coriolis { 1.0 } else { 0.0 };
        let (m11, m22, m33) = (self.m11, self.m22, self.m33);
        let mut j = SMatrix::<f64, 6, 6>::zeros();
        j[(0, 0)] = self.a11;
        j[(0, 1)] = c * m22 / m11 * r;
        j[(0, 2)] = c * m22 / m11 * v;
        j[(1, 0)] = -c * m11 / m22 * r;
        j[(1, 1)] = self.a22;
        j[(1, 2)] = self.a23 - c * m11 / m22 * u;
        j[(2, 0)] = c * (m11 - m22) / m33 * v;
        j[(2, 1)] = c * (m11 - m22) / m33 * u + self.a32;
        j[(2, 2)] = self.a33;
        j[(3, 0)] = 1.0;
        j[(3, 2)] = z2;
        j[(3, 4)] = r;
        j[(4, 1)] = 1.0;
        j[(4, 2)] = -z1;
        j[(4, 3)] = -r;
        j[(5, 2)] = 1.0;
        j
    }

    /// Input matrix `B` of eq (8).
    pub fn b_matrix(&self) -> SMatrix<f64, 6, 2> {
        let mut b = SMatrix::<f64, 6, 2>::zeros();
        b[(0, 0)] = self.b1;
        b[(1, 1)] = self.b2;
        b[(2, 1)] = self.b3;
        b
    }

    /// `A5` of eq (11): eq (9) linearised at the origin, without `z2`.
    pub fn a5(&self) -> Mat5 {
        let mut a = Mat5::zeros();
        a[(0, 0)] = self.a11;
        a[(1, 1)] = self.a22;
        a[(1, 2)] = self.a23;
        a[(2, 1)] = self.a32;
        a[(2, 2)] = self.a33;
        a[(3, 0)] = 1.0;
        a[(4, 2)] = 1.0;
        a
    }

    /// `B5` of eq (11).
    pub fn b5(&self) -> SMatrix<f64, 5, 2> {
        let mut b = SMatrix::<f64, 5, 2>::zeros();
        b[(0, 0)] = self.b1;
        b[(1, 1)] = self.b2;
        b[(2, 1)] = self.b3;
        b
    }
}

/// A constant external force (wind, current) in newtons, in the paper's global frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Disturbance {
    /// Force towards east, N.
    #[serde(default)]
    pub force_east: f64,
    /// Force towards north, N.
    #[serde(default)]
    pub force_north: f64,
}

impl Disturbance {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        finite(&format!("{section}.force_east"), self.force_east)?;
        finite(&format!("{section}.force_north"), self.force_north)?;
        Ok(())
    }

    /// The force `[F_u, F_v]` in the body frame of a vessel at global heading `psi` (paper frame).
    #[inline]
    pub fn body_force(&self, psi: f64) -> Vector2<f64> {
        let (s, c) = psi.sin_cos();
        Matrix2x1::new(
            c * self.force_east + s * self.force_north,
            -s * self.force_east + c * self.force_north,
        )
    }

    /// The same force seen in a frame rotated by `angle` (e.g. a goal frame with heading `angle`).
    pub fn rotated(&self, angle: f64) -> Disturbance {
        let f = self.body_force(angle);
        Disturbance {
            force_east: f[0],
            force_north: f[1],
        }
    }

    pub fn is_zero(&self) -> bool {
        self.force_east == 0.0 && self.force_north == 0.0
    }
}

/// Kinematics of eq (2): `eta_dot = J(psi) nu` in the paper's global frame.
#[inline]
pub fn eta_dot(psi: f64, nu: &Vector3<f64>) -> Vector3<f64> {
    let (s, c) = psi.sin_cos();
    Vector3::new(c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central-difference check of [`VesselParams::jacobian`].
    #[test]
    fn jacobian_matches_finite_differences() {
        let p = VesselParams {
            a23: 0.03,
            a32: -0.02,
            ..VesselParams::paper()
        };
        let x = State::from([0.4, -0.2, 0.1, 1.5, -0.7, 0.3]);
        let tau = Tau::zeros();
        let f0 = Vector2::zeros();
        let j = p.jacobian(&x);
        for k in 0..6 {
            let h = 1e-6;
            let mut xp = x;
            let mut xm = x;
            xp[k] += h;
            xm[k] -= h;
            let col = (p.x_dot(&xp, &tau, &f0) - p.x_dot(&xm, &tau, &f0)) / (2.0 * h);
            for i in 0..6 {
                assert!(
                    (col[i] - j[(i, k)]).abs() < 1e-8,
                    "d f{i}/d x{k}: {} vs {}",
                    col[i],
                    j[(i, k)]
                );
            }
        }
    }

    /// Eq (4) follows from eq (2)-(3): the rotated-coordinate rates of `x_dot` equal the
    /// derivative of eq (3) along the global kinematics.
    #[test]
    fn rotated_kinematics_agree_with_global() {
        let p = VesselParams::paper();
        let (gx, gy, psi) = (1.3, -2.1, 0.7);
        let nu = Vector3::new(0.5, -0.3, 0.2);
        let e = eta_dot(psi, &nu);
        let (s, c) = psi.sin_cos();
        let z1 = gx * c + gy * s;
        let z2 = -gx * s + gy * c;
        let z1_dot = e[0] * c + e[1] * s + e[2] * (-gx * s + gy * c);
        let z2_dot = -e[0] * s + e[1] * c + e[2] * (-gx * c - gy * s);
        let x = State::from([nu[0], nu[1], nu[2], z1, z2, psi]);
        let xd = p.x_dot(&x, &Tau::zeros(), &Vector2::zeros());
        assert!((xd[3] - z1_dot).abs() < 1e-12);
        assert!((xd[4] - z2_dot).abs() < 1e-12);
    }

    #[test]
    fn validate_names_the_key() {
        let p = VesselParams {
            b1: 0.0,
            ..VesselParams::paper()
        };
        let e = p.validate("vessel").unwrap_err();
        assert!(e.to_string().contains("vessel.b1"), "{e}");
        let p = VesselParams {
            a22: f64::NAN,
            ..VesselParams::paper()
        };
        assert!(p
            .validate("vessel")
            .unwrap_err()
            .to_string()
            .contains("vessel.a22"));
    }
}
