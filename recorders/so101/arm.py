"""SO-101 leader and follower arms on top of a :class:`FeetechBus`.

Joint vectors are float32 arrays of shape (6,) in :data:`JOINT_NAMES` order:
degrees from the middle of each calibrated range, gripper in 0..100 %.
"""

from __future__ import annotations

import numpy as np

from .bus import BusError, FeetechBus
from .calibration import JOINT_NAMES, Calibration, CalibrationError
from .protocol import STS3215_MODEL_NUMBER

__all__ = ["JOINT_NAMES", "SO101Leader", "SO101Follower"]


class _SO101Arm:
    def __init__(self, bus: FeetechBus, calibration: Calibration) -> None:
        self.bus = bus
        self.calibration = calibration
        self.ids = calibration.ids

    joint_names = JOINT_NAMES

    def connect(self) -> None:
        """Check every servo answers as an STS3215 with the calibrated homing offset.

        A different offset means the servo reports positions in another frame
        than the calibration's range, so every reading would be wrong.
        """
        for name, c in self.calibration.joints.items():
            model = self.bus.ping(c.id)
            if model != STS3215_MODEL_NUMBER:
                raise BusError(
                    f"joint {name}: model number {model}, expected STS3215 ({STS3215_MODEL_NUMBER})",
                    port=self.bus.port, servo_id=c.id, register="Model_Number",
                )
            offset = self.bus.read(c.id, "Homing_Offset")
            if offset != c.homing_offset:
                raise CalibrationError(
                    f"servo id {c.id} on {self.bus.port} has Homing_Offset {offset}, the calibration "
                    f"says {c.homing_offset}; recalibrate this arm",
                    field=f"{name}.homing_offset",
                )

    def read_steps(self) -> dict[int, int]:
        """Present positions in encoder steps, ``{servo_id: steps}``."""
        return self.bus.sync_read("Present_Position", self.ids)

    def read_joints(self) -> np.ndarray:
        """Present joint positions, float32 (6,): degrees, gripper %."""
        return self.calibration.steps_to_joints(self.read_steps())


class SO101Leader(_SO101Arm):
    """The arm a human moves. Torque stays off so it can be back-driven."""

    def connect(self) -> None:
        super().connect()
        self.bus.torque(False, self.ids)


class SO101Follower(_SO101Arm):
    """The arm that follows commanded goals."""

    def enable_torque(self) -> None:
        # Goal := present first, or the arm jumps to whatever goal it last had.
        present = self.read_steps()
        self.bus.sync_write("Goal_Position", present)
        self.bus.torque(True, self.ids)

    def disable_torque(self) -> None:
        self.bus.torque(False, self.ids)

    def write_joints(self, goal) -> np.ndarray:
        """Command joint goals (degrees, gripper %), clipped to the calibrated range.

        Returns the goal actually sent, in joint units, float32 (6,).
        Raises ValueError for a wrong shape or a non-finite value.
        """
        steps = self.calibration.joints_to_steps(goal)
        self.bus.sync_write("Goal_Position", steps)
        return self.calibration.steps_to_joints(steps)
