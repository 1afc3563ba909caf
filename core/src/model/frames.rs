//! Every frame conversion of holdfast, in one place.
//!
//! - **Paper frame** (eq 2-3): X east, Y north, `psi` from the X axis counter-clockwise; body
//!   `u` forward, `v` to port, `r` counter-clockwise.
//! - **MAVLink / ArduPilot**: local NED (north, east, down), yaw from north clockwise; body
//!   forward-right-down, yaw rate clockwise positive.
//! - **WGS84**: latitude, longitude (degrees) and height; converted to a local NED frame at a
//!   home point through ECEF, exact to well under 1 cm within 2 km.
//! - **Goal frame**: the paper maps any goal pose to the origin (Section 2.2); [`relative_state`]
//!   does that and applies eq (3).

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::vessel::State;

/// Wrap an angle to `(-pi, pi]`.
pub fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w > PI {
        w - TAU
    } else {
        w
    }
}

/// Wrap an angle to `[0, 2 pi)`.
pub fn wrap_2pi(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w >= TAU {
        0.0
    } else {
        w
    }
}

/// NED yaw (from north, clockwise) to paper heading (from east, counter-clockwise), wrapped.
pub fn yaw_ned_to_psi(yaw: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - yaw)
}

/// Paper heading to NED yaw, wrapped to `(-pi, pi]` as in MAVLink ATTITUDE.
pub fn psi_to_yaw_ned(psi: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - psi)
}

/// A pose in the paper's global frame: X east (m), Y north (m), psi (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub psi: f64,
}

impl Pose {
    pub fn new(x: f64, y: f64, psi: f64) -> Self {
        Pose { x, y, psi }
    }

    /// From local NED north/east (m) and NED yaw (rad).
    pub fn from_ned(north: f64, east: f64, yaw: f64) -> Self {
        Pose {
            x: east,
            y: north,
            psi: yaw_ned_to_psi(yaw),
        }
    }

    /// `(north, east, yaw)` in local NED.
    pub fn to_ned(&self) -> (f64, f64, f64) {
        (self.y, self.x, psi_to_yaw_ned(self.psi))
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.psi.is_finite()
    }
}

/// Body velocities `[u, v, r]` (paper: v to port, r counter-clockwise) from NED ground velocity
/// (m/s), NED yaw (rad) and the NED yaw rate (rad/s, clockwise positive).
pub fn body_velocity_from_ned(v_north: f64, v_east: f64, yaw: f64, yaw_rate: f64) -> Vector3<f64> {
    let (s, c) = yaw.sin_cos();
    let forward = v_north * c + v_east * s;
    let right = -v_north * s + v_east * c;
    Vector3::new(forward, -right, -yaw_rate)
}

/// NED ground velocity `(v_north, v_east)` and NED yaw rate from body velocities.
pub fn body_velocity_to_ned(nu: &Vector3<f64>, yaw: f64) -> (f64, f64, f64) {
    let (s, c) = yaw.sin_cos();
    let (forward, right) = (nu[0], -nu[1]);
    (forward * c - right * s, forward * s + right * c, -nu[2])
}

/// The state `x = [u, v, r, z1, z2, psi]` of eq (5) relative to `goal`: the global frame is
/// translated and rotated so that the goal is the origin with heading 0 (Section 2.2), the
/// heading error is wrapped to `(-pi, pi]` (the paper does not say; unwrapped, a boat near
/// `+-pi` would turn a full circle), then eq (3) gives `z1, z2`.
pub fn relative_state(pose: &Pose, nu: &Vector3<f64>, goal: &Pose) -> State {
    let (sg, cg) = goal.psi.sin_cos();
    let (dx, dy) = (pose.x - goal.x, pose.y - goal.y);
    let gx = cg * dx + sg * dy;
    let gy = -sg * dx + cg * dy;
    let psi = wrap_pi(pose.psi - goal.psi);
    let (s, c) = psi.sin_cos();
    State::from([nu[0], nu[1], nu[2], gx * c + gy * s, -gx * s + gy * c, psi])
}

/// Inverse of [`relative_state`] for the position part: the global pose of a state.
pub fn pose_from_state(x: &State, goal: &Pose) -> Pose {
    let (s, c) = x[5].sin_cos();
    let (z1, z2) = (x[3], x[4]);
    let gx = z1 * c - z2 * s;
    let gy = z1 * s + z2 * c;
    let (sg, cg) = goal.psi.sin_cos();
    Pose {
        x: goal.x + cg * gx - sg * gy,
        y: goal.y + sg * gx + cg * gy,
        psi: wrap_pi(goal.psi + x[5]),
    }
}

