"""What the pymavlink peers of the interop tests share: a ground station (sysid 255, compid
190) that waits on messages with a wall-clock bound and keeps the autopilot's simulated time,
commands with their COMMAND_ACK, parameters, RC overrides, and the check / FAIL / PASS
protocol the Rust tests read (exit 0 with PASS, or exit 1 with "FAIL: <check>").

The scripts of this folder import it directly (a script's own folder is on sys.path); those
of holdfast's tests/interop through tests/interop/holdfast_peer.py.
"""
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
ACCEPTED = M.MAV_RESULT_ACCEPTED
AUTOPILOT = (1, 1)
# holdfast is a component of the vehicle: the autopilot's system id, component 191.
HOLDFAST = (1, 191)
MANUAL, HOLD = 0, 4
# RC_CHANNELS_OVERRIDE: this channel is not overridden.
UNUSED = 65535


# The WGS84 semi-major axis (m), as holdfast's frames (core/src/model/frames.rs WGS84_A).
WGS84_A = 6_378_137.0


def metres(a, b):
    """North and east metres from GLOBAL_POSITION_INT `a` to `b` (flat earth of radius
    WGS84_A: fine a few metres apart)."""
    k = math.radians(1e-7) * WGS84_A
    dn = (b.lat - a.lat) * k
    de = (b.lon - a.lon) * k * math.cos(math.radians(a.lat * 1e-7))
    return dn, de


class Fail(Exception):
    pass


def check(cond, what):
    if not cond:
        raise Fail(what)
    print("ok:", what, flush=True)


def run(main):
    """Run `main`; a failed check prints "FAIL: <check>" and exits 1."""
    try:
        main()
    except Fail as e:
        print("FAIL:", e, flush=True)
        sys.exit(1)


def connect(url, key=None, sysid=255):
    """A pymavlink connection as a ground station, signing with `key` (bytes) if given."""
    m = mavutil.mavlink_connection(url, source_system=sysid, source_component=190)
    if key is not None:
        m.setup_signing(key, sign_outgoing=True)
    return m


def src(msg):
    return (msg.get_srcSystem(), msg.get_srcComponent())


