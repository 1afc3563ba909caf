#!/usr/bin/env python3
"""MAVSDK (the C++ library, through the `mavsdk` package's ctypes binding) against
holdfast-sitl over UDP: connect, read version and identification, read every parameter with
its type, require MAVSDK's health to be all ok, arm, switch to HOLD.

Usage: mavsdk_connect.py --connect udpout://127.0.0.1:PORT
Prints PASS on success, exit 1 with FAIL otherwise (naming the health fields not ok).
"""
import argparse
import asyncio

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.info import InfoAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from mavpeer import Fail, check, run

HEALTH_FIELDS = (
    "is_gyrometer_calibration_ok",
    "is_accelerometer_calibration_ok",
    "is_magnetometer_calibration_ok",
    "is_local_position_ok",
    "is_global_position_ok",
    "is_home_position_ok",
    "is_armable",
)
INT_PARAMS = {"FRAME_CLASS", "SYSID_THISMAV", "SYSID_MYGCS", "INITIAL_MODE", "LOIT_TYPE", "CRUISE_THROTTLE"}


async def first(get, cond, what, timeout=30.0):
    """Poll `get()` (a MAVSDK accessor of the latest value) until `cond` holds."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while loop.time() < deadline:
        x = await get()
        if cond(x):
            return x
        await asyncio.sleep(0.2)
    raise Fail("timed out waiting for " + what)


async def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    args = ap.parse_args()
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(args.connect)
        system = await mavsdk.first_autopilot(timeout_s=30.0)
        check(system is not None, "MAVSDK found the autopilot")
        check(await system.get_system_id() == 1, "system id 1")
        print("autopilot type:", await system.autopilot_type(), "vehicle:", await system.vehicle_type(), flush=True)

        info = InfoAsync(system)
        v = await info.get_version()
        check((v.flight_sw_major, v.flight_sw_minor) == (4, 5), "version %d.%d.%d" % (v.flight_sw_major, v.flight_sw_minor, v.flight_sw_patch))
        ident = await info.get_identification()
        print("identification:", ident, flush=True)

        param = ParamAsync(system)
        allp = await param.get_all_params()
        ints = {p.name: p.value for p in allp.int_params}
        floats = {p.name: p.value for p in allp.float_params}
        check(len(ints) + len(floats) >= 33, "%d int and %d float parameters" % (len(ints), len(floats)))
        for n in INT_PARAMS:
            check(n in ints, "%s read as an integer" % n)
        check(ints["CRUISE_THROTTLE"] == 50, "CRUISE_THROTTLE = 50 (INT8)")
        check("LOIT_RADIUS" in floats and abs(floats["LOIT_RADIUS"] - 2.0) < 1e-6, "LOIT_RADIUS = 2.0 (REAL32)")
        check(await param.get_param_int("SYSID_MYGCS") == 255, "get_param_int SYSID_MYGCS")

        telem = TelemetryAsync(system)
        # Every field of MAVSDK's Health must be true: it derives them from SYS_STATUS
        # (gyro/accel/mag calibration from the sensor bits, is_armable from PREARM_CHECK),
        # GPS_RAW_INT / the EKF (local and global position) and HOME_POSITION.
        health = None

        async def all_ok():
            nonlocal health
            health = await telem.health()
            return health

        try:
            await first(all_ok, lambda h: all(getattr(h, f) for f in HEALTH_FIELDS), "health all ok", timeout=10.0)
        except Fail:
            bad = [f for f in HEALTH_FIELDS if health is None or not getattr(health, f)]
            raise Fail("MAVSDK health not all ok: %s false (%s)" % (", ".join(bad), health))
        check(await telem.health_all_ok(), "MAVSDK health all ok: %s" % health)

        action = ActionAsync(system)
        await action.arm()
        await first(telem.armed, lambda a: a, "armed")
        check(True, "armed")
        # action.hold() raises unless the COMMAND_ACK (DO_SET_MODE HOLD) is ACCEPTED.
        await action.hold()
        check(True, "HOLD accepted")
        await asyncio.sleep(1.0)
        await first(telem.flight_mode, lambda m: m == FlightMode.HOLD, "flight mode HOLD")
        check(True, "MAVSDK sees flight mode HOLD")
        await action.disarm()
        await first(telem.armed, lambda a: not a, "disarmed")
        print("PASS", flush=True)


if __name__ == "__main__":
    run(lambda: asyncio.run(main()))
