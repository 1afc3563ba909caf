//! ArduPilot Rover's flight modes: the HEARTBEAT `custom_mode` numbers of Rover/mode.h
//! (`enum class Number`), with their names as ground stations show them.

use std::fmt;

/// A Rover mode (Rover/mode.h `Mode::Number`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RoverMode {
    Manual,
    Acro,
    Steering,
    Hold,
    Loiter,
    Follow,
    Simple,
    Dock,
    Circle,
    Auto,
    Rtl,
    SmartRtl,
    Guided,
    Initialising,
}

impl RoverMode {
    /// Every mode, in number order.
    pub const ALL: [RoverMode; 14] = [
        RoverMode::Manual,
        RoverMode::Acro,
        RoverMode::Steering,
        RoverMode::Hold,
        RoverMode::Loiter,
        RoverMode::Follow,
        RoverMode::Simple,
        RoverMode::Dock,
        RoverMode::Circle,
        RoverMode::Auto,
        RoverMode::Rtl,
        RoverMode::SmartRtl,
        RoverMode::Guided,
        RoverMode::Initialising,
    ];

    /// HEARTBEAT `custom_mode`.
    pub const fn number(self) -> u32 {
        match self {
            RoverMode::Manual => 0,
            RoverMode::Acro => 1,
            RoverMode::Steering => 3,
            RoverMode::Hold => 4,
            RoverMode::Loiter => 5,
            RoverMode::Follow => 6,
            RoverMode::Simple => 7,
            RoverMode::Dock => 8,
            RoverMode::Circle => 9,
            RoverMode::Auto => 10,
            RoverMode::Rtl => 11,
            RoverMode::SmartRtl => 12,
            RoverMode::Guided => 15,
            RoverMode::Initialising => 16,
        }
    }

    /// The mode of a `custom_mode`; `None` for a number Rover does not define.
    pub fn from_number(n: u32) -> Option<RoverMode> {
        RoverMode::ALL.into_iter().find(|m| m.number() == n)
    }

    /// The name MAVProxy and Mission Planner show (`MANUAL`, `SMART_RTL`, ...).
    pub const fn name(self) -> &'static str {
        match self {
            RoverMode::Manual => "MANUAL",
            RoverMode::Acro => "ACRO",
            RoverMode::Steering => "STEERING",
            RoverMode::Hold => "HOLD",
            RoverMode::Loiter => "LOITER",
            RoverMode::Follow => "FOLLOW",
            RoverMode::Simple => "SIMPLE",
            RoverMode::Dock => "DOCK",
            RoverMode::Circle => "CIRCLE",
            RoverMode::Auto => "AUTO",
            RoverMode::Rtl => "RTL",
            RoverMode::SmartRtl => "SMART_RTL",
            RoverMode::Guided => "GUIDED",
            RoverMode::Initialising => "INITIALISING",
        }
    }

    /// The mode named `s` (case-insensitive), or given as its number.
    pub fn parse(s: &str) -> Option<RoverMode> {
        let s = s.trim();
        if let Ok(n) = s.parse::<u32>() {
            return RoverMode::from_number(n);
        }
        RoverMode::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s))
    }

    /// MANUAL, ACRO and STEERING pass pilot input (RC and overrides) to the outputs and set
    /// MAV_MODE_FLAG_MANUAL_INPUT_ENABLED (Rover/GCS_Mavlink.cpp `base_mode`).
    pub const fn is_manual_input(self) -> bool {
        matches!(
            self,
            RoverMode::Manual | RoverMode::Acro | RoverMode::Steering
        )
    }

    /// Modes that need a position estimate to be entered (`Mode::requires_position`).
    pub const fn requires_position(self) -> bool {
        matches!(
            self,
            RoverMode::Loiter
                | RoverMode::Follow
                | RoverMode::Dock
                | RoverMode::Circle
                | RoverMode::Auto
                | RoverMode::Rtl
                | RoverMode::SmartRtl
                | RoverMode::Guided
        )
    }
}

impl fmt::Display for RoverMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The name of a `custom_mode` number, `mode N` for one Rover does not define.
pub fn name_of(n: u32) -> String {
    match RoverMode::from_number(n) {
        Some(m) => m.name().to_string(),
        None => format!("mode {n}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip_and_match_rover() {
        for m in RoverMode::ALL {
            assert_eq!(RoverMode::from_number(m.number()), Some(m));
            assert_eq!(RoverMode::parse(m.name()), Some(m));
            assert_eq!(RoverMode::parse(&m.number().to_string()), Some(m));
        }
        assert_eq!(RoverMode::Manual.number(), 0);
        assert_eq!(RoverMode::Hold.number(), 4);
        assert_eq!(RoverMode::Loiter.number(), 5);
        assert_eq!(RoverMode::Auto.number(), 10);
        assert_eq!(RoverMode::Guided.number(), 15);
        assert_eq!(RoverMode::from_number(2), None);
        assert_eq!(name_of(13), "mode 13");
        assert_eq!(RoverMode::parse("smart_rtl"), Some(RoverMode::SmartRtl));
    }

    #[test]
    fn the_crate_dialect_agrees() {
        use mavlink::dialects::ardupilotmega::RoverMode as Dialect;
        assert_eq!(Dialect::ROVER_MODE_HOLD as u32, RoverMode::Hold.number());
        assert_eq!(
            Dialect::ROVER_MODE_SMART_RTL as u32,
            RoverMode::SmartRtl.number()
        );
        assert_eq!(
            Dialect::ROVER_MODE_GUIDED as u32,
            RoverMode::Guided.number()
        );
    }
}
