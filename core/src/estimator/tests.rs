use super::*;
use crate::model::vessel::VesselParams;
use crate::sim::Noise;

/// The truth: the model of eq (1)-(2) with a force (earth frame) and a command, RK4
/// ([`crate::sim::rk4_plant`]) at 100 Hz.
struct Boat {
    vessel: VesselParams,
    eta: Vector3<f64>,
    nu: Vector3<f64>,
    force: Disturbance,
}

impl Boat {
    fn step(&mut self, tau: &Tau, dt: f64) {
        let (e, n) = (self.eta, self.nu);
        let s = [e[0], e[1], e[2], n[0], n[1], n[2]];
        let s = crate::sim::rk4_plant(&self.vessel, &self.force, &s, tau, dt);
        self.eta = Vector3::new(s[0], s[1], s[2]);
        self.nu = Vector3::new(s[3], s[4], s[5]);
    }
}

/// 120 s of a boat pushed by a force and steered by a wandering command, measured at 10 Hz with
/// GPS 0.2 m / 0.05 m/s and compass 1 deg; returns the estimator and the truth.
fn run(force: Disturbance, vessel_truth: VesselParams, seconds: f64) -> (Estimator, Boat) {
    let model = VesselParams::paper();
    let mut est = Estimator::new(model, EstimatorParams::default());
    let mut boat = Boat {
        vessel: vessel_truth,
        eta: Vector3::new(3.0, -2.0, 0.4),
        nu: Vector3::zeros(),
        force,
    };
    let mut rng = Noise(0x9e37_79b9_7f4a_7c15);
    let steps = (seconds * 100.0) as usize;
    for k in 0..steps {
        let t = k as f64 * 0.01;
        let tau = Tau::new(0.3 * (0.05 * t).sin(), 0.2 * (0.13 * t).cos());
        est.set_tau(tau);
        boat.step(&tau, 0.01);
        if k % 10 == 0 {
            let t = t + 0.01;
            let v = eta_dot(boat.eta[2], &boat.nu);
            est.on_position(PositionFix {
                t,
                x: boat.eta[0] + 0.2 * rng.normal(),
                y: boat.eta[1] + 0.2 * rng.normal(),
                velocity: Some(Vector2::new(
                    v[0] + 0.05 * rng.normal(),
                    v[1] + 0.05 * rng.normal(),
                )),
            })
            .ok();
            est.on_heading(HeadingFix {
                t,
                psi: wrap_pi(boat.eta[2] + 1f64.to_radians() * rng.normal()),
                r: boat.nu[2],
            })
            .ok();
        }
    }
    (est, boat)
}

#[test]
fn estimates_a_steady_force_and_converges() {
    let force = Disturbance {
        force_east: -4.0,
        force_north: 3.0,
    };
    let (est, boat) = run(force, VesselParams::paper(), 120.0);
    assert!(est.converged(), "force std {:.2} N", est.force_std());
    let f = est.force();
    let err = (f.force_east - force.force_east).hypot(f.force_north - force.force_north);
    assert!(err < 1.0, "force {f:?} vs {force:?}");
    assert!(est.moment().abs() < 2.0, "moment {}", est.moment());
    let (pose, nu) = est.pose_nu();
    let pos_err = (pose[0] - boat.eta[0]).hypot(pose[1] - boat.eta[1]);
    assert!(
        pos_err < 0.15,
        "position off by {pos_err:.3} m (GPS noise 0.2 m)"
    );
    assert!(wrap_pi(pose[2] - boat.eta[2]).abs() < 1f64.to_radians());
    assert!((nu - boat.nu).amax() < 0.03, "{nu:?} vs {:?}", boat.nu);
}

#[test]
fn a_thrust_model_error_shows_up_as_force_along_the_boat() {
    // The truth's thrust is 1.4 times the model's: the estimate explains the motion anyway.
    let truth = VesselParams {
        b1: 0.28,
        b2: 0.154,
        b3: -0.252,
        ..VesselParams::paper()
    };
    let (est, boat) = run(Disturbance::default(), truth, 60.0);
    let (_, nu) = est.pose_nu();
    assert!((nu - boat.nu).amax() < 0.03, "{nu:?} vs {:?}", boat.nu);
    assert!(
        est.moment().abs() > 0.1,
        "the extra yaw authority is a moment"
    );
}

#[test]
fn not_converged_before_it_has_seen_the_boat_move_for_a_while() {
    let (est, _) = run(Disturbance::default(), VesselParams::paper(), 0.5);
    assert!(est.initialised());
    assert!(!est.converged(), "std {:.2} N", est.force_std());
}

#[test]
fn refuses_nan_old_and_outliers_and_restarts_after_a_run_of_them() {
    let mut est = Estimator::new(VesselParams::paper(), EstimatorParams::default());
    let at = |t: f64, x: f64| PositionFix {
        t,
        x,
        y: 0.0,
        velocity: Some(Vector2::zeros()),
    };
    let hd = |t: f64, psi: f64| HeadingFix { t, psi, r: 0.0 };
    assert_eq!(
        est.on_position(PositionFix {
            x: f64::NAN,
            ..at(1.0, 0.0)
        }),
        Err(Refused::NotFinite)
    );
    est.on_position(at(1.0, 0.0)).unwrap();
    assert!(!est.initialised(), "needs a heading too");
    est.on_heading(hd(1.0, 3.1)).unwrap();
    assert!(est.initialised());
    for k in 1..=20 {
        est.on_position(at(1.0 + 0.1 * k as f64, 0.0)).unwrap();
        // The heading wraps at pi without an innovation of 2 pi.
        est.on_heading(hd(
            1.0 + 0.1 * k as f64,
            if k % 2 == 0 { 3.13 } else { -3.13 },
        ))
        .unwrap();
    }
    assert!(est.pose_nu().0[2].abs() > 3.0);
    assert_eq!(est.on_position(at(2.7, 0.0)), Err(Refused::Old));
    // 50 m off: gated four times, then taken as the new truth.
    for k in 1..REJECTS_TO_RESET {
        let r = est.on_position(at(3.0 + 0.1 * k as f64, 50.0));
        assert_eq!(r, Err(Refused::Gated));
        assert!(est.pose_nu().0[0].abs() < 1.0);
    }
    let _ = est.on_position(at(3.5, 50.0));
    assert!((est.pose_nu().0[0] - 50.0).abs() < 1e-9);
    assert!(est.pose_nu().0.iter().all(|v| v.is_finite()));
    // A NaN command is no command.
    est.set_tau(Tau::new(f64::NAN, 0.0));
    est.on_position(at(3.6, 50.0)).unwrap();
    assert!(est.state().iter().all(|v| v.is_finite()));
}
