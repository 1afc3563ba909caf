//! The fit on data the model itself generated: it must recover the parameters.

use nalgebra::Vector3;

use super::*;
use crate::model::vessel::{Disturbance, Tau};
use crate::sim::rk4_plant;

/// A hull unlike the paper's, with cross terms.
fn truth() -> VesselParams {
    VesselParams {
        a11: -0.14,
        a22: -0.25,
        a23: 0.04,
        a32: -0.03,
        a33: -0.7,
        b1: 0.28,
        b2: 0.09,
        b3: -0.24,
        ..VesselParams::paper()
    }
}

/// The next of a deterministic pseudo-random sequence (an LCG on `x`), uniform in [0, 1).
fn uniform(x: &mut u64) -> f64 {
    *x = x
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*x >> 11) as f64 / (1u64 << 53) as f64
}

/// `duration` s at 10 Hz of the model driven by pseudo-random steps of tau held 2-6 s,
/// integrated at 100 Hz, with an optional constant force; `noise` m/s (and rad/s / 5) of a
/// deterministic pseudo-random measurement error on nu.
pub(crate) fn generate(v: &VesselParams, force: (f64, f64), duration: f64, noise: f64) -> Series {
    let mut x = 12345u64;
    let mut rnd = || uniform(&mut x);
    let dist = Disturbance {
        force_east: force.0,
        force_north: force.1,
    };
    let mut x = [0.0, 0.0, 0.3, 0.0, 0.0, 0.0];
    let mut s = Series {
        dt: 0.1,
        ..Series::default()
    };
    let mut tau = Tau::zeros();
    let mut hold_until = 0.0;
    let h = 0.01;
    let n = (duration / s.dt) as usize;
    for i in 0..n {
        let t = i as f64 * s.dt;
        if t >= hold_until {
            hold_until = t + 2.0 + 4.0 * rnd();
            let th = 1.2 * rnd() - 0.3;
            let az = (rnd() - 0.5) * 2.0;
            tau = Tau::new(th * az.cos(), th * az.sin());
        }
        let mut e = || (rnd() - 0.5) * 2.0 * 3f64.sqrt() * noise;
        s.t.push(t);
        s.east.push(x[0]);
        s.north.push(x[1]);
        s.psi.push(x[2]);
        s.nu.push(Vector3::new(x[3] + e(), x[4] + e(), x[5] + e() / 5.0));
        s.tau.push(tau);
        for _ in 0..10 {
            x = rk4_plant(v, &dist, &x, &tau, h);
        }
    }
    s
}

fn assert_close(e: &Estimate, v: &VesselParams, force: (f64, f64), rel: f64, abs: f64) {
    let want = [
        v.a11, v.a22, v.a23, v.a32, v.a33, v.b1, v.b2, v.b3, force.0, force.1,
    ];
    for (k, p) in Param::ALL.iter().enumerate() {
        let tol = match p {
            // Newtons.
            Param::ForceEast | Param::ForceNorth => (rel * want[k].abs()).max(0.5),
            Param::A23 | Param::A32 => abs,
            _ => (rel * want[k].abs()).max(1e-3),
        };
        assert!(
            (e.theta[k] - want[k]).abs() <= tol,
            "{}: {} vs truth {} (tol {tol})\n{:?}",
            p.name(),
            e.theta[k],
            want[k],
            e.theta.as_slice()
        );
    }
}

#[test]
fn equation_error_recovers_a_noise_free_model() {
    let v = truth();
    let s = generate(&v, (0.0, 0.0), 300.0, 0.0);
    let e = equation_error(&[s], &FitConfig::default())
        .unwrap()
        .least_squares;
    assert_close(&e, &v, (0.0, 0.0), 0.01, 0.002);
}

#[test]
fn output_error_recovers_a_noisy_model_with_a_force() {
    let v = truth();
    let force = (6.0, -4.0);
    let s = generate(&v, force, 300.0, 0.03);
    let cfg = FitConfig::default();
    let ee = equation_error(std::slice::from_ref(&s), &cfg)
        .unwrap()
        .least_squares;
    let oe = output_error(&[s], &cfg, &ee).unwrap();
    // Each 5 s window starts from a measured (noisy) state: the sway channel comes out off
    // (a22 by 7 %, b2 by 13 %, a23 by 0.046 here); surge and yaw within 3 %. `identify` keeps whichever of
    // the two estimates predicts the held-out part better.
    assert_close(&oe, &v, force, 0.15, 0.05);
    // Every parameter has a finite, positive reported uncertainty.
    for p in Param::ALL {
        assert!(oe.std(p).is_finite() && oe.std(p) > 0.0, "{}", p.name());
    }
}

