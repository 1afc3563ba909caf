//! The state estimate of eq (5) relative to the target, from GLOBAL_POSITION_INT (position,
//! NED velocity) and ATTITUDE (yaw, yaw rate). Pure: samples in, estimates out; every frame
//! conversion is `holdfast_core::model::frames`.
//!
//! Times are the autopilot's `time_boot_ms` in seconds. A sample with a NaN, infinite or
//! out-of-range field is refused whole and leaves the previous one in place (which then ages
//! into staleness). The samples are kept as they came: the controller's state is smoothed by
//! the estimator (`super::station`), which is fed the samples accepted here.

use holdfast_core::model::frames::{
    body_velocity_from_ned, relative_state, wrap_pi, GeoPoint, LocalFrame, Pose,
};
use holdfast_core::model::vessel::State;
use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA};
use nalgebra::Vector3;

/// Why a telemetry sample was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Reject {
    #[error("no position (lat = lon = 0)")]
    NoFix,
    #[error("{0} out of range")]
    OutOfRange(&'static str),
    #[error("{0} is not finite")]
    NotFinite(&'static str),
    #[error("older than the previous sample")]
    Old,
    #[error("{0} moved further than the boat can")]
    Jump(&'static str),
}

/// A position sample in the local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionSample {
    pub t: f64,
    pub geo: GeoPoint,
    pub north: f64,
    pub east: f64,
    pub v_north: f64,
    pub v_east: f64,
}

/// An attitude sample (NED yaw, clockwise yaw rate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeSample {
    pub t: f64,
    pub yaw: f64,
    pub yaw_rate: f64,
}

/// A pose with body velocities `[u, v, r]` in the paper's frames, and its time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub t: f64,
    pub pose: Pose,
    pub nu: Vector3<f64>,
}

impl Estimate {
    /// `x` of eq (5) about `goal` (Section 2.2: the goal mapped to the origin, eq 3).
    pub fn relative_to(&self, goal: &Pose) -> State {
        relative_state(&self.pose, &self.nu, goal)
    }
}

/// Largest believable ground speed (m/s) and yaw rate (rad/s) of a small boat.
const MAX_SPEED: f64 = 30.0;
const MAX_YAW_RATE: f64 = 10.0;
/// A jump back in `time_boot_ms` larger than this (s) is an autopilot reboot.
const REBOOT_JUMP: f64 = 1.0;

/// The plausibility gate: a position further than `JUMP_SPEED * dt + JUMP_MARGIN_M` from the
/// prediction, or a yaw further than `JUMP_YAW_RATE * dt + JUMP_MARGIN_RAD`, is refused. The
/// margins cover GPS and compass noise and an EKF's small corrections; the speeds are beyond
/// what a small boat does (10 m/s, 2 rad/s).
const JUMP_SPEED: f64 = 10.0;
const JUMP_MARGIN_M: f64 = 3.0;
const JUMP_YAW_RATE: f64 = 2.0;
const JUMP_MARGIN_RAD: f64 = 0.5;
/// After this many refusals in a row the new value is taken as the truth (an EKF reset, a
/// new GPS) and [`Telemetry::take_jump`] says so once: holdfast lets go.
const JUMPS_TO_REANCHOR: u32 = 3;

/// The latest position and attitude, and the local NED frame they are expressed in (its
/// origin is the first fix heard).
#[derive(Debug, Clone, Default)]
pub struct Telemetry {
    frame: Option<LocalFrame>,
    position: Option<PositionSample>,
    attitude: Option<AttitudeSample>,
    /// Refusals in a row by the plausibility gate, of position and of yaw.
    position_jumps: u32,
    yaw_jumps: u32,
    /// A run of refusals ended with the new value taken: not yet reported.
    jumped: Option<&'static str>,
}

impl Telemetry {
    pub fn new() -> Self {
        Telemetry::default()
    }

    pub fn frame(&self) -> Option<&LocalFrame> {
        self.frame.as_ref()
    }

