//! The LQR of eq (10)-(14) against reference gains from scipy (tools/lqr_reference.py, output
//! committed as tests/fixtures/lqr_reference.json; no Python needed here), plus the residual,
//! stability and error cases.

use holdfast_core::control::lqr::{care, lqr_gain, relative_residual, LqrError, LqrWeights};
use holdfast_core::model::vessel::{Mat5 as M5, VesselParams};
use nalgebra::{SMatrix, SVector, Schur};
use serde::Deserialize;

const FIXTURE: &str = include_str!("fixtures/lqr_reference.json");
/// Gains must match scipy to this, elementwise relative to the largest |entry| of the matrix.
const GAIN_TOL: f64 = 1e-6;

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    vessel: Vessel,
    q: [f64; 5],
    r: [f64; 2],
    k5: [[f64; 5]; 2],
    p5: [[f64; 5]; 5],
}

#[derive(Deserialize)]
struct Vessel {
    a11: f64,
    a22: f64,
    a23: f64,
    a32: f64,
    a33: f64,
    b1: f64,
    b2: f64,
    b3: f64,
    m11: f64,
    m22: f64,
    m33: f64,
}

impl Case {
    fn vessel(&self) -> VesselParams {
        let v = &self.vessel;
        VesselParams {
            a11: v.a11,
            a22: v.a22,
            a23: v.a23,
            a32: v.a32,
            a33: v.a33,
            b1: v.b1,
            b2: v.b2,
            b3: v.b3,
            m11: v.m11,
            m22: v.m22,
            m33: v.m33,
            coriolis: true,
        }
    }
    fn weights(&self) -> LqrWeights {
        LqrWeights {
            q: self.q,
            r: self.r,
        }
    }
}

fn cases() -> Vec<Case> {
    serde_json::from_str::<Fixture>(FIXTURE).unwrap().cases
}

/// max_ij |got - want| / max_ij |want|.
fn rel_err<const R: usize, const C: usize>(got: &SMatrix<f64, R, C>, want: &[[f64; C]; R]) -> f64 {
    let want = SMatrix::<f64, R, C>::from_fn(|i, j| want[i][j]);
    (got - want).abs().max() / want.abs().max()
}

fn max_re(m: &M5) -> f64 {
    let eig = Schur::try_new(*m, f64::EPSILON, 10_000)
        .unwrap()
        .complex_eigenvalues();
    eig.iter().map(|l| l.re).fold(f64::MIN, f64::max)
}

fn diag_q_r(w: &LqrWeights) -> (M5, SMatrix<f64, 2, 2>) {
    (
        M5::from_diagonal(&SVector::from(w.q)),
        SMatrix::<f64, 2, 2>::from_diagonal(&SVector::from(w.r)),
    )
}

#[test]
fn fixture_covers_the_paper_and_coupled_vessels() {
    let cases = cases();
    assert!(cases.len() >= 3);
    let paper = cases
        .iter()
        .find(|c| c.name == "paper")
        .expect("paper case");
    assert_eq!(paper.vessel(), VesselParams::paper());
    assert_eq!(paper.weights(), LqrWeights::paper());
    let coupled = cases
        .iter()
        .filter(|c| c.vessel.a23 != 0.0 && c.vessel.a32 != 0.0)
        .count();
    assert!(coupled >= 2, "{coupled} cases with sway-yaw coupling");
}

#[test]
fn gains_match_scipy() {
    for c in cases() {
        let g = lqr_gain(&c.vessel(), &c.weights()).unwrap_or_else(|e| panic!("{}: {e}", c.name));
        let (ek, ep) = (rel_err(&g.k5, &c.k5), rel_err(&g.p5, &c.p5));
        let k: Vec<String> = g.k5.transpose().iter().map(|x| format!("{x:.6}")).collect();
        println!(
            "{}: K5 rel err {ek:.1e}, P5 rel err {ep:.1e}, K5 (row-major) = {k:?}",
            c.name
        );
        assert!(ek < GAIN_TOL, "{}: K5 relative error {ek:e}", c.name);
        assert!(ep < GAIN_TOL, "{}: P5 relative error {ep:e}", c.name);
    }
}

