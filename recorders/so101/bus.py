"""Feetech servo bus client for the SO-101, built on ``scservo_sdk``.

The stock SDK has traps that bite SO-101 users; this wrapper closes them:

* the receive loop busy-waits with ``ser.timeout = 0`` - we set a 10 ms read
  timeout after every (re)open, so waiting costs no CPU;
* ``clearPort()`` only flushes *output*, so a late reply is parsed as the
  answer to the next request - we flush input before every transaction and,
  after any failure, first send a *resync* request whose reply has a shape
  nothing else uses (a READ of 5, 6 or 7 bytes at address 0, cycling) and
  discard everything that arrives before its reply.  Replies on a serial bus
  stay in order, so a late reply to the failed request can only come before
  it.  (Waiting for the line to go quiet instead would cost a timeout per
  failure and still lose to a reply that lands just after the next request.)
  Sync reads also reject a second reply from the same servo;
* ``is_using`` stays set forever if anything raises mid-transaction - we reset
  it in ``finally``;
* ``GroupSyncRead`` ignores error bytes and keeps last cycle's bytes for ids
  after a failing one - we send the SDK's sync-read packet but parse the
  replies ourselves, one fresh parser per attempt, requiring exactly one
  well-formed reply per id;
* timeouts use ``time.time()`` (jumps with NTP) - we use ``time.monotonic()``;
* byte order comes from a module global set by ``PacketHandler(0|1)`` - we
  encode and decode register bytes ourselves.

Error bits in status packets (see :class:`~recorders.so101.protocol.ErrorBit`):

* **fatal** by default - ANGLE (the position sensor itself is faulty, so the
  reading is meaningless), OVERHEAT, OVERCURRENT, OVERLOAD (the servo's
  protection has kicked in and it is no longer doing what it is told), and any
  bit the datasheet does not name.  These raise :class:`ServoErrorBits` and
  are not retried: they describe servo state, not a garbled packet.
* **warning** - VOLTAGE (supply outside the configured window; common on
  SO-101 supplies, and the reading is still valid).  The value is returned, the
  bits are recorded in ``stats.warnings`` and ``last_error_bits[id]``, and a
  log warning is emitted the first time per servo and bit pattern.

Pass ``fatal_error_bits`` to change the split.  Error bits on the ack of a
torque-*disable* never raise: the servo did what was asked.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Callable, Iterable, Mapping, TypeVar

import scservo_sdk as scs

from .bus_faults import _FAULT_KIND, BusCorruptError, BusError, BusStats, BusTimeoutError, ServoErrorBits, _Stale
from .protocol import (
    BROADCAST_ID,
    CommResult,
    ErrorBit,
    Instruction,
    Packet,
    PacketParser,
    Register,
    describe_error_bits,
    register,
)

log = logging.getLogger(__name__)

T = TypeVar("T")

DEFAULT_IDS = (1, 2, 3, 4, 5, 6)
#: Error bits that raise ServoErrorBits; everything else is a warning.
DEFAULT_FATAL_ERROR_BITS = 0xFF & ~int(ErrorBit.VOLTAGE)
#: Read timeout of the serial port while waiting: bounds how long one wait
#: blocks (and how late we notice a deadline), without spinning.
_SERIAL_POLL_S = 0.01
#: The resync request reads from address 0 (firmware version, model number,
#: id ...) a length no other request of this module uses; it cycles so that a
#: late reply to one resync cannot pass for the reply to the next.
_RESYNC_ADDRESS, _RESYNC_SIZES = 0, (5, 6, 7)


# ------------------------------------------------------------------ SDK port


class _PortHandler(scs.PortHandler):
    """``scservo_sdk.PortHandler`` with a blocking read timeout, our own packet
    timeout and a monotonic clock."""

    def __init__(self, port_name: str, timeout_ms: float) -> None:
        super().__init__(port_name)
        self.timeout_ms = timeout_ms

    def setupPort(self, cflag_baud):  # noqa: N802 (SDK naming)
        ok = super().setupPort(cflag_baud)
        # The SDK opens with timeout=0 and then polls in_waiting in a tight loop.
        self.ser.timeout = _SERIAL_POLL_S
        return ok

    def setPacketTimeout(self, packet_length):  # noqa: N802
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.timeout_ms

    def getCurrentTime(self):  # noqa: N802
        return time.monotonic() * 1000.0


# ------------------------------------------------------------------ the bus


class FeetechBus:
    """One Feetech serial bus (e.g. one SO-101 arm on ``/dev/ttyACM0``).

    ``timeout_s`` bounds the wait for one reply (or one sync-read group);
    ``retries`` is how many times a timed-out or corrupt exchange is repeated
    before raising.  Values are decoded register values (steps for positions).
    All methods are thread-safe; one lock serialises the bus.
    """

    def __init__(
        self,
        port: str,
        baudrate: int = 1_000_000,
        ids: Iterable[int] = DEFAULT_IDS,
        timeout_s: float = 0.05,
        retries: int = 2,
        fatal_error_bits: int = DEFAULT_FATAL_ERROR_BITS,
    ) -> None:
        if retries < 0:
            raise ValueError("retries must be >= 0")
        if timeout_s <= 0:
            raise ValueError("timeout_s must be > 0")
        self.port = port
        self.baudrate = baudrate
        self.ids = tuple(ids)
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self.fatal_error_bits = int(fatal_error_bits)
        self.stats = BusStats()
        #: Error byte of the latest status packet from each servo (0 = clean).
        self.last_error_bits: dict[int, int] = {}
        self._warned: set[tuple[int, int]] = set()
        self._lock = threading.Lock()
        self._port: _PortHandler | None = None
        self._ph = None
        # Set after a failed exchange: a late reply may still be on its way.
        self._dirty = False
        self._last_problem = ""
        self._resync_count = 0

    # -------------------------------------------------------- open / close

    def open(self) -> "FeetechBus":
        with self._lock:
            if self._port is not None:
                return self
            port = _PortHandler(self.port, self.timeout_s * 1000.0)
            if port.getCFlagBaud(self.baudrate) <= 0:
                raise BusError(f"unsupported baud rate {self.baudrate}", port=self.port)
            port.baudrate = self.baudrate
            try:
                ok = port.openPort()
            except Exception as exc:  # serial.SerialException, OSError
                raise BusError(f"cannot open serial port: {exc}", port=self.port) from exc
            if not ok:
                raise BusError("cannot open serial port", port=self.port)
            self._ph = scs.PacketHandler(0)  # 0 = STS little-endian (sets an SDK global)
            self._port = port
            self._dirty = False
            return self

    def close(self) -> None:
        with self._lock:
            if self._port is not None:
                try:
                    self._port.closePort()
                finally:
                    self._port = None

    @property
    def is_open(self) -> bool:
        return self._port is not None

    def __enter__(self) -> "FeetechBus":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"FeetechBus({self.port!r}, ids={self.ids}, open={self.is_open})"

    # -------------------------------------------------------- public API

    def ping(self, servo_id: int) -> int:
        """Ping one servo; return its model number (777 for an STS3215)."""
        reg = register("Model_Number")

        def attempt() -> int:
            if self._single(servo_id, reg, Instruction.PING):
                raise _Stale("ping answered with a data reply", port=self.port, servo_id=servo_id, register=reg.name)
            return self._read_once(servo_id, reg)

        return self._transact(attempt, servo_id=servo_id, reg=reg)

    def read(self, servo_id: int, name: str) -> int:
        """Read one register of one servo (decoded value)."""
        reg = register(name)
        return self._transact(lambda: self._read_once(servo_id, reg), servo_id=servo_id, reg=reg)

    def write(self, servo_id: int, name: str, value: int) -> None:
        """Write one register of one servo and wait for its acknowledgement."""
        reg = register(name)
        data = self._encode(reg, value, servo_id)
        self._transact(lambda: self._write_once(servo_id, reg, data), servo_id=servo_id, reg=reg)

    def sync_read(self, name: str, ids: Iterable[int] | None = None) -> dict[int, int]:
        """Read one register from several servos in one exchange.

        Returns ``{id: value}`` for every requested id, or raises a
        :class:`BusError` naming the first id that failed.
        """
        reg = register(name)
        ids = self._ids(ids)
        return self._transact(lambda: self._sync_read_once(reg, ids), servo_id=None, reg=reg, resync_id=ids[0])

    def sync_write(self, name: str, values: Mapping[int, int]) -> None:
        """Write one register on several servos in one broadcast packet.

        Nothing acknowledges a broadcast: a lost packet is not detected here
        (read back if it matters).
        """
        reg = register(name)
        if not values:
            return
        param: list[int] = []
        for sid, value in values.items():
            self._check_id(sid)
            param.append(sid)
            param.extend(self._encode(reg, value, sid))

        def attempt() -> None:
            result = self._ph.syncWriteTxOnly(self._port, reg.address, reg.size, param, len(param))
            self._check_result(result, None, reg)

        # Only sending can fail here; resending a broadcast write is harmless.
        self._transact(attempt, servo_id=None, reg=reg, resync_id=next(iter(values)))

    def torque(self, enable: bool, ids: Iterable[int] | None = None) -> None:
        """Switch torque on or off, servo by servo, each write acknowledged."""
        reg = register("Torque_Enable")
        data = reg.encode(1 if enable else 0)
        for sid in self._ids(ids):
            self._transact(
                lambda sid=sid: self._write_once(sid, reg, data, tolerate_bits=not enable),
                servo_id=sid,
                reg=reg,
            )

    # -------------------------------------------------------- transaction core

    def _transact(
        self,
        attempt: Callable[[], T],
        *,
        servo_id: int | None,
        reg: Register,
        resync_id: int | None = None,
        retries: int | None = None,
    ) -> T:
        """Run ``attempt`` under the bus lock with retries.

        ``resync_id`` is the servo that answers the resync request when the
        previous exchange failed (default ``servo_id``).
        """
        retries = self.retries if retries is None else retries
        resync_id = servo_id if resync_id is None else resync_id
        with self._lock:
            if self._port is None:
                raise BusError("bus is not open", port=self.port, servo_id=servo_id, register=reg.name)
            self.stats.transactions += 1
            for n in range(retries + 1):
                if n:
                    self.stats.retries += 1
                self.stats.attempts += 1
                try:
                    self._prepare(resync_id, reg)
                    return attempt()
                except BusError as exc:
                    kind = _FAULT_KIND.get(type(exc)) or {
                        CommResult.PORT_BUSY: "port_busy",
                        CommResult.TX_FAIL: "tx_fail",
                    }.get(exc.code, "other")
                    self.stats.faults[kind] += 1
                    if kind != "error_bits":
                        self._dirty = True
                        self._last_problem = exc.problem
                    retryable = isinstance(exc, (BusTimeoutError, BusCorruptError)) or kind in ("port_busy", "tx_fail")
                    if not retryable or n == retries:
                        self.stats.failures += 1
                        raise exc.after_attempts(n + 1) from None
                    log.debug("retrying after: %s", exc)
                except Exception:
                    self._dirty = True
                    self.stats.failures += 1
                    raise
                finally:
                    # The SDK leaves this set on every path it does not finish.
                    self._port.is_using = False
        raise AssertionError("unreachable")

    def _prepare(self, resync_id: int, reg: Register) -> None:
        """Make sure no leftover bytes can be taken for the coming reply."""
        self._port.ser.reset_input_buffer()
        if self._dirty:
            self._resync(resync_id, reg)
            self._dirty = False

    def _resync(self, servo_id: int, reg: Register) -> None:
        """Send the resync request; swallow everything up to its reply."""
        self.stats.resyncs += 1
        size = _RESYNC_SIZES[self._resync_count % len(_RESYNC_SIZES)]
        self._resync_count += 1
        ser = self._port.ser
        txpacket = [0, 0, servo_id, 4, Instruction.READ, _RESYNC_ADDRESS, size, 0]
        result = self._ph.txPacket(self._port, txpacket)
        self._port.is_using = False  # txPacket sets it; the real exchange follows
        self._check_result(result, servo_id, reg)
        deadline = time.monotonic() + self.timeout_s
        parser = PacketParser()
        skipped = 0
        while time.monotonic() < deadline:
            chunk = ser.read(ser.in_waiting or 1)  # blocks <= _SERIAL_POLL_S
            for pkt in parser.feed(chunk):
                if pkt.servo_id == servo_id and len(pkt.params) == size:
                    self.stats.discarded_bytes += skipped + parser.discarded_bytes
                    return
                skipped += len(pkt.params) + 6
        self.stats.discarded_bytes += skipped + parser.discarded_bytes + parser.pending
        # Still failing the way the previous attempt did: say that, not "resync".
        raise BusTimeoutError(f"no status packet (to the resync read after: {self._last_problem})",
                              port=self.port, servo_id=servo_id, register=reg.name,
                              code=CommResult.RX_TIMEOUT)

    def _single(self, servo_id: int, reg: Register, instruction: int, params: list[int] = ()) -> bytes:
        """One instruction to one servo through the SDK; returns reply params."""
        self._check_id(servo_id)
        txpacket = [0, 0, servo_id, len(params) + 2, instruction, *params, 0]
        rxpacket, result, error = self._ph.txRxPacket(self._port, txpacket)
        self._check_result(result, servo_id, reg)
        if not rxpacket or len(rxpacket) < 6 or rxpacket[2] != servo_id:
            raise _Stale("reply from the wrong servo", port=self.port, servo_id=servo_id, register=reg.name)
        self._check_error_bits(servo_id, reg, error)
        return bytes(rxpacket[5 : 5 + rxpacket[3] - 2])

    def _read_once(self, servo_id: int, reg: Register) -> int:
        data = self._single(servo_id, reg, Instruction.READ, [reg.address, reg.size])
        return self._decode(reg, data, servo_id)

    def _write_once(self, servo_id: int, reg: Register, data: bytes, tolerate_bits: bool = False) -> None:
        try:
            params = self._single(servo_id, reg, Instruction.WRITE, [reg.address, *data])
        except ServoErrorBits:
            if not tolerate_bits:
                raise
            return
        if params:
            # A write ack has no parameters: this is some other request's reply.
            raise _Stale("write acknowledged with a data reply", port=self.port, servo_id=servo_id, register=reg.name)

    def _sync_read_once(self, reg: Register, ids: tuple[int, ...]) -> dict[int, int]:
        port, ser = self._port, self._port.ser
        result = self._ph.syncReadTx(port, reg.address, reg.size, list(ids), len(ids))
        self._check_result(result, None, reg)
        # Group deadline: replies' wire time plus the timeout.
        deadline = time.monotonic() + self.timeout_s + len(ids) * (6 + reg.size) * 10 / self.baudrate
        parser = PacketParser()
        replies: dict[int, Packet] = {}
        while len(replies) < len(ids):
            if parser.bad_checksums or parser.discarded_bytes:
                missing = next(i for i in ids if i not in replies)
                raise BusCorruptError(
                    "corrupt status packet (bad checksum or garbage) during sync read",
                    port=self.port, servo_id=missing, register=reg.name, code=CommResult.RX_CORRUPT,
                )
            if time.monotonic() >= deadline:
                missing = next(i for i in ids if i not in replies)
                cls, problem, code = (
                    (BusCorruptError, "truncated status packet", CommResult.RX_CORRUPT)
                    if parser.pending
                    else (BusTimeoutError, "no status packet", CommResult.RX_TIMEOUT)
                )
                raise cls(
                    f"{problem} in sync read ({len(replies)}/{len(ids)} servos answered)",
                    port=self.port, servo_id=missing, register=reg.name, code=code,
                )
            for pkt in parser.feed(ser.read(ser.in_waiting or 1)):
                if pkt.servo_id not in ids or pkt.servo_id in replies or len(pkt.params) != reg.size:
                    raise _Stale(
                        f"unexpected reply (id {pkt.servo_id}, {len(pkt.params)} data bytes) in sync read",
                        port=self.port, servo_id=pkt.servo_id, register=reg.name,
                    )
                replies[pkt.servo_id] = pkt
        if parser.bad_checksums or parser.discarded_bytes:
            # Junk next to a full set: one fresh reply may have been the junk
            # and a leftover taken in its place.
            raise BusCorruptError("corrupt bytes among sync read replies",
                                  port=self.port, register=reg.name, code=CommResult.RX_CORRUPT)
        # Look at every servo's error byte before raising for any of them, so
        # last_error_bits and the warnings cover the whole cycle.
        fatal = [(sid, replies[sid].error) for sid in ids if self._note_error_bits(sid, reg, replies[sid].error)]
        if fatal:
            detail = "; ".join(f"servo id {sid} reports {describe_error_bits(bits)}" for sid, bits in fatal)
            raise ServoErrorBits(detail, port=self.port, servo_id=fatal[0][0], register=reg.name, error_bits=fatal[0][1])
        return {sid: self._decode(reg, replies[sid].params, sid) for sid in ids}

    # -------------------------------------------------------- checks

    def _check_result(self, result: int, servo_id: int | None, reg: Register) -> None:
        if result == CommResult.SUCCESS:
            return
        kw = dict(port=self.port, servo_id=servo_id, register=reg.name, code=result)
        if result == CommResult.RX_TIMEOUT:
            raise BusTimeoutError("no status packet", **kw)
        if result == CommResult.RX_CORRUPT:
            raise BusCorruptError("corrupt or truncated status packet", **kw)
        if result == CommResult.PORT_BUSY:
            raise BusError("port busy", **kw)
        if result == CommResult.TX_FAIL:
            raise BusError("failed to transmit instruction packet", **kw)
        raise BusError("transaction failed", **kw)

    def _check_error_bits(self, servo_id: int, reg: Register, bits: int) -> None:
        if self._note_error_bits(servo_id, reg, bits):
            raise ServoErrorBits(
                f"servo reports {describe_error_bits(bits)}",
                port=self.port, servo_id=servo_id, register=reg.name, error_bits=bits,
            )

    def _note_error_bits(self, servo_id: int, reg: Register, bits: int) -> int:
        """Record a status byte; return its fatal bits (0: the reply may be used)."""
        self.last_error_bits[servo_id] = bits
        if not bits:
            return 0
        fatal = bits & self.fatal_error_bits
        if fatal:
            return fatal
        for bit in ErrorBit:
            if bits & bit:
                self.stats.warnings[bit.name] += 1
        if (servo_id, bits) not in self._warned:
            self._warned.add((servo_id, bits))
            log.warning("%s servo %d: status reports %s (%s still returned)",
                        self.port, servo_id, describe_error_bits(bits), reg.name)
        return 0

    def _decode(self, reg: Register, data: bytes, servo_id: int) -> int:
        if len(data) != reg.size:
            raise _Stale(f"reply has {len(data)} data bytes, expected {reg.size}",
                         port=self.port, servo_id=servo_id, register=reg.name)
        value = reg.decode(data)
        lo, hi = reg.value_range()
        if not lo <= value <= hi:
            raise BusCorruptError(f"implausible value {value} (valid {lo}..{hi})",
                                  port=self.port, servo_id=servo_id, register=reg.name)
        return value

    def _encode(self, reg: Register, value: int, servo_id: int | None) -> bytes:
        try:
            return reg.encode(int(value))
        except ValueError as exc:
            raise ValueError(f"port {self.port}, servo id {servo_id}: {exc}") from None

    def _check_id(self, servo_id: int) -> None:
        if not 0 <= servo_id < BROADCAST_ID:
            raise ValueError(f"servo id {servo_id} outside 0..{BROADCAST_ID - 1}")

    def _ids(self, ids: Iterable[int] | None) -> tuple[int, ...]:
        ids = self.ids if ids is None else tuple(ids)
        if not ids:
            raise ValueError("no servo ids given")
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicate servo ids in {ids}")
        for sid in ids:
            self._check_id(sid)
        return ids
