"""SO-101 joint calibration: file format, unit conversion and the calibration run.

Units: raw positions are encoder steps (4096 per turn) as ``Present_Position``
reads them, i.e. *after* the servo subtracts its ``Homing_Offset``.  Joint
values are degrees from the middle of the calibrated range, except the
gripper, which is 0..100 % of its range.  ``drive_mode`` 1 flips the sign
(degrees) or the direction (gripper %).

The JSON file uses LeRobot's per-motor layout, so files can be swapped::

    {"shoulder_pan": {"id": 1, "drive_mode": 0, "homing_offset": 0,
                      "range_min": 812, "range_max": 3310}, ...}

(LeRobot divides by 4095 where we divide by 4096 steps per turn: a 0.02 %
difference in degrees.)
"""

from __future__ import annotations

import json
import logging
import math
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from .protocol import STEPS_PER_TURN

log = logging.getLogger(__name__)

JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan",
    "shoulder_lift",
    "elbow_flex",
    "wrist_flex",
    "wrist_roll",
    "gripper",
)
#: Joints measured in percent of range rather than degrees.
PERCENT_JOINTS = frozenset({"gripper"})
DEFAULT_JOINT_IDS: dict[str, int] = {name: i + 1 for i, name in enumerate(JOINT_NAMES)}

DEG_PER_STEP = 360.0 / STEPS_PER_TURN
#: Homing puts the calibration pose here: the middle of the encoder range.
HOMING_CENTER = 2047
_MAX_OFFSET = 2047  # Homing_Offset is sign-magnitude with the sign in bit 11

_FIELDS = ("id", "drive_mode", "homing_offset", "range_min", "range_max")


class CalibrationError(ValueError):
    """Invalid calibration data or a failed calibration run.

    ``path`` and ``field`` (e.g. ``"elbow_flex.range_min"``) say where.
    """

    def __init__(self, problem: str, *, path: str | os.PathLike | None = None, field: str | None = None) -> None:
        self.problem = problem
        self.path = None if path is None else str(path)
        self.field = field
        prefix = ""
        if self.path:
            prefix += f"{self.path}: "
        if field:
            prefix += f"field {field!r}: "
        super().__init__(prefix + problem)


@dataclass(frozen=True)
class JointCalibration:
    """Calibration of one joint; all positions in encoder steps."""

    id: int
    drive_mode: int
    homing_offset: int
    range_min: int
    range_max: int

    @property
    def direction(self) -> int:
        """+1 or -1: the sign applied when converting steps to joint units."""
        return -1 if self.drive_mode else 1

    @property
    def mid(self) -> float:
        return (self.range_min + self.range_max) / 2.0


def _check_int(value, field: str, lo: int, hi: int, path) -> int:
    # bool is an int subclass; "true" as a step count is a typo, not a value.
    if not isinstance(value, int) or isinstance(value, bool):
        raise CalibrationError(f"expected an integer, got {value!r}", path=path, field=field)
    if not lo <= value <= hi:
        raise CalibrationError(f"{value} is outside {lo}..{hi}", path=path, field=field)
    return value


