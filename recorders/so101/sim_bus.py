"""Hardware-free stand-in for an SO-101 servo bus, served on a pseudo-terminal.

The simulator opens a pty pair and answers the Feetech protocol on the master
side, so the *real* ``scservo_sdk`` (and :class:`recorders.so101.bus.FeetechBus`)
can talk to ``sim.port_path`` exactly as to ``/dev/ttyACM0``.

Model, per servo (positions in encoder steps, time in seconds):

* a 256-byte control table (model number 777, limits 0..4095, ...);
* a physical encoder angle ``actual``; ``Present_Position`` reads
  ``(actual - Homing_Offset) mod 4096``;
* torque on: ``actual`` moves toward ``Goal_Position + Homing_Offset`` (goal
  clipped to the position limits) at ``speed`` steps/s;
* torque off: if a ``trajectory(t)`` was given, ``actual`` follows it (that is
  the "human" moving a leader arm); otherwise it stays put.  ``trajectory``
  gets the seconds since the simulator was created and returns
  ``{servo_id: actual_steps}``; ids it leaves out keep their position.
* when torque is switched on, ``Goal_Position`` is set to the present position,
  so the arm holds still instead of jumping to an old goal.

Faults are injected per reply packet (a sync read gets one draw per servo) with
a seeded RNG, or forced one at a time with :meth:`ServoBusSimulator.inject`.
A late reply is held back ``late_delay_s`` while the serving thread waits, so
it reaches the client after the client gave up, ahead of the answer to the
client's next request - the stale-reply trap of a real USB-serial bus.  With
``late_delay_s=None`` it is held until the next request arrives and sent just
before that request's answer: the worst case, and free of timing luck.
Replies behind a held one are held too, so order on the wire is kept.
"""

from __future__ import annotations

import logging
import math
import os
import random
import select
import threading
import time
import tty
from collections import Counter, deque
from dataclasses import dataclass
from typing import Callable, Iterable, Mapping

from .protocol import (
    BROADCAST_ID,
    STEPS_PER_TURN,
    STS3215_MODEL_NUMBER,
    ErrorBit,
    Instruction,
    PacketParser,
    encode_packet,
    register,
)

log = logging.getLogger(__name__)

Trajectory = Callable[[float], Mapping[int, float]]

FAULT_KINDS = ("missing", "late", "corrupt", "error_bits")

_PRESENT_POS = register("Present_Position")
_PRESENT_VEL = register("Present_Velocity")
_GOAL = register("Goal_Position")
_TORQUE = register("Torque_Enable")
_OFFSET = register("Homing_Offset")
_MIN = register("Min_Position_Limit")
_MAX = register("Max_Position_Limit")


@dataclass
class FaultConfig:
    """Per-reply fault probabilities (each 0..1; at most one fault per reply).

    ``late_delay_s`` (seconds) should exceed the client's timeout so the reply
    misses its own transaction; ``None`` holds it until the next request.  ``error_bits_value`` is the error byte sent by an
    ``error_bits`` fault.
    """

    missing: float = 0.0
    late: float = 0.0
    corrupt: float = 0.0
    error_bits: float = 0.0
    late_delay_s: float | None = 0.08
    error_bits_value: int = int(ErrorBit.OVERLOAD)

    def total(self) -> float:
        return self.missing + self.late + self.corrupt + self.error_bits