/// Independent of the solver's own check: the residual of the Riccati equation under (14) with
/// the transpose restored, relative to the sum of the terms' norms.
#[test]
fn residual_is_small_and_p_symmetric_psd() {
    for c in cases() {
        let v = c.vessel();
        let (a, b) = (v.a5(), v.b5());
        let (q, r) = diag_q_r(&c.weights());
        let p = care(&a, &b, &q, &r).unwrap();
        let pbr = p * b * r.try_inverse().unwrap() * b.transpose() * p;
        let res = a.transpose() * p + p * a - pbr + q;
        let scale = (a.transpose() * p).norm() * 2.0 + pbr.norm() + q.norm();
        let rel = res.norm() / scale;
        println!("{}: relative residual {rel:.2e}", c.name);
        // The near-uncontrollable case is ill-conditioned: forming P G P with |P| ~ 1e5 loses
        // digits (scipy's own relative residual there is ~1e-10).
        let tol = if c.name == "near_uncontrollable" {
            1e-10
        } else {
            1e-13
        };
        assert!(rel < tol, "{}: residual {rel:e}", c.name);
        assert!(relative_residual(&a, &b, &q, &r, &p) < tol, "{}", c.name);
        assert_eq!(p, p.transpose(), "{}: P not symmetric", c.name);
        let p_min = p.symmetric_eigen().eigenvalues.min();
        assert!(
            p_min >= -1e-12 * p.norm(),
            "{}: P eigenvalue {p_min}",
            c.name
        );
    }
}

#[test]
fn closed_loop_is_hurwitz_and_z2_column_zero() {
    for c in cases() {
        let v = c.vessel();
        let g = lqr_gain(&v, &c.weights()).unwrap();
        let m = max_re(&(v.a5() - v.b5() * g.k5));
        assert!(
            m < -1e-3,
            "{}: max Re eigenvalue of A5 - B5 K5 = {m}",
            c.name
        );
        let k6 = g.k6();
        assert_eq!(k6[(0, 4)], 0.0);
        assert_eq!(k6[(1, 4)], 0.0);
        assert_eq!(k6[(1, 5)], g.k5[(1, 4)]);
    }
}

/// Eq (12): with diagonal Q5, R and no surge coupling, K_d and K_p have the zero pattern of
/// port-starboard symmetry: tau_x uses only u, z1; tau_y only v, r, psi.
#[test]
fn gain_has_the_structure_of_eq_12() {
    for c in cases() {
        let k = lqr_gain(&c.vessel(), &c.weights()).unwrap().k5;
        let tol = 1e-10 * k.abs().max();
        for (i, j) in [(0, 1), (0, 2), (0, 4), (1, 0), (1, 3)] {
            assert!(
                k[(i, j)].abs() < tol,
                "{}: K5[{i},{j}] = {}",
                c.name,
                k[(i, j)]
            );
        }
        assert!(k[(0, 0)].abs() > tol && k[(0, 3)].abs() > tol && k[(1, 4)].abs() > tol);
    }
}

/// The paper's gain in closed form: surge/z1 and yaw/psi decouple into double integrators with
/// damping, so K_z1 = sqrt(q_z1 / r_x) and K_psi = -sqrt(q_psi / r_y) (sign of b3 < 0).
#[test]
fn paper_gain_position_terms_in_closed_form() {
    let g = lqr_gain(&VesselParams::paper(), &LqrWeights::paper()).unwrap();
    assert!(
        (g.k5[(0, 3)] - (1.0f64 / 10.0).sqrt()).abs() < 1e-12,
        "{}",
        g.k5
    );
    assert!((g.k5[(1, 4)] + 1.0).abs() < 1e-12, "{}", g.k5);
    // q_v = 0 and v is decoupled: nothing to gain from feeding back v.
    assert!(g.k5[(1, 1)].abs() < 1e-12, "{}", g.k5);
}

#[test]
fn refuses_r_not_positive_definite() {
    let v = VesselParams::paper();
    let (a, b, q) = (v.a5(), v.b5(), diag_q_r(&LqrWeights::paper()).0);
    for r in [
        SMatrix::<f64, 2, 2>::new(0.0, 0.0, 0.0, 10.0),
        SMatrix::<f64, 2, 2>::new(10.0, 0.0, 0.0, -1.0),
        SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0),
        SMatrix::<f64, 2, 2>::new(10.0, 5.0, 0.0, 10.0), // not symmetric
    ] {
        assert_eq!(
            care(&a, &b, &q, &r),
            Err(LqrError::RNotPositiveDefinite),
            "{r}"
        );
    }
    let w = LqrWeights {
        r: [0.0, 10.0],
        ..LqrWeights::paper()
    };
    assert_eq!(
        lqr_gain(&v, &w).unwrap_err(),
        LqrError::RNotPositiveDefinite
    );
}

