//! The mission protocol for missions, fence and rally points, as ArduPilot's
//! MissionItemProtocol (libraries/GCS_MAVLink/MissionItemProtocol.cpp and
//! MissionItemProtocol_{Waypoints,Fence,Rally}.cpp) answers it. Items are stored and given
//! back; this SITL does not fly missions (no AUTO mode).
//!
//! - `handle_mission_request_list`: MISSION_COUNT of the type asked for. The mission
//!   (AP_Mission) always holds home as item 0, so an empty mission counts 1 and item 0 is
//!   home; fence and rally count 0 when empty.
//! - `handle_mission_request_int` / `handle_mission_request`: the item as MISSION_ITEM_INT /
//!   MISSION_ITEM; a sequence past the end -> MISSION_ACK INVALID_SEQUENCE.
//! - `handle_mission_count`: 0 clears and acknowledges ACCEPTED; otherwise an upload starts
//!   and every item is asked for in turn with MISSION_REQUEST_INT (`queued_request_send`); an
//!   upload already under way from another link -> MISSION_ACK DENIED.
//! - `handle_mission_item`: the expected sequence is stored and the next asked for; another
//!   sequence is ignored (the next request repeats); after the last, MISSION_ACK ACCEPTED and
//!   the upload replaces the stored list.
//! - `handle_mission_clear_all`: clears (the mission keeps home), MISSION_ACK ACCEPTED.

use holdfast_core::model::GeoPoint;
use holdfast_mav::Address;
use mavlink::dialects::ardupilotmega::*;

use crate::links::PeerId;

/// Which list a message is about (index into the stores).
fn index(t: MavMissionType) -> Option<usize> {
    match t {
        MavMissionType::MAV_MISSION_TYPE_MISSION => Some(0),
        MavMissionType::MAV_MISSION_TYPE_FENCE => Some(1),
        MavMissionType::MAV_MISSION_TYPE_RALLY => Some(2),
        _ => None,
    }
}

#[derive(Debug, Clone)]
struct Upload {
    peer: PeerId,
    sender: Address,
    kind: MavMissionType,
    count: u16,
    items: Vec<MISSION_ITEM_INT_DATA>,
}

/// Stored missions, fences and rally points, and an upload under way.
#[derive(Debug, Clone, Default)]
pub struct Missions {
    stores: [Vec<MISSION_ITEM_INT_DATA>; 3],
    upload: Option<Upload>,
}

/// A reply addressed to the peer that asked.
pub type Reply = (PeerId, MavMessage);

fn ack(to: Address, kind: MavMissionType, result: MavMissionResult) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: to.system,
        target_component: to.component,
        mavtype: result,
        mission_type: kind,
        opaque_id: 0,
    })
}

fn request(to: Address, kind: MavMissionType, seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: to.system,
        target_component: to.component,
        mission_type: kind,
    })
}

fn item_from_float(m: &MISSION_ITEM_DATA) -> MISSION_ITEM_INT_DATA {
    let global = !matches!(
        m.frame,
        MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_MISSION | MavFrame::MAV_FRAME_BODY_FRD
    );
    let scale = |v: f32| {
        if global {
            (v as f64 * 1e7).round() as i32
        } else {
            v as i32
        }
    };
    MISSION_ITEM_INT_DATA {
        param1: m.param1,
        param2: m.param2,
        param3: m.param3,
        param4: m.param4,
        x: scale(m.x),
        y: scale(m.y),
        z: m.z,
        seq: m.seq,
        command: m.command,
        target_system: m.target_system,
        target_component: m.target_component,
        frame: m.frame,
        current: m.current,
        autocontinue: m.autocontinue,
        mission_type: m.mission_type,
    }
}

impl Missions {
    /// Items of `kind` as a download gives them (the mission with home at 0).
    pub fn items(&self, kind: MavMissionType, home: &GeoPoint) -> Vec<MISSION_ITEM_INT_DATA> {
        let Some(i) = index(kind) else {
            return Vec::new();
        };
        if i == 0 && self.stores[0].is_empty() {
            let (lat, lon, alt_mm) = home.to_e7();
            return vec![MISSION_ITEM_INT_DATA {
                x: lat,
                y: lon,
                z: alt_mm as f32 / 1000.0,
                seq: 0,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame: MavFrame::MAV_FRAME_GLOBAL,
                autocontinue: 1,
                mission_type: kind,
                ..Default::default()
            }];
        }
        self.stores[i].clone()
    }