class _Servo:
    def __init__(self, servo_id: int, position: float) -> None:
        self.id = servo_id
        self.mem = bytearray(256)
        self.actual = float(position)
        self.sticky_error = 0
        self.pending_reg_write: tuple[int, bytes] | None = None
        self._put("Model_Number", STS3215_MODEL_NUMBER)
        self._put("ID", servo_id)
        self._put("Min_Position_Limit", 0)
        self._put("Max_Position_Limit", STEPS_PER_TURN - 1)
        self._put("Present_Voltage", 120)  # 12.0 V
        self._put("Present_Temperature", 30)  # deg C
        self._put("Lock", 1)
        self.sync_present()
        self._put("Goal_Position", self.present())

    def _put(self, name: str, value: int) -> None:
        reg = register(name)
        self.mem[reg.address : reg.address + reg.size] = reg.encode(value)

    def get(self, name: str) -> int:
        reg = register(name)
        return reg.decode(self.mem[reg.address : reg.address + reg.size])

    def present(self) -> int:
        return (round(self.actual) - self.get("Homing_Offset")) % STEPS_PER_TURN

    def sync_present(self, velocity: float = 0.0) -> None:
        self._put("Present_Position", self.present())
        v = max(-32767, min(32767, round(velocity)))
        self.mem[_PRESENT_VEL.address : _PRESENT_VEL.address + 2] = _PRESENT_VEL.encode(v)

    @property
    def torque(self) -> bool:
        return bool(self.mem[_TORQUE.address])

    def goal_actual(self) -> float:
        goal = self.get("Goal_Position")
        goal = min(max(goal, self.get("Min_Position_Limit")), self.get("Max_Position_Limit"))
        return float(goal + self.get("Homing_Offset"))

    def write(self, address: int, data: bytes) -> None:
        torque_before = self.torque
        end = min(256, address + len(data))
        self.mem[address:end] = data[: end - address]
        if not torque_before and self.torque:
            self._put("Goal_Position", self.present())


