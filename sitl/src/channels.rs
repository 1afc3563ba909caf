//! Telemetry rates per MAVLink channel, as ArduPilot keeps them (one `GCS_MAVLINK` per serial
//! port, with its `SRn_` stream rates and deferred-message buckets), not per peer.
//!
//! By default every peer (a TCP client, a UDP source address) is a channel of its own. With
//! `links.shared_channel = true` all peers share one channel, as several ground stations and
//! companions behind mavlink-router on one serial port do: what one asks for
//! (REQUEST_DATA_STREAM, SET_MESSAGE_INTERVAL) changes what all of them get, and every stream
//! due on the channel goes to every member.
//!
//! ArduPilot's functions imitated here (libraries/GCS_MAVLink/GCS_Common.cpp):
//! - `GCS_MAVLINK::handle_request_data_stream`: start_stop 0 stops, 1 starts at
//!   req_message_rate (0 = stop); MAV_DATA_STREAM_ALL sets every stream but PARAMS; each
//!   stream's rate is then applied to every message of the stream
//!   (`initialise_message_intervals_for_stream`), overwriting intervals set one by one.
//! - `GCS_MAVLINK::set_message_interval`: 0 = the default interval, -1 = stop, below 1 ms ->
//!   1 ms, above 60 s -> 60 s; a message id it cannot send -> FAILED
//!   (`set_mavlink_message_id_interval` fails), never DENIED.
//! - Rover/GCS_Mavlink.cpp: the `STREAM_*_msgs` lists and the `SRn_` defaults (1 Hz for every
//!   stream, PARAMS 10 Hz, ADSB 0).

use std::collections::BTreeMap;

use mavlink::dialects::ardupilotmega::{MavDataStream, MavResult, REQUEST_DATA_STREAM_DATA};

use crate::links::PeerId;
use crate::telemetry::Stream;

/// One MAVLink channel (ArduPilot's `mavlink_channel_t`).
pub type ChannelId = u64;

/// The channel every peer is on with `links.shared_channel`.
pub const SHARED: ChannelId = 0;

/// Rover's `STREAM_*_msgs` group of a stream (Rover/GCS_Mavlink.cpp); `None` for messages
/// outside the streams (HEARTBEAT, HOME_POSITION, GPS_GLOBAL_ORIGIN).
pub fn group(s: Stream) -> Option<MavDataStream> {
    use MavDataStream::*;
    Some(match s {
        // STREAM_EXTENDED_STATUS: MSG_SYS_STATUS, MSG_GPS_RAW, ...
        Stream::SysStatus | Stream::GpsRawInt => MAV_DATA_STREAM_EXTENDED_STATUS,
        // STREAM_RC_CHANNELS: MSG_SERVO_OUTPUT_RAW, MSG_RC_CHANNELS.
        Stream::ServoOutputRaw | Stream::RcChannels => MAV_DATA_STREAM_RC_CHANNELS,
        // STREAM_POSITION: MSG_LOCATION (GLOBAL_POSITION_INT), MSG_LOCAL_POSITION.
        Stream::GlobalPositionInt | Stream::LocalPositionNed => MAV_DATA_STREAM_POSITION,
        // STREAM_EXTRA1: MSG_ATTITUDE, ...
        Stream::Attitude => MAV_DATA_STREAM_EXTRA1,
        // STREAM_EXTRA2: MSG_VFR_HUD.
        Stream::VfrHud => MAV_DATA_STREAM_EXTRA2,
        // STREAM_EXTRA3: MSG_EKF_STATUS_REPORT, ...
        Stream::EkfStatusReport => MAV_DATA_STREAM_EXTRA3,
        _ => return None,
    })
}

/// Default interval (us) of a stream on a new channel; `None` = not streamed (HOME_POSITION
/// and GPS_GLOBAL_ORIGIN are sent once when a peer appears and on request).
pub fn default_interval_us(s: Stream, default_hz: f64) -> Option<u64> {
    match s {
        Stream::Heartbeat => Some(1_000_000),
        Stream::GpsGlobalOrigin | Stream::HomePosition => None,
        _ => Some((1e6 / default_hz).round().max(1000.0) as u64),
    }
}

/// The stream schedule of one channel.
#[derive(Debug, Clone)]
pub struct Schedule {
    /// `(interval_us, next_due_us)` per [`Stream::ALL`] entry.
    slots: Vec<(Option<u64>, u64)>,
    default_hz: f64,
}

impl Schedule {
    pub fn new(now_us: u64, default_hz: f64) -> Self {
        let slots = Stream::ALL
            .iter()
            .map(|s| (default_interval_us(*s, default_hz), now_us))
            .collect();
        Schedule { slots, default_hz }
    }

    fn idx(s: Stream) -> usize {
        Stream::ALL.iter().position(|x| *x == s).unwrap_or(0)
    }

    /// Set a stream's interval: `None` stops it; the next message is due one interval on.
    pub fn set_interval(&mut self, s: Stream, interval_us: Option<u64>, now_us: u64) {
        let slot = &mut self.slots[Self::idx(s)];
        slot.0 = interval_us;
        slot.1 = now_us + interval_us.unwrap_or(0);
    }

