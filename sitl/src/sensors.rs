//! What the autopilot's sensors report: the types shared by the physics (which produces
//! them) and the autopilot (which reads them), so neither imports the other.

/// One GPS fix, held until the next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsFix {
    /// Time of the fix (s).
    pub t: f64,
    pub north: f64,
    pub east: f64,
    pub v_north: f64,
    pub v_east: f64,
}

/// What the autopilot's sensors see.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Latest GPS fix; `None` during a dropout.
    pub gps: Option<GpsFix>,
    /// Compass heading, NED yaw (rad).
    pub yaw: f64,
    /// Gyro yaw rate, NED (rad/s, clockwise positive).
    pub yaw_rate: f64,
}
