#!/usr/bin/env python3
"""What QGroundControl does when it connects to a vehicle, done with pymavlink (sysid 255,
compid 190, as QGC) against holdfast-sitl:

1. HEARTBEAT as a GCS (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID) at 1 Hz throughout, and wait for
   the vehicle's HEARTBEAT (QGC's MultiVehicleManager creates the Vehicle on it).
2. MAV_CMD_REQUEST_MESSAGE AUTOPILOT_VERSION (148): COMMAND_ACK ACCEPTED and the message, with
   the MAVLINK2 and MISSION_INT capabilities QGC's Vehicle checks.
3. MAV_CMD_REQUEST_MESSAGE HOME_POSITION (242): COMMAND_ACK ACCEPTED and the message.
4. PARAM_REQUEST_LIST and every PARAM_VALUE, by index (QGC's ParameterManager: after a lull
   it asks for the missing indices with PARAM_REQUEST_READ); the count must be --params.
5. Mission download (QGC's PlanManager) for MISSION, FENCE and RALLY: MISSION_REQUEST_LIST ->
   MISSION_COUNT -> MISSION_REQUEST_INT for each sequence -> MISSION_ITEM_INT -> MISSION_ACK.
6. A TIMESYNC round (tc1 = 0 request, the reply echoes ts1 with tc1 set).

Then, beyond connect, a fence and rally round trip (upload with MISSION_COUNT /
MISSION_REQUEST_INT / MISSION_ITEM_INT / MISSION_ACK, download again, compare) so that the
download's MISSION_REQUEST_INT path is also exercised for those types.

Every step has a wall-clock timeout (--step-timeout); a timeout fails with
"FAIL: step '<step>' timed out waiting for <what>".

Usage: qgc_connect.py --connect tcp:127.0.0.1:5760 --params 65
Exit 0 and print PASS on success; exit 1 with FAIL: ... otherwise.
"""
import argparse
import time

from mavpeer import M, Fail, check, connect, run

MISSION_TYPES = (
    ("MISSION", M.MAV_MISSION_TYPE_MISSION),
    ("FENCE", M.MAV_MISSION_TYPE_FENCE),
    ("RALLY", M.MAV_MISSION_TYPE_RALLY),
)


