//! Stream negotiation: the SET_MESSAGE_INTERVAL requests holdfast makes of the autopilot when a
//! link comes up, one in flight at a time (the COMMAND_ACK does not say which message it
//! answers), each retried every second up to five times; and the watchdog: the rate each
//! stream actually arrives at is measured over 2 s windows, and one below 70 % of what was
//! asked is asked for again (ArduPilot keeps rates per channel, so a ground station sharing the
//! port, or a REQUEST_DATA_STREAM from it, can reset them).

use holdfast_mav::dialect::{MavResult, MavSeverity};
use holdfast_mav::dialect::{
    ATTITUDE_DATA, EKF_STATUS_REPORT_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA,
    HEARTBEAT_DATA, RC_CHANNELS_DATA,
};
use holdfast_mav::{msg, Address};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MessageData;

use super::time::WallTime;

/// Wall seconds between attempts of one request.
const RETRY_S: f64 = 1.0;
const MAX_ATTEMPTS: u32 = 5;

/// Watchdog window (autopilot s) and the fraction of the asked rate below which a stream is
/// asked for again.
const WATCH_WINDOW_S: f64 = 2.0;
const WATCH_FRACTION: f64 = 0.7;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Request {
    id: u32,
    hz: f64,
    sent: Option<WallTime>,
    attempts: u32,
    done: bool,
    /// Messages received in the current watchdog window.
    received: u32,
}

/// The rates holdfast asks for (Hz, autopilot time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rates {
    pub telemetry_hz: f64,
    pub rc_channels_hz: f64,
    pub heartbeat_hz: f64,
    /// GPS_RAW_INT and EKF_STATUS_REPORT: whether the position can be trusted.
    pub health_hz: f64,
}

#[derive(Debug, Clone, Default)]
pub struct Streams {
    requests: Vec<Request>,
    /// Start of the watchdog window (wall), once every request is settled.
    window: Option<WallTime>,
}

impl Streams {
    /// Start over with the full list (a new link).
    pub fn restart(&mut self, r: Rates) {
        self.requests = [
            (GLOBAL_POSITION_INT_DATA::ID, r.telemetry_hz),
            (ATTITUDE_DATA::ID, r.telemetry_hz),
            (RC_CHANNELS_DATA::ID, r.rc_channels_hz),
            (HEARTBEAT_DATA::ID, r.heartbeat_hz),
            (GPS_RAW_INT_DATA::ID, r.health_hz),
            (EKF_STATUS_REPORT_DATA::ID, r.health_hz),
        ]
        .into_iter()
        .map(|(id, hz)| Request {
            id,
            hz,
            sent: None,
            attempts: 0,
            done: false,
            received: 0,
        })
        .collect();
        self.window = None;
    }

    /// A message with id `id` arrived from the autopilot.
    pub fn on_received(&mut self, id: u32) {
        if let Some(r) = self.requests.iter_mut().find(|r| r.id == id) {
            r.received = r.received.saturating_add(1);
        }
    }

    /// The watchdog, at the end of each window of `WATCH_WINDOW_S` autopilot seconds (`rate`
    /// autopilot s per wall s): streams that came too slowly are asked for again; one warning
    /// for them all.
    pub fn watch(&mut self, now: WallTime, rate: f64) -> Option<(MavSeverity, String)> {
        if !self.settled() {
            self.window = None;
            return None;
        }
        let start = *self.window.get_or_insert(now);
        let span = now.since(start) * rate;
        if span + 1e-6 < WATCH_WINDOW_S {
            return None;
        }
        self.window = Some(now);
        let mut slow = Vec::new();
        for r in &mut self.requests {
            let got = r.received as f64 / span;
            r.received = 0;
            if got < WATCH_FRACTION * r.hz {
                slow.push(format!("{} at {got:.1} of {} Hz", r.id, r.hz));
                r.done = false;
                r.attempts = 0;
                r.sent = None;
            }
        }
        (!slow.is_empty()).then(|| {
            (
                MavSeverity::MAV_SEVERITY_WARNING,
                format!("holdfast: msg {}, asking again", slow.join(", ")),
            )
        })
    }

    /// Whether every request was answered or given up.
    pub fn settled(&self) -> bool {
        self.requests.iter().all(|r| r.done)
    }

    /// The next request to send to `ap`, if one is due; a warning when one is given up.
    pub fn poll(
        &mut self,
        now: WallTime,
        ap: Address,
        out: &mut Vec<MavMessage>,
    ) -> Option<(MavSeverity, String)> {
        let r = self.requests.iter_mut().find(|r| !r.done)?;
        if r.sent.is_some_and(|s| now.since(s) < RETRY_S) {
            return None;
        }
        if r.attempts >= MAX_ATTEMPTS {
            r.done = true;
            // Given up: the watchdog must not ask again for ever.
            r.hz = 0.0;
            return Some((
                MavSeverity::MAV_SEVERITY_WARNING,
                format!("holdfast: no answer to rate request of msg {}", r.id),
            ));
        }
        r.attempts += 1;
        r.sent = Some(now);
        out.push(msg::set_message_interval(ap, r.id, r.hz));
        None
    }