    pub fn reset_default(&mut self, s: Stream, now_us: u64) {
        self.set_interval(s, default_interval_us(s, self.default_hz), now_us);
    }

    pub fn interval(&self, s: Stream) -> Option<u64> {
        self.slots[Self::idx(s)].0
    }

    /// Streams due at `now_us` (advancing their schedule). With `stalled`, only HEARTBEAT.
    pub fn due(&mut self, now_us: u64, stalled: bool, out: &mut Vec<Stream>) {
        for (i, slot) in self.slots.iter_mut().enumerate() {
            if let Some(iv) = slot.0 {
                if now_us >= slot.1 {
                    slot.1 = if now_us - slot.1 >= iv {
                        now_us + iv
                    } else {
                        slot.1 + iv
                    };
                    let s = Stream::ALL[i];
                    if !stalled || s == Stream::Heartbeat {
                        out.push(s);
                    }
                }
            }
        }
    }

    /// `GCS_MAVLINK::handle_request_data_stream`.
    pub fn request_data_stream(&mut self, r: &REQUEST_DATA_STREAM_DATA, now_us: u64) {
        let hz = match r.start_stop {
            0 => 0,
            1 => r.req_message_rate,
            _ => return,
        };
        let interval = (hz > 0).then(|| (1e6 / hz as f64).round() as u64);
        for s in Stream::ALL {
            let Some(g) = group(s) else { continue };
            // MAV_DATA_STREAM_ALL leaves STREAM_PARAMS alone; no stream here is PARAMS.
            if r.req_stream_id == MavDataStream::MAV_DATA_STREAM_ALL || r.req_stream_id == g {
                self.set_interval(s, interval, now_us);
            }
        }
    }

    /// `GCS_MAVLINK::set_message_interval` (param1 message id, param2 interval in us).
    pub fn set_message_interval(&mut self, id: f32, interval_us: f32, now_us: u64) -> MavResult {
        use MavResult::*;
        if !id.is_finite() || !interval_us.is_finite() || id < 0.0 {
            return MAV_RESULT_FAILED;
        }
        let Some(s) = Stream::from_id(id as u32) else {
            return MAV_RESULT_FAILED;
        };
        // (int32_t)packet.param2
        match interval_us as i64 {
            0 => self.reset_default(s, now_us),
            -1 => self.set_interval(s, None, now_us),
            x if x < 1000 => self.set_interval(s, Some(1000), now_us),
            x => self.set_interval(s, Some((x as u64).min(60_000_000)), now_us),
        }
        MAV_RESULT_ACCEPTED
    }
}

/// The channels and which peers are on them.
#[derive(Debug, Clone)]
pub struct Channels {
    shared: bool,
    default_hz: f64,
    schedules: BTreeMap<ChannelId, Schedule>,
    members: BTreeMap<PeerId, ChannelId>,
}

impl Channels {
    pub fn new(shared: bool, default_hz: f64) -> Self {
        Channels {
            shared,
            default_hz,
            schedules: BTreeMap::new(),
            members: BTreeMap::new(),
        }
    }

    /// A new peer joins its channel (its own, or the shared one, created with the defaults
    /// when it has no member yet). Returns the channel.
    pub fn add_peer(&mut self, peer: PeerId, now_us: u64) -> ChannelId {
        let ch = if self.shared { SHARED } else { peer };
        let hz = self.default_hz;
        self.schedules
            .entry(ch)
            .or_insert_with(|| Schedule::new(now_us, hz));
        self.members.insert(peer, ch);
        ch
    }

    /// A peer leaves; a channel without members is dropped.
    pub fn remove_peer(&mut self, peer: PeerId) {
        if let Some(ch) = self.members.remove(&peer) {
            if !self.members.values().any(|c| *c == ch) {
                self.schedules.remove(&ch);
            }
        }
    }

    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// Number of channels (one per peer, or one shared).
    pub fn len(&self) -> usize {
        self.schedules.len()
    }

    /// The schedule of `peer`'s channel.
    pub fn schedule_mut(&mut self, peer: PeerId) -> Option<&mut Schedule> {
        let ch = *self.members.get(&peer)?;
        self.schedules.get_mut(&ch)
    }

    pub fn schedule(&self, peer: PeerId) -> Option<&Schedule> {
        self.schedules.get(self.members.get(&peer)?)
    }

    /// Streams due at `now_us` on each channel, as `(channel, stream)`.
    pub fn due(&mut self, now_us: u64, stalled: bool, out: &mut Vec<(ChannelId, Stream)>) {
        let mut due = Vec::new();
        for (ch, s) in self.schedules.iter_mut() {
            due.clear();
            s.due(now_us, stalled, &mut due);
            out.extend(due.iter().map(|d| (*ch, *d)));
        }
    }

