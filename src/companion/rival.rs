//! A second source of RC overrides on holdfast's channels (a ground-station joystick sending
//! RC_CHANNELS_OVERRIDE or MANUAL_CONTROL as the same ground-station sysid), seen two ways:
//!
//! - **on the link**: ArduPilot forwards such frames to holdfast's link when they are not for
//!   the autopilot alone (`MAVLink_routing::check_and_forward`: MANUAL_CONTROL has a target
//!   system and no target component, so it goes to every component of the vehicle, holdfast
//!   included; an RC_CHANNELS_OVERRIDE with target component 0, as MAVProxy sends it, too);
//! - **in RC_CHANNELS**: ArduPilot reports an overridden channel with the override value in
//!   force (`RC_Channel::get_radio_in`), so a steering or throttle value that is none of the
//!   overrides holdfast sent within the echo window (nor the last few before it, which may
//!   still be in force) is someone else's. RC_CHANNELS lags the override by a round trip and
//!   up to a sample period, hence the window rather than the last override alone; with two
//!   sources alternating the samples show one or the other, hence a count over the last
//!   [`SAMPLES`] samples rather than a run.
//!
//! A release (0) of holdfast's channels heard from the ground station is no rival (it drives
//! nothing; holdfast's next override takes the channel back): MAVProxy's `rc 3 0` sends ten
//! all-zero overrides over a second (`mavproxy_rc.py` `set_override`, `override_counter =
//! 10`), each putting the receiver's value in force until then, so RC_CHANNELS samples within
//! the echo window of a heard release are explained.

use std::collections::VecDeque;

use holdfast_mav::dialect::{MavMessage, RC_CHANNELS_DATA};
use holdfast_mav::{msg, Address};

use super::sticks::rc_channels;
use super::time::WallTime;

/// RC_CHANNELS samples remembered.
pub const SAMPLES: usize = 10;
/// Of the last [`SAMPLES`], this many unexplained ones are another source (at 5 Hz: a fight
/// is seen within about a second; a run of lost overrides long enough to leave four samples
/// unexplained needs the link to lose about 1.3 s of them in a row, which the stale limit
/// catches first).
pub const UNEXPLAINED: usize = 4;
/// A reported value this close (us) to one of holdfast's overrides is holdfast's.
const TOLERANCE_US: u16 = 2;
/// Overrides remembered at most (RC_CHANNELS may not come at all): 25 s at 10 Hz.
const MAX_SENT: usize = 256;
/// The last overrides sent explain a sample whatever their age: when holdfast itself stalls
/// (a loaded companion computer), the RC_CHANNELS queued meanwhile show overrides older than
/// the window, and no newer ones were sent (measured: a release "other RC source unknown" on a
/// test machine loaded by two builds).
const LAST_SENT: usize = 10;

#[derive(Debug, Clone, PartialEq)]
pub struct RivalWatch {
    steering_channel: u8,
    throttle_channel: u8,
    /// (wall time sent, (steering, throttle)), oldest first.
    sent: VecDeque<(WallTime, (u16, u16))>,
    /// When holdfast's first override of this engagement was sent.
    first: Option<WallTime>,
    /// Whether each of the last samples was unexplained, newest last.
    samples: VecDeque<bool>,
    /// The last other sender seen driving holdfast's channels on the link.
    heard: Option<Address>,
    /// The last release of holdfast's channels heard on the link.
    release: Option<Release>,
}

/// A release heard, anchored at the first RC_CHANNELS sample after it (the sample that may
/// show the receiver's value it put in force).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Release {
    /// No RC_CHANNELS sample since.
    Unsampled,
    /// The time of the first sample after it.
    SampledAt(WallTime),
}

/// Whether `v` sets an RC channel (0 releases it on channels 1-8, 65535 leaves it alone).
fn sets(v: u16) -> bool {
    v != 0 && v < u16::MAX - 1
}

impl RivalWatch {
    pub fn new(steering_channel: u8, throttle_channel: u8) -> Self {
        RivalWatch {
            steering_channel,
            throttle_channel,
            sent: VecDeque::new(),
            first: None,
            samples: VecDeque::new(),
            heard: None,
            release: None,
        }
    }