    /// The autopilot's COMMAND_ACK of SET_MESSAGE_INTERVAL: it answers the oldest request in
    /// flight. A refusal is worth a warning.
    pub fn on_ack(&mut self, result: MavResult) -> Option<(MavSeverity, String)> {
        let r = self
            .requests
            .iter_mut()
            .find(|r| !r.done && r.sent.is_some())?;
        r.done = true;
        if result == MavResult::MAV_RESULT_ACCEPTED {
            tracing::debug!("message {} at {} Hz accepted", r.id, r.hz);
            None
        } else {
            Some((
                MavSeverity::MAV_SEVERITY_WARNING,
                format!("holdfast: rate of msg {} refused ({result:?})", r.id),
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn interval_of(m: &MavMessage) -> (u32, f32) {
        match m {
            MavMessage::COMMAND_LONG(c) => (c.param1 as u32, c.param2),
            _ => panic!("{m:?}"),
        }
    }

    /// Restarted at 10 Hz telemetry and heartbeat, 5 Hz RC channels and health.
    fn restarted() -> Streams {
        let mut s = Streams::default();
        s.restart(Rates {
            telemetry_hz: 10.0,
            rc_channels_hz: 5.0,
            heartbeat_hz: 10.0,
            health_hz: 5.0,
        });
        s
    }

    #[test]
    fn one_in_flight_retried_then_given_up() {
        let mut s = restarted();
        let ap = Address::AUTOPILOT;
        let mut out = Vec::new();
        let t = WallTime(0.0);
        assert_eq!(s.poll(t, ap, &mut out), None);
        assert_eq!(s.poll(t + 0.5, ap, &mut out), None);
        assert_eq!(out.len(), 1, "one in flight");
        assert_eq!(
            interval_of(&out[0]),
            (GLOBAL_POSITION_INT_DATA::ID, 100_000.0)
        );
        assert_eq!(s.on_ack(MavResult::MAV_RESULT_ACCEPTED), None);
        s.poll(t + 0.6, ap, &mut out);
        assert_eq!(interval_of(&out[1]).0, ATTITUDE_DATA::ID);
        assert!(
            s.on_ack(MavResult::MAV_RESULT_DENIED).is_some(),
            "refusal warned"
        );
        // RC_CHANNELS unanswered: 5 attempts a second apart, then a warning and the next.
        out.clear();
        let mut warned = None;
        for i in 0..6 {
            warned = s.poll(t + 1.0 + i as f64 * 1.01, ap, &mut out).or(warned);
        }
        assert_eq!(out.len(), 5);
        assert!(warned
            .unwrap()
            .1
            .contains(&RC_CHANNELS_DATA::ID.to_string()));
        for id in [
            HEARTBEAT_DATA::ID,
            GPS_RAW_INT_DATA::ID,
            EKF_STATUS_REPORT_DATA::ID,
        ] {
            assert!(!s.settled());
            s.poll(t + 20.0, ap, &mut out);
            assert_eq!(interval_of(out.last().unwrap()).0, id);
            s.on_ack(MavResult::MAV_RESULT_ACCEPTED);
        }
        assert!(s.settled());
    }

    #[test]
    fn the_watchdog_asks_again_for_a_slow_stream() {
        let mut s = restarted();
        let ap = Address::AUTOPILOT;
        let mut out = Vec::new();
        let mut t = WallTime(0.0);
        while !s.settled() {
            s.poll(t, ap, &mut out);
            s.on_ack(MavResult::MAV_RESULT_ACCEPTED);
            t = t + 0.01;
        }
        let rates = [
            (GLOBAL_POSITION_INT_DATA::ID, 10.0),
            (ATTITUDE_DATA::ID, 10.0),
            (RC_CHANNELS_DATA::ID, 5.0),
            (HEARTBEAT_DATA::ID, 10.0),
            (GPS_RAW_INT_DATA::ID, 5.0),
            (EKF_STATUS_REPORT_DATA::ID, 5.0),
        ];
        let feed = |s: &mut Streams, secs: f64, slow_gpi: bool| {
            for (id, hz) in rates {
                let hz = if slow_gpi && id == GLOBAL_POSITION_INT_DATA::ID {
                    1.0
                } else {
                    hz
                };
                for _ in 0..(hz * secs) as u32 {
                    s.on_received(id);
                }
            }
        };
        assert_eq!(s.watch(t, 1.0), None, "the window starts");
        feed(&mut s, 2.0, false);
        assert_eq!(s.watch(t + 2.0, 1.0), None, "all at their rates");
        assert!(s.settled());
        // A ground station resets GLOBAL_POSITION_INT to 1 Hz.
        feed(&mut s, 2.0, true);
        let w = s.watch(t + 4.0, 1.0).expect("a warning");
        assert!(
            w.1.contains(&format!("{} at 1.0 of 10 Hz", GLOBAL_POSITION_INT_DATA::ID)),
            "{w:?}"
        );
        assert!(!s.settled());
        out.clear();
        s.poll(t + 4.0, ap, &mut out);
        assert_eq!(
            interval_of(&out[0]).0,
            GLOBAL_POSITION_INT_DATA::ID,
            "asked again"
        );
    }
}