#[test]
fn refuses_unstabilisable() {
    // b1 = 0: u (and so z1, an integrator at lambda = 0) has no input.
    let v = VesselParams {
        b1: 0.0,
        ..VesselParams::paper()
    };
    let e = lqr_gain(&v, &LqrWeights::paper()).unwrap_err();
    let LqrError::NotStabilisable(msg) = &e else {
        panic!("{e:?}")
    };
    assert!(msg.contains("u, z1") && !msg.contains("psi"), "{e}");
    println!("{e}");
    // b2 = b3 = 0: sway, yaw and psi have no input; also with an unstable surge (a11 > 0).
    for v in [
        VesselParams {
            b2: 0.0,
            b3: 0.0,
            ..VesselParams::paper()
        },
        VesselParams {
            a11: 0.1,
            b1: 0.0,
            ..VesselParams::paper()
        },
    ] {
        let e = lqr_gain(&v, &LqrWeights::paper()).unwrap_err();
        assert!(matches!(e, LqrError::NotStabilisable(_)), "{e:?}");
    }
}

/// A stable mode without input is fine (stabilisable, not controllable).
#[test]
fn accepts_stabilisable_but_uncontrollable() {
    let a = M5::from_diagonal(&SVector::from([-1.0, 0.5, -3.0, -4.0, -5.0]));
    let mut b = SMatrix::<f64, 5, 2>::zeros();
    b[(0, 0)] = 1.0;
    b[(1, 1)] = 1.0;
    let (q, r) = (M5::identity(), SMatrix::<f64, 2, 2>::identity());
    let p = care(&a, &b, &q, &r).unwrap();
    // The uncontrolled modes solve the Lyapunov equation 2 a_ii p_ii + 1 = 0.
    for i in 2..5 {
        assert!((p[(i, i)] + 1.0 / (2.0 * a[(i, i)])).abs() < 1e-12, "{p}");
    }
    // The unstable controlled scalar mode: p = a + sqrt(a^2 + 1).
    assert!((p[(1, 1)] - (0.5 + 1.25f64.sqrt())).abs() < 1e-12, "{p}");
}

/// An unweighted mode on the imaginary axis: the Hamiltonian has eigenvalues there and there
/// is no stabilising solution; must be an error, not a garbage gain.
#[test]
fn refuses_undetectable_on_imaginary_axis() {
    let v = VesselParams::paper();
    for (k, name) in [(3, "z1"), (4, "psi")] {
        let mut w = LqrWeights::paper();
        w.q[k] = 0.0;
        let e = lqr_gain(&v, &w).unwrap_err();
        let LqrError::NotDetectable(msg) = &e else {
            panic!("{e:?}")
        };
        assert!(msg.contains(name), "{e}");
        println!("{e}");
    }
    // An undamped sway-yaw oscillator (eigenvalues +-i) with no weight on v, r, psi.
    let v = VesselParams {
        a22: 0.0,
        a23: 1.0,
        a32: -1.0,
        a33: 0.0,
        ..VesselParams::paper()
    };
    let w = LqrWeights {
        q: [1.0, 0.0, 0.0, 1.0, 0.0],
        ..LqrWeights::paper()
    };
    let e = lqr_gain(&v, &w).unwrap_err();
    assert!(matches!(e, LqrError::NotDetectable(_)), "{e:?}");
}

#[test]
fn refuses_non_finite_and_negative_q() {
    let w = LqrWeights::paper();
    for (v, what) in [
        (
            VesselParams {
                a22: f64::NAN,
                ..VesselParams::paper()
            },
            "A",
        ),
        (
            VesselParams {
                a32: f64::INFINITY,
                ..VesselParams::paper()
            },
            "A",
        ),
        (
            VesselParams {
                b3: f64::NAN,
                ..VesselParams::paper()
            },
            "B",
        ),
    ] {
        assert_eq!(lqr_gain(&v, &w), Err(LqrError::NonFinite(what)));
    }
    let v = VesselParams::paper();
    let nan_q = LqrWeights {
        q: [1.0, f64::NAN, 1.0, 1.0, 10.0],
        ..w
    };
    assert_eq!(lqr_gain(&v, &nan_q), Err(LqrError::NonFinite("Q")));
    let nan_r = LqrWeights {
        r: [f64::NAN, 1.0],
        ..w
    };
    assert_eq!(lqr_gain(&v, &nan_r), Err(LqrError::NonFinite("R")));
    let neg_q = LqrWeights {
        q: [1.0, -1.0, 1.0, 1.0, 10.0],
        ..w
    };
    assert_eq!(
        lqr_gain(&v, &neg_q),
        Err(LqrError::QNotPositiveSemiDefinite)
    );
}
