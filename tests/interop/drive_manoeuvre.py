#!/usr/bin/env python3
"""A pymavlink ground station (sysid 255, compid 190) driving an identification manoeuvre.

Connected through MAVProxy (its --out), so that MAVProxy's .tlog records the drive: ask the
autopilot for GLOBAL_POSITION_INT, ATTITUDE, SERVO_OUTPUT_RAW and RC_CHANNELS at 10 Hz (on
MAVProxy's channel, which forwards the request), arm, take MANUAL, then send the schedule's
(steering, throttle) as RC_CHANNELS_OVERRIDE on channels 1 and 3 at the schedule's simulated
times, release the sticks and put the boat in HOLD. Times are the autopilot's (time_boot_ms),
so a sped-up simulator is driven at its own pace.

Usage: drive_manoeuvre.py --connect udpin:127.0.0.1:14560 --schedule schedule.csv
(schedule.csv: "t,steering,throttle" rows, t in simulated seconds from the start).
Exit 0 and print PASS on success; exit 1 with the failed step otherwise.
"""
import argparse
import csv
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

WALL_TIMEOUT = 120.0
AUTOPILOT = (1, 1)
MANUAL, HOLD = 0, 4
IGNORE = 65535


class Drive:
    def __init__(self, url):
        self.m = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.sim_ms = None

    def pump(self, timeout=0.05):
        msg = self.m.recv_match(blocking=True, timeout=timeout)
        if msg is None:
            return None
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == AUTOPILOT and hasattr(msg, "time_boot_ms"):
            self.sim_ms = max(self.sim_ms or 0, msg.time_boot_ms)
        return msg

    def wait(self, what, cond):
        deadline = time.monotonic() + WALL_TIMEOUT
        while time.monotonic() < deadline:
            msg = self.pump(1.0)
            if msg is not None and cond(msg):
                return msg
        raise SystemExit(f"FAIL: no {what}")

    def command(self, cmd, *p):
        p = list(p) + [0] * (7 - len(p))
        for _ in range(5):
            self.m.mav.command_long_send(*AUTOPILOT, cmd, 0, *p)
            try:
                ack = self.wait_ack(cmd)
            except TimeoutError:
                continue
            if ack.result != 0:
                raise SystemExit(f"FAIL: command {cmd} answered {ack.result}")
            return
        raise SystemExit(f"FAIL: command {cmd} not acknowledged")

    def wait_ack(self, cmd):
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            msg = self.pump(0.5)
            if msg is not None and msg.get_type() == "COMMAND_ACK" and msg.command == cmd:
                return msg
        raise TimeoutError

    def rc(self, steering, throttle):
        ch = [IGNORE] * 8
        ch[0], ch[2] = steering, throttle
        self.m.mav.rc_channels_override_send(*AUTOPILOT, *ch)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--schedule", required=True)
    a = ap.parse_args()
    with open(a.schedule) as f:
        rows = [(float(r["t"]), int(r["steering"]), int(r["throttle"])) for r in csv.DictReader(f)]
    d = Drive(a.connect)
    d.wait("autopilot HEARTBEAT", lambda m: m.get_type() == "HEARTBEAT"
           and (m.get_srcSystem(), m.get_srcComponent()) == AUTOPILOT)
    for msg_id in (33, 30, 36, 65):
        d.command(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 100000)
    d.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    d.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, MANUAL)
    d.wait("simulated time", lambda m: d.sim_ms is not None)
    t0 = d.sim_ms / 1000.0
    print(f"driving {len(rows)} steps from t = {t0:.1f} s", flush=True)
    deadline = time.monotonic() + WALL_TIMEOUT * 4
    i, sent = 0, 0
    while i < len(rows):
        if time.monotonic() > deadline:
            raise SystemExit(f"FAIL: the manoeuvre stalled at step {i}")
        d.pump(0.02)
        now = d.sim_ms / 1000.0 - t0
        while i < len(rows) and rows[i][0] <= now:
            i += 1
        # One override per schedule step (10 Hz simulated): RC_OVERRIDE_TIME never lapses.
        if i > sent:
            d.rc(rows[i - 1][1], rows[i - 1][2])
            sent = i
    d.rc(0, 0)
    d.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, HOLD)
    print(f"PASS drove {len(rows)} steps, {d.sim_ms / 1000.0 - t0:.1f} simulated s", flush=True)


if __name__ == "__main__":
    sys.exit(main())
