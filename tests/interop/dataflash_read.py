"""Read a DataFlash .bin with pymavlink's DFReader (the reader MAVExplorer and mavlogdump use)
and print, as JSON, what it decoded: the message types it knows from the FMT records, the
records it read per type, the fields holdfast's reader uses and the units of each field. The Rust test
(tests/identify_dataflash.rs) compares them with its own reader's view of the same file.

usage: dataflash_read.py FILE.bin
"""

import json
import sys

from pymavlink import DFReader


def main():
    log = DFReader.DFReader_binary(sys.argv[1], zero_time_base=True)
    out = {
        "formats": sorted(f.name for f in log.formats.values()),
        "counts": {},
        "ATT": [],
        "POS": [],
        "RCOU": [],
        "XKF1": [],
        "IMU": [],
        "GPS": [],
        "MODE": [],
        "MSG": [],
        "PARM": {},
        "units": {},
    }
    while True:
        m = log.recv_msg()
        if m is None:
            break
        t = m.get_type()
        out["counts"][t] = out["counts"].get(t, 0) + 1
        if t == "ATT":
            out["ATT"].append([m.TimeUS, m.Yaw])
        elif t == "POS":
            out["POS"].append([m.TimeUS, m.Lat, m.Lng])
        elif t == "RCOU":
            out["RCOU"].append([m.TimeUS, m.C1, m.C3])
        elif t == "XKF1":
            out["XKF1"].append([m.TimeUS, m.C, m.VN, m.VE, m.PN, m.PE])
        elif t == "IMU":
            out["IMU"].append([m.TimeUS, m.GyrZ])
        elif t == "GPS":
            out["GPS"].append([m.TimeUS, m.Status, m.Lat, m.Lng, m.Spd, m.GCrs])
        elif t == "MODE":
            out["MODE"].append([m.TimeUS, m.Mode])
        elif t == "MSG":
            out["MSG"].append(m.Message)
        elif t == "PARM":
            out["PARM"][m.Name] = m.Value
    # Units as DFReader derives them from the UNIT, MULT and FMTU records.
    for f in log.formats.values():
        if f.units is not None:
            out["units"][f.name] = dict(zip(f.columns, f.units))
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
