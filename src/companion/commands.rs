//! The command server: COMMAND_LONG and COMMAND_INT addressed to holdfast's component, parsed
//! into what they ask for. Applying them is the engage machine's business.
//!
//! - MAV_CMD_DO_REPOSITION (param4 yaw in deg NED, NaN = keep; param5/x latitude, param6/y
//!   longitude, 0/0 or INT32_MAX = here): hold that pose.
//! - MAV_CMD_COMPONENT_ARM_DISARM: param1 1 = hold here, 0 = let go (leaving the boat in HOLD).
//! - MAV_CMD_USER_2 ([`crate::companion::guided::IDENTIFY_COMMAND`]): param1 1 = start a
//!   guided identification run here, 0 = stop it (leaving the boat in HOLD).

use holdfast_core::model::frames::GeoPoint;
use holdfast_mav::dialect::{MavCmd, MavMessage};
use holdfast_mav::Address;

use super::guided::IDENTIFY_COMMAND;

/// What a command to holdfast asks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Hold `geo` (None = the current position) at NED yaw `yaw_deg` (NaN = the current one).
    Reposition {
        geo: Option<GeoPoint>,
        yaw_deg: f64,
    },
    /// A DO_REPOSITION whose position is not a valid WGS84 point.
    BadPosition,
    EngageHere,
    Disengage,
    /// Start (true) or stop a guided identification run.
    Identify {
        start: bool,
    },
    /// COMPONENT_ARM_DISARM with a param1 other than 0 or 1.
    BadArm,
    Unsupported,
}

/// A command for holdfast: who sent it, which, and what it asks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    pub from: Address,
    pub command: MavCmd,
    pub what: Command,
}

fn arm(param1: f32) -> Command {
    if param1 == 1.0 {
        Command::EngageHere
    } else if param1 == 0.0 {
        Command::Disengage
    } else {
        Command::BadArm
    }
}

fn identify(param1: f32) -> Command {
    match arm(param1) {
        Command::EngageHere => Command::Identify { start: true },
        Command::Disengage => Command::Identify { start: false },
        other => other,
    }
}

fn reposition(geo: Option<GeoPoint>, yaw_deg: f32) -> Command {
    match geo {
        Some(g) if !g.is_valid() => Command::BadPosition,
        geo => Command::Reposition {
            geo,
            yaw_deg: yaw_deg as f64,
        },
    }
}

/// The command in `m` if it is one addressed to `me` (its component exactly, its system or
/// any: a broadcast command is the autopilot's).
pub fn parse(me: Address, from: Address, m: &MavMessage) -> Option<Request> {
    let ours = |sys: u8, comp: u8| comp == me.component && (sys == 0 || sys == me.system);
    let (command, what) = match m {
        MavMessage::COMMAND_LONG(c) if ours(c.target_system, c.target_component) => {
            let what = match c.command {
                MavCmd::MAV_CMD_DO_REPOSITION => {
                    // NaN (unset) or 0/0 latitude and longitude: the current position.
                    let (lat, lon) = (c.param5 as f64, c.param6 as f64);
                    let geo = (lat.is_finite() && lon.is_finite() && !(lat == 0.0 && lon == 0.0))
                        .then(|| GeoPoint::new(lat, lon, 0.0));
                    reposition(geo, c.param4)
                }
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => arm(c.param1),
                IDENTIFY_COMMAND => identify(c.param1),
                _ => Command::Unsupported,
            };
            (c.command, what)
        }
        MavMessage::COMMAND_INT(c) if ours(c.target_system, c.target_component) => {
            let what = match c.command {
                MavCmd::MAV_CMD_DO_REPOSITION => {
                    let geo = (!(c.x == 0 && c.y == 0) && c.x != i32::MAX && c.y != i32::MAX)
                        .then(|| GeoPoint::from_e7(c.x, c.y, 0));
                    reposition(geo, c.param4)
                }
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => arm(c.param1),
                _ => Command::Unsupported,
            };
            (c.command, what)
        }
        _ => return None,
    };
    Some(Request {
        from,
        command,
        what,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use holdfast_mav::msg;

    const ME: Address = Address::new(255, 191);

    fn long(cmd: MavCmd, p: [f32; 7]) -> MavMessage {
        msg::command_long(ME, cmd, p)
    }

    #[test]
    fn parses_what_holdfast_serves() {
        let from = Address::GCS;
        let c = |m: &MavMessage| parse(ME, from, m).map(|r| r.what);
        let arm1 = long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0., 0., 0., 0., 0., 0.],
        );
        assert_eq!(c(&arm1), Some(Command::EngageHere));
        let arm0 = long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]);
        assert_eq!(c(&arm0), Some(Command::Disengage));
        let arm2 = long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [2.0, 0., 0., 0., 0., 0., 0.],
        );
        assert_eq!(c(&arm2), Some(Command::BadArm));
        let here = long(
            MavCmd::MAV_CMD_DO_REPOSITION,
            [-1., 0., 0., f32::NAN, 0., 0., 0.],
        );
        assert!(matches!(
            c(&here),
            Some(Command::Reposition { geo: None, .. })
        ));
        let there = msg::command_int(
            ME,
            MavCmd::MAV_CMD_DO_REPOSITION,
            [-1.0, 0.0, 0.0, 90.0],
            423_500_000,
            -710_900_000,
            0.0,
        );
        match c(&there) {
            Some(Command::Reposition {
                geo: Some(g),
                yaw_deg,
            }) => {
                assert!((g.lat_deg - 42.35).abs() < 1e-9 && yaw_deg == 90.0)
            }
            other => panic!("{other:?}"),
        }
        let bad = msg::command_int(
            ME,
            MavCmd::MAV_CMD_DO_REPOSITION,
            [0.0; 4],
            950_000_000,
            0,
            0.0,
        );
        assert_eq!(c(&bad), Some(Command::BadPosition));
        let nan = long(
            MavCmd::MAV_CMD_DO_REPOSITION,
            [0., 0., 0., 0., f32::NAN, 1.0, 0.],
        );
        assert!(
            matches!(c(&nan), Some(Command::Reposition { geo: None, .. })),
            "unset: here"
        );
        let far = long(
            MavCmd::MAV_CMD_DO_REPOSITION,
            [0., 0., 0., 0., 95.0, 1.0, 0.],
        );
        assert_eq!(c(&far), Some(Command::BadPosition));
        let ident = |p1: f32| long(IDENTIFY_COMMAND, [p1, 0., 0., 0., 0., 0., 0.]);
        assert_eq!(c(&ident(1.0)), Some(Command::Identify { start: true }));
        assert_eq!(c(&ident(0.0)), Some(Command::Identify { start: false }));
        assert_eq!(c(&ident(0.5)), Some(Command::BadArm));
        let other = long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0., 0., 0., 0., 0.]);
        assert_eq!(c(&other), Some(Command::Unsupported));
        // Addressed to the autopilot, or broadcast to every component: not ours.
        let ap = msg::command_long(
            Address::AUTOPILOT,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0; 7],
        );
        assert_eq!(c(&ap), None);
        let bc = msg::command_long(
            Address::new(0, 0),
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0; 7],
        );
        assert_eq!(c(&bc), None);
    }
}
