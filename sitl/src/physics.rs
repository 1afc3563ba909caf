//! The truth vessel: the paper's model (eq 1-2, `VesselParams::nu_dot` and `eta_dot` from
//! holdfast-core) integrated by fixed-step RK4, behind the actuator model (thrust lag,
//! azimuth rate limit), with disturbances and sensors. Pure: no clock, no socket; time only
//! advances through [`Physics::step`], so a benchmark can run it as fast as the CPU allows.

use holdfast_core::actuator::{ActuatorParams, ThrusterResponse};
use holdfast_core::model::frames::{body_velocity_to_ned, psi_to_yaw_ned, wrap_pi, yaw_ned_to_psi};
use holdfast_core::model::vessel::{eta_dot, Disturbance, Tau, VesselParams};
use nalgebra::{Vector2, Vector3};

use crate::config::{EnvironmentConfig, SensorConfig, SitlConfig};
use crate::rng::Rng;
use crate::sensors::{GpsFix, Measurement};

/// The true state, in the paper's frame and in NED.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Simulated time (s).
    pub t: f64,
    /// `[X east, Y north, psi]` (m, m, rad; psi counter-clockwise from east).
    pub eta: Vector3<f64>,
    /// `[u, v, r]` body velocities (v to port, r counter-clockwise).
    pub nu: Vector3<f64>,
    /// Applied thrust (tau units) and azimuth (rad, positive = turn right).
    pub thrust: f64,
    pub azimuth: f64,
    /// The `tau` acting on the hull.
    pub tau: Tau,
    /// Total disturbance force, east and north (N).
    pub force_en: Vector2<f64>,
    /// PWM inputs being applied (us).
    pub steering_pwm: f64,
    pub throttle_pwm: f64,
}

impl Truth {
    pub fn north(&self) -> f64 {
        self.eta[1]
    }
    pub fn east(&self) -> f64 {
        self.eta[0]
    }
    /// NED yaw (rad, clockwise from north).
    pub fn yaw(&self) -> f64 {
        psi_to_yaw_ned(self.eta[2])
    }
    /// `(v_north, v_east, yaw_rate_ned)`.
    pub fn ned_velocity(&self) -> (f64, f64, f64) {
        body_velocity_to_ned(&self.nu, self.yaw())
    }
}

/// The simulated boat and its sensors.
#[derive(Debug, Clone)]
pub struct Physics {
    pub vessel: VesselParams,
    pub actuator: ActuatorParams,
    pub environment: EnvironmentConfig,
    pub sensors: SensorConfig,
    dt: f64,
    steps: u64,
    eta: Vector3<f64>,
    nu: Vector3<f64>,
    thruster: ThrusterResponse,
    gust: Vector2<f64>,
    steering_pwm: f64,
    throttle_pwm: f64,
    gust_rng: Rng,
    sensor_rng: Rng,
    /// Slow GPS error (north, east; m): first-order Gauss-Markov, own random stream.
    gps_wander: Vector2<f64>,
    wander_rng: Rng,
    gps: Option<GpsFix>,
    next_gps_t: f64,
    yaw_meas: f64,
}

impl Physics {
    /// A boat at rest at home, facing `sim.initial_yaw_deg`.
    pub fn new(c: &SitlConfig) -> Self {
        let yaw = c.sim.initial_yaw_deg.to_radians();
        let mut p = Physics {
            vessel: c.vessel,
            actuator: c.actuator,
            environment: c.environment.clone(),
            sensors: c.sensors.clone(),
            dt: 1.0 / c.sim.rate_hz,
            steps: 0,
            eta: Vector3::new(0.0, 0.0, yaw_ned_to_psi(yaw)),
            nu: Vector3::zeros(),
            thruster: ThrusterResponse::default(),
            gust: Vector2::zeros(),
            steering_pwm: c.actuator.pwm_trim,
            throttle_pwm: c.actuator.pwm_trim,
            gust_rng: Rng::stream(c.sim.seed, 1),
            sensor_rng: Rng::stream(c.sim.seed, 2),
            gps_wander: Vector2::zeros(),
            wander_rng: Rng::stream(c.sim.seed, 3),
            gps: None,
            next_gps_t: 0.0,
            yaw_meas: yaw,
        };
        p.sample_sensors();
        p
    }