    pub fn position(&self) -> Option<&PositionSample> {
        self.position.as_ref()
    }

    pub fn attitude(&self) -> Option<&AttitudeSample> {
        self.attitude.as_ref()
    }

    /// Forget the samples (not the frame): an autopilot reboot or a new link.
    pub fn clear(&mut self) {
        self.position = None;
        self.attitude = None;
        self.position_jumps = 0;
        self.yaw_jumps = 0;
    }

    /// A run of refused jumps ended with the new value taken (`"position"` or `"heading"`),
    /// once.
    pub fn take_jump(&mut self) -> Option<&'static str> {
        self.jumped.take()
    }

    /// The gate for a value `err` off its prediction over `dt`: `Ok` passes (after a run of
    /// refusals it re-anchors and marks `jumped`), `Err` refuses.
    fn gate(
        count: &mut u32,
        jumped: &mut Option<&'static str>,
        what: &'static str,
        err: f64,
        limit: f64,
    ) -> Result<(), Reject> {
        if err <= limit {
            *count = 0;
            return Ok(());
        }
        *count += 1;
        if *count < JUMPS_TO_REANCHOR {
            return Err(Reject::Jump(what));
        }
        *count = 0;
        *jumped = Some(what);
        Ok(())
    }

    fn check_time(prev: Option<f64>, t: f64) -> Result<bool, Reject> {
        match prev {
            Some(p) if t < p - REBOOT_JUMP => Ok(true),
            Some(p) if t < p => Err(Reject::Old),
            _ => Ok(false),
        }
    }

    pub fn on_global_position(&mut self, m: &GLOBAL_POSITION_INT_DATA) -> Result<(), Reject> {
        if m.lat == 0 && m.lon == 0 {
            return Err(Reject::NoFix);
        }
        if m.lat.unsigned_abs() > 900_000_000 {
            return Err(Reject::OutOfRange("lat"));
        }
        if m.lon.unsigned_abs() > 1_800_000_000 {
            return Err(Reject::OutOfRange("lon"));
        }
        let (v_north, v_east) = (m.vx as f64 * 0.01, m.vy as f64 * 0.01);
        if v_north.hypot(v_east) > MAX_SPEED {
            return Err(Reject::OutOfRange("vx/vy"));
        }
        let t = m.time_boot_ms as f64 * 1e-3;
        if Self::check_time(self.position.map(|p| p.t), t)? {
            self.clear();
        }
        let geo = GeoPoint::from_e7(m.lat, m.lon, 0);
        let frame = *self.frame.get_or_insert_with(|| LocalFrame::new(geo));
        let ned = frame.to_ned(&geo);
        if !(ned[0].is_finite() && ned[1].is_finite()) {
            return Err(Reject::NotFinite("position"));
        }
        let (north, east) = (ned[0], ned[1]);
        if let Some(prev) = self.position.filter(|p| t >= p.t) {
            let dt = t - prev.t;
            let off = (north - (prev.north + prev.v_north * dt))
                .hypot(east - (prev.east + prev.v_east * dt));
            let limit = JUMP_SPEED * dt + JUMP_MARGIN_M;
            Self::gate(
                &mut self.position_jumps,
                &mut self.jumped,
                "position",
                off,
                limit,
            )?;
        }
        self.position = Some(PositionSample {
            t,
            geo,
            north,
            east,
            v_north,
            v_east,
        });
        Ok(())
    }

    pub fn on_attitude(&mut self, m: &ATTITUDE_DATA) -> Result<(), Reject> {
        let (yaw, rate) = (m.yaw as f64, m.yawspeed as f64);
        if !yaw.is_finite() {
            return Err(Reject::NotFinite("yaw"));
        }
        if !rate.is_finite() {
            return Err(Reject::NotFinite("yawspeed"));
        }
        if yaw.abs() > 2.0 * std::f64::consts::PI + 1e-3 {
            return Err(Reject::OutOfRange("yaw"));
        }
        if rate.abs() > MAX_YAW_RATE {
            return Err(Reject::OutOfRange("yawspeed"));
        }
        let t = m.time_boot_ms as f64 * 1e-3;
        if Self::check_time(self.attitude.map(|a| a.t), t)? {
            self.clear();
        }
        if let Some(prev) = self.attitude.filter(|p| t >= p.t) {
            let dt = t - prev.t;
            let off = wrap_pi(yaw - (prev.yaw + prev.yaw_rate * dt)).abs();
            let limit = JUMP_YAW_RATE * dt + JUMP_MARGIN_RAD;
            Self::gate(&mut self.yaw_jumps, &mut self.jumped, "heading", off, limit)?;
        }
        self.attitude = Some(AttitudeSample {
            t,
            yaw,
            yaw_rate: rate,
        });
        Ok(())
    }

    /// Age (s) of the older of the two samples at autopilot time `now`; `None` without both.
    pub fn age(&self, now: f64) -> Option<f64> {
        let (p, a) = (self.position?, self.attitude?);
        Some(now - p.t.min(a.t))
    }

    /// Both samples exist and are younger than `limit` at `now`.
    pub fn fresh(&self, now: f64, limit: f64) -> bool {
        self.age(now).is_some_and(|age| age <= limit)
    }

    /// Time of the newer sample.
    pub fn latest_t(&self) -> Option<f64> {
        Some(self.position?.t.max(self.attitude?.t))
    }

    /// The pose and body velocities in the paper's frames (Section 2.1).
    pub fn estimate(&self) -> Option<Estimate> {
        let (p, a) = (self.position?, self.attitude?);
        let pose = Pose::from_ned(p.north, p.east, a.yaw);
        let nu = body_velocity_from_ned(p.v_north, p.v_east, a.yaw, a.yaw_rate);
        Some(Estimate {
            t: p.t.max(a.t),
            pose,
            nu,
        })
    }

    /// A WGS84 point and a NED yaw as a pose in the local frame (for a DO_REPOSITION target).
    pub fn pose_of(&self, geo: &GeoPoint, yaw: f64) -> Option<Pose> {
        let frame = self.frame?;
        let ned = frame.to_ned(&GeoPoint::new(geo.lat_deg, geo.lon_deg, 0.0));
        let pose = Pose::from_ned(ned[0], ned[1], yaw);
        pose.is_finite().then_some(pose)
    }

    /// A local pose as WGS84 (for logs and STATUSTEXT).
    pub fn geo_of(&self, pose: &Pose) -> Option<GeoPoint> {
        let (n, e, _) = pose.to_ned();
        Some(self.frame?.from_ned(&Vector3::new(n, e, 0.0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use holdfast_core::model::frames::LocalFrame;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    const HOME: (f64, f64) = (42.3601, -71.0942);

    fn gpi(t_ms: u32, north: f64, east: f64, vn: f64, ve: f64) -> GLOBAL_POSITION_INT_DATA {
        let f = LocalFrame::new(GeoPoint::new(HOME.0, HOME.1, 0.0));
        let g = f.from_ned(&Vector3::new(north, east, 0.0));
        let (lat, lon, _) = g.to_e7();
        GLOBAL_POSITION_INT_DATA {
            time_boot_ms: t_ms,
            lat,
            lon,
            vx: (vn * 100.0).round() as i16,
            vy: (ve * 100.0).round() as i16,
            ..Default::default()
        }
    }

    fn att(t_ms: u32, yaw: f64, rate: f64) -> ATTITUDE_DATA {
        ATTITUDE_DATA {
            time_boot_ms: t_ms,
            yaw: yaw as f32,
            yawspeed: rate as f32,
            ..Default::default()
        }
    }

    #[test]
    fn jumps_are_refused_then_reanchored_once() {
        let mut t = Telemetry::new();
        t.on_global_position(&gpi(1000, 0.0, 0.0, 1.0, 0.0))
            .unwrap();
        t.on_attitude(&att(1000, 0.0, 0.0)).unwrap();
        // 1 km away a tenth of a second later: refused twice, the previous sample stands.
        for i in 1..=2 {
            let r = t.on_global_position(&gpi(1000 + 100 * i, 1000.0, 0.0, 1.0, 0.0));
            assert_eq!(r, Err(Reject::Jump("position")));
            assert_eq!(t.position().unwrap().t, 1.0);
        }
        assert_eq!(t.take_jump(), None);
        // The third in a row is taken as the new truth, and said once.
        t.on_global_position(&gpi(1300, 1000.0, 0.0, 1.0, 0.0))
            .unwrap();
        assert!(
            (t.position().unwrap().north - 1000.0).abs() < 0.01,
            "no smoothing across it"
        );
        assert_eq!(t.take_jump(), Some("position"));
        assert_eq!(t.take_jump(), None);
        // Normal motion passes: 0.1 m per 0.1 s at 1 m/s, and GPS noise of a metre.
        t.on_global_position(&gpi(1400, 1000.1, 1.0, 1.0, 0.0))
            .unwrap();
        // A heading flip of 180 deg in 0.1 s is refused; 10 deg is not.
        assert_eq!(
            t.on_attitude(&att(1100, PI, 0.0)),
            Err(Reject::Jump("heading"))
        );
        t.on_attitude(&att(1200, 0.17, 0.0)).unwrap();
    }

    #[test]
    fn boat_north_of_goal_facing_north() {
        let mut t = Telemetry::new();
        t.on_global_position(&gpi(1000, 0.0, 0.0, 0.0, 0.0))
            .unwrap();
        t.on_attitude(&att(1000, 0.0, 0.0)).unwrap();
        let goal = t.estimate().unwrap().pose;
        t.on_global_position(&gpi(1100, 3.0, 0.0, 1.0, 0.0))
            .unwrap();
        t.on_attitude(&att(1100, 0.0, 0.2)).unwrap();
        let x = t.estimate().unwrap().relative_to(&goal);
        // Goal heading north (psi = pi/2); 3 m ahead along the goal's X axis: z1 = 3.
        assert!((x[3] - 3.0).abs() < 0.02 && x[4].abs() < 0.02, "{x:?}");
        // Moving forward at 1 m/s, turning clockwise: u = 1, r = -0.2 (paper r is ccw).
        assert!((x[0] - 1.0).abs() < 1e-6 && (x[2] + 0.2).abs() < 1e-6);
        assert!(x[5].abs() < 1e-9);
        assert!((goal.psi - FRAC_PI_2).abs() < 1e-6);
    }

    #[test]
    fn refuses_bad_samples_and_keeps_the_last_good_one() {
        let mut t = Telemetry::new();
        assert_eq!(
            t.on_global_position(&GLOBAL_POSITION_INT_DATA::default()),
            Err(Reject::NoFix)
        );
        t.on_global_position(&gpi(900, 0.0, 0.0, 0.0, 0.0)).unwrap();
        t.on_global_position(&gpi(1000, 1.0, 2.0, 0.0, 0.0))
            .unwrap();
        let bad_lat = GLOBAL_POSITION_INT_DATA {
            lat: 950_000_000,
            ..gpi(1100, 0.0, 0.0, 0.0, 0.0)
        };
        assert_eq!(
            t.on_global_position(&bad_lat),
            Err(Reject::OutOfRange("lat"))
        );
        let fast = gpi(1100, 0.0, 0.0, 200.0, 0.0);
        assert_eq!(
            t.on_global_position(&fast),
            Err(Reject::OutOfRange("vx/vy"))
        );
        assert_eq!(
            t.on_attitude(&att(1000, f64::NAN, 0.0)),
            Err(Reject::NotFinite("yaw"))
        );
        assert_eq!(
            t.on_attitude(&ATTITUDE_DATA {
                yawspeed: f32::INFINITY,
                ..att(1000, 0.0, 0.0)
            }),
            Err(Reject::NotFinite("yawspeed"))
        );
        assert_eq!(
            t.on_attitude(&att(1000, 9.0, 0.0)),
            Err(Reject::OutOfRange("yaw"))
        );
        assert!(t.estimate().is_none(), "no attitude accepted yet");
        t.on_attitude(&att(1000, 0.5, 0.0)).unwrap();
        assert_eq!(t.on_attitude(&att(900, 0.5, 0.0)), Err(Reject::Old));
        let p = t.position().unwrap();
        assert!((p.north - 1.0).abs() < 0.02 && (p.east - 2.0).abs() < 0.02);
    }

    #[test]
    fn ages_and_freshness() {
        let mut t = Telemetry::new();
        assert!(!t.fresh(1.0, 0.5));
        t.on_global_position(&gpi(1000, 0.0, 0.0, 0.0, 0.0))
            .unwrap();
        assert!(t.age(1.0).is_none());
        t.on_attitude(&att(1200, 0.0, 0.0)).unwrap();
        assert!((t.age(1.3).unwrap() - 0.3).abs() < 1e-9);
        assert!(t.fresh(1.5, 0.5));
        assert!(!t.fresh(1.51, 0.5));
        assert_eq!(t.latest_t(), Some(1.2));
    }

    #[test]
    fn reboot_clears_the_other_sample() {
        let mut t = Telemetry::new();
        t.on_global_position(&gpi(100_000, 0.0, 0.0, 0.0, 0.0))
            .unwrap();
        t.on_attitude(&att(100_000, 0.0, 0.0)).unwrap();
        t.on_attitude(&att(500, 0.0, 0.0)).unwrap();
        assert!(t.position().is_none() && t.estimate().is_none());
    }

    #[test]
    fn reposition_target_round_trip() {
        let mut t = Telemetry::new();
        t.on_global_position(&gpi(1000, 0.0, 0.0, 0.0, 0.0))
            .unwrap();
        let f = LocalFrame::new(GeoPoint::new(HOME.0, HOME.1, 0.0));
        let g = f.from_ned(&Vector3::new(-7.0, 10.0, 0.0));
        let p = t.pose_of(&g, std::f64::consts::PI).unwrap();
        assert!((p.x - 10.0).abs() < 0.02 && (p.y + 7.0).abs() < 0.02);
        assert!((wrap_pi(p.psi + FRAC_PI_2)).abs() < 1e-9);
        let back = t.geo_of(&p).unwrap();
        assert!((back.lat_deg - g.lat_deg).abs() < 1e-9);
    }

    proptest! {
        /// Distance to the goal and speed are what the autopilot reports, whatever the headings.
        #[test]
        fn relative_state_preserves_distance_and_speed(
            n in -500.0f64..500.0, e in -500.0f64..500.0, yaw in -3.1f64..3.1,
            gyaw in -3.1f64..3.1, vn in -3.0f64..3.0, ve in -3.0f64..3.0,
        ) {
            let mut t = Telemetry::new();
            t.on_global_position(&gpi(1000, 0.0, 0.0, 0.0, 0.0)).unwrap();
            t.on_attitude(&att(1000, gyaw, 0.0)).unwrap();
            let goal = t.estimate().unwrap().pose;
            // 100 s later: a move of up to 700 m is no jump then.
            t.on_global_position(&gpi(101_000, n, e, vn, ve)).unwrap();
            t.on_attitude(&att(101_000, yaw, 0.0)).unwrap();
            let x = t.estimate().unwrap().relative_to(&goal);
            prop_assert!((x[3].hypot(x[4]) - n.hypot(e)).abs() < 0.05);
            let v = ((vn * 100.0).round() / 100.0).hypot((ve * 100.0).round() / 100.0);
            prop_assert!((x[0].hypot(x[1]) - v).abs() < 1e-4);
            prop_assert!((wrap_pi(x[5] - (gyaw - yaw))).abs() < 1e-5, "psi error is goal yaw - yaw");
        }
    }
}
