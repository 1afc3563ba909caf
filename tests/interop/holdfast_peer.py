"""What holdfast's pymavlink peers share: the SITL's peer pieces (sitl/tests/interop/mavpeer.py,
found from this file's own folder) and the wall-clock bound of a wait, generous for a loaded
2-core machine. The scripts of this folder import it directly (a script's own folder is on
sys.path), so the path to mavpeer is set here only.
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../sitl/tests/interop"))
from mavpeer import (  # noqa: E402,F401
    ACCEPTED,
    AUTOPILOT,
    HOLD,
    HOLDFAST,
    MANUAL,
    M,
    Fail,
    Gcs,
    check,
    metres,
    run,
    src,
)

WALL_TIMEOUT = 120.0
