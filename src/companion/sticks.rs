//! Pilot-stick detection: a watched RC channel is pilot input if it carries a real value
//! further than the deadband from its trim. holdfast's own steering and throttle channels are
//! not watched here: ArduPilot reports an overridden channel in RC_CHANNELS with the override
//! value, which the other-source check ([`crate::companion::rival`]) tells from holdfast's own.

use holdfast_mav::dialect::RC_CHANNELS_DATA;

#[derive(Debug, Clone)]
pub struct StickWatch {
    /// Channels watched (1-18), none of them holdfast's own.
    watch: Vec<u8>,
    trim_pwm: f64,
}

/// The 18 channels of RC_CHANNELS.
pub fn rc_channels(rc: &RC_CHANNELS_DATA) -> [u16; 18] {
    [
        rc.chan1_raw,
        rc.chan2_raw,
        rc.chan3_raw,
        rc.chan4_raw,
        rc.chan5_raw,
        rc.chan6_raw,
        rc.chan7_raw,
        rc.chan8_raw,
        rc.chan9_raw,
        rc.chan10_raw,
        rc.chan11_raw,
        rc.chan12_raw,
        rc.chan13_raw,
        rc.chan14_raw,
        rc.chan15_raw,
        rc.chan16_raw,
        rc.chan17_raw,
        rc.chan18_raw,
    ]
}

impl StickWatch {
    pub fn new(watch: Vec<u8>, trim_pwm: f64) -> Self {
        StickWatch { watch, trim_pwm }
    }

    /// Whether `rc` shows the pilot at the sticks, with deadband `deadband` (us).
    pub fn pilot_moved(&self, rc: &RC_CHANNELS_DATA, deadband: f64) -> bool {
        let raw = rc_channels(rc);
        self.watch.iter().any(|&ch| {
            if ch == 0 || ch as usize > rc.chancount as usize || ch as usize > raw.len() {
                return false;
            }
            let v = raw[ch as usize - 1];
            if v == 0 || v == u16::MAX {
                return false;
            }
            (v as f64 - self.trim_pwm).abs() > deadband
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rc(ch1: u16, ch3: u16, ch4: u16) -> RC_CHANNELS_DATA {
        RC_CHANNELS_DATA {
            chan1_raw: ch1,
            chan2_raw: 1500,
            chan3_raw: ch3,
            chan4_raw: ch4,
            chancount: 8,
            ..Default::default()
        }
    }

    #[test]
    fn a_watched_channel_off_trim_is_the_pilot() {
        let w = StickWatch::new(vec![1, 4], 1500.0);
        let db = 50.0;
        assert!(!w.pilot_moved(&rc(1520, 1480, 1530), db), "centred sticks");
        assert!(w.pilot_moved(&rc(1500, 1500, 1800), db), "yaw stick moved");
        assert!(w.pilot_moved(&rc(1200, 1600, 1500), db), "steering moved");
        assert!(
            !w.pilot_moved(&rc(1500, 1900, 1500), db),
            "channel 3 not watched"
        );
        assert!(
            !w.pilot_moved(&rc(0, 1500, u16::MAX), db),
            "no receiver values"
        );
        let few = RC_CHANNELS_DATA {
            chancount: 2,
            ..rc(1500, 1500, 1900)
        };
        assert!(!w.pilot_moved(&few, db), "channel 4 not reported");
    }
}