    /// Fixed step (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    /// Simulated time in microseconds (exact, from the step count).
    pub fn time_us(&self) -> u64 {
        (self.steps as f64 * self.dt * 1e6).round() as u64
    }

    /// Put the boat at a pose (paper frame) with body velocities, e.g. for a scenario start.
    pub fn set_state(&mut self, eta: Vector3<f64>, nu: Vector3<f64>) {
        self.eta = eta;
        self.nu = nu;
    }

    /// Set the PWM inputs (us) applied from the next step on. Non-finite values are neutral.
    pub fn set_pwm(&mut self, steering: f64, throttle: f64) {
        let trim = self.actuator.pwm_trim;
        self.steering_pwm = if steering.is_finite() { steering } else { trim };
        self.throttle_pwm = if throttle.is_finite() { throttle } else { trim };
    }

    /// The constant disturbance force, east and north (N).
    fn constant_force(&self) -> Vector2<f64> {
        let d = &self.environment;
        // The force comes FROM `from_deg`, so it pushes towards from_deg + 180.
        let to = d.from_deg.to_radians() + std::f64::consts::PI;
        Vector2::new(d.force_n * to.sin(), d.force_n * to.cos())
    }

    /// Advance one fixed step.
    pub fn step(&mut self) {
        let dt = self.dt;
        // Actuators: first-order thrust lag, rate-limited azimuth.
        let tau = (self.thruster).step(&self.actuator, self.steering_pwm, self.throttle_pwm, dt);

        // Gusts: first-order Gauss-Markov per axis, held over the step.
        let d = &self.environment;
        if d.gust_std_n > 0.0 {
            let phi = (-dt / d.gust_time_constant_s).exp();
            let q = d.gust_std_n * (1.0 - phi * phi).sqrt();
            self.gust = Vector2::new(
                phi * self.gust[0] + q * self.gust_rng.normal(),
                phi * self.gust[1] + q * self.gust_rng.normal(),
            );
        } else {
            self.gust = Vector2::zeros();
        }
        let f = self.constant_force() + self.gust;
        let dist = Disturbance {
            force_east: f[0],
            force_north: f[1],
        };

        // RK4 of eq (1)-(2); the world-frame force is rotated into the body at each stage.
        let v = &self.vessel;
        let deriv = |eta: &Vector3<f64>, nu: &Vector3<f64>| {
            let fb = dist.body_force(eta[2]);
            (eta_dot(eta[2], nu), v.nu_dot(nu, &tau, &fb))
        };
        let (e0, n0) = (self.eta, self.nu);
        let (k1e, k1n) = deriv(&e0, &n0);
        let (k2e, k2n) = deriv(&(e0 + k1e * (dt / 2.0)), &(n0 + k1n * (dt / 2.0)));
        let (k3e, k3n) = deriv(&(e0 + k2e * (dt / 2.0)), &(n0 + k2n * (dt / 2.0)));
        let (k4e, k4n) = deriv(&(e0 + k3e * dt), &(n0 + k3n * dt));
        let eta = e0 + (k1e + 2.0 * k2e + 2.0 * k3e + k4e) * (dt / 6.0);
        let nu = n0 + (k1n + 2.0 * k2n + 2.0 * k3n + k4n) * (dt / 6.0);
        if eta.iter().chain(nu.iter()).all(|x| x.is_finite()) {
            self.eta = Vector3::new(eta[0], eta[1], wrap_pi(eta[2]));
            self.nu = nu;
        } else {
            tracing::error!("non-finite vessel state; step discarded");
        }
        self.steps += 1;
        self.sample_sensors();
    }

    /// Advance `n` steps.
    pub fn run(&mut self, n: u64) {
        for _ in 0..n {
            self.step();
        }
    }