class Calibration:
    """Per-joint calibration of one SO-101 arm, in :data:`JOINT_NAMES` order."""

    def __init__(self, joints: Mapping[str, JointCalibration], *, path: str | os.PathLike | None = None) -> None:
        missing = [n for n in JOINT_NAMES if n not in joints]
        if missing:
            raise CalibrationError(f"missing joint(s): {', '.join(missing)}", path=path)
        extra = [n for n in joints if n not in JOINT_NAMES]
        if extra:
            raise CalibrationError(
                f"unknown joint(s): {', '.join(extra)} (expected {', '.join(JOINT_NAMES)})", path=path
            )
        self.joints: dict[str, JointCalibration] = {n: joints[n] for n in JOINT_NAMES}
        self._validate(path)
        j = list(self.joints.values())
        self._min = np.array([c.range_min for c in j], dtype=np.float64)
        self._max = np.array([c.range_max for c in j], dtype=np.float64)
        self._mid = (self._min + self._max) / 2.0
        self._dir = np.array([c.direction for c in j], dtype=np.float64)
        self._pct = np.array([n in PERCENT_JOINTS for n in JOINT_NAMES])

    def _validate(self, path) -> None:
        seen: dict[int, str] = {}
        for name, c in self.joints.items():
            _check_int(c.id, f"{name}.id", 0, 252, path)
            _check_int(c.drive_mode, f"{name}.drive_mode", 0, 1, path)
            _check_int(c.homing_offset, f"{name}.homing_offset", -_MAX_OFFSET, _MAX_OFFSET, path)
            _check_int(c.range_min, f"{name}.range_min", 0, STEPS_PER_TURN - 1, path)
            _check_int(c.range_max, f"{name}.range_max", 0, STEPS_PER_TURN - 1, path)
            if c.range_min >= c.range_max:
                raise CalibrationError(
                    f"range_min {c.range_min} must be below range_max {c.range_max}", path=path, field=f"{name}.range_max"
                )
            if c.id in seen:
                raise CalibrationError(f"id {c.id} is also used by {seen[c.id]}", path=path, field=f"{name}.id")
            seen[c.id] = name

    def __eq__(self, other) -> bool:
        return isinstance(other, Calibration) and self.joints == other.joints

    def __repr__(self) -> str:
        return f"Calibration({self.joints!r})"

    @property
    def ids(self) -> tuple[int, ...]:
        """Servo ids in joint order."""
        return tuple(c.id for c in self.joints.values())

    # ---------------------------------------------------------------- files

    def to_dict(self) -> dict:
        return {name: asdict(c) for name, c in self.joints.items()}

    @classmethod
    def from_dict(cls, data, *, path: str | os.PathLike | None = None) -> "Calibration":
        if not isinstance(data, dict):
            raise CalibrationError(f"expected a JSON object of joints, got {type(data).__name__}", path=path)
        joints = {}
        for name, entry in data.items():
            if not isinstance(entry, dict):
                raise CalibrationError(f"expected an object, got {entry!r}", path=path, field=name)
            for f in _FIELDS:
                if f not in entry:
                    raise CalibrationError("missing", path=path, field=f"{name}.{f}")
            unknown = sorted(set(entry) - set(_FIELDS))
            if unknown:
                raise CalibrationError(f"unknown key(s) {', '.join(unknown)}", path=path, field=name)
            for f in _FIELDS:
                _check_int(entry[f], f"{name}.{f}", -(2**31), 2**31, path)
            joints[name] = JointCalibration(**{f: entry[f] for f in _FIELDS})
        return cls(joints, path=path)

    def save(self, path: str | os.PathLike) -> Path:
        """Write JSON atomically (a crash never leaves half a file)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".partial")
        tmp.write_text(json.dumps(self.to_dict(), indent=4) + "\n")
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Calibration":
        try:
            text = Path(path).read_text()
        except FileNotFoundError:
            raise CalibrationError("file not found (run the calibrate command first)", path=path) from None
        except OSError as exc:
            raise CalibrationError(f"cannot read: {exc}", path=path) from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise CalibrationError(f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", path=path) from None
        return cls.from_dict(data, path=path)

    # ---------------------------------------------------------------- units

    def steps_to_joints(self, steps: Mapping[int, int] | Sequence[float]) -> np.ndarray:
        """Encoder steps -> joint values, float32 (6,): degrees, gripper %.

        ``steps`` is ``{servo_id: steps}`` or a sequence in joint order.
        Values outside the calibrated range are not clipped.
        """
        s = self._as_array(steps)
        deg = (s - self._mid) * DEG_PER_STEP * self._dir
        pct = (s - self._min) / (self._max - self._min) * 100.0
        pct = np.where(self._dir < 0, 100.0 - pct, pct)
        return np.where(self._pct, pct, deg).astype(np.float32)

    def joints_to_steps(self, values: Sequence[float]) -> dict[int, int]:
        """Joint values (degrees, gripper %) -> ``{servo_id: steps}``, clipped to range."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (len(JOINT_NAMES),):
            raise ValueError(f"expected {len(JOINT_NAMES)} joint values, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"joint values must be finite, got {v.tolist()}")
        from_deg = self._mid + v / DEG_PER_STEP * self._dir
        pct = np.where(self._dir < 0, 100.0 - v, v)
        from_pct = self._min + pct / 100.0 * (self._max - self._min)
        steps = np.clip(np.rint(np.where(self._pct, from_pct, from_deg)), self._min, self._max)
        return {sid: int(x) for sid, x in zip(self.ids, steps)}

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) joint values of the calibrated range, float32 (6,) each."""
        a, b = self.steps_to_joints(self._min), self.steps_to_joints(self._max)
        return np.minimum(a, b), np.maximum(a, b)

    def _as_array(self, steps) -> np.ndarray:
        if isinstance(steps, Mapping):
            try:
                return np.array([steps[i] for i in self.ids], dtype=np.float64)
            except KeyError as exc:
                raise ValueError(f"no reading for servo id {exc.args[0]}") from None
        s = np.asarray(steps, dtype=np.float64)
        if s.shape != (len(JOINT_NAMES),):
            raise ValueError(f"expected {len(JOINT_NAMES)} step values, got shape {s.shape}")
        return s


# -------------------------------------------------------------------- the run


def calibrate(
    bus,
    out_path: str | os.PathLike,
    *,
    seconds: float = 10.0,
    sample_hz: float = 50.0,
    joint_ids: Mapping[str, int] | None = None,
    drive_modes: Mapping[str, int] | None = None,
    interactive: bool | None = None,
    set_homing: bool | None = None,
    min_span_steps: int = 100,
    input_fn: Callable[[str], str] = input,
    print_fn: Callable[[str], None] | None = print,
) -> Calibration:
    """Record each joint's range of motion while the arm is moved by hand.

    Torque is switched off, then ``Present_Position`` is sampled at
    ``sample_hz`` for ``seconds`` and the per-joint min/max become the range.
    ``interactive`` (default: stdin is a TTY) prompts before each step; when
    not interactive nothing waits for input.  ``set_homing`` (default: same
    as ``interactive``) first writes each servo's ``Homing_Offset`` so that
    the pose the arm is in reads 2047 - the arm must be at the middle of its
    range then; otherwise the offsets already in the servos are kept and
    recorded.  Raises :class:`CalibrationError` if a joint moved less than
    ``min_span_steps`` or its range crosses the encoder's 4095/0 wrap.
    """
    from .bus_faults import BusError  # needs no SDK

    say = print_fn or (lambda _msg: None)
    joint_ids = dict(joint_ids or DEFAULT_JOINT_IDS)
    if sorted(joint_ids) != sorted(JOINT_NAMES):
        raise CalibrationError(f"joint_ids must name exactly {', '.join(JOINT_NAMES)}")
    drive_modes = dict(drive_modes or {})
    ids = tuple(joint_ids[n] for n in JOINT_NAMES)
    if interactive is None:
        interactive = bool(sys.stdin and sys.stdin.isatty())
    if set_homing is None:
        set_homing = interactive

    bus.torque(False, ids)
    if set_homing:
        if interactive:
            input_fn("Move the arm to the MIDDLE of its range of motion, then press Enter... ")
        _write_half_turn_homing(bus, ids)

    if interactive:
        input_fn(f"Press Enter, then move every joint through its full range for {seconds:g} s... ")
    say(f"Recording range of motion for {seconds:g} s at {sample_hz:g} Hz")

    lo = {i: math.inf for i in ids}
    hi = {i: -math.inf for i in ids}
    prev: dict[int, int] | None = None
    samples = failed = 0
    period = 1.0 / sample_hz
    start = time.monotonic()
    next_tick = start
    while True:
        now = time.monotonic()
        if now - start >= seconds:
            break
        if now < next_tick:
            time.sleep(next_tick - now)
        next_tick += period
        try:
            pos = bus.sync_read("Present_Position", ids)
        except BusError as exc:
            # A few lost samples only narrow the range slightly; keep going.
            failed += 1
            log.warning("calibration sample failed: %s", exc)
            continue
        samples += 1
        for i, v in pos.items():
            if prev is not None and abs(v - prev[i]) > STEPS_PER_TURN // 2:
                name = JOINT_NAMES[ids.index(i)]
                raise CalibrationError(
                    f"joint {name} (id {i}) crossed the encoder wrap (4095 -> 0); "
                    "run interactively with homing so its range is centred",
                    path=out_path,
                )
            lo[i] = min(lo[i], v)
            hi[i] = max(hi[i], v)
        prev = pos
    if samples == 0 or failed > 0.25 * (samples + failed):
        raise CalibrationError(f"too many failed reads ({failed} of {samples + failed})", path=out_path)

    still = [f"{n} (moved {hi[i] - lo[i]:.0f} steps)" for n, i in zip(JOINT_NAMES, ids) if hi[i] - lo[i] < min_span_steps]
    if still:
        raise CalibrationError(
            f"joint(s) not moved through a range of at least {min_span_steps} steps: {', '.join(still)}",
            path=out_path,
        )
    offsets = {i: bus.read(i, "Homing_Offset") for i in ids}
    calib = Calibration(
        {
            n: JointCalibration(
                id=i,
                drive_mode=int(drive_modes.get(n, 0)),
                homing_offset=offsets[i],
                range_min=int(lo[i]),
                range_max=int(hi[i]),
            )
            for n, i in zip(JOINT_NAMES, ids)
        },
        path=out_path,
    )
    calib.save(out_path)
    say(f"{samples} samples ({failed} failed); calibration written to {out_path}")
    for n, c in calib.joints.items():
        say(f"  {n:<14} id {c.id}  range {c.range_min:>4}..{c.range_max:<4}  offset {c.homing_offset:+d}")
    return calib


def _write_half_turn_homing(bus, ids: Iterable[int]) -> None:
    """Set Homing_Offset so the current pose reads HOMING_CENTER on every servo."""
    for i in ids:
        present = bus.read(i, "Present_Position")
        old = bus.read(i, "Homing_Offset")
        actual = present + old  # what the encoder reads before the offset
        offset = (actual - HOMING_CENTER + STEPS_PER_TURN // 2) % STEPS_PER_TURN - STEPS_PER_TURN // 2
        offset = max(-_MAX_OFFSET, min(_MAX_OFFSET, offset))
        # EEPROM registers only persist with the lock released.
        bus.write(i, "Lock", 0)
        bus.write(i, "Homing_Offset", offset)
        bus.write(i, "Lock", 1)
