"""SO-101 arm (Feetech STS3215 servos): bus client, simulator, calibration, arms.

Modules:

* :mod:`.protocol`    - packet format, control table, pure helpers
* :mod:`.bus`         - :class:`FeetechBus` on ``scservo_sdk`` with the SDK's traps closed
* :mod:`.sim_bus`     - :class:`ServoBusSimulator`, a pty-served stand-in with fault injection
* :mod:`.calibration` - :class:`Calibration` JSON, unit conversion, :func:`calibrate`
* :mod:`.arm`         - :class:`SO101Leader`, :class:`SO101Follower`
* :mod:`.cli`         - ``calibrate`` sub-command for argparse
"""

from .arm import SO101Follower, SO101Leader
from .bus import BusCorruptError, BusError, BusStats, BusTimeoutError, FeetechBus, ServoErrorBits
from .calibration import JOINT_NAMES, Calibration, CalibrationError, JointCalibration, calibrate
from .sim_bus import FaultConfig, ServoBusSimulator, sweep_trajectory

__all__ = [
    "JOINT_NAMES",
    "BusCorruptError",
    "BusError",
    "BusStats",
    "BusTimeoutError",
    "Calibration",
    "CalibrationError",
    "FaultConfig",
    "FeetechBus",
    "JointCalibration",
    "SO101Follower",
    "SO101Leader",
    "ServoBusSimulator",
    "ServoErrorBits",
    "calibrate",
    "sweep_trajectory",
]
