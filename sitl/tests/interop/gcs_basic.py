#!/usr/bin/env python3
"""A pymavlink ground station (sysid 255) against holdfast-sitl.

Flow (issue 3 acceptance): see the boat heartbeat, fetch the parameters, arm, switch MANUAL,
drive with RC_CHANNELS_OVERRIDE and see the boat move in GLOBAL_POSITION_INT, switch HOLD and
see the thrust stop with overrides ignored, stop sending and see an override lapse after
RC_OVERRIDE_TIME, change a stream rate and see it. Every time check uses the simulated time
in the messages, never the wall clock.

Usage: gcs_basic.py --connect tcp:127.0.0.1:5760
Exit 0 and print PASS on success; exit 1 with the failed check otherwise.
"""
import argparse
import math

from mavpeer import ACCEPTED, Fail, Gcs, check, mavutil, metres, run


def c_div(a, b):
    """Integer division truncating towards zero, as C's."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


def throttle_pct_for(p, pwm):
    """MANUAL's throttle demand (-100..100) for a steady RC3 input `pwm`:
    RC_Channel::pwm_to_angle_dz_trim with RC3_MIN/TRIM/MAX/DZ (integer, truncating)."""
    lo, trim, hi, dz = (int(p[n]) for n in ("RC3_MIN", "RC3_TRIM", "RC3_MAX", "RC3_DZ"))
    r = min(max(pwm, lo), hi)
    if r > trim + dz and hi != trim + dz:
        return c_div(100 * (r - trim - dz), hi - trim - dz)
    if r < trim - dz and trim - dz != lo:
        return c_div(100 * (r - trim + dz), trim - dz - lo)
    return 0


def servo3_for(p, pwm):
    """SERVO3 once the slew has settled for a steady RC3 input `pwm`, through ArduPilot's
    MANUAL output chain as the SITL runs it: RC3 scaling with its dead zone, MOT_THR_MAX,
    AP_MotorsUGV::get_scaled_throttle's MOT_THR_MIN (MOT_THST_EXPO must be 0 here), then
    SRV_Channel::pwm_from_angle with SERVO3_MIN/TRIM/MAX (truncating). With the defaults,
    1800 -> (1800 - 1530) * 100 / 370 = 72 % -> 1500 + 72 * 4 = 1788."""
    thr = float(throttle_pct_for(p, pwm))
    thr = max(-p["MOT_THR_MAX"], min(p["MOT_THR_MAX"], thr))
    thr_min = p["MOT_THR_MIN"]
    if thr != 0.0 and thr_min > 0.0:
        k = (100.0 - thr_min) * 0.01
        thr = (thr_min if thr > 0 else -thr_min) + thr * k
    lo, trim, hi = (int(p[n]) for n in ("SERVO3_MIN", "SERVO3_TRIM", "SERVO3_MAX"))
    if thr > 0:
        return trim + int(thr * (hi - trim) / 100.0)
    return trim - int(-thr * (trim - lo) / 100.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    args = ap.parse_args()
    g = Gcs(args.connect)

    hb = g.recv(["HEARTBEAT"], lambda h: h.get_srcSystem() == 1 and h.get_srcComponent() == 1, "autopilot HEARTBEAT")
    check(hb.type == mavutil.mavlink.MAV_TYPE_SURFACE_BOAT, "heartbeat type SURFACE_BOAT")
    check(hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, "heartbeat autopilot ARDUPILOTMEGA")
    check(hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED == 0, "disarmed at boot")
    check(g.m.mode_mapping() is not None and g.m.flightmode == "MANUAL", "pymavlink sees Rover MANUAL")

    # Parameter fetch, as MAVProxy does at start-up.
    g.m.mav.param_request_list_send(1, 1)
    seen, total = {}, None
    while total is None or len(seen) < total:
        p = g.recv(["PARAM_VALUE"], what="PARAM_VALUE")
        total = p.param_count
        seen[p.param_index] = (p.param_id, p.param_value)
    params = dict(seen.values())
    for n in ["RC_OVERRIDE_TIME", "SYSID_MYGCS", "LOIT_RADIUS", "LOIT_TYPE", "WP_SPEED"]:
        check(n in params, "parameter %s listed" % n)
    # The output chain the expected PWMs below are computed with (see servo3_for).
    for n in ["RC3_MIN", "RC3_TRIM", "RC3_MAX", "RC3_DZ", "MOT_THR_MIN", "MOT_THR_MAX",
              "MOT_SLEWRATE", "MOT_THST_EXPO", "SERVO3_MIN", "SERVO3_TRIM", "SERVO3_MAX"]:
        check(n in params, "parameter %s listed" % n)
    check(params["MOT_THST_EXPO"] == 0.0, "MOT_THST_EXPO 0 (linear thrust)")
    # AP_MotorsUGV::slew_limit_throttle: MOT_SLEWRATE %/s in every mode, HOLD's zero too.
    slew_s = params["MOT_THR_MAX"] / params["MOT_SLEWRATE"] if params["MOT_SLEWRATE"] > 0 else 0.0

    check(g.set_interval(33, 10) == ACCEPTED, "GLOBAL_POSITION_INT at 10 Hz")
    check(g.set_interval(36, 10) == ACCEPTED, "SERVO_OUTPUT_RAW at 10 Hz")
    check(g.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED, "arm accepted")
    g.recv(["HEARTBEAT"], lambda h: h.get_srcComponent() == 1 and h.base_mode & 128, "armed HEARTBEAT")
    check(g.set_mode(0) == ACCEPTED, "MANUAL accepted")

    # Drive: overrides must not lapse while a slow client sends them.
    g.param_set("RC_OVERRIDE_TIME", -1.0)
    p0 = g.recv(["GLOBAL_POSITION_INT"])
    while True:
        g.override(1500, 1900)
        p = g.recv(["GLOBAL_POSITION_INT"])
        dn, de = metres(p0, p)
        if math.hypot(dn, de) > 5.0:
            break
        if p.time_boot_ms > p0.time_boot_ms + 60000:
            raise Fail("the boat did not move under RC override")
    check(dn > 4.5, "the boat moved %.1f m north under RC override" % dn)

    # HOLD: thrust stops, overrides ignored. Steering is centred at once; the throttle
    # (at most MOT_THR_MAX) slews to zero at MOT_SLEWRATE, so it may take slew_s to reach
    # trim, only ever moving down, whatever the overrides ask. 500 ms margin as before for
    # the simulated time between t_hold and the mode change, and the 10 Hz samples.
    check(g.set_mode(4) == ACCEPTED, "HOLD accepted")
    t_hold = g.sim_ms
    trim3 = int(params["SERVO3_TRIM"])
    settled_ms = t_hold + 1000 * slew_s + 500
    prev3 = None
    while True:
        g.override(1900, 1900)
        s = g.recv(["SERVO_OUTPUT_RAW"])
        t = s.time_usec // 1000
        out = (s.servo1_raw, s.servo3_raw)
        ramping = prev3 is not None and trim3 <= s.servo3_raw <= prev3
        if t > t_hold + 500 and s.servo1_raw != 1500:
            raise Fail("HOLD steering %d at %d ms" % (s.servo1_raw, t))
        if t > settled_ms and out != (1500, trim3):
            raise Fail("HOLD output %d/%d at %d ms" % (out + (t,)))
        if t > t_hold + 500 and prev3 is not None and not ramping:
            raise Fail("HOLD throttle %d -> %d at %d ms: not slewing to trim" % (prev3, s.servo3_raw, t))
        prev3 = s.servo3_raw
        if t > settled_ms + 2000:
            break
    check(True, "HOLD outputs 1500/1500 within the %.1f s slew and ignores overrides" % slew_s)

    # Lapse: one override, then silence.
    g.param_set("RC_OVERRIDE_TIME", 3.0)
    check(g.set_mode(0) == ACCEPTED, "MANUAL again")
    # The override of 1800 comes out as the chain makes it (1788 with the defaults); it is
    # reached after the slew up and left, at the lapse, with the same slew down, so the
    # time between the two is RC_OVERRIDE_TIME.
    want3 = servo3_for(params, 1800)
    check(want3 > trim3, "servo3 for an override of 1800 is %d" % want3)
    g.override(1500, 1800)
    s = g.recv(["SERVO_OUTPUT_RAW"], lambda s: s.servo3_raw == want3, "servo3 %d" % want3)
    t_on = s.time_usec // 1000
    s = g.recv(["SERVO_OUTPUT_RAW"], lambda s: s.servo3_raw == trim3, "servo3 back to %d" % trim3)
    lapse = s.time_usec // 1000 - t_on
    check(2800 <= lapse <= 3300, "override lapsed after %d ms of simulated time" % lapse)

    # Stream rate change.
    def count(msg_type, span_ms):
        first = g.recv([msg_type])
        field = "time_boot_ms"
        n = 0
        while True:
            m = g.recv([msg_type])
            if getattr(m, field) > getattr(first, field) + span_ms:
                return n
            n += 1

    check(g.set_interval(30, 5) == ACCEPTED, "ATTITUDE at 5 Hz")
    g.recv(["ATTITUDE"])
    n = count("ATTITUDE", 4000)
    check(18 <= n <= 21, "ATTITUDE 5 Hz: %d in 4 s" % n)
    check(g.set_interval(30, 20) == ACCEPTED, "ATTITUDE at 20 Hz")
    g.recv(["ATTITUDE"])
    g.recv(["ATTITUDE"])
    n = count("ATTITUDE", 2000)
    check(38 <= n <= 41, "ATTITUDE 20 Hz: %d in 2 s" % n)

    check(g.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ACCEPTED, "disarm accepted")
    print("PASS", flush=True)


if __name__ == "__main__":
    run(main)