    fn sample_sensors(&mut self) {
        let t = self.time();
        let truth = self.truth();
        let s = &self.sensors;
        let cn = s.compass_noise_deg.to_radians();
        self.yaw_meas = wrap_pi(truth.yaw() + cn * self.sensor_rng.normal());
        if t + 1e-9 >= self.next_gps_t {
            self.next_gps_t += 1.0 / s.gps_rate_hz;
            if self.next_gps_t <= t {
                self.next_gps_t = t + 1.0 / s.gps_rate_hz;
            }
            // The receiver's slow error (multipath, ionosphere) is correlated over minutes:
            // a first-order Gauss-Markov process per axis, sampled at the fix rate, on top of
            // the white noise. It runs through dropouts (the sky does not wait).
            let (w_std, w_tc) = (s.gps_wander_m, s.gps_wander_tc_s);
            if w_std > 0.0 && w_tc > 0.0 {
                let phi = (-1.0 / (s.gps_rate_hz * w_tc)).exp();
                let q = w_std * (1.0 - phi * phi).sqrt();
                let r = &mut self.wander_rng;
                self.gps_wander = Vector2::new(
                    phi * self.gps_wander[0] + q * r.normal(),
                    phi * self.gps_wander[1] + q * r.normal(),
                );
            } else {
                self.gps_wander = Vector2::zeros();
            }
            let wander = self.gps_wander;
            if s.gps_dropout {
                self.gps = None;
            } else {
                let (vn, ve, _) = truth.ned_velocity();
                let (pn, vnoise) = (s.gps_noise_m, s.gps_vel_noise_m_s);
                let r = &mut self.sensor_rng;
                self.gps = Some(GpsFix {
                    t,
                    north: truth.north() + wander[0] + pn * r.normal(),
                    east: truth.east() + wander[1] + pn * r.normal(),
                    v_north: vn + vnoise * r.normal(),
                    v_east: ve + vnoise * r.normal(),
                });
            }
        } else if s.gps_dropout {
            self.gps = None;
        }
    }

    /// The GPS's slow error (north, east; m) now: what the wander adds to each fix.
    pub fn gps_wander(&self) -> Vector2<f64> {
        self.gps_wander
    }

    pub fn truth(&self) -> Truth {
        Truth {
            t: self.time(),
            eta: self.eta,
            nu: self.nu,
            thrust: self.thruster.thrust,
            azimuth: self.thruster.azimuth,
            tau: self.thruster.tau(&self.actuator),
            force_en: self.constant_force() + self.gust,
            steering_pwm: self.steering_pwm,
            throttle_pwm: self.throttle_pwm,
        }
    }

    pub fn measurement(&self) -> Measurement {
        let (_, _, yaw_rate) = self.truth().ned_velocity();
        Measurement {
            gps: self.gps,
            yaw: self.yaw_meas,
            yaw_rate,
        }
    }
}

/// CSV writer of the truth state (one row per call).
pub struct TruthLog<W: std::io::Write> {
    out: W,
}

impl<W: std::io::Write> TruthLog<W> {
    pub const HEADER: &'static str =
        "t,north,east,yaw_deg,x_east,y_north,psi,u,v,r,thrust,azimuth_deg,tau_x,tau_y,force_east,force_north,steering_pwm,throttle_pwm";

    pub fn new(mut out: W) -> std::io::Result<Self> {
        writeln!(out, "{}", Self::HEADER)?;
        Ok(TruthLog { out })
    }

