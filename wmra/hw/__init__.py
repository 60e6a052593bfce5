"""Hardware layer: a Galil controller client, an emulator (more to come: WMRA-II mapping,
safety supervisor, the loop). Nothing here is imported by the core library.
"""

from .emulator import AxisState, GalilEmulator
from .errors import GalilCommandError, HardwareError, LinkBrokenError
from .galil import AXES, LIMITS, GalilClient
from .supervisor import STATES, Supervisor, SupervisorFaultError
from .wmra2 import AxisMap, Wmra2Mapping

__all__ = [
    "AXES",
    "LIMITS",
    "STATES",
    "AxisMap",
    "AxisState",
    "GalilClient",
    "GalilCommandError",
    "GalilEmulator",
    "HardwareError",
    "LinkBrokenError",
    "Supervisor",
    "SupervisorFaultError",
    "Wmra2Mapping",
]
