#!/usr/bin/env python3
"""A pymavlink ground station (sysid 255, compid 190) driving holdfast's flow.

Against a running autopilot (holdfast-sitl) with `holdfast run` connected to it: see both
HEARTBEATs, arm, drive away in MANUAL, press HOLD, read holdfast's STATUSTEXT ("pressed",
"engaged") and NAMED_VALUE_FLOAT (z2_inf, pos_err), read and change a holdfast parameter
(accepted: HF_T_V; refused: HF_R_X = 0 answered with the old value), wait for pos_err to drop
under 0.5 m, then disengage holdfast with COMPONENT_ARM_DISARM(0) to its component and see the
boat left in HOLD. Time checks use the simulated time of the messages, not the wall clock.

Usage: gcs_hold.py --connect tcp:127.0.0.1:5760
Exit 0 and print PASS on success; exit 1 with the failed check otherwise.
"""
import argparse
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

WALL_TIMEOUT = 120.0
# holdfast is a component of the vehicle: the autopilot's system id, component 191.
HOLDFAST = (1, 191)
AUTOPILOT = (1, 1)
MANUAL, HOLD = 0, 4


class Fail(Exception):
    pass


def check(cond, what):
    if not cond:
        raise Fail(what)
    print("ok:", what, flush=True)


class Gcs:
    def __init__(self, url):
        self.m = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.sim_ms = 0
        self.texts = []
        self.named = {}

    def note(self, msg):
        t = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if hasattr(msg, "time_boot_ms") and src == AUTOPILOT:
            self.sim_ms = max(self.sim_ms, msg.time_boot_ms)
        if t == "STATUSTEXT" and src == HOLDFAST:
            print("holdfast says:", msg.text, flush=True)
            self.texts.append(msg.text)
        if t == "NAMED_VALUE_FLOAT" and src == HOLDFAST:
            self.named[msg.name] = msg.value

    def recv(self, types, cond=lambda m: True, what=None):
        deadline = time.monotonic() + WALL_TIMEOUT
        while time.monotonic() < deadline:
            msg = self.m.recv_match(blocking=True, timeout=1.0)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            self.note(msg)
            if msg.get_type() in types and cond(msg):
                return msg
        raise Fail("timed out waiting for %s" % (what or types))

    def src(self, msg):
        return (msg.get_srcSystem(), msg.get_srcComponent())

    def command(self, target, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(target[0], target[1], cmd, 0, *p)
        ack = self.recv(
            ["COMMAND_ACK"],
            lambda a: a.command == cmd and self.src(a) == target,
            "COMMAND_ACK %d from %s" % (cmd, target),
        )
        return ack.result

    def wait_mode(self, mode):
        self.recv(
            ["HEARTBEAT"],
            lambda h: self.src(h) == AUTOPILOT and h.custom_mode == mode,
            "HEARTBEAT in mode %d" % mode,
        )

    def wait_text(self, needle):
        if any(needle in t for t in self.texts):
            return
        self.recv(
            ["STATUSTEXT"],
            lambda s: self.src(s) == HOLDFAST and needle in s.text,
            "STATUSTEXT '%s' from holdfast" % needle,
        )

    def sim_wait(self, secs):
        end = self.sim_ms + secs * 1000
        self.recv(["GLOBAL_POSITION_INT"], lambda m: m.time_boot_ms >= end, "time")

    def param(self, name, value=None):
        if value is None:
            self.m.mav.param_request_read_send(HOLDFAST[0], HOLDFAST[1], name.encode(), -1)
        else:
            self.m.mav.param_set_send(
                HOLDFAST[0], HOLDFAST[1], name.encode(), value,
                mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        msg = self.recv(
            ["PARAM_VALUE"],
            lambda p: self.src(p) == HOLDFAST and p.param_id == name,
            "PARAM_VALUE %s" % name,
        )
        return msg.param_value


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    args = ap.parse_args()
    g = Gcs(args.connect)
    mav = mavutil.mavlink
    g.m.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    g.recv(["HEARTBEAT"], lambda h: g.src(h) == AUTOPILOT, "autopilot HEARTBEAT")
    hb = g.recv(["HEARTBEAT"], lambda h: g.src(h) == HOLDFAST, "holdfast HEARTBEAT")
    check(hb.type == mav.MAV_TYPE_ONBOARD_CONTROLLER, "holdfast is an onboard controller")
    check(g.command(AUTOPILOT, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 100000) == 0,
          "GLOBAL_POSITION_INT at 10 Hz")

    check(g.command(AUTOPILOT, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0, "armed")
    check(g.command(AUTOPILOT, mav.MAV_CMD_DO_SET_MODE, 1, MANUAL) == 0, "MANUAL")
    end = g.sim_ms + 5000
    while g.sim_ms < end:
        g.m.mav.rc_channels_override_send(1, 1, 1550, 65535, 1750, 65535, 65535, 65535, 65535, 65535)
        g.recv(["GLOBAL_POSITION_INT"])
    g.m.mav.rc_channels_override_send(1, 1, 0, 65535, 0, 65535, 65535, 65535, 65535, 65535)
    pos = g.recv(["GLOBAL_POSITION_INT"])
    check(abs(pos.vx) + abs(pos.vy) > 20, "moving (%d, %d cm/s)" % (pos.vx, pos.vy))

    check(g.command(AUTOPILOT, mav.MAV_CMD_DO_SET_MODE, 1, HOLD) == 0, "HOLD pressed")
    g.wait_text("pressed")
    g.wait_mode(MANUAL)
    check(True, "holdfast took MANUAL")
    g.wait_text("engaged")
    t_engaged = g.sim_ms
    g.sim_wait(3)
    for name in ("z2_inf", "pos_err", "hdg_err"):
        check(name in g.named, "NAMED_VALUE_FLOAT %s = %s" % (name, g.named.get(name)))

    check(abs(g.param("HF_T_V") - 10.0) < 1e-6, "HF_T_V reads 10 (the shipped value)")
    check(abs(g.param("HF_T_V", 8.0) - 8.0) < 1e-6, "HF_T_V set to 8")
    check(abs(g.param("HF_R_X", 0.0) - 10.0) < 1e-6, "HF_R_X = 0 refused, old value 10 back")
    g.wait_text("refused")
    check(abs(g.param("HF_T_V", 10.0) - 10.0) < 1e-6, "HF_T_V back to 10")

    deadline = t_engaged + 90000
    while True:
        g.recv(["NAMED_VALUE_FLOAT"], lambda n: g.src(n) == HOLDFAST and n.name == "pos_err")
        if g.named["pos_err"] < 0.5:
            break
        if g.sim_ms > deadline:
            raise Fail("pos_err still %.2f m after 90 s" % g.named["pos_err"])
    check(True, "pos_err %.2f m after %.1f s" % (g.named["pos_err"], (g.sim_ms - t_engaged) / 1e3))

    check(g.command(HOLDFAST, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == 0, "disengage accepted")
    g.wait_mode(HOLD)
    g.wait_text("disengaged")
    check(True, "boat left in HOLD")
    print("PASS", flush=True)


if __name__ == "__main__":
    try:
        main()
    except Fail as e:
        print("FAIL:", e, flush=True)
        sys.exit(1)
