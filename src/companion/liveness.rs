//! Link liveness: which node is the autopilot, whether it is being heard, and when the link
//! counts as lost (no HEARTBEAT from it for `link.timeout_s` of autopilot time).

use holdfast_mav::dialect::{MavAutopilot, MavType, HEARTBEAT_DATA};
use holdfast_mav::Address;

use super::time::{ApClock, WallTime};

/// What a HEARTBEAT changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Heard {
    /// Not the autopilot's.
    Other,
    /// The autopilot's, on a link already up.
    Autopilot,
    /// The autopilot's, first on this link: ask for the streams.
    LinkUp,
}

#[derive(Debug, Clone)]
pub struct Liveness {
    /// `link.target_sysid` (0 = the first autopilot heard) and `link.target_compid`.
    want_sysid: u8,
    want_compid: u8,
    timeout_s: f64,
    autopilot: Option<Address>,
    last_heartbeat: Option<WallTime>,
    up: bool,
}

impl Liveness {
    pub fn new(want_sysid: u8, want_compid: u8, timeout_s: f64) -> Self {
        Liveness {
            want_sysid,
            want_compid,
            timeout_s,
            autopilot: None,
            last_heartbeat: None,
            up: false,
        }
    }

    pub fn autopilot(&self) -> Option<Address> {
        self.autopilot
    }

    pub fn is_up(&self) -> bool {
        self.up
    }

    pub fn last_heartbeat(&self) -> Option<WallTime> {
        self.last_heartbeat
    }

    /// Whether `from` is the autopilot holdfast follows.
    pub fn is_autopilot(&self, from: Address) -> bool {
        self.autopilot == Some(from)
    }

    /// A HEARTBEAT from `from`. An autopilot is a node with a real autopilot type that is
    /// neither a GCS nor a companion, with the configured component and system (or any
    /// system when 0). Once chosen, the autopilot's address is kept across reconnects.
    pub fn on_heartbeat(&mut self, now: WallTime, from: Address, hb: &HEARTBEAT_DATA) -> Heard {
        if !self.is_autopilot(from) {
            let is_autopilot = hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                && !matches!(
                    hb.mavtype,
                    MavType::MAV_TYPE_GCS | MavType::MAV_TYPE_ONBOARD_CONTROLLER
                )
                && from.component == self.want_compid
                && (self.want_sysid == 0 || from.system == self.want_sysid);
            if !is_autopilot || self.autopilot.is_some() {
                return Heard::Other;
            }
            tracing::info!("autopilot {from} ({:?}) found", hb.mavtype);
            self.autopilot = Some(from);
        }
        self.last_heartbeat = Some(now);
        if self.up {
            Heard::Autopilot
        } else {
            self.up = true;
            Heard::LinkUp
        }
    }

    /// True once when the autopilot has been silent for the timeout (in autopilot time,
    /// converted at the clock's measured rate); the link is then down.
    pub fn check_timeout(&mut self, now: WallTime, clock: &ApClock) -> Option<f64> {
        if !self.up {
            return None;
        }
        let silent = self.last_heartbeat.map(|t| now.since(t)).unwrap_or(0.0);
        if silent > clock.wall_duration(self.timeout_s) {
            self.up = false;
            Some(silent)
        } else {
            None
        }
    }

    /// The transport is gone.
    pub fn lost(&mut self) {
        self.up = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use holdfast_mav::dialect::MavModeFlag;

    fn hb(mavtype: MavType, autopilot: MavAutopilot) -> HEARTBEAT_DATA {
        HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype,
            autopilot,
            base_mode: MavModeFlag::empty(),
            system_status: Default::default(),
            mavlink_version: 3,
        }
    }

    #[test]
    fn picks_the_autopilot_and_times_out() {
        let mut l = Liveness::new(0, 1, 3.0);
        let boat = hb(
            MavType::MAV_TYPE_SURFACE_BOAT,
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        );
        let gcs = hb(MavType::MAV_TYPE_GCS, MavAutopilot::MAV_AUTOPILOT_INVALID);
        let t = WallTime(1.0);
        assert_eq!(l.on_heartbeat(t, Address::GCS, &gcs), Heard::Other);
        assert_eq!(
            l.on_heartbeat(t, Address::new(1, 2), &boat),
            Heard::Other,
            "compid"
        );
        assert_eq!(l.on_heartbeat(t, Address::AUTOPILOT, &boat), Heard::LinkUp);
        assert_eq!(
            l.on_heartbeat(t, Address::AUTOPILOT, &boat),
            Heard::Autopilot
        );
        assert_eq!(
            l.on_heartbeat(t, Address::new(2, 1), &boat),
            Heard::Other,
            "second boat"
        );
        let clock = ApClock::new();
        assert_eq!(l.check_timeout(t + 2.9, &clock), None);
        assert!(l.check_timeout(t + 3.1, &clock).is_some());
        assert!(!l.is_up());
        assert_eq!(l.check_timeout(t + 9.0, &clock), None, "reported once");
        assert_eq!(
            l.on_heartbeat(t + 9.0, Address::AUTOPILOT, &boat),
            Heard::LinkUp
        );
    }
}
