"""Hardware layer: a Galil controller client over a byte link, an emulator, the WMRA-II
mapping, the safety supervisor, the heartbeat program that stops the axes on the
controllers when the host goes silent, clocks (wall or lock-step virtual). The loop is in
:mod:`wmra.hw.loop`, the bring-up check in :mod:`wmra.hw.bringup`. Nothing here is
imported by the core library.
"""

from .clock import Clock, VirtualClock, WallClock
from .emulator import AxisState, GalilEmulator, LockstepLink
from .errors import GalilCommandError, HardwareError, LinkBrokenError, TrackingError
from .galil import AXES, LIMITS, GalilClient
from .heartbeat import HEARTBEAT_TIMEOUT, Heartbeat, HeartbeatError, heartbeat_program
from .link import Link, SocketLink
from .supervisor import STATES, Supervisor, SupervisorFaultError
from .wmra2 import AxisMap, Wmra2Mapping

__all__ = [
    "AXES",
    "HEARTBEAT_TIMEOUT",
    "LIMITS",
    "STATES",
    "AxisMap",
    "AxisState",
    "Clock",
    "GalilClient",
    "GalilCommandError",
    "GalilEmulator",
    "HardwareError",
    "Heartbeat",
    "HeartbeatError",
    "Link",
    "LinkBrokenError",
    "LockstepLink",
    "SocketLink",
    "Supervisor",
    "SupervisorFaultError",
    "TrackingError",
    "VirtualClock",
    "WallClock",
    "Wmra2Mapping",
    "heartbeat_program",
]