/// A WGS84 position: latitude and longitude in degrees, height above the ellipsoid in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeoPoint {
    pub lat_deg: f64,
    pub lon_deg: f64,
    #[serde(default)]
    pub alt_m: f64,
}

impl GeoPoint {
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        GeoPoint {
            lat_deg,
            lon_deg,
            alt_m,
        }
    }

    /// From MAVLink integer degE7 and millimetres.
    pub fn from_e7(lat_e7: i32, lon_e7: i32, alt_mm: i32) -> Self {
        GeoPoint {
            lat_deg: lat_e7 as f64 * 1e-7,
            lon_deg: lon_e7 as f64 * 1e-7,
            alt_m: alt_mm as f64 * 1e-3,
        }
    }

    /// To MAVLink integer degE7 and millimetres (rounded).
    pub fn to_e7(&self) -> (i32, i32, i32) {
        (
            (self.lat_deg * 1e7).round() as i32,
            (self.lon_deg * 1e7).round() as i32,
            (self.alt_m * 1e3).round() as i32,
        )
    }

    pub fn is_valid(&self) -> bool {
        self.lat_deg.is_finite()
            && self.lon_deg.is_finite()
            && self.alt_m.is_finite()
            && self.lat_deg.abs() <= 90.0
            && self.lon_deg.abs() <= 180.0
    }

    fn ecef(&self) -> Vector3<f64> {
        let (lat, lon) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (sl, cl) = lat.sin_cos();
        let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
        Vector3::new(
            (n + self.alt_m) * cl * lon.cos(),
            (n + self.alt_m) * cl * lon.sin(),
            (n * (1.0 - WGS84_E2) + self.alt_m) * sl,
        )
    }

    fn from_ecef(p: &Vector3<f64>) -> GeoPoint {
        // Bowring's iteration; three rounds reach sub-millimetre accuracy near the surface.
        let lon = p.y.atan2(p.x);
        let rho = (p.x * p.x + p.y * p.y).sqrt();
        let mut lat = p.z.atan2(rho * (1.0 - WGS84_E2));
        let mut alt = 0.0;
        for _ in 0..4 {
            let sl = lat.sin();
            let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
            alt = if lat.cos().abs() > 1e-9 {
                rho / lat.cos() - n
            } else {
                p.z.abs() - n * (1.0 - WGS84_E2)
            };
            lat = p.z.atan2(rho * (1.0 - WGS84_E2 * n / (n + alt)));
        }
        GeoPoint {
            lat_deg: lat.to_degrees(),
            lon_deg: lon.to_degrees(),
            alt_m: alt,
        }
    }
}

const WGS84_A: f64 = 6_378_137.0;
const WGS84_F: f64 = 1.0 / 298.257_223_563;
const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A local NED tangent frame at a home point (the EKF origin of ArduPilot).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    home: GeoPoint,
    home_ecef: Vector3<f64>,
    /// Rows: north, east, down unit vectors in ECEF.
    rot: nalgebra::Matrix3<f64>,
}

impl LocalFrame {
    pub fn new(home: GeoPoint) -> Self {
        let (lat, lon) = (home.lat_deg.to_radians(), home.lon_deg.to_radians());
        let (sl, cl) = lat.sin_cos();
        let (so, co) = lon.sin_cos();
        let rot = nalgebra::Matrix3::new(
            -sl * co,
            -sl * so,
            cl, //
            -so,
            co,
            0.0, //
            -cl * co,
            -cl * so,
            -sl,
        );
        LocalFrame {
            home,
            home_ecef: home.ecef(),
            rot,
        }
    }

    pub fn home(&self) -> GeoPoint {
        self.home
    }

    /// `[north, east, down]` in metres of a WGS84 point.
    pub fn to_ned(&self, p: &GeoPoint) -> Vector3<f64> {
        self.rot * (p.ecef() - self.home_ecef)
    }