class Gcs:
    """A ground station that notes, from every message it reads, the autopilot's simulated
    time (`sim_ms`, from time_boot_ms) and holdfast's STATUSTEXT and NAMED_VALUE_FLOAT."""

    def __init__(self, url, wall_timeout=60.0, key=None):
        self.m = connect(url, key)
        self.wall_timeout = wall_timeout
        self.sim_ms = 0
        self.texts = []
        self.named = {}

    def note(self, msg):
        t = msg.get_type()
        if hasattr(msg, "time_boot_ms") and src(msg) == AUTOPILOT:
            self.sim_ms = max(self.sim_ms, msg.time_boot_ms)
        if t == "STATUSTEXT" and src(msg) == HOLDFAST:
            print("holdfast says:", msg.text, flush=True)
            self.texts.append(msg.text)
        if t == "NAMED_VALUE_FLOAT" and src(msg) == HOLDFAST:
            self.named[msg.name] = msg.value

    def poll(self, timeout):
        """The next message within `timeout` s of wall time (noted), or None."""
        msg = self.m.recv_match(blocking=True, timeout=timeout)
        if msg is None or msg.get_type() == "BAD_DATA":
            return None
        self.note(msg)
        return msg

    def recv(self, types, cond=lambda m: True, what=None, timeout=None):
        """The next message of `types` meeting `cond`; Fail after `timeout` s (default
        `wall_timeout`)."""
        deadline = time.monotonic() + (self.wall_timeout if timeout is None else timeout)
        while time.monotonic() < deadline:
            msg = self.poll(1.0)
            if msg is not None and msg.get_type() in types and cond(msg):
                return msg
        raise Fail("timed out waiting for %s" % (what or types))

    def heartbeat(self):
        """One GCS HEARTBEAT (an autopilot answers a UDP peer, and holds SYSID_MYGCS, on it)."""
        self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def command(self, cmd, *params, target=AUTOPILOT, tries=1, ack_timeout=None, done_when=None):
        """COMMAND_LONG to `target`; the result of its COMMAND_ACK. Sent up to `tries` times,
        each waiting `ack_timeout` s (default `wall_timeout`), for a lossy link. `done_when`
        (message types, predicate): a message that shows the command done also counts, as
        ACCEPTED, when its ACK is lost."""
        p = list(params) + [0.0] * (7 - len(params))
        what = "COMMAND_ACK %d from %s" % (cmd, target)
        types, shown = done_when or ([], lambda m: False)

        def answer(m):
            if m.get_type() == "COMMAND_ACK":
                return m.command == cmd and src(m) == target
            return shown(m)

        for attempt in range(tries):
            self.m.mav.command_long_send(target[0], target[1], cmd, attempt, *p)
            try:
                m = self.recv(["COMMAND_ACK"] + list(types), answer, what, ack_timeout)
            except Fail:
                continue
            return m.result if m.get_type() == "COMMAND_ACK" else M.MAV_RESULT_ACCEPTED
        raise Fail("timed out waiting for %s (%d tries)" % (what, tries))

    def set_mode(self, mode):
        return self.command(M.MAV_CMD_DO_SET_MODE, 1, mode)

    def set_interval(self, msg_id, hz):
        return self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    def override(self, steering, throttle):
        """RC_CHANNELS_OVERRIDE of steering (ch1) and throttle (ch3); 0 releases a channel."""
        u = UNUSED
        self.m.mav.rc_channels_override_send(*AUTOPILOT, steering, u, throttle, u, u, u, u, u)

    def param_set(self, name, value):
        """Set an autopilot parameter and wait for its PARAM_VALUE with the new value."""
        self.m.mav.param_set_send(*AUTOPILOT, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
        self.recv(["PARAM_VALUE"], lambda p: p.param_id == name and abs(p.param_value - value) < 1e-6,
                  "PARAM_VALUE %s=%s" % (name, value))

    def holdfast_param(self, name, value=None):
        """Read (or set) one of holdfast's parameters; the value it answers with."""
        if value is None:
            self.m.mav.param_request_read_send(*HOLDFAST, name.encode(), -1)
        else:
            self.m.mav.param_set_send(*HOLDFAST, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
        msg = self.recv(
            ["PARAM_VALUE"],
            lambda p: src(p) == HOLDFAST and p.param_id == name,
            "PARAM_VALUE %s" % name,
        )
        return msg.param_value

    def wait_mode(self, mode):
        self.recv(
            ["HEARTBEAT"],
            lambda h: src(h) == AUTOPILOT and h.custom_mode == mode,
            "HEARTBEAT in mode %d" % mode,
        )

    def wait_text(self, needle):
        if any(needle in t for t in self.texts):
            return
        self.recv(
            ["STATUSTEXT"],
            lambda s: src(s) == HOLDFAST and needle in s.text,
            "STATUSTEXT '%s' from holdfast" % needle,
        )

    def sim_wait(self, secs):
        end = self.sim_ms + secs * 1000
        self.recv(["GLOBAL_POSITION_INT"], lambda m: m.time_boot_ms >= end, "time")

    def drive_away(self, steering=1550, throttle=1750, secs=5.0):
        """Ask for GLOBAL_POSITION_INT at 10 Hz, arm, take MANUAL and drive with overrides for
        `secs` simulated s, then release the sticks and check the boat is moving."""
        check(self.set_interval(33, 10) == ACCEPTED, "GLOBAL_POSITION_INT at 10 Hz")
        check(self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED, "armed")
        check(self.set_mode(MANUAL) == ACCEPTED, "MANUAL")
        end = self.sim_ms + secs * 1000
        while self.sim_ms < end:
            self.override(steering, throttle)
            self.recv(["GLOBAL_POSITION_INT"])
        self.override(0, 0)
        pos = self.recv(["GLOBAL_POSITION_INT"])
        check(abs(pos.vx) + abs(pos.vy) > 20, "moving (%d, %d cm/s)" % (pos.vx, pos.vy))
        return pos