    /// The peers on channel `ch`.
    pub fn members(&self, ch: ChannelId) -> impl Iterator<Item = PeerId> + '_ {
        self.members
            .iter()
            .filter(move |(_, c)| **c == ch)
            .map(|(p, _)| *p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_rates() {
        let mut s = Schedule::new(0, 1.0);
        let mut out = vec![];
        for t in (0..=10_000_000u64).step_by(10_000) {
            s.due(t, false, &mut out);
        }
        let hb = out.iter().filter(|x| **x == Stream::Heartbeat).count();
        assert_eq!(hb, 11);
        assert!(!out.contains(&Stream::HomePosition));
        out.clear();
        s.set_interval(Stream::Attitude, Some(100_000), 10_000_000);
        for t in (10_010_000..=11_000_000u64).step_by(10_000) {
            s.due(t, false, &mut out);
        }
        assert_eq!(out.iter().filter(|x| **x == Stream::Attitude).count(), 10);
        out.clear();
        s.due(20_000_000, true, &mut out);
        assert_eq!(out, vec![Stream::Heartbeat]);
    }

    fn rds(stream: MavDataStream, hz: u16, start: u8) -> REQUEST_DATA_STREAM_DATA {
        REQUEST_DATA_STREAM_DATA {
            req_message_rate: hz,
            target_system: 1,
            target_component: 1,
            req_stream_id: stream,
            start_stop: start,
        }
    }

    #[test]
    fn set_message_interval_like_ardupilot() {
        use MavResult::*;
        let mut s = Schedule::new(0, 1.0);
        let gpi = Stream::GlobalPositionInt.id() as f32;
        assert_eq!(s.set_message_interval(gpi, 100.0, 0), MAV_RESULT_ACCEPTED);
        assert_eq!(s.interval(Stream::GlobalPositionInt), Some(1000));
        assert_eq!(s.set_message_interval(gpi, 1e9, 0), MAV_RESULT_ACCEPTED);
        assert_eq!(s.interval(Stream::GlobalPositionInt), Some(60_000_000));
        assert_eq!(s.set_message_interval(gpi, -1.0, 0), MAV_RESULT_ACCEPTED);
        assert_eq!(s.interval(Stream::GlobalPositionInt), None);
        assert_eq!(s.set_message_interval(gpi, 0.0, 0), MAV_RESULT_ACCEPTED);
        assert_eq!(s.interval(Stream::GlobalPositionInt), Some(1_000_000));
        // An id it cannot send: FAILED (not DENIED), as set_mavlink_message_id_interval fails.
        assert_eq!(s.set_message_interval(9999.0, 1e5, 0), MAV_RESULT_FAILED);
        assert_eq!(s.set_message_interval(f32::NAN, 1e5, 0), MAV_RESULT_FAILED);
    }

    #[test]
    fn request_data_stream_overwrites_message_intervals() {
        let mut s = Schedule::new(0, 1.0);
        s.set_message_interval(Stream::GlobalPositionInt.id() as f32, 1e5, 0);
        s.request_data_stream(&rds(MavDataStream::MAV_DATA_STREAM_POSITION, 4, 1), 0);
        assert_eq!(s.interval(Stream::GlobalPositionInt), Some(250_000));
        assert_eq!(s.interval(Stream::LocalPositionNed), Some(250_000));
        assert_eq!(s.interval(Stream::Attitude), Some(1_000_000));
        s.request_data_stream(&rds(MavDataStream::MAV_DATA_STREAM_ALL, 2, 1), 0);
        assert_eq!(s.interval(Stream::Attitude), Some(500_000));
        assert_eq!(s.interval(Stream::Heartbeat), Some(1_000_000));
        s.request_data_stream(&rds(MavDataStream::MAV_DATA_STREAM_EXTRA1, 5, 0), 0);
        assert_eq!(s.interval(Stream::Attitude), None);
        // start_stop other than 0/1 is ignored.
        s.request_data_stream(&rds(MavDataStream::MAV_DATA_STREAM_ALL, 9, 2), 0);
        assert_eq!(s.interval(Stream::VfrHud), Some(500_000));
    }

    #[test]
    fn shared_channel_is_one_schedule() {
        let mut c = Channels::new(true, 1.0);
        c.add_peer(7, 0);
        c.add_peer(9, 0);
        assert_eq!(c.len(), 1);
        c.schedule_mut(9)
            .unwrap()
            .request_data_stream(&rds(MavDataStream::MAV_DATA_STREAM_POSITION, 10, 1), 0);
        assert_eq!(
            c.schedule(7).unwrap().interval(Stream::GlobalPositionInt),
            Some(100_000)
        );
        assert_eq!(c.members(SHARED).collect::<Vec<_>>(), vec![7, 9]);
        c.remove_peer(7);
        assert_eq!(c.len(), 1);
        c.remove_peer(9);
        assert_eq!(c.len(), 0);

        let mut c = Channels::new(false, 1.0);
        c.add_peer(7, 0);
        c.add_peer(9, 0);
        assert_eq!(c.len(), 2);
        c.schedule_mut(9)
            .unwrap()
            .request_data_stream(&rds(MavDataStream::MAV_DATA_STREAM_POSITION, 10, 1), 0);
        assert_eq!(
            c.schedule(7).unwrap().interval(Stream::GlobalPositionInt),
            Some(1_000_000)
        );
    }
}