    /// holdfast sent this (steering, throttle) override at `now`.
    pub fn sent(&mut self, now: WallTime, pwm: (u16, u16)) {
        self.first.get_or_insert(now);
        self.sent.push_back((now, pwm));
        while self.sent.len() > MAX_SENT {
            self.sent.pop_front();
        }
    }

    /// holdfast let go: nothing it sent explains anything now.
    pub fn clear(&mut self) {
        self.sent.clear();
        self.first = None;
        self.samples.clear();
        self.heard = None;
        self.release = None;
    }

    /// A frame heard on holdfast's link from `from`: whether it is RC_CHANNELS_OVERRIDE or
    /// MANUAL_CONTROL for the vehicle `vehicle` that sets holdfast's steering or throttle, sent
    /// as the ground-station sysid the autopilot obeys (`gcs_sysid`) by someone other than
    /// holdfast (`me`). ArduPilot takes RC_CHANNELS_OVERRIDE whatever its target system
    /// (`GCS_MAVLINK::handle_rc_channels_override`) and MANUAL_CONTROL for its own system
    /// only (`GCS_MAVLINK::handle_manual_control`); MANUAL_CONTROL INT16_MAX releases.
    pub fn on_frame(&mut self, from: Address, me: Address, vehicle: u8, m: &MavMessage) -> bool {
        if from == me || from.system != me.system {
            return false;
        }
        let drives = match m {
            MavMessage::RC_CHANNELS_OVERRIDE(r) => {
                let ch = msg::override_channels(r);
                let value = |c: u8| {
                    (1..=8)
                        .contains(&c)
                        .then(|| ch.get(c as usize - 1).copied())
                        .flatten()
                };
                let on = |c: u8| value(c).is_some_and(sets);
                let ours = r.target_system == vehicle || r.target_system == 0;
                if ours
                    && (value(self.steering_channel) == Some(0)
                        || value(self.throttle_channel) == Some(0))
                {
                    self.release = Some(Release::Unsampled);
                }
                ours && (on(self.steering_channel) || on(self.throttle_channel))
            }
            MavMessage::MANUAL_CONTROL(c) => {
                c.target == vehicle && (c.y != i16::MAX || c.z != i16::MAX)
            }
            _ => false,
        };
        if drives {
            self.heard = Some(from);
        }
        drives
    }

    /// The other sender last seen on the link, if any.
    pub fn heard(&self) -> Option<Address> {
        self.heard
    }