class Qgc:
    def __init__(self, url, step_timeout):
        self.m = connect(url)
        self.step_timeout = step_timeout
        self.step = "start"
        self.last_hb = 0.0
        self.target = (1, 1)

    def begin(self, step):
        self.step = step
        self.deadline = time.monotonic() + self.step_timeout
        print("step:", step, flush=True)

    def heartbeat(self):
        now = time.monotonic()
        if now - self.last_hb >= 1.0:
            self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
            self.last_hb = now

    def recv(self, types, cond=lambda m: True, what=None, quiet=None):
        """The next message of `types` meeting `cond`, before the step's deadline. With
        `quiet` (s), returns None after that long without one (for QGC's retry logic)."""
        lull = time.monotonic() + quiet if quiet else None
        while True:
            now = time.monotonic()
            if now >= self.deadline:
                raise Fail("step '%s' timed out waiting for %s" % (self.step, what or "/".join(types)))
            if lull is not None and now >= lull:
                return None
            self.heartbeat()
            msg = self.m.recv_match(type=types, blocking=True, timeout=0.2)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            if msg.get_srcSystem() != self.target[0]:
                continue
            if cond(msg):
                return msg

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(*self.target, cmd, 0, *p)
        ack = self.recv(["COMMAND_ACK"], lambda a: a.command == cmd, "COMMAND_ACK %d" % cmd)
        return ack.result

    def request_message(self, msg_id, name):
        self.begin("REQUEST_MESSAGE %s (%d)" % (name, msg_id))
        self.m.mav.command_long_send(*self.target, M.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0)
        ack, msg = None, None
        while ack is None or msg is None:
            got = self.recv(["COMMAND_ACK", name],
                            lambda x: x.get_type() == name or x.command == M.MAV_CMD_REQUEST_MESSAGE,
                            "COMMAND_ACK and %s" % name)
            if got.get_type() == "COMMAND_ACK":
                ack = got
            else:
                msg = got
        check(ack.result == M.MAV_RESULT_ACCEPTED, "REQUEST_MESSAGE %s accepted" % name)
        return msg

    def params(self, want):
        self.begin("PARAM_REQUEST_LIST")
        self.m.mav.param_request_list_send(*self.target)
        got, count = {}, None
        while count is None or len(got) < count:
            p = self.recv(["PARAM_VALUE"], what="PARAM_VALUE (%d of %s)" % (len(got), count), quiet=1.0)
            if p is None:
                if count is not None:
                    missing = [i for i in range(count) if i not in got]
                    print("re-requesting %d missing parameters" % len(missing), flush=True)
                    for i in missing:
                        self.m.mav.param_request_read_send(*self.target, b"", i)
                continue
            if count is None:
                count = p.param_count
            check_same = p.param_count == count
            if not check_same:
                raise Fail("param_count changed from %d to %d" % (count, p.param_count))
            if 0 <= p.param_index < count:
                got[p.param_index] = (p.param_id, p.param_value)
        check(count == want, "param_count %d (want %d)" % (count, want))
        names = {n for n, _ in got.values()}
        check(len(names) == count, "%d distinct parameter names at indices 0..%d" % (len(names), count - 1))
        return got

    def download(self, label, mtype):
        self.begin("mission download %s: MISSION_REQUEST_LIST" % label)
        self.m.mav.mission_request_list_send(*self.target, mtype)
        c = self.recv(["MISSION_COUNT"], lambda c: c.mission_type == mtype, "MISSION_COUNT (%s)" % label)
        items = []
        for seq in range(c.count):
            self.begin("mission download %s: MISSION_REQUEST_INT %d/%d" % (label, seq, c.count))
            self.m.mav.mission_request_int_send(*self.target, seq, mtype)
            it = self.recv(["MISSION_ITEM_INT"], lambda i: i.mission_type == mtype and i.seq == seq,
                           "MISSION_ITEM_INT %d (%s)" % (seq, label))
            items.append(it)
        self.m.mav.mission_ack_send(*self.target, M.MAV_MISSION_ACCEPTED, mtype)
        print("ok: %s download: %d items" % (label, len(items)), flush=True)
        return items

    def upload(self, label, mtype, items):
        self.begin("mission upload %s: MISSION_COUNT" % label)
        self.m.mav.mission_count_send(*self.target, len(items), mtype)
        while True:
            r = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                          lambda r: r.mission_type == mtype, "MISSION_REQUEST_INT / MISSION_ACK (%s)" % label)
            if r.get_type() == "MISSION_ACK":
                check(r.type == M.MAV_MISSION_ACCEPTED, "%s upload acknowledged ACCEPTED" % label)
                return
            self.begin("mission upload %s: item %d" % (label, r.seq))
            cmd, frame, p1, lat, lon = items[r.seq]
            self.m.mav.mission_item_int_send(*self.target, r.seq, frame, cmd, 0, 1, p1, 0, 0, 0,
                                             lat, lon, 0, mtype)

    def timesync(self):
        self.begin("TIMESYNC")
        ts1 = time.monotonic_ns()
        self.m.mav.timesync_send(0, ts1)
        r = self.recv(["TIMESYNC"], lambda t: t.ts1 == ts1 and t.tc1 != 0, "TIMESYNC reply with ts1 %d" % ts1)
        rtt_ms = (time.monotonic_ns() - ts1) / 1e6
        check(r.tc1 > 0, "TIMESYNC answered (tc1 %d ns, round trip %.1f ms)" % (r.tc1, rtt_ms))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--params", type=int, required=True, help="expected PARAM_VALUE count")
    ap.add_argument("--step-timeout", type=float, default=10.0)
    args = ap.parse_args()
    q = Qgc(args.connect, args.step_timeout)

    q.begin("vehicle HEARTBEAT")
    hb = q.recv(["HEARTBEAT"], lambda h: h.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA, "the vehicle's HEARTBEAT")
    check(hb.type == M.MAV_TYPE_SURFACE_BOAT, "vehicle 1:%d is an ArduPilot boat" % hb.get_srcComponent())
    q.target = (hb.get_srcSystem(), hb.get_srcComponent())

    v = q.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION")
    caps = M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    check(v.capabilities & caps == caps, "AUTOPILOT_VERSION capabilities 0x%x have MAVLINK2 and MISSION_INT" % v.capabilities)
    sw = v.flight_sw_version
    print("flight_sw_version %d.%d.%d" % (sw >> 24, (sw >> 16) & 0xFF, (sw >> 8) & 0xFF), flush=True)
    home = q.request_message(M.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION")
    check(home.latitude != 0 or home.longitude != 0, "HOME_POSITION %d, %d" % (home.latitude, home.longitude))

    q.params(args.params)

    for label, mtype in MISSION_TYPES:
        items = q.download(label, mtype)
        if mtype == M.MAV_MISSION_TYPE_MISSION:
            check(len(items) >= 1 and items[0].x == home.latitude and items[0].y == home.longitude,
                  "mission item 0 is home")

    q.timesync()

    # Beyond connect: a fence polygon and two rally points up and down again.
    lat, lon = home.latitude, home.longitude
    fence = [(M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_FRAME_GLOBAL, 4, lat + dy, lon + dx)
             for dy, dx in ((-1000, -1000), (-1000, 1000), (1000, 1000), (1000, -1000))]
    rally = [(M.MAV_CMD_NAV_RALLY_POINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, 0, lat + 500, lon + 500 * k)
             for k in (-1, 1)]
    for label, mtype, sent in (("FENCE", M.MAV_MISSION_TYPE_FENCE, fence), ("RALLY", M.MAV_MISSION_TYPE_RALLY, rally)):
        q.upload(label, mtype, sent)
        back = q.download(label, mtype)
        check([(i.command, i.x, i.y) for i in back] == [(c, la, lo) for c, _, _, la, lo in sent],
              "%s round trip gives back the %d items" % (label, len(sent)))

    print("PASS", flush=True)


if __name__ == "__main__":
    run(main)
