//! Pilot-stick detection: a watched RC channel is pilot input if it carries a real value
//! further than the deadband from both its trim and every override holdfast sent recently
//! (ArduPilot reports overridden channels in RC_CHANNELS with the override value).

use std::collections::VecDeque;

use holdfast_mav::dialect::RC_CHANNELS_DATA;

/// Overrides remembered for telling the pilot from holdfast's own echo.
const HISTORY: usize = 20;

#[derive(Debug, Clone)]
pub struct StickWatch {
    /// Channels watched (1-18).
    watch: Vec<u8>,
    steering_channel: u8,
    throttle_channel: u8,
    trim_pwm: f64,
    /// (steering, throttle) overrides sent, newest last.
    sent: VecDeque<(u16, u16)>,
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
    pub fn new(watch: Vec<u8>, steering_channel: u8, throttle_channel: u8, trim_pwm: f64) -> Self {
        StickWatch {
            watch,
            steering_channel,
            throttle_channel,
            trim_pwm,
            sent: VecDeque::new(),
        }
    }

    /// holdfast sent this (steering, throttle) override.
    pub fn sent(&mut self, pwm: (u16, u16)) {
        self.sent.push_back(pwm);
        while self.sent.len() > HISTORY {
            self.sent.pop_front();
        }
    }

    /// holdfast let go: its old overrides no longer explain anything.
    pub fn clear(&mut self) {
        self.sent.clear();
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
            let v = v as f64;
            if (v - self.trim_pwm).abs() <= deadband {
                return false;
            }
            let own = |&(s, t): &(u16, u16)| {
                if ch == self.steering_channel {
                    Some(s)
                } else if ch == self.throttle_channel {
                    Some(t)
                } else {
                    None
                }
            };
            !self
                .sent
                .iter()
                .filter_map(own)
                .any(|o| (v - o as f64).abs() <= deadband)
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
    fn own_overrides_echoed_in_rc_channels_are_not_the_pilot() {
        let mut w = StickWatch::new(vec![1, 3, 4], 1, 3, 1500.0);
        w.sent((1700, 1600));
        w.sent((1750, 1650));
        let db = 50.0;
        assert!(
            !w.pilot_moved(&rc(1700, 1600, 1500), db),
            "our previous override"
        );
        assert!(
            !w.pilot_moved(&rc(1740, 1660, 1500), db),
            "within the deadband of ours"
        );
        assert!(!w.pilot_moved(&rc(1520, 1480, 1530), db), "centred sticks");
        assert!(w.pilot_moved(&rc(1500, 1500, 1800), db), "yaw stick moved");
        assert!(
            w.pilot_moved(&rc(1200, 1600, 1500), db),
            "steering far from ours"
        );
        assert!(
            !w.pilot_moved(&rc(0, u16::MAX, 1500), db),
            "no receiver values"
        );
        let few = RC_CHANNELS_DATA {
            chancount: 2,
            ..rc(1500, 1500, 1900)
        };
        assert!(!w.pilot_moved(&few, db), "channel 4 not reported");
        w.clear();
        assert!(w.pilot_moved(&rc(1700, 1600, 1500), db), "history cleared");
        for i in 0..30 {
            w.sent((1100 + i, 1500));
        }
        assert!(
            !w.pilot_moved(&rc(1129, 1500, 1500), 5.0),
            "the newest is ours"
        );
        assert!(
            w.pilot_moved(&rc(1100, 1500, 1500), 5.0),
            "only the last 20 are kept"
        );
    }
}