    /// Whether an upload is under way.
    pub fn uploading(&self) -> bool {
        self.upload.is_some()
    }

    /// A link went away: an upload from it is abandoned.
    pub fn remove_peer(&mut self, peer: PeerId) {
        if self.upload.as_ref().is_some_and(|u| u.peer == peer) {
            self.upload = None;
        }
    }

    /// Handle a mission-protocol message from `peer` (`sender` its address); `false` if `msg`
    /// is not one.
    pub fn handle(
        &mut self,
        peer: PeerId,
        sender: Address,
        msg: &MavMessage,
        home: &GeoPoint,
        out: &mut Vec<Reply>,
    ) -> bool {
        use MavMissionResult::*;
        match msg {
            MavMessage::MISSION_REQUEST_LIST(r) => {
                if index(r.mission_type).is_none() {
                    out.push((peer, ack(sender, r.mission_type, MAV_MISSION_UNSUPPORTED)));
                    return true;
                }
                let n = self.items(r.mission_type, home).len();
                out.push((
                    peer,
                    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                        count: n as u16,
                        target_system: sender.system,
                        target_component: sender.component,
                        mission_type: r.mission_type,
                        opaque_id: 0,
                    }),
                ));
            }
            MavMessage::MISSION_REQUEST_INT(r) => {
                let items = self.items(r.mission_type, home);
                match items.get(r.seq as usize) {
                    Some(it) => {
                        let mut it = it.clone();
                        it.seq = r.seq;
                        it.target_system = sender.system;
                        it.target_component = sender.component;
                        it.mission_type = r.mission_type;
                        out.push((peer, MavMessage::MISSION_ITEM_INT(it)));
                    }
                    None => out.push((
                        peer,
                        ack(sender, r.mission_type, MAV_MISSION_INVALID_SEQUENCE),
                    )),
                }
            }
            MavMessage::MISSION_REQUEST(r) => {
                // Deprecated: answered with the float MISSION_ITEM.
                let items = self.items(r.mission_type, home);
                match items.get(r.seq as usize) {
                    Some(it) => {
                        let global = !matches!(it.frame, MavFrame::MAV_FRAME_LOCAL_NED);
                        let f = |v: i32| if global { v as f32 * 1e-7 } else { v as f32 };
                        out.push((
                            peer,
                            MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                                param1: it.param1,
                                param2: it.param2,
                                param3: it.param3,
                                param4: it.param4,
                                x: f(it.x),
                                y: f(it.y),
                                z: it.z,
                                seq: r.seq,
                                command: it.command,
                                target_system: sender.system,
                                target_component: sender.component,
                                frame: it.frame,
                                current: it.current,
                                autocontinue: it.autocontinue,
                                mission_type: r.mission_type,
                            }),
                        ))
                    }
                    None => out.push((
                        peer,
                        ack(sender, r.mission_type, MAV_MISSION_INVALID_SEQUENCE),
                    )),
                }
            }
            MavMessage::MISSION_COUNT(c) => {
                let Some(i) = index(c.mission_type) else {
                    out.push((peer, ack(sender, c.mission_type, MAV_MISSION_UNSUPPORTED)));
                    return true;
                };
                if self.upload.as_ref().is_some_and(|u| u.peer != peer) {
                    out.push((peer, ack(sender, c.mission_type, MAV_MISSION_DENIED)));
                    return true;
                }
                if c.count == 0 {
                    self.stores[i].clear();
                    self.upload = None;
                    out.push((peer, ack(sender, c.mission_type, MAV_MISSION_ACCEPTED)));
                    return true;
                }
                self.upload = Some(Upload {
                    peer,
                    sender,
                    kind: c.mission_type,
                    count: c.count,
                    items: Vec::with_capacity(c.count.min(1024) as usize),
                });
                out.push((peer, request(sender, c.mission_type, 0)));
            }
            MavMessage::MISSION_ITEM_INT(it) => self.item(peer, it.clone(), out),
            MavMessage::MISSION_ITEM(it) => self.item(peer, item_from_float(it), out),
            MavMessage::MISSION_CLEAR_ALL(c) => {
                let all = c.mission_type == MavMissionType::MAV_MISSION_TYPE_ALL;
                match index(c.mission_type) {
                    Some(i) => self.stores[i].clear(),
                    None if all => self.stores.iter_mut().for_each(Vec::clear),
                    None => {
                        out.push((peer, ack(sender, c.mission_type, MAV_MISSION_UNSUPPORTED)));
                        return true;
                    }
                }
                out.push((peer, ack(sender, c.mission_type, MAV_MISSION_ACCEPTED)));
            }
            _ => return false,
        }
        true
    }

    fn item(&mut self, peer: PeerId, it: MISSION_ITEM_INT_DATA, out: &mut Vec<Reply>) {
        let Some(u) = self.upload.as_mut() else {
            return;
        };
        if u.peer != peer || it.mission_type != u.kind {
            return;
        }
        let next = u.items.len() as u16;
        if it.seq != next {
            out.push((peer, request(u.sender, u.kind, next)));
            return;
        }
        u.items.push(it);
        if u.items.len() as u16 == u.count {
            let u = self.upload.take().expect("upload under way");
            if let Some(i) = index(u.kind) {
                self.stores[i] = u.items;
            }
            out.push((
                peer,
                ack(u.sender, u.kind, MavMissionResult::MAV_MISSION_ACCEPTED),
            ));
        } else {
            out.push((peer, request(u.sender, u.kind, next + 1)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GCS: Address = Address {
        system: 255,
        component: 190,
    };

    fn home() -> GeoPoint {
        GeoPoint::new(42.3555, -71.088, 0.0)
    }

    fn list(m: &mut Missions, kind: MavMissionType) -> u16 {
        let mut out = vec![];
        let msg = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: kind,
        });
        assert!(m.handle(1, GCS, &msg, &home(), &mut out));
        let [(_, MavMessage::MISSION_COUNT(c))] = out.as_slice() else {
            panic!("{out:?}")
        };
        c.count
    }

    #[test]
    fn empty_lists_and_home() {
        let mut m = Missions::default();
        assert_eq!(list(&mut m, MavMissionType::MAV_MISSION_TYPE_MISSION), 1);
        assert_eq!(list(&mut m, MavMissionType::MAV_MISSION_TYPE_FENCE), 0);
        assert_eq!(list(&mut m, MavMissionType::MAV_MISSION_TYPE_RALLY), 0);
        let h = &m.items(MavMissionType::MAV_MISSION_TYPE_MISSION, &home())[0];
        assert_eq!(h.x, 423_555_000);
    }

    #[test]
    fn upload_then_download() {
        let mut m = Missions::default();
        let kind = MavMissionType::MAV_MISSION_TYPE_RALLY;
        let mut out = vec![];
        let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: 2,
            target_system: 1,
            target_component: 1,
            mission_type: kind,
            opaque_id: 0,
        });
        m.handle(1, GCS, &count, &home(), &mut out);
        assert!(matches!(out[0].1, MavMessage::MISSION_REQUEST_INT(ref r) if r.seq == 0));
        // Another link cannot start an upload meanwhile.
        out.clear();
        m.handle(2, GCS, &count, &home(), &mut out);
        assert!(
            matches!(out[0].1, MavMessage::MISSION_ACK(ref a) if a.mavtype == MavMissionResult::MAV_MISSION_DENIED)
        );
        for seq in 0..2u16 {
            out.clear();
            let it = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                seq,
                x: 1000 + seq as i32,
                mission_type: kind,
                command: MavCmd::MAV_CMD_NAV_RALLY_POINT,
                ..Default::default()
            });
            m.handle(1, GCS, &it, &home(), &mut out);
        }
        assert!(
            matches!(out[0].1, MavMessage::MISSION_ACK(ref a) if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        assert_eq!(list(&mut m, kind), 2);
        assert_eq!(m.items(kind, &home())[1].x, 1001);
        out.clear();
        let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_ALL,
        });
        m.handle(1, GCS, &clear, &home(), &mut out);
        assert_eq!(list(&mut m, kind), 0);
    }
}