/// The output error of `s` started from the paper's parameters (no force), not from the
/// equation error.
fn output_error_from_the_paper(s: Series, cfg: &FitConfig) -> Estimate {
    let mut start = equation_error(std::slice::from_ref(&s), cfg)
        .unwrap()
        .least_squares;
    start.theta = theta_of(&VesselParams::paper(), (0.0, 0.0));
    let oe = output_error(&[s], cfg, &start).unwrap();
    assert!(oe.iterations > 1);
    oe
}

#[test]
fn output_error_from_a_poor_start_converges() {
    let v = truth();
    let s = generate(&v, (0.0, 0.0), 300.0, 0.01);
    let oe = output_error_from_the_paper(s, &FitConfig::default());
    assert_close(&oe, &v, (0.0, 0.0), 0.03, 0.01);
}

#[test]
fn a_drive_without_steering_is_singular() {
    let v = truth();
    let mut s = generate(&v, (0.0, 0.0), 100.0, 0.0);
    for t in &mut s.tau {
        t[1] = 0.0;
    }
    assert!(matches!(
        equation_error(&[s], &FitConfig::default()),
        Err(FitError::Singular(_))
    ));
}

#[test]
fn integral_equation_error_recovers_a_noise_free_model() {
    let v = truth();
    let s = generate(&v, (0.0, 0.0), 300.0, 0.0);
    let e = integral_equation_error(&[s], &FitConfig::default())
        .unwrap()
        .least_squares;
    assert_close(&e, &v, (0.0, 0.0), 0.01, 0.002);
}

#[test]
fn integral_equation_error_recovers_a_noisy_model_with_a_force() {
    let v = truth();
    let force = (6.0, -4.0);
    let s = generate(&v, force, 300.0, 0.03);
    let e = integral_equation_error(&[s], &FitConfig::default())
        .unwrap()
        .least_squares;
    // White noise on every sample enters the 1 s windows' end points and regressors alike:
    // the sway channel comes out biased (b2 by 23 %, a23 by 0.042 here) along the steady-turn
    // relation; surge and yaw within 2 %. identify keeps whichever candidate predicts the
    // held-out part better.
    assert_close(&e, &v, force, 0.25, 0.05);
    for (p, want) in [
        (Param::A11, v.a11),
        (Param::A33, v.a33),
        (Param::B1, v.b1),
        (Param::B3, v.b3),
    ] {
        let got = e.get(p);
        assert!(
            ((got - want) / want).abs() < 0.03,
            "{}: {got} vs {want}",
            p.name()
        );
    }
    for p in Param::ALL {
        assert!(e.std(p).is_finite() && e.std(p) > 0.0, "{}", p.name());
    }
}

#[test]
fn a_drive_without_steering_is_singular_in_integral_form_too() {
    let v = truth();
    let mut s = generate(&v, (0.0, 0.0), 100.0, 0.0);
    for t in &mut s.tau {
        t[1] = 0.0;
    }
    assert!(matches!(
        integral_equation_error(&[s], &FitConfig::default()),
        Err(FitError::Singular(_))
    ));
}

/// With the sway velocity's measurement noise at the level of the signal, least squares
/// shrinks `a22`; the instrumental variables do not (both measured, so the test fails if the
/// instruments stop helping).
#[test]
fn instrumental_variables_are_not_biased_by_a_noisy_sway() {
    let v = truth();
    let s = generate(&v, (0.0, 0.0), 300.0, 0.08);
    let cfg = FitConfig {
        iv_passes: 3,
        ..FitConfig::default()
    };
    let fit = equation_error(std::slice::from_ref(&s), &cfg).unwrap();
    let a22 = |e: &Estimate| ((e.get(Param::A22) - v.a22) / v.a22).abs();
    let (e_ls, e_iv) = (
        a22(&fit.least_squares),
        a22(&fit.instrumental.expect("passes asked for").unwrap()),
    );
    eprintln!("a22 error: least squares {e_ls:.3}, instrumental variables {e_iv:.3}");
    assert!(e_iv < 0.5 * e_ls, "{e_iv} vs {e_ls}");
}

