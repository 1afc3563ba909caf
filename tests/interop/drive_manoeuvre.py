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
import time

from holdfast_peer import ACCEPTED, AUTOPILOT, HOLD, MANUAL, WALL_TIMEOUT, M, Fail, Gcs, check, run, src

# Through MAVProxy's UDP --out a command or its ACK can be lost: each is sent up to 5 times.
TRIES, ACK_TIMEOUT = 5, 2.0


def command(g, cmd, *p):
    result = g.command(cmd, *p, tries=TRIES, ack_timeout=ACK_TIMEOUT)
    check(result == ACCEPTED, "command %d accepted (answered %d)" % (cmd, result))


def hold(g):
    """HOLD, confirmed by its COMMAND_ACK or by the autopilot's HEARTBEAT in HOLD (as a ground
    station shows the mode): at the end of the drive, with both cores loaded, MAVProxy fell
    behind the SITL's 10x streams and five ACKs in 10 s were all lost (a CI run, 21 Dec)."""
    in_hold = (["HEARTBEAT"], lambda h: src(h) == AUTOPILOT and h.custom_mode == HOLD)
    result = g.command(
        M.MAV_CMD_DO_SET_MODE, 1, HOLD, tries=2 * TRIES, ack_timeout=2 * ACK_TIMEOUT, done_when=in_hold
    )
    check(result == ACCEPTED, "HOLD (answered %d)" % result)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--schedule", required=True)
    a = ap.parse_args()
    with open(a.schedule) as f:
        rows = [(float(r["t"]), int(r["steering"]), int(r["throttle"])) for r in csv.DictReader(f)]
    g = Gcs(a.connect, wall_timeout=WALL_TIMEOUT)
    g.recv(["HEARTBEAT"], lambda m: src(m) == AUTOPILOT, "autopilot HEARTBEAT")
    for msg_id in (33, 30, 36, 65):
        command(g, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 100000)
    command(g, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command(g, M.MAV_CMD_DO_SET_MODE, 1, MANUAL)
    g.recv(["GLOBAL_POSITION_INT", "ATTITUDE"], lambda m: src(m) == AUTOPILOT, "simulated time")
    t0 = g.sim_ms / 1000.0
    print(f"driving {len(rows)} steps from t = {t0:.1f} s", flush=True)
    deadline = time.monotonic() + WALL_TIMEOUT * 4
    i, sent = 0, 0
    while i < len(rows):
        if time.monotonic() > deadline:
            raise Fail(f"the manoeuvre stalled at step {i}")
        g.poll(0.02)
        now = g.sim_ms / 1000.0 - t0
        while i < len(rows) and rows[i][0] <= now:
            i += 1
        # One override per schedule step (10 Hz simulated): RC_OVERRIDE_TIME never lapses.
        if i > sent:
            g.override(rows[i - 1][1], rows[i - 1][2])
            sent = i
    g.override(0, 0)
    hold(g)
    print(f"PASS drove {len(rows)} steps, {g.sim_ms / 1000.0 - t0:.1f} simulated s", flush=True)


if __name__ == "__main__":
    run(main)
