//! Who is who on a MAVLink network: a (system, component) pair, and the ids ArduPilot and
//! ground stations use by convention.

use std::fmt;

use mavlink::MavHeader;

/// A MAVLink endpoint: system id and component id, never two bare `u8`s.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Address {
    pub system: u8,
    pub component: u8,
}

/// MAV_COMP_ID_AUTOPILOT1.
pub const COMPID_AUTOPILOT: u8 = 1;
/// MAV_COMP_ID_MISSIONPLANNER, what MAVProxy and the scripted GCS send with.
pub const COMPID_GCS: u8 = 190;
/// MAV_COMP_ID_ONBOARD_COMPUTER: holdfast's component.
pub const COMPID_COMPANION: u8 = 191;
/// The ground station's system id ArduPilot accepts overrides from by default (SYSID_MYGCS).
pub const SYSID_GCS: u8 = 255;

impl Address {
    pub const fn new(system: u8, component: u8) -> Self {
        Address { system, component }
    }

    /// ArduPilot's default: system 1, component 1.
    pub const AUTOPILOT: Address = Address::new(1, COMPID_AUTOPILOT);
    /// A ground station as MAVProxy introduces itself: 255/190.
    pub const GCS: Address = Address::new(SYSID_GCS, COMPID_GCS);

    /// The sender of a frame. A MAVLink 2 system id that does not fit in 8 bits maps to 0
    /// (nobody): the wire format has 8 bits, so such a header is not a real sender.
    pub fn of_sender(h: &MavHeader) -> Address {
        Address::new(u8::try_from(h.system_id).unwrap_or(0), h.component_id)
    }

    /// The header to send a frame as this address (the sequence is the connection's).
    pub fn header(self, sequence: u8) -> MavHeader {
        MavHeader {
            system_id: self.system as u32,
            component_id: self.component,
            sequence,
        }
    }

    /// Whether a message with target fields `(system, component)` is for this address: each
    /// is 0 (broadcast) or ours (GCS_MAVLINK::accept_packet / MAVLink_routing.cpp).
    pub fn accepts(self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.system)
            && (target_component == 0 || target_component == self.component)
    }
}

impl From<(u8, u8)> for Address {
    fn from((system, component): (u8, u8)) -> Self {
        Address::new(system, component)
    }
}

impl fmt::Display for Address {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.system, self.component)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sender_and_targets() {
        let h = MavHeader {
            system_id: 300,
            component_id: 5,
            sequence: 0,
        };
        assert_eq!(Address::of_sender(&h), Address::new(0, 5));
        let a = Address::AUTOPILOT;
        assert!(a.accepts(0, 0) && a.accepts(1, 0) && a.accepts(1, 1));
        assert!(!a.accepts(2, 1) && !a.accepts(1, 191));
        assert_eq!(Address::GCS.to_string(), "255/190");
        assert_eq!(Address::of_sender(&Address::GCS.header(7)), Address::GCS);
    }
}
