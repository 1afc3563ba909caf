//! The MAVLink messages holdfast sends, built from plain values.

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavParamType, MavResult, MavSeverity, MavState,
    MavType, COMMAND_ACK_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, NAMED_VALUE_FLOAT_DATA,
    PARAM_VALUE_DATA, RC_CHANNELS_OVERRIDE_DATA, STATUSTEXT_DATA,
};

/// RC_CHANNELS_OVERRIDE ch1-8: leave the channel alone.
pub const RC_IGNORE: u16 = u16::MAX;
/// RC_CHANNELS_OVERRIDE ch1-8: give the channel back to the receiver.
pub const RC_RELEASE: u16 = 0;
/// STATUSTEXT text length.
pub const STATUSTEXT_LEN: usize = 50;

pub fn heartbeat(active: bool) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: if active {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        },
        mavlink_version: 3,
    })
}

pub fn command_long(
    target: (u8, u8),
    command: MavCmd,
    confirmation: u8,
    params: [f32; 7],
) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: target.0,
        target_component: target.1,
        command,
        confirmation,
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        param5: params[4],
        param6: params[5],
        param7: params[6],
    })
}

/// DO_SET_MODE with the custom-mode flag (ArduPilot denies it without).
pub fn set_mode(target: (u8, u8), mode: u32) -> MavMessage {
    let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
    command_long(
        target,
        MavCmd::MAV_CMD_DO_SET_MODE,
        0,
        [custom, mode as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// SET_MESSAGE_INTERVAL for message `id` at `hz`.
pub fn set_message_interval(target: (u8, u8), id: u32, hz: f64) -> MavMessage {
    let us = (1e6 / hz).round() as f32;
    command_long(
        target,
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        0,
        [id as f32, us, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

pub fn command_ack(to: (u8, u8), command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        progress: 0,
        result_param2: 0,
        target_system: to.0,
        target_component: to.1,
    })
}

/// RC_CHANNELS_OVERRIDE with `values` on the given channels (1-8) and "leave alone" elsewhere.
pub fn rc_override(target: (u8, u8), values: &[(u8, u16)]) -> MavMessage {
    let mut ch = [RC_IGNORE; 8];
    for &(c, v) in values {
        if (1..=8).contains(&c) {
            ch[c as usize - 1] = v;
        }
    }
    MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
        target_system: target.0,
        target_component: target.1,
        chan1_raw: ch[0],
        chan2_raw: ch[1],
        chan3_raw: ch[2],
        chan4_raw: ch[3],
        chan5_raw: ch[4],
        chan6_raw: ch[5],
        chan7_raw: ch[6],
        chan8_raw: ch[7],
        // ch9-18: 0 = leave alone.
        ..Default::default()
    })
}

/// STATUSTEXT frames for `text`: one if it fits in 50 bytes, else chunks sharing `id` (MAVLink 2
/// extension) cut at character boundaries.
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
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    for (seq, chunk) in bytes.chunks(STATUSTEXT_LEN).enumerate() {
        let s = std::str::from_utf8(chunk).unwrap_or("");
        out.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: s.into(),
            id,
            chunk_seq: seq as u8,
        }));
    }
    out
}

/// NAMED_VALUE_FLOAT; `name` is cut to 10 characters.
pub fn named_value(time_boot_ms: u32, name: &str, value: f64) -> MavMessage {
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        value: value as f32,
        name: name.into(),
    })
}

pub fn param_value(name: &str, value: f64, index: usize, count: usize) -> MavMessage {
    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: value as f32,
        param_count: count as u16,
        param_index: index as u16,
        param_id: name.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// The text of a fixed-size MAVLink string field.
pub fn char_array_str<const N: usize>(c: &mavlink::types::CharArray<N>) -> String {
    c.to_str().unwrap_or("").to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn override_leaves_other_channels_alone() {
        let MavMessage::RC_CHANNELS_OVERRIDE(m) = rc_override((1, 1), &[(1, 1600), (3, 1700)])
        else {
            panic!()
        };
        assert_eq!((m.chan1_raw, m.chan3_raw), (1600, 1700));
        for c in [
            m.chan2_raw,
            m.chan4_raw,
            m.chan5_raw,
            m.chan6_raw,
            m.chan7_raw,
            m.chan8_raw,
        ] {
            assert_eq!(c, RC_IGNORE);
        }
        assert_eq!((m.chan9_raw, m.chan18_raw), (0, 0));
    }

    #[test]
    fn heartbeat_is_not_armed() {
        let MavMessage::HEARTBEAT(h) = heartbeat(false) else {
            panic!()
        };
        assert!(h.base_mode.is_empty());
        assert_eq!(h.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
    }

    #[test]
    fn long_statustext_is_chunked() {
        let text = "x".repeat(120);
        let v = statustext(MavSeverity::MAV_SEVERITY_INFO, &text, 7);
        assert_eq!(v.len(), 3);
        let short = statustext(MavSeverity::MAV_SEVERITY_INFO, "holdfast: engaged", 7);
        let MavMessage::STATUSTEXT(s) = &short[0] else {
            panic!()
        };
        assert_eq!(char_array_str(&s.text), "holdfast: engaged");
        assert_eq!(s.id, 0);
    }

    #[test]
    fn set_mode_has_the_custom_flag() {
        let MavMessage::COMMAND_LONG(c) = set_mode((1, 1), 4) else {
            panic!()
        };
        assert_eq!((c.param1, c.param2), (1.0, 4.0));
        assert_eq!(c.command, MavCmd::MAV_CMD_DO_SET_MODE);
    }
}
