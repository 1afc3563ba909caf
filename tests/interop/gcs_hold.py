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

from holdfast_peer import AUTOPILOT, HOLD, HOLDFAST, MANUAL, WALL_TIMEOUT, M, Fail, Gcs, check, run, src


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    args = ap.parse_args()
    g = Gcs(args.connect, WALL_TIMEOUT)
    g.heartbeat()
    g.recv(["HEARTBEAT"], lambda h: src(h) == AUTOPILOT, "autopilot HEARTBEAT")
    hb = g.recv(["HEARTBEAT"], lambda h: src(h) == HOLDFAST, "holdfast HEARTBEAT")
    check(hb.type == M.MAV_TYPE_ONBOARD_CONTROLLER, "holdfast is an onboard controller")
    g.drive_away()

    check(g.set_mode(HOLD) == 0, "HOLD pressed")
    g.wait_text("pressed")
    g.wait_mode(MANUAL)
    check(True, "holdfast took MANUAL")
    g.wait_text("engaged")
    t_engaged = g.sim_ms
    g.sim_wait(3)
    for name in ("z2_inf", "pos_err", "hdg_err"):
        check(name in g.named, "NAMED_VALUE_FLOAT %s = %s" % (name, g.named.get(name)))

    check(abs(g.holdfast_param("HF_T_V") - 10.0) < 1e-6, "HF_T_V reads 10 (the shipped value)")
    check(abs(g.holdfast_param("HF_T_V", 8.0) - 8.0) < 1e-6, "HF_T_V set to 8")
    check(abs(g.holdfast_param("HF_R_X", 0.0) - 10.0) < 1e-6, "HF_R_X = 0 refused, old value 10 back")
    g.wait_text("refused")
    check(abs(g.holdfast_param("HF_T_V", 10.0) - 10.0) < 1e-6, "HF_T_V back to 10")

    deadline = t_engaged + 90000
    while True:
        g.recv(["NAMED_VALUE_FLOAT"], lambda n: src(n) == HOLDFAST and n.name == "pos_err")
        if g.named["pos_err"] < 0.5:
            break
        if g.sim_ms > deadline:
            raise Fail("pos_err still %.2f m after 90 s" % g.named["pos_err"])
    check(True, "pos_err %.2f m after %.1f s" % (g.named["pos_err"], (g.sim_ms - t_engaged) / 1e3))

    check(g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, target=HOLDFAST) == 0, "disengage accepted")
    g.wait_mode(HOLD)
    g.wait_text("disengaged")
    check(True, "boat left in HOLD")
    print("PASS", flush=True)


if __name__ == "__main__":
    run(main)
