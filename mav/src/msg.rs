//! The MAVLink messages holdfast, its SITL and its scripted ground station build, from plain
//! values. Message ids come from the dialect (`<MSG>_DATA::ID`), never literals.

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavParamType, MavResult, MavSeverity, MavState,
    MavType, COMMAND_ACK_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA,
    NAMED_VALUE_FLOAT_DATA, PARAM_SET_DATA, PARAM_VALUE_DATA, RC_CHANNELS_OVERRIDE_DATA,
    STATUSTEXT_DATA,
};

use crate::addr::Address;
use crate::mode::RoverMode;

/// RC_CHANNELS_OVERRIDE ch1-8: leave the channel alone.
pub const RC_IGNORE: u16 = u16::MAX;
/// RC_CHANNELS_OVERRIDE ch1-8: give the channel back to the receiver.
pub const RC_RELEASE: u16 = 0;
/// STATUSTEXT text length.
pub const STATUSTEXT_LEN: usize = 50;

/// A HEARTBEAT of a node that is not a vehicle (no mode, not armed: `MavModeFlag::default()`
/// would say SAFETY_ARMED).
pub fn heartbeat(mavtype: MavType, system_status: MavState) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status,
        mavlink_version: 3,
    })
}

/// A companion computer's HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER), ACTIVE while it drives.
pub fn companion_heartbeat(active: bool) -> MavMessage {
    heartbeat(
        MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        if active {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        },
    )
}

/// A ground station's HEARTBEAT (MAV_TYPE_GCS), as MAVProxy sends it at 1 Hz.
pub fn gcs_heartbeat() -> MavMessage {
    heartbeat(MavType::MAV_TYPE_GCS, MavState::MAV_STATE_ACTIVE)
}

pub fn command_long(target: Address, command: MavCmd, params: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: target.system,
        target_component: target.component,
        command,
        confirmation: 0,
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        param5: params[4],
        param6: params[5],
        param7: params[6],
    })
}

/// COMMAND_INT with a position in degE7 (`x` latitude, `y` longitude), frame GLOBAL.
pub fn command_int(
    target: Address,
    command: MavCmd,
    params: [f32; 4],
    x: i32,
    y: i32,
    z: f32,
) -> MavMessage {
    MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        x,
        y,
        z,
        command,
        target_system: target.system,
        target_component: target.component,
        frame: mavlink::dialects::ardupilotmega::MavFrame::MAV_FRAME_GLOBAL,
        current: 0,
        autocontinue: 0,
    })
}

/// DO_SET_MODE with the custom-mode flag (ArduPilot denies it without), as MAVProxy's `mode`
/// sends it.
pub fn set_mode(target: Address, mode: RoverMode) -> MavMessage {
    let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
    command_long(
        target,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [custom, mode.number() as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// COMPONENT_ARM_DISARM: 1 arms, 0 disarms.
pub fn arm(target: Address, arm: bool) -> MavMessage {
    command_long(
        target,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [f32::from(u8::from(arm)), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// SET_MESSAGE_INTERVAL for message `id` (`<MSG>_DATA::ID`) at `hz`.
pub fn set_message_interval(target: Address, id: u32, hz: f64) -> MavMessage {
    let us = (1e6 / hz).round() as f32;
    command_long(
        target,
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [id as f32, us, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// COMMAND_ACK addressed to the command's sender.
pub fn command_ack(to: Address, command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        progress: 0,
        result_param2: 0,
        target_system: to.system,
        target_component: to.component,
    })
}

/// RC_CHANNELS_OVERRIDE, built channel by channel: every channel not set is "leave alone"
/// (65535 on ch1-8, 0 on ch9-18), as ArduPilot reads them (GCS_MAVLINK::handle_rc_channels_override).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RcOverride {
    target: Address,
    ch: [u16; 8],
}

impl RcOverride {
    pub fn new(target: Address) -> Self {
        RcOverride {
            target,
            ch: [RC_IGNORE; 8],
        }
    }

    /// Drive channel `ch` (1-8) at `pwm` us; other channel numbers are ignored.
    pub fn set(mut self, ch: u8, pwm: u16) -> Self {
        if (1..=8).contains(&ch) {
            self.ch[ch as usize - 1] = pwm;
        }
        self
    }

    /// Give channel `ch` (1-8) back to the receiver (0).
    pub fn release(self, ch: u8) -> Self {
        self.set(ch, RC_RELEASE)
    }

    pub fn channels(&self) -> [u16; 8] {
        self.ch
    }

    pub fn build(self) -> MavMessage {
        let c = self.ch;
        MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
            target_system: self.target.system,
            target_component: self.target.component,
            chan1_raw: c[0],
            chan2_raw: c[1],
            chan3_raw: c[2],
            chan4_raw: c[3],
            chan5_raw: c[4],
            chan6_raw: c[5],
            chan7_raw: c[6],
            chan8_raw: c[7],
            // ch9-18: 0 = leave alone.
            ..Default::default()
        })
    }
}

/// The eight channels of an RC_CHANNELS_OVERRIDE.
pub fn override_channels(r: &RC_CHANNELS_OVERRIDE_DATA) -> [u16; 8] {
    [
        r.chan1_raw,
        r.chan2_raw,
        r.chan3_raw,
        r.chan4_raw,
        r.chan5_raw,
        r.chan6_raw,
        r.chan7_raw,
        r.chan8_raw,
    ]
}

/// STATUSTEXT frames for `text`: one if it fits in 50 bytes, else chunks sharing `id` (MAVLink 2
/// extension) cut at character boundaries. Non-ASCII and control characters are dropped.
pub fn statustext(severity: MavSeverity, text: &str, id: u16) -> Vec<MavMessage> {
    let text: String = text
        .chars()
        .filter(|c| c.is_ascii() && !c.is_ascii_control())
        .collect();
    if text.len() <= STATUSTEXT_LEN {
        return vec![MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: text.as_str().into(),
            id: 0,
            chunk_seq: 0,
        })];
    }
    text.as_bytes()
        .chunks(STATUSTEXT_LEN)
        .enumerate()
        .map(|(seq, chunk)| {
            MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity,
                text: std::str::from_utf8(chunk).unwrap_or("").into(),
                id,
                chunk_seq: seq as u8,
            })
        })
        .collect()
}

