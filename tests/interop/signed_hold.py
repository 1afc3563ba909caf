#!/usr/bin/env python3
"""End-to-end hold on an autopilot that requires MAVLink 2 signing (holdfast-sitl with
`links.signing_key_file`), with a pymavlink ground station that signs (`setup_signing`).

--expect hold: holdfast has the key. The ground station arms, drives away in MANUAL, presses
HOLD; holdfast's STATUSTEXT ("pressed", "engaged", signed by holdfast, forwarded by the
autopilot) arrive, the autopilot goes to MANUAL, and from 10 s after engaging every
GLOBAL_POSITION_INT for 20 s is within --radius m of where the boat was when HOLD was pressed.

--expect ignored: holdfast has no key. The autopilot drops its unsigned frames: after the
press nothing of holdfast's reaches the ground station, the autopilot stays in HOLD for 20 s
and the boat comes to rest.

Usage: signed_hold.py --connect tcp:127.0.0.1:5760 --key HEX64 --expect hold|ignored
Exit 0 and print PASS on success; exit 1 with the failed check otherwise.
"""
import argparse
import math

from holdfast_peer import AUTOPILOT, HOLD, HOLDFAST, MANUAL, WALL_TIMEOUT, Gcs, check, metres, run, src


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--key", required=True, help="64 hex digits")
    ap.add_argument("--expect", required=True, choices=["hold", "ignored"])
    ap.add_argument("--radius", type=float, default=3.0)
    a = ap.parse_args()
    g = Gcs(a.connect, WALL_TIMEOUT, key=bytes.fromhex(a.key))
    g.heartbeat()
    g.recv(["HEARTBEAT"], lambda h: src(h) == AUTOPILOT, "autopilot HEARTBEAT")
    # Every command of the drive is signed: each one ACCEPTED is a signed command obeyed.
    g.drive_away()
    heard_before = len(g.texts)
    check(g.set_mode(HOLD) == 0, "HOLD pressed")
    pressed = g.recv(["GLOBAL_POSITION_INT"])

    if a.expect == "hold":
        g.wait_text("pressed")
        g.wait_mode(MANUAL)
        g.wait_text("engaged")
        g.sim_wait(10)
        start, worst, n = g.sim_ms, 0.0, 0
        while g.sim_ms < start + 20000:
            p = g.recv(["GLOBAL_POSITION_INT"])
            worst, n = max(worst, math.hypot(*metres(pressed, p))), n + 1
        check(n >= 100, "%d positions over 20 s" % n)
        check(worst <= a.radius, "held within %.2f m of the press for 20 s (<= %.1f)"
              % (worst, a.radius))
        hb = g.recv(["HEARTBEAT"], lambda h: src(h) == AUTOPILOT, "autopilot HEARTBEAT")
        check(hb.custom_mode == MANUAL, "holdfast still driving in MANUAL")
    else:
        start, modes, own = g.sim_ms, set(), 0
        last = pressed
        while g.sim_ms < start + 20000:
            m = g.recv(["HEARTBEAT", "GLOBAL_POSITION_INT", "STATUSTEXT", "NAMED_VALUE_FLOAT"])
            if src(m) == HOLDFAST:
                own += 1
            elif m.get_type() == "HEARTBEAT" and src(m) == AUTOPILOT:
                modes.add(m.custom_mode)
            elif m.get_type() == "GLOBAL_POSITION_INT":
                last = m
        check(own == 0 and len(g.texts) == heard_before,
              "nothing of holdfast's reached the ground station")
        check(modes == {HOLD}, "the autopilot stayed in HOLD (modes seen %s)" % sorted(modes))
        speed = math.hypot(last.vx, last.vy) / 100.0
        check(speed < 0.1, "the boat at rest in HOLD (%.2f m/s)" % speed)
    print("PASS", flush=True)


if __name__ == "__main__":
    run(main)