    /// The WGS84 point at local `[north, east, down]`.
    pub fn from_ned(&self, ned: &Vector3<f64>) -> GeoPoint {
        GeoPoint::from_ecef(&(self.home_ecef + self.rot.transpose() * ned))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn angle_close(a: f64, b: f64) -> bool {
        wrap_pi(a - b).abs() < 1e-9
    }

    #[test]
    fn cardinal_headings() {
        // Facing north: NED yaw 0, paper psi = pi/2. Facing east: yaw pi/2, psi 0.
        assert!(angle_close(yaw_ned_to_psi(0.0), FRAC_PI_2));
        assert!(angle_close(yaw_ned_to_psi(FRAC_PI_2), 0.0));
        assert!(angle_close(yaw_ned_to_psi(PI), -FRAC_PI_2));
        // A boat heading north moving north at 1 m/s has u = 1, v = 0.
        let nu = body_velocity_from_ned(1.0, 0.0, 0.0, 0.0);
        assert!((nu[0] - 1.0).abs() < 1e-12 && nu[1].abs() < 1e-12);
        // Heading north, drifting west (to port): v > 0. Turning right (cw): r < 0.
        let nu = body_velocity_from_ned(0.0, -1.0, 0.0, 0.3);
        assert!((nu[1] - 1.0).abs() < 1e-12 && (nu[2] + 0.3).abs() < 1e-12);
    }

    #[test]
    fn charles_river_home_round_trip_at_2km() {
        let f = LocalFrame::new(GeoPoint::new(42.3601, -71.0942, 0.0));
        for (n, e) in [(2000.0, 0.0), (0.0, -2000.0), (-1414.0, 1414.0), (1.0, 1.0)] {
            let ned = Vector3::new(n, e, 0.0);
            let back = f.to_ned(&f.from_ned(&ned));
            assert!((back - ned).norm() < 1e-3, "{ned:?} -> {back:?}");
        }
        // One degree of latitude there is about 111.1 km.
        let d = f.to_ned(&GeoPoint::new(42.3701, -71.0942, 0.0));
        assert!((d[0] - 1110.6).abs() < 2.0 && d[1].abs() < 0.01, "{d:?}");
    }

    proptest! {
        #[test]
        fn heading_round_trip(psi in -10.0f64..10.0) {
            prop_assert!(angle_close(yaw_ned_to_psi(psi_to_yaw_ned(psi)), psi));
            let w = wrap_pi(psi);
            prop_assert!(w > -PI - 1e-12 && w <= PI + 1e-12);
            let w2 = wrap_2pi(psi);
            prop_assert!((0.0..TAU).contains(&w2));
        }

        #[test]
        fn body_velocity_round_trip(vn in -5.0f64..5.0, ve in -5.0f64..5.0,
                                    yaw in -4.0f64..4.0, rate in -1.0f64..1.0) {
            let nu = body_velocity_from_ned(vn, ve, yaw, rate);
            let (n2, e2, r2) = body_velocity_to_ned(&nu, yaw);
            prop_assert!((n2 - vn).abs() < 1e-9 && (e2 - ve).abs() < 1e-9 && (r2 - rate).abs() < 1e-12);
            // Speed is frame-independent.
            prop_assert!((nu[0].hypot(nu[1]) - vn.hypot(ve)).abs() < 1e-9);
        }

        #[test]
        fn relative_state_round_trip(x in -100.0f64..100.0, y in -100.0f64..100.0, psi in -7.0f64..7.0,
                                     gx in -100.0f64..100.0, gy in -100.0f64..100.0, gpsi in -7.0f64..7.0) {
            let pose = Pose::new(x, y, psi);
            let goal = Pose::new(gx, gy, gpsi);
            let s = relative_state(&pose, &Vector3::zeros(), &goal);
            let back = pose_from_state(&s, &goal);
            prop_assert!((back.x - x).abs() < 1e-9 && (back.y - y).abs() < 1e-9);
            prop_assert!(angle_close(back.psi, psi));
            // Distance to the goal is preserved by eq (3).
            prop_assert!((s[3].hypot(s[4]) - (x - gx).hypot(y - gy)).abs() < 1e-9);
        }

        #[test]
        fn ned_pose_round_trip(n in -1e3f64..1e3, e in -1e3f64..1e3, yaw in -4.0f64..4.0) {
            let p = Pose::from_ned(n, e, yaw);
            let (n2, e2, y2) = p.to_ned();
            prop_assert!((n2 - n).abs() < 1e-12 && (e2 - e).abs() < 1e-12 && angle_close(y2, yaw));
        }

        #[test]
        fn geodesy_round_trip_within_2km(lat in -70.0f64..70.0, lon in -179.0f64..179.0,
                                         n in -2000.0f64..2000.0, e in -2000.0f64..2000.0, d in -50.0f64..50.0) {
            let f = LocalFrame::new(GeoPoint::new(lat, lon, 10.0));
            let ned = Vector3::new(n, e, d);
            let g = f.from_ned(&ned);
            prop_assert!(g.is_valid());
            prop_assert!((f.to_ned(&g) - ned).norm() < 0.01);
            // degE7 quantisation costs at most ~1.1 cm per axis.
            let (la, lo, al) = g.to_e7();
            let q = f.to_ned(&GeoPoint::from_e7(la, lo, al));
            prop_assert!((q - ned).norm() < 0.02);
        }
    }
}