/// NAMED_VALUE_FLOAT; `name` is cut to 10 characters.
pub fn named_value(time_boot_ms: u32, name: &str, value: f64) -> MavMessage {
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        value: value as f32,
        name: name.into(),
    })
}

pub fn param_value(
    name: &str,
    value: f64,
    ty: MavParamType,
    index: usize,
    count: usize,
) -> MavMessage {
    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: value as f32,
        param_count: count as u16,
        param_index: index as u16,
        param_id: name.into(),
        param_type: ty,
    })
}

pub fn param_set(target: Address, name: &str, value: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: target.system,
        target_component: target.component,
        param_id: name.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// The text of a fixed-size MAVLink string field (empty if it is not UTF-8).
pub fn text<const N: usize>(c: &mavlink::types::CharArray<N>) -> String {
    c.to_str().unwrap_or("").to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn override_leaves_other_channels_alone() {
        let MavMessage::RC_CHANNELS_OVERRIDE(m) = RcOverride::new(Address::AUTOPILOT)
            .set(1, 1600)
            .set(3, 1700)
            .set(9, 1000)
            .build()
        else {
            panic!()
        };
        assert_eq!((m.chan1_raw, m.chan3_raw), (1600, 1700));
        let ch = override_channels(&m);
        for i in [1, 3, 4, 5, 6, 7] {
            assert_eq!(ch[i], RC_IGNORE);
        }
        assert_eq!((m.chan9_raw, m.chan18_raw), (0, 0));
        assert_eq!((m.target_system, m.target_component), (1, 1));
        let r = RcOverride::new(Address::AUTOPILOT).release(3).channels();
        assert_eq!(r[2], RC_RELEASE);
    }

    #[test]
    fn heartbeats_are_not_armed() {
        for hb in [companion_heartbeat(false), gcs_heartbeat()] {
            let MavMessage::HEARTBEAT(h) = hb else {
                panic!()
            };
            assert!(h.base_mode.is_empty());
            assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
        }
        let MavMessage::HEARTBEAT(h) = companion_heartbeat(true) else {
            panic!()
        };
        assert_eq!(h.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        assert_eq!(h.system_status, MavState::MAV_STATE_ACTIVE);
    }

    #[test]
    fn long_statustext_is_chunked() {
        let v = statustext(MavSeverity::MAV_SEVERITY_INFO, &"x".repeat(120), 7);
        assert_eq!(v.len(), 3);
        let short = statustext(MavSeverity::MAV_SEVERITY_INFO, "holdfast: engaged\u{7}é", 7);
        let MavMessage::STATUSTEXT(s) = &short[0] else {
            panic!()
        };
        assert_eq!(text(&s.text), "holdfast: engaged");
        assert_eq!(s.id, 0);
    }

    #[test]
    fn set_mode_has_the_custom_flag() {
        let MavMessage::COMMAND_LONG(c) = set_mode(Address::AUTOPILOT, RoverMode::Hold) else {
            panic!()
        };
        assert_eq!((c.param1, c.param2), (1.0, 4.0));
        assert_eq!(c.command, MavCmd::MAV_CMD_DO_SET_MODE);
    }
}