class ServoBusSimulator:
    """Feetech bus with servos ``ids`` behind a pty. See the module docstring.

    ``speed`` is in steps/s; ``positions`` gives initial actual positions in
    steps (default 2048); ``pace_bytes`` delays each reply by its wire time at
    ``baudrate`` (10 bits per byte), off by default.
    """

    def __init__(
        self,
        ids: Iterable[int] = range(1, 7),
        *,
        positions: Mapping[int, float] | None = None,
        speed: float = 3000.0,
        trajectory: Trajectory | None = None,
        faults: FaultConfig | None = None,
        seed: int = 0,
        pace_bytes: bool = False,
        baudrate: int = 1_000_000,
    ) -> None:
        positions = dict(positions or {})
        self._servos = {i: _Servo(i, positions.get(i, 2048)) for i in ids}
        self.speed = float(speed)
        self.trajectory = trajectory
        self.faults = faults or FaultConfig()
        self.pace_bytes = pace_bytes
        self.baudrate = baudrate
        self._rng = random.Random(seed)
        self._forced: deque[tuple[str, int | None, int]] = deque()
        self._held: list[bytes] = []  # late replies waiting for the next request
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._answering = True
        self._thread: threading.Thread | None = None
        self._master_fd: int | None = None
        self._slave_fd: int | None = None
        self._t0 = time.monotonic()
        self._last_update = self._t0
        #: Injected faults by kind ("missing", "late", "corrupt_checksum", ...).
        self.fault_counts: Counter[str] = Counter()
        self.requests = 0
        self.replies = 0
        #: Exceptions raised inside the serving thread (e.g. by ``trajectory``).
        self.errors: list[BaseException] = []
        self.port_path: str | None = None

    # ------------------------------------------------------------ lifecycle

    def start(self) -> "ServoBusSimulator":
        if self._thread is not None:
            return self
        master, slave = os.openpty()
        # Raw mode: no echo, no line editing, 0x0A/0x0D/0x03 pass through as data.
        tty.setraw(slave)
        # Non-blocking writes: a client that stops reading must not wedge the
        # serving thread; a full buffer drops bytes like a UART overrun.
        os.set_blocking(master, False)
        self._master_fd, self._slave_fd = master, slave
        # Holding the slave fd open keeps the master from reporting hang-up
        # (endless readable EIO) between client close and reopen.
        self.port_path = os.ttyname(slave)
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="so101-sim-bus", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for fd in (self._master_fd, self._slave_fd):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master_fd = self._slave_fd = None

    def __enter__(self) -> "ServoBusSimulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ------------------------------------------------------------ controls

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(self._servos)

    def elapsed(self) -> float:
        """Seconds since construction: the time base of ``trajectory``."""
        return time.monotonic() - self._t0

    def stop_answering(self) -> None:
        """Dead bus: requests are still read but never answered."""
        self._answering = False

    def resume_answering(self) -> None:
        self._answering = True

    def inject(self, kind: str, count: int = 1, servo_id: int | None = None) -> None:
        """Force a fault on the next ``count`` replies (of ``servo_id`` if given).

        Only replies to requests that arrive after this call are affected, so
        a reply still in flight from an earlier request is never hit.
        ``kind`` is one of ``missing``, ``late``, ``corrupt`` (bad checksum),
        ``truncated``, ``error_bits``.
        """
        if kind not in FAULT_KINDS + ("truncated",):
            raise ValueError(f"unknown fault kind {kind!r}")
        with self._lock:
            self._forced.extend([(kind, servo_id, self.requests + 1)] * count)

    def set_error_bits(self, servo_id: int, bits: int) -> None:
        """Make every reply of ``servo_id`` carry ``bits`` (0 clears)."""
        with self._lock:
            self._servos[servo_id].sticky_error = bits

    def present_position(self, servo_id: int) -> int:
        """What Present_Position would read right now (steps)."""
        with self._lock:
            self._update()
            return self._servos[servo_id].present()

    def set_position(self, servo_id: int, actual_steps: float) -> None:
        """Move the physical shaft (ignored while torque or trajectory drive it)."""
        with self._lock:
            self._update()
            self._servos[servo_id].actual = float(actual_steps)
            self._servos[servo_id].sync_present()

    def get_register(self, servo_id: int, name: str) -> int:
        with self._lock:
            self._update()
            return self._servos[servo_id].get(name)

    def set_register(self, servo_id: int, name: str, value: int) -> None:
        reg = register(name)
        with self._lock:
            self._servos[servo_id].write(reg.address, reg.encode(value))

    # ------------------------------------------------------------ physics

    def _update(self) -> None:
        now = time.monotonic()
        dt = now - self._last_update
        self._last_update = now
        traj = None
        for servo in self._servos.values():
            before = servo.actual
            if servo.torque:
                target = servo.goal_actual()
                step = self.speed * dt
                delta = target - servo.actual
                servo.actual = target if abs(delta) <= step else servo.actual + math.copysign(step, delta)
            elif self.trajectory is not None:
                if traj is None:
                    try:
                        traj = self.trajectory(now - self._t0)
                    except Exception as exc:  # a broken script must not kill the bus
                        log.exception("simulator trajectory failed")
                        self.errors.append(exc)
                        traj = {}
                if servo.id in traj:
                    servo.actual = float(traj[servo.id])
            servo.sync_present((servo.actual - before) / dt if dt > 0 else 0.0)

    # ------------------------------------------------------------ serving

    def _serve(self) -> None:
        parser = PacketParser()
        fd = self._master_fd
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([fd], [], [], 0.05)
                if not ready:
                    continue
                data = os.read(fd, 4096)
            except BlockingIOError:
                continue
            except OSError as exc:
                if self._stop.is_set():
                    return
                log.warning("simulator read failed: %s", exc)
                self._stop.wait(0.05)  # avoid spinning on a persistent error
                continue
            for packet in parser.feed(data):
                try:
                    self._handle(packet)
                except Exception as exc:
                    log.exception("simulator failed to handle %r", packet)
                    self.errors.append(exc)

    def _handle(self, packet) -> None:
        with self._lock:
            self.requests += 1
            seq = self.requests
            if not self._answering:
                return
            self._update()
            replies = self._respond(packet.servo_id, packet.code, packet.params)
        if self._held:
            held, self._held = self._held, []
            for raw in held:
                self._write(raw)
        for servo_id, error, params in replies:
            self._send(servo_id, error, params, seq)

    def _respond(self, sid: int, inst: int, params: bytes) -> list[tuple[int, int, bytes]]:
        """Apply a request; return the status packets to send (id, error, params)."""
        servos = self._servos
        if inst == Instruction.SYNC_WRITE and sid == BROADCAST_ID and len(params) >= 2:
            address, size = params[0], params[1]
            body = params[2:]
            for i in range(0, len(body) - size, size + 1):
                if body[i] in servos:
                    servos[body[i]].write(address, body[i + 1 : i + 1 + size])
            return []
        if inst == Instruction.SYNC_READ and sid == BROADCAST_ID and len(params) >= 2:
            address, size = params[0], params[1]
            return [
                (i, 0, bytes(servos[i].mem[address : address + size]))
                for i in params[2:]
                if i in servos
            ]
        if inst == Instruction.ACTION:
            targets = servos.values() if sid == BROADCAST_ID else [servos[sid]] if sid in servos else []
            for servo in targets:
                if servo.pending_reg_write is not None:
                    servo.write(*servo.pending_reg_write)
                    servo.pending_reg_write = None
            return [] if sid == BROADCAST_ID or sid not in servos else [(sid, 0, b"")]
        if sid == BROADCAST_ID:
            if inst in (Instruction.WRITE, Instruction.REG_WRITE) and params:
                for servo in servos.values():
                    if inst == Instruction.WRITE:
                        servo.write(params[0], params[1:])
                    else:
                        servo.pending_reg_write = (params[0], params[1:])
            return []  # nothing answers a broadcast
        servo = servos.get(sid)
        if servo is None:
            return []
        if inst == Instruction.PING:
            return [(sid, 0, b"")]
        if inst == Instruction.READ and len(params) == 2:
            address, size = params
            return [(sid, 0, bytes(servo.mem[address : address + size]))]
        if inst == Instruction.WRITE and params:
            servo.write(params[0], params[1:])
            return [(sid, 0, b"")]
        if inst == Instruction.REG_WRITE and params:
            servo.pending_reg_write = (params[0], bytes(params[1:]))
            return [(sid, 0, b"")]
        return []  # unknown instruction: a real servo stays silent too

    def _pick_fault(self, servo_id: int, seq: int) -> str | None:
        with self._lock:
            for i, (kind, target, first_seq) in enumerate(self._forced):
                if seq >= first_seq and (target is None or target == servo_id):
                    del self._forced[i]
                    return kind
            f = self.faults
            if f.total() <= 0:
                return None
            r = self._rng.random()
            for kind, p in (("missing", f.missing), ("late", f.late), ("corrupt", f.corrupt), ("error_bits", f.error_bits)):
                if r < p:
                    if kind == "corrupt":
                        return "truncated" if self._rng.random() < 0.5 else "corrupt"
                    return kind
                r -= p
            return None

    def _send(self, servo_id: int, error: int, params: bytes, seq: int) -> None:
        fault = self._pick_fault(servo_id, seq)
        error |= self._servos[servo_id].sticky_error
        if fault == "error_bits":
            error |= self.faults.error_bits_value
        packet = bytearray(encode_packet(servo_id, error, params))
        if fault == "missing":
            self.fault_counts["missing"] += 1
            return
        if fault == "corrupt":
            packet[-1] ^= 1 << self._rng.randrange(8)
            self.fault_counts["corrupt_checksum"] += 1
        elif fault == "truncated":
            del packet[self._rng.randrange(1, len(packet)) :]
            self.fault_counts["corrupt_truncated"] += 1
        elif fault is not None:
            self.fault_counts[fault] += 1
        if fault == "late" or self._held:
            if self.faults.late_delay_s is None or self._held:
                self._held.append(bytes(packet))
                return
            # Block the serving thread like a wedged USB adapter: later replies
            # queue up behind this one, so order on the wire is kept.
            if self._stop.wait(self.faults.late_delay_s):
                return
        self._write(bytes(packet))

    def _write(self, packet: bytes) -> None:
        if self.pace_bytes:
            time.sleep(len(packet) * 10 / self.baudrate)
        try:
            os.write(self._master_fd, packet)
            self.replies += 1
        except BlockingIOError:
            self.fault_counts["overrun"] += 1
        except OSError as exc:
            if not self._stop.is_set():
                log.warning("simulator write failed: %s", exc)


# Centre and half-span (steps) of each joint's sweep: roughly an SO-101's reach.
_SWEEP = {1: (2048, 1000), 2: (2048, 900), 3: (2048, 900), 4: (2048, 900), 5: (2048, 1500), 6: (2500, 500)}


def sweep_trajectory(period_s: float = 4.0, spans: Mapping[int, tuple[float, float]] | None = None) -> Trajectory:
    """A scripted "hand" that swings every joint through its range.

    Servo ``i`` follows ``centre + half_span * sin(2 pi t / period_s + phase_i)``
    (steps, ``t`` in seconds); any window of one ``period_s`` covers each
    joint's full range.  ``spans`` maps id -> (centre, half_span).
    """
    spans = dict(spans or _SWEEP)
    if period_s <= 0:
        raise ValueError("period_s must be > 0")

    def trajectory(t: float) -> dict[int, float]:
        return {
            i: c + a * math.sin(2 * math.pi * t / period_s + 0.9 * i)
            for i, (c, a) in spans.items()
        }

    return trajectory
