//! What the companion is doing, for tests, the demo and logs.

use std::fmt;

use holdfast_core::model::frames::{GeoPoint, Pose};
use holdfast_mav::Address;

use crate::companion::engage::Phase;

/// Where the engage machine is, without its data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PhaseKind {
    #[default]
    Idle,
    Engaging,
    Engaged,
    Stopped,
}

impl PhaseKind {
    pub fn of(p: &Phase) -> PhaseKind {
        match p {
            Phase::Idle => PhaseKind::Idle,
            Phase::Engaging { .. } => PhaseKind::Engaging,
            Phase::Engaged { .. } => PhaseKind::Engaged,
            Phase::Stopped => PhaseKind::Stopped,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            PhaseKind::Idle => "idle",
            PhaseKind::Engaging => "engaging",
            PhaseKind::Engaged => "engaged",
            PhaseKind::Stopped => "stopped",
        }
    }
}

impl fmt::Display for PhaseKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What the companion is doing, for tests, the demo and logs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CompanionStatus {
    /// A link is open and the autopilot's HEARTBEAT is being heard.
    pub connected: bool,
    pub autopilot: Option<Address>,
    pub phase: PhaseKind,
    /// The autopilot's mode and arming state.
    pub mode: Option<u32>,
    pub armed: bool,
    /// The target in the local frame and as WGS84.
    pub target: Option<Pose>,
    pub target_geo: Option<GeoPoint>,
    /// Autopilot time (s) of the last controller step, and the step count since start.
    pub last_step_t: Option<f64>,
    pub steps: u64,
    /// Distance (m) and heading error (rad) to the target at the last step.
    pub position_error: Option<f64>,
    pub heading_error: Option<f64>,
    pub z2_inf: Option<f64>,
    pub mcc_on: bool,
    /// Times the MCC switched on since the engagement (Figure 4's hysteresis crossed upwards).
    pub mcc_switch_ons: u32,
    /// The estimated force (east, north; N) once converged.
    pub force_en: Option<(f64, f64)>,
    /// The heading policy turns the goal heading bow into the force.
    pub weathervaning: bool,
    /// The last override sent (steering, throttle), `None` when not overriding.
    pub pwm: Option<(u16, u16)>,
    /// Reconnections after the first connection.
    pub reconnects: u32,
}
