//! The estimator against a simulated boat with noisy sensors and a steady force.

use holdfast_core::estimator::{Estimator, EstimatorParams, Refused};
use holdfast_core::model::frames::wrap_pi;
use holdfast_core::model::vessel::{eta_dot, Disturbance, Tau, VesselParams};
use nalgebra::Vector3;

/// A small deterministic normal generator (xorshift64* + Box-Muller), so the test needs no RNG crate.
struct Normal(u64);
impl Normal {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn sample(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

struct Truth {
    eta: Vector3<f64>,
    nu: Vector3<f64>,
}

fn step(v: &VesselParams, d: &Disturbance, t: &mut Truth, tau: &Tau, h: f64) {
    // Semi-implicit Euler at a small step is enough for a reference trajectory.
    let a = v.nu_dot(&t.nu, tau, &d.body_force(t.eta[2]));
    t.nu += a * h;
    t.eta += eta_dot(t.eta[2], &t.nu) * h;
}

struct Run {
    pos_err_rms: f64,
    raw_err_rms: f64,
    heading_err_rms: f64,
    u_err_rms: f64,
    force: Disturbance,
}

fn run(force: Disturbance, seconds: f64) -> Run {
    let v = VesselParams::paper();
    let mut est = Estimator::new(
        v,
        EstimatorParams {
            gps_pos_m: 0.2,
            gps_vel_m_s: 0.05,
            heading_deg: 1.0,
            ..Default::default()
        },
    );
    let mut n = Normal(0x9E37_79B9_7F4A_7C15);
    let mut truth = Truth {
        eta: Vector3::new(3.0, -2.0, 0.7),
        nu: Vector3::zeros(),
    };
    let (mut e2, mut r2, mut h2, mut u2, mut count) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let h = 0.01;
    let mut t: f64 = 0.0;
    for k in 0..(seconds / h) as usize {
        // Gentle manoeuvres: throttle and steering varying slowly.
        let tau = Tau::new(0.3 + 0.3 * (0.05 * t).sin(), 0.4 * (0.11 * t).sin());
        step(&v, &force, &mut truth, &tau, h);
        t += h;
        if k % 10 == 9 {
            let (s, c) = truth.eta[2].sin_cos();
            let (ve, vn) = (
                c * truth.nu[0] - s * truth.nu[1],
                s * truth.nu[0] + c * truth.nu[1],
            );
            let (xm, ym) = (
                truth.eta[0] + 0.2 * n.sample(),
                truth.eta[1] + 0.2 * n.sample(),
            );
            let _ = est.update_position(t, xm, ym, &tau);
            let _ = est.update_velocity(t, ve + 0.05 * n.sample(), vn + 0.05 * n.sample(), &tau);
            let _ = est.update_heading(
                t,
                truth.eta[2] + 1f64.to_radians() * n.sample(),
                truth.nu[2],
                &tau,
            );
            if t > 20.0 {
                let p = est.pose();
                e2 += (p.x - truth.eta[0]).powi(2) + (p.y - truth.eta[1]).powi(2);
                r2 += (xm - truth.eta[0]).powi(2) + (ym - truth.eta[1]).powi(2);
                h2 += wrap_pi(p.psi - truth.eta[2]).powi(2);
                u2 += (est.nu()[0] - truth.nu[0]).powi(2);
                count += 1.0;
            }
        }
    }
    assert!(est.ready());
    Run {
        pos_err_rms: (e2 / count).sqrt(),
        raw_err_rms: (r2 / count).sqrt(),
        heading_err_rms: (h2 / count).sqrt(),
        u_err_rms: (u2 / count).sqrt(),
        force: est.disturbance(),
    }
}

#[test]
fn filters_gps_noise_and_learns_a_steady_force() {
    let force = Disturbance {
        force_east: -6.0,
        force_north: 3.0,
    };
    let r = run(force, 240.0);
    assert!(
        r.pos_err_rms < 0.5 * r.raw_err_rms,
        "filtered {:.3} m vs raw {:.3} m",
        r.pos_err_rms,
        r.raw_err_rms
    );
    assert!(
        r.heading_err_rms < 1f64.to_radians(),
        "heading {:.4} rad",
        r.heading_err_rms
    );
    assert!(r.u_err_rms < 0.05, "surge speed {:.3} m/s", r.u_err_rms);
    let (de, dn) = (
        r.force.force_east - force.force_east,
        r.force.force_north - force.force_north,
    );
    assert!(
        de.hypot(dn) < 1.5,
        "force estimate {:?} vs {force:?}",
        r.force
    );
}

#[test]
fn no_force_means_none_learnt() {
    let r = run(Disturbance::default(), 120.0);
    assert!(
        r.force.force_east.hypot(r.force.force_north) < 1.5,
        "{:?}",
        r.force
    );
}

#[test]
fn bad_measurements_are_refused() {
    let mut est = Estimator::new(VesselParams::paper(), EstimatorParams::default());
    let tau = Tau::zeros();
    est.update_position(1.0, 0.0, 0.0, &tau).unwrap();
    est.update_heading(1.0, 0.0, 0.0, &tau).unwrap();
    assert!(est.ready());
    assert_eq!(
        est.update_position(1.1, f64::NAN, 0.0, &tau),
        Err(Refused::NotFinite)
    );
    assert!(
        matches!(
            est.update_position(1.2, 50.0, 0.0, &tau),
            Err(Refused::Gated(_))
        ),
        "a 50 m jump is gated"
    );
    assert_eq!(est.update_heading(0.5, 0.0, 0.0, &tau), Err(Refused::Old));
    let p = est.pose();
    assert!(p.x.abs() < 0.1 && p.y.abs() < 0.1 && p.is_finite(), "{p:?}");
    // A NaN command is treated as no command, not propagated.
    est.predict_to(1.3, &Tau::new(f64::NAN, 0.0)).unwrap();
    assert!(est.pose().is_finite() && est.nu().iter().all(|v| v.is_finite()));
    // A persistent jump (the boat really is elsewhere, e.g. a GPS reset) restarts the filter.
    for k in 0..12 {
        let _ = est.update_position(1.4 + 0.1 * k as f64, 50.0, 0.0, &tau);
    }
    let _ = est.update_position(2.7, 50.0, 0.0, &tau);
    assert!((est.pose().x - 50.0).abs() < 1.0, "{:?}", est.pose());
}
