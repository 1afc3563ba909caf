//! The RC receiver and the RC input channels, as ArduPilot's RC_Channels library keeps them.
//!
//! Imitated from libraries/RC_Channel:
//! - `RC_Channels::read_input`: channels are updated only when the receiver has a new frame
//!   (`hal.rcin->new_input()`) or a new override arrived (`has_new_overrides`); otherwise
//!   nothing changes and it returns false.
//! - `RC_Channel::update`: a channel takes its live override, else the receiver's value if
//!   there has ever been a receiver (`has_had_rc_receiver`), else it keeps its last value and
//!   reports no update. So on a boat with no receiver the last override stays in force after
//!   RC_OVERRIDE_TIME and after a 0 release (a release hands the channel back to a receiver
//!   that has nothing to give).
//! - `RC_Channel::set_override` (a 0 is stored too and means "no override", and it flags
//!   `has_new_overrides`), `RC_Channel::has_override` (RC_OVERRIDE_TIME), and
//!   `RC_Channels::clear_overrides` (which does not re-run `read_input`: the channel values
//!   stay as they were until the next update).
//! - `Rover::read_radio`: `failsafe.last_valid_rc_ms` is refreshed whenever `read_input`
//!   returns true, so an active GCS override counts as valid RC input, a receiver's frames do,
//!   and nothing else does.
//! - ArduPilot SITL's `SIM_RC_FAIL` (libraries/SITL/SITL.cpp @Values 0:Disabled, 1:No RC
//!   pulses, 2:All Channels neutral except Throttle is 950us).

use crate::autopilot_params::AutopilotParams;

/// RC input channels modelled (RC_CHANNELS_OVERRIDE ch1-8).
pub const NUM_CHANNELS: usize = 8;
/// The centred stick (RCn_TRIM default).
pub const TRIM_PWM: u16 = 1500;
/// Throttle of a receiver in SIM_RC_FAIL=2 (ArduPilot SITL: "Throttle is 950us").
pub const RC_FAIL_THROTTLE_PWM: u16 = 950;
/// The throttle channel (RCMAP_THROTTLE 3, 0-based).
pub const THROTTLE_CH: usize = 2;

/// SIM_RC_FAIL values.
pub const SIM_RC_FAIL_NONE: u8 = 0;
pub const SIM_RC_FAIL_NO_PULSES: u8 = 1;
pub const SIM_RC_FAIL_NEUTRAL: u8 = 2;

#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Override {
    /// 0 = released (`override_value == 0` is "no override" in `has_override`).
    pwm: u16,
    t: f64,
}

/// The receiver and the RC input channels.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Radio {
    overrides: [Option<Override>; NUM_CHANNELS],
    /// `RC_Channel::radio_in`: 0 until a channel has had any input.
    radio_in: [u16; NUM_CHANNELS],
    has_new_overrides: bool,
    has_had_rc_receiver: bool,
    /// `Rover::failsafe.last_valid_rc_ms` (s); 0 at boot like ArduPilot's.
    last_valid_rc: f64,
}

/// The frame the receiver delivers this step, if any: the pilot's sticks centred, or what
/// SIM_RC_FAIL makes of them. No receiver, or SIM_RC_FAIL=1, gives no frame.
pub fn receiver_frame(p: &AutopilotParams) -> Option<[u16; NUM_CHANNELS]> {
    if !p.rc_receiver || p.sim_rc_fail == SIM_RC_FAIL_NO_PULSES {
        return None;
    }
    let mut f = [TRIM_PWM; NUM_CHANNELS];
    if p.sim_rc_fail == SIM_RC_FAIL_NEUTRAL {
        f[THROTTLE_CH] = RC_FAIL_THROTTLE_PWM;
    }
    Some(f)
}

impl Radio {
    /// `RC_Channel::set_override`: `pwm` 0 releases the channel. Flags a new override.
    pub fn set_override(&mut self, ch: usize, pwm: u16, t: f64) {
        if let Some(slot) = self.overrides.get_mut(ch) {
            *slot = Some(Override { pwm, t });
            self.has_new_overrides = true;
        }
    }

    /// `RC_Channels::clear_overrides` (called by `Rover::failsafe_trigger`).
    pub fn clear_overrides(&mut self) {
        self.overrides = [None; NUM_CHANNELS];
    }

    /// `RC_Channel::has_override`: a non-zero override younger than RC_OVERRIDE_TIME (0
    /// disables overrides, negative never lapses).
    pub fn has_override(&self, ch: usize, t: f64, rc_override_time: f64) -> bool {
        self.live_override(ch, t, rc_override_time).is_some()
    }

    fn live_override(&self, ch: usize, t: f64, timeout: f64) -> Option<u16> {
        match self.overrides.get(ch).copied().flatten() {
            Some(o) if o.pwm != 0 && timeout != 0.0 && (timeout < 0.0 || t - o.t <= timeout) => {
                Some(o.pwm)
            }
            _ => None,
        }
    }