    /// An RC_CHANNELS sample at `now`, with `window` the wall time within which holdfast's
    /// overrides may still be what the autopilot reports: whether [`UNEXPLAINED`] of the last
    /// [`SAMPLES`] showed holdfast's steering or throttle at a value it did not send. Judged
    /// only once holdfast's first override is older than the window (before that the
    /// autopilot may still report what was in force before holdfast took over). A sample
    /// within the window of a heard release is explained.
    pub fn on_rc_channels(&mut self, now: WallTime, window: f64, rc: &RC_CHANNELS_DATA) -> bool {
        let since = WallTime(now.secs() - window);
        // Keep the newest overrides sent before the window: they may still be in force.
        while self.sent.len() > LAST_SENT && self.sent[1].0 < since {
            self.sent.pop_front();
        }
        if self.release == Some(Release::Unsampled) {
            self.release = Some(Release::SampledAt(now));
        }
        match self.first {
            Some(f) if f < since => {}
            _ => return false,
        }
        let released =
            matches!(self.release, Some(Release::SampledAt(r)) if now.secs() - r.secs() <= window);
        let raw = rc_channels(rc);
        let value = |c: u8| raw.get((c as usize).wrapping_sub(1)).copied();
        let strange = |c: u8, pick: fn(&(u16, u16)) -> u16| {
            value(c).is_some_and(|v| {
                sets(v)
                    && !self
                        .sent
                        .iter()
                        .any(|(_, p)| pick(p).abs_diff(v) <= TOLERANCE_US)
            })
        };
        let unexplained = !released
            && (strange(self.steering_channel, |p| p.0) || strange(self.throttle_channel, |p| p.1));

        self.samples.push_back(unexplained);
        while self.samples.len() > SAMPLES {
            self.samples.pop_front();
        }
        self.samples.iter().filter(|u| **u).count() >= UNEXPLAINED
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use holdfast_mav::dialect::MANUAL_CONTROL_DATA;

    fn rc(ch1: u16, ch3: u16) -> RC_CHANNELS_DATA {
        RC_CHANNELS_DATA {
            chan1_raw: ch1,
            chan2_raw: 1500,
            chan3_raw: ch3,
            ..Default::default()
        }
    }

    const ME: Address = Address {
        system: 255,
        component: 191,
    };

    #[test]
    fn the_echo_of_any_override_within_the_window_is_holdfasts() {
        let mut w = RivalWatch::new(1, 3);
        for i in 0..20 {
            w.sent(WallTime(i as f64 * 0.1), (1500 + i, 1600 + i));
        }
        // At 2.0 s the window (0.5 s) holds the overrides of 1.5-1.9 s, and the last
        // LAST_SENT (those of 1.0-1.9 s) explain a sample whatever their age.
        for _ in 0..SAMPLES {
            assert!(!w.on_rc_channels(WallTime(2.0), 0.5, &rc(1510, 1610)));
            assert!(!w.on_rc_channels(WallTime(2.0), 0.5, &rc(1519, 1619)));
            assert!(
                !w.on_rc_channels(WallTime(2.0), 0.5, &rc(1521, 1612)),
                "2 us"
            );
            assert!(!w.on_rc_channels(WallTime(2.0), 0.5, &rc(0, u16::MAX)));
        }
        // Older ones no longer explain a sample; three such samples are not yet a rival.
        for i in 0..UNEXPLAINED - 1 {
            assert!(
                !w.on_rc_channels(WallTime(2.0), 0.5, &rc(1501, 1615)),
                "{i}"
            );
        }
        assert!(
            w.on_rc_channels(WallTime(2.0), 0.5, &rc(1515, 1600)),
            "throttle"
        );
    }

    #[test]
    fn a_stalled_holdfast_is_not_its_own_rival() {
        // holdfast sent nothing for 2 s (a stall); what the autopilot reports meanwhile is
        // its last overrides.
        let mut w = RivalWatch::new(1, 3);
        for i in 0..10 {
            w.sent(WallTime(i as f64 * 0.1), (1500 + i, 1600 + i));
        }
        for i in 0..SAMPLES as u16 {
            assert!(!w.on_rc_channels(WallTime(3.0), 0.5, &rc(1500 + i, 1600 + i)));
        }
        let mut w = RivalWatch::new(1, 3);
        w.sent(WallTime(2.0), (1500, 1500));
        for _ in 0..SAMPLES {
            assert!(
                !w.on_rc_channels(WallTime(2.3), 0.5, &rc(1900, 1900)),
                "not judged before the first override is older than the window"
            );
        }
    }

    #[test]
    fn alternating_samples_are_counted_not_run_lengths() {
        let mut w = RivalWatch::new(1, 3);
        w.sent(WallTime(0.0), (1520, 1480));
        let mut seen = None;
        for i in 0..SAMPLES {
            let r = if i % 2 == 0 {
                rc(1520, 1480)
            } else {
                rc(1500, 1500)
            };
            if w.on_rc_channels(WallTime(1.0 + i as f64 * 0.2), 0.5, &r) {
                seen.get_or_insert(i);
            }
        }
        assert_eq!(seen, Some(2 * UNEXPLAINED - 1));
    }

    /// MAVProxy's `rc 3 0` as HOLD is pressed: ten all-zero overrides over a second, each
    /// leaving the receiver's value in RC_CHANNELS until holdfast's next override.
    #[test]
    fn a_burst_of_releases_from_the_ground_station_is_explained() {
        let mut w = RivalWatch::new(1, 3);
        let gcs = Address::new(255, 190);
        let release = msg::RcOverride::new(Address::new(1, 0))
            .set(1, 0)
            .set(3, 0)
            .build();
        for i in 0..10 {
            w.sent(WallTime(i as f64 * 0.1), (1600, 1700));
        }
        let mut t = 1.0;
        for _ in 0..5 {
            // Two releases per 5 Hz sample, then the receiver's trim in force.
            assert!(!w.on_frame(gcs, ME, 1, &release));
            assert!(!w.on_frame(gcs, ME, 1, &release));
            assert!(!w.on_rc_channels(WallTime(t), 0.5, &rc(1500, 1500)), "{t}");
            t += 0.2;
        }
        // The burst over, the same values are someone else's again.
        let rival = (0..UNEXPLAINED).map(|k| {
            w.sent(WallTime(t + 0.6 + k as f64 * 0.1), (1600, 1700));
            w.on_rc_channels(WallTime(t + 0.6 + k as f64 * 0.1), 0.5, &rc(1500, 1500))
        });
        assert!(
            rival.last().unwrap(),
            "a rival once the releases stop explaining"
        );
    }

    #[test]
    fn clear_forgets_everything_but_the_channels() {
        let fresh = RivalWatch::new(1, 3);
        let mut w = fresh.clone();
        let gcs = Address::new(255, 190);
        w.sent(WallTime(0.0), (1600, 1700));
        w.on_rc_channels(WallTime(1.0), 0.5, &rc(1500, 1500));
        let drive = msg::RcOverride::new(Address::new(1, 0))
            .set(1, 1500)
            .build();
        assert!(w.on_frame(gcs, ME, 1, &drive));
        let release = msg::RcOverride::new(Address::new(1, 0)).set(3, 0).build();
        w.on_frame(gcs, ME, 1, &release);
        assert_ne!(w.sent, fresh.sent);
        assert_ne!(w.first, fresh.first);
        assert_ne!(w.samples, fresh.samples);
        assert_ne!(w.heard, fresh.heard);
        assert_ne!(w.release, fresh.release);
        w.clear();
        assert_eq!(w, fresh);
    }

    #[test]
    fn frames_that_drive_holdfasts_channels_as_the_gcs_id_are_a_rival() {
        let mut w = RivalWatch::new(1, 3);
        let joystick = Address::new(255, 190);
        let ov = |target: u8, ch1: u16, ch3: u16| {
            msg::RcOverride::new(Address::new(target, 0))
                .set(1, ch1)
                .set(3, ch3)
                .build()
        };
        let mc = |target: u8, y: i16, z: i16| {
            MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
                target,
                y,
                z,
                ..Default::default()
            })
        };
        assert!(w.on_frame(joystick, ME, 1, &ov(1, 1500, 1500)));
        assert_eq!(w.heard(), Some(joystick));
        assert!(w.on_frame(joystick, ME, 1, &ov(0, 1500, u16::MAX)));
        assert!(w.on_frame(joystick, ME, 1, &mc(1, 0, 0)));
        assert!(w.on_frame(Address::new(255, 0), ME, 1, &mc(1, i16::MAX, 0)));
        assert!(
            !w.on_frame(ME, ME, 1, &ov(1, 1500, 1500)),
            "holdfast itself"
        );
        assert!(
            !w.on_frame(Address::new(42, 190), ME, 1, &ov(1, 1500, 1500)),
            "a sysid the autopilot ignores"
        );
        assert!(
            !w.on_frame(joystick, ME, 2, &ov(1, 1500, 1500)),
            "another boat"
        );
        assert!(!w.on_frame(joystick, ME, 1, &mc(2, 0, 0)), "another boat");
        assert!(!w.on_frame(joystick, ME, 1, &ov(1, 0, 0)), "releases only");
        assert!(
            !w.on_frame(joystick, ME, 1, &mc(1, i16::MAX, i16::MAX)),
            "releases only"
        );
        let ch4 = msg::RcOverride::new(Address::new(1, 1))
            .set(4, 1800)
            .build();
        assert!(
            !w.on_frame(joystick, ME, 1, &ch4),
            "not holdfast's channels"
        );
    }
}
