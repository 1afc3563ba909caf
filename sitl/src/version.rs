//! What a ground station asks an autopilot at connect, besides parameters and missions:
//! AUTOPILOT_VERSION (its version and capability flags) and TIMESYNC.
//!
//! ArduPilot's functions imitated (libraries/GCS_MAVLink/GCS_Common.cpp unless named):
//! - `GCS_MAVLINK::send_autopilot_version`: flight_sw_version = major << 24 | minor << 16 |
//!   patch << 8 | fw_type (FIRMWARE_VERSION_TYPE_OFFICIAL = 255), the git hash in
//!   flight_custom_version, capabilities = `capabilities()`. Sent for MAV_CMD_REQUEST_MESSAGE
//!   148, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES (`handle_command_request_autopilot_capabilities`:
//!   param1 must be 1, else FAILED) and the AUTOPILOT_VERSION_REQUEST message.
//! - `GCS_MAVLINK_Rover::capabilities` (Rover/GCS_Mavlink.cpp): MISSION_FLOAT, MISSION_INT,
//!   COMMAND_INT, SET_POSITION_TARGET_LOCAL_NED, SET_POSITION_TARGET_GLOBAL_INT,
//!   SET_ATTITUDE_TARGET, plus `GCS_MAVLINK::capabilities`: PARAM_ENCODE_C_CAST (integer
//!   parameters are sent as their value cast to float), MAVLINK2 on a MAVLink 2 port,
//!   MISSION_FENCE and MISSION_RALLY with fence and rally libraries present. ArduPilot also sets
//!   COMPASS_CALIBRATION and FTP; this SITL does neither, so it does not claim them.
//! - `GCS_MAVLINK::handle_timesync`: a TIMESYNC with tc1 = 0 is a request, answered with
//!   tc1 = our time in ns and ts1 echoed; tc1 != 0 is a reply to a request of ours (we send
//!   none) and is ignored.

use holdfast_mav::Address;
use mavlink::dialects::ardupilotmega::*;

/// The ArduPilot Rover release this SITL answers as.
pub const VERSION: (u8, u8, u8) = (4, 5, 7);

/// Eight characters where ArduPilot puts its git hash.
pub const CUSTOM_VERSION: [u8; 8] = *b"holdfast";

/// `flight_sw_version` as `send_autopilot_version` encodes it.
pub fn flight_sw_version() -> u32 {
    let (major, minor, patch) = VERSION;
    (major as u32) << 24
        | (minor as u32) << 16
        | (patch as u32) << 8
        | FirmwareVersionType::FIRMWARE_VERSION_TYPE_OFFICIAL as u32
}

/// Rover's capability flags, less what this SITL does not implement (see the module docs).
pub fn capabilities() -> MavProtocolCapability {
    use MavProtocolCapability as C;
    C::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        | C::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
}

/// AUTOPILOT_VERSION of this SITL; `uid` identifies the vehicle (its sysid here).
pub fn autopilot_version(uid: u64) -> MavMessage {
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: capabilities(),
        uid,
        flight_sw_version: flight_sw_version(),
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: CUSTOM_VERSION,
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        uid2: [0; 18],
    })
}

/// `handle_command_request_autopilot_capabilities`: param1 must be 1.
pub fn capabilities_request_ok(param1: f32) -> bool {
    param1 == 1.0
}

/// `handle_timesync`: the answer to a TIMESYNC from `sender`, if it is a request.
pub fn timesync_reply(t: &TIMESYNC_DATA, now_us: u64, sender: Address) -> Option<MavMessage> {
    if t.tc1 != 0 {
        return None;
    }
    Some(MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: (now_us as i64).saturating_mul(1000),
        ts1: t.ts1,
        target_system: sender.system,
        target_component: sender.component,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn version_encoding_like_ardupilot() {
        assert_eq!(flight_sw_version(), 0x0405_07FF);
        let MavMessage::AUTOPILOT_VERSION(v) = autopilot_version(1) else {
            panic!()
        };
        assert!(v
            .capabilities
            .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT));
        assert!(!v
            .capabilities
            .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE));
        assert!(!capabilities_request_ok(0.0));
    }

    #[test]
    fn timesync_answers_requests_only() {
        let req = TIMESYNC_DATA {
            tc1: 0,
            ts1: 42,
            ..Default::default()
        };
        let MavMessage::TIMESYNC(r) = timesync_reply(&req, 1500, Address::new(255, 190)).unwrap()
        else {
            panic!()
        };
        assert_eq!((r.tc1, r.ts1, r.target_system), (1_500_000, 42, 255));
        let reply = TIMESYNC_DATA { tc1: 5, ..req };
        assert!(timesync_reply(&reply, 1500, Address::new(255, 190)).is_none());
    }
}