#[test]
fn theta_of_is_the_inverse_of_the_estimates_vessel_and_force() {
    let theta = Theta::from([-0.1, -0.2, 0.03, -0.04, -0.5, 0.2, 0.11, -0.18, 1.5, -2.5]);
    let cfg = FitConfig::default();
    let est = Estimate {
        theta,
        covariance: super::Covariance::zeros(),
        rms: (0.0, 0.0, 0.0),
        iterations: 0,
    };
    assert_eq!(super::theta_of(&est.vessel(&cfg), est.force()), theta);
}

/// At speed the hull is course-unstable (above 0.8 m/s; its thrust gain b1 0.45 takes it up to
/// 2 m/s, where an error in the sway and yaw doubles in about a second; 687 of the 6000
/// samples are above 1 m/s), and the output error's windows are cut where a start-state error
/// would have doubled. Measured on this drive: every parameter within 0.8 %, the couplings
/// within 0.001; with uncut 16 s windows a33 4.6 %, b3 3.4 %, b2 2.7 %, a22 2.2 % (this test
/// and the windows' own fail then).
#[test]
fn output_error_is_not_biased_by_a_course_unstable_hull_at_speed() {
    let v = VesselParams {
        b1: 0.45,
        ..truth()
    };
    let s = generate(&v, (0.0, 0.0), 600.0, 0.05);
    let fast = s.nu.iter().filter(|n| n[0] > 1.0).count();
    assert!(fast > 500, "{fast} samples above 1 m/s");
    let cfg = FitConfig::default();
    let ee = equation_error(std::slice::from_ref(&s), &cfg)
        .unwrap()
        .least_squares;
    let oe = output_error(&[s], &cfg, &ee).unwrap();
    assert_close(&oe, &v, (0.0, 0.0), 0.02, 0.005);
}

/// The velocity-only output error (`FitConfig::positions` off: three outputs, three start
/// components per window) recovers the model from a drive without noise.
#[test]
fn output_error_without_positions_recovers_a_noise_free_model() {
    let v = truth();
    let s = generate(&v, (0.0, 0.0), 300.0, 0.0);
    let cfg = FitConfig {
        positions: false,
        ..FitConfig::default()
    };
    let oe = output_error_from_the_paper(s, &cfg);
    assert_close(&oe, &v, (0.0, 0.0), 0.01, 0.002);
}

/// `s` with white (uniform) noise of standard deviation `sd_uv` on `u` and `v`, `sd_r` on
/// `r` and `sd_pos` on the positions (a GPS's velocity and position, a gyro's yaw rate).
fn with_sensor_noise(mut s: Series, sd_uv: f64, sd_r: f64, sd_pos: f64) -> Series {
    let mut x = 987654321u64;
    let mut e = |sd: f64| (uniform(&mut x) - 0.5) * 2.0 * 3f64.sqrt() * sd;
    for i in 0..s.len() {
        s.nu[i] += Vector3::new(e(sd_uv), e(sd_uv), e(sd_r));
        s.east[i] += e(sd_pos);
        s.north[i] += e(sd_pos);
    }
    s
}

/// With the GPS's noise on the velocities (0.05 m/s) and positions (0.2 m) and a gyro's on
/// the yaw rate (0.0004 rad/s), each output ends weighted by its own noise: the yaw rate's
/// residual RMS is its noise, not the initial model's error, and the sway, which the yaw
/// rate tells through the Munk moment, comes out close.
#[test]
fn output_error_weights_each_output_by_its_noise() {
    let v = truth();
    let s = with_sensor_noise(generate(&v, (0.0, 0.0), 300.0, 0.0), 0.05, 0.0004, 0.2);
    let cfg = FitConfig {
        window_s: 64.0,
        ..FitConfig::default()
    };
    let oe = output_error_from_the_paper(s, &cfg);
    let (ru, rv, rr) = oe.rms;
    assert!(
        (ru / 0.05 - 1.0).abs() < 0.2 && (rv / 0.05 - 1.0).abs() < 0.2,
        "{:?}",
        oe.rms
    );
    assert!((rr / 0.0004 - 1.0).abs() < 0.2, "yaw rate residual {rr}");
    assert_close(&oe, &v, (0.0, 0.0), 0.03, 0.01);
}