    /// `RC_Channels::read_input` followed by `Rover::read_radio`'s bookkeeping: returns whether
    /// any channel was updated (and then refreshes the valid-RC time).
    pub fn read_input(&mut self, t: f64, p: &AutopilotParams) -> bool {
        let frame = receiver_frame(p);
        if frame.is_some() {
            self.has_had_rc_receiver = true;
        } else if !self.has_new_overrides {
            return false;
        }
        self.has_new_overrides = false;
        let mut success = false;
        for ch in 0..NUM_CHANNELS {
            // RC_Channel::update
            if let Some(pwm) = self.live_override(ch, t, p.rc_override_time) {
                self.radio_in[ch] = pwm;
            } else if self.has_had_rc_receiver {
                // hal.rcin->read: the newest frame, or the last one if none came.
                if let Some(f) = frame {
                    self.radio_in[ch] = f[ch];
                }
            } else {
                continue;
            }
            success = true;
        }
        if success {
            self.last_valid_rc = t;
        }
        success
    }

    /// `RC_Channel::get_radio_in` after the last `read_input` (0 = never had input).
    pub fn radio_in(&self, ch: usize) -> u16 {
        self.radio_in.get(ch).copied().unwrap_or(0)
    }

    /// What channel `ch` reads at `t` without waiting for the next `read_input`: its live
    /// override, else the receiver's frame, else the value it kept.
    pub fn peek(&self, ch: usize, t: f64, p: &AutopilotParams) -> u16 {
        if let Some(pwm) = self.live_override(ch, t, p.rc_override_time) {
            return pwm;
        }
        match receiver_frame(p) {
            Some(f) if ch < NUM_CHANNELS => f[ch],
            _ => self.radio_in(ch),
        }
    }

    /// Time of the last valid RC input (`failsafe.last_valid_rc_ms`, s).
    pub fn last_valid_rc(&self) -> f64 {
        self.last_valid_rc
    }

    /// `RC_Channels::get_valid_channel_count` = the receiver's channel count: 0 without one
    /// (RC_CHANNELS.chancount, `GCS_MAVLINK::send_rc_channels`), whatever is overridden.
    pub fn chancount(p: &AutopilotParams) -> u8 {
        if p.rc_receiver {
            NUM_CHANNELS as u8
        } else {
            0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(receiver: bool) -> AutopilotParams {
        AutopilotParams {
            rc_receiver: receiver,
            ..Default::default()
        }
    }

    #[test]
    fn receiver_gives_centred_sticks_and_valid_input() {
        let p = params(true);
        let mut r = Radio::default();
        assert!(r.read_input(0.01, &p));
        assert_eq!(r.radio_in(THROTTLE_CH), 1500);
        assert_eq!(r.last_valid_rc(), 0.01);
        // An override wins, and lapses back to the sticks.
        r.set_override(THROTTLE_CH, 1800, 1.0);
        assert!(r.read_input(1.0, &p));
        assert_eq!(r.radio_in(THROTTLE_CH), 1800);
        assert!(r.read_input(4.1, &p));
        assert_eq!(r.radio_in(THROTTLE_CH), 1500);
    }

    #[test]
    fn no_receiver_keeps_the_last_override() {
        let p = params(false);
        let mut r = Radio::default();
        assert!(!r.read_input(0.01, &p), "nothing to read");
        assert_eq!(r.radio_in(THROTTLE_CH), 0);
        r.set_override(THROTTLE_CH, 1800, 1.0);
        assert!(r.read_input(1.0, &p), "a new override is valid input");
        assert_eq!(r.last_valid_rc(), 1.0);
        // Lapse: no update at all, the value stays.
        assert!(!r.read_input(10.0, &p));
        assert_eq!(r.radio_in(THROTTLE_CH), 1800);
        assert_eq!(r.peek(THROTTLE_CH, 10.0, &p), 1800);
        // A 0 release is a new override message, but no channel can update.
        r.set_override(THROTTLE_CH, 0, 11.0);
        assert!(!r.read_input(11.0, &p));
        assert_eq!(r.radio_in(THROTTLE_CH), 1800);
        assert_eq!(r.last_valid_rc(), 1.0);
        // clear_overrides leaves the value too.
        r.clear_overrides();
        assert!(!r.read_input(12.0, &p));
        assert_eq!(r.peek(THROTTLE_CH, 12.0, &p), 1800);
    }

    #[test]
    fn sim_rc_fail() {
        let mut p = params(true);
        p.sim_rc_fail = SIM_RC_FAIL_NEUTRAL;
        let mut r = Radio::default();
        assert!(r.read_input(0.0, &p));
        assert_eq!((r.radio_in(0), r.radio_in(THROTTLE_CH)), (1500, 950));
        p.sim_rc_fail = SIM_RC_FAIL_NO_PULSES;
        assert!(!r.read_input(0.1, &p));
        assert_eq!(r.radio_in(THROTTLE_CH), 950, "the last frame stays");
        assert_eq!(Radio::chancount(&p), 8);
        assert_eq!(Radio::chancount(&params(false)), 0);
    }
}
