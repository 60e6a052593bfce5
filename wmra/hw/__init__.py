"""Hardware layer: a Galil controller client, an emulator (more to come: WMRA-II mapping,
safety supervisor, the loop). Nothing here is imported by the core library.
"""

from .emulator import AxisState, GalilEmulator
from .errors import GalilCommandError, HardwareError, LinkBrokenError
from .galil import AXES, LIMITS, GalilClient

__all__ = [
    "AXES",
    "LIMITS",
    "AxisState",
    "GalilClient",
    "GalilCommandError",
    "GalilEmulator",
    "HardwareError",
    "LinkBrokenError",
]