    pub fn write(&mut self, t: &Truth) -> std::io::Result<()> {
        writeln!(
            self.out,
            "{:.3},{:.4},{:.4},{:.3},{:.4},{:.4},{:.5},{:.4},{:.4},{:.5},{:.4},{:.3},{:.4},{:.4},{:.3},{:.3},{:.0},{:.0}",
            t.t,
            t.north(),
            t.east(),
            t.yaw().to_degrees(),
            t.eta[0],
            t.eta[1],
            t.eta[2],
            t.nu[0],
            t.nu[1],
            t.nu[2],
            t.thrust,
            t.azimuth.to_degrees(),
            t.tau[0],
            t.tau[1],
            t.force_en[0],
            t.force_en[1],
            t.steering_pwm,
            t.throttle_pwm
        )
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet() -> SitlConfig {
        let mut c = SitlConfig::default();
        c.sensors.gps_noise_m = 0.0;
        c.sensors.gps_vel_noise_m_s = 0.0;
        c.sensors.compass_noise_deg = 0.0;
        c
    }

    #[test]
    fn rests_without_input_and_reaches_steady_surge() {
        let mut p = Physics::new(&quiet());
        p.run(1000);
        assert!(p.truth().eta.norm() < 1e-12 || p.truth().eta[2].abs() > 0.0);
        assert!(p.truth().nu.norm() < 1e-12);
        // Full forward, centred: u -> -b1 T / a11 = 0.2 * 1.2 / 0.1 = 2.4 m/s, heading north.
        p.set_pwm(1500.0, 1900.0);
        p.run(100 * 120);
        let t = p.truth();
        assert!((t.nu[0] - 2.4).abs() < 0.01, "{:?}", t.nu);
        let (vn, ve, _) = t.ned_velocity();
        assert!(vn > 2.3 && ve.abs() < 1e-6);
        let m = p.measurement();
        let g = m.gps.unwrap();
        assert!(
            (g.north - t.north()).abs() < 2.4 / 5.0 + 1e-6,
            "held at most one GPS period"
        );
    }

    #[test]
    fn right_steering_turns_clockwise() {
        let mut p = Physics::new(&quiet());
        p.set_pwm(1800.0, 1800.0);
        p.run(500);
        let (_, _, yaw_rate) = p.truth().ned_velocity();
        assert!(
            yaw_rate > 0.0,
            "NED yaw rate {yaw_rate} should be clockwise positive"
        );
        assert!(p.truth().yaw() > 0.0);
    }

    #[test]
    fn constant_force_pushes_downwind_and_thrust_lags() {
        let mut c = quiet();
        c.environment.force_n = 10.0;
        c.environment.from_deg = 0.0; // from the north
        let mut p = Physics::new(&c);
        p.run(1000);
        assert!(
            p.truth().north() < -0.1,
            "pushed south: {}",
            p.truth().north()
        );
        let mut p = Physics::new(&quiet());
        p.set_pwm(1500.0, 1900.0);
        p.step();
        assert!(p.truth().thrust > 0.0 && p.truth().thrust < 0.1);
        p.set_pwm(1900.0, 1900.0);
        p.run(10);
        // 90 deg/s for 0.1 s.
        assert!((p.truth().azimuth.to_degrees() - 9.0).abs() < 1e-6);
    }

    #[test]
    fn seeded_gusts_and_noise_are_reproducible() {
        let mut c = SitlConfig::default();
        c.environment.gust_std_n = 5.0;
        let mut a = Physics::new(&c);
        let mut b = Physics::new(&c);
        a.run(500);
        b.run(500);
        assert_eq!(a.truth(), b.truth());
        assert_eq!(a.measurement(), b.measurement());
        c.sim.seed = 2;
        let mut d = Physics::new(&c);
        d.run(500);
        assert_ne!(a.truth().eta, d.truth().eta);
    }

    #[test]
    fn gps_rate_and_dropout() {
        let mut c = SitlConfig::default();
        c.sensors.gps_rate_hz = 5.0;
        let mut p = Physics::new(&c);
        let mut fixes = std::collections::BTreeSet::new();
        for _ in 0..100 {
            p.step();
            fixes.insert((p.measurement().gps.unwrap().t * 1000.0).round() as i64);
        }
        assert_eq!(fixes.len(), 6, "fixes at 0, 0.2, ..., 1.0 s: {fixes:?}");
        p.sensors.gps_dropout = true;
        p.step();
        assert!(p.measurement().gps.is_none());
    }

    #[test]
    fn nan_pwm_is_neutral() {
        let mut p = Physics::new(&quiet());
        p.set_pwm(f64::NAN, f64::INFINITY);
        p.run(100);
        assert!(p.truth().nu.norm() < 1e-12);
    }
}
