"""Feetech STS/SCS serial protocol (the one the STS3215 servos of an SO-101 speak).

Wire format of every packet, instruction and status alike::

    FF FF | ID | LEN | INST-or-ERROR | params ... | CHK

``LEN = len(params) + 2`` and ``CHK = ~(ID + LEN + INST + sum(params)) & 0xFF``.
A status packet (the servo's reply) carries the servo's error byte where an
instruction packet carries the instruction.  Multi-byte values are
little-endian (``PacketHandler(0)`` in ``scservo_sdk``); some registers keep a
sign in one bit (sign-magnitude), not two's complement.

This module is pure: no I/O, no threads.  Both the bus client (``bus.py``) and
the simulator (``sim_bus.py``) build on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE
MAX_ID = 0xFC
#: Same cap as the SDK's RXPACKET_MAX_LEN; a LEN byte above it is noise.
MAX_PACKET_LENGTH = 250

#: Encoder resolution of the STS3215: steps per full turn.
STEPS_PER_TURN = 4096
#: Model number the STS3215 reports at address 3.
STS3215_MODEL_NUMBER = 777


class Instruction(IntEnum):
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83


class CommResult(IntEnum):
    """Result codes returned by ``scservo_sdk`` calls (``COMM_*``)."""

    SUCCESS = 0
    PORT_BUSY = -1
    TX_FAIL = -2
    RX_FAIL = -3
    TX_ERROR = -4
    RX_WAITING = -5
    RX_TIMEOUT = -6
    RX_CORRUPT = -7
    NOT_AVAILABLE = -9

    @classmethod
    def describe(cls, code: int) -> str:
        try:
            return f"{cls(code).name} ({code})"
        except ValueError:
            return f"unknown result code {code}"


class ErrorBit(IntFlag):
    """Bits of the error byte in a status packet."""

    VOLTAGE = 1
    ANGLE = 2
    OVERHEAT = 4
    OVERCURRENT = 8
    OVERLOAD = 32


def describe_error_bits(bits: int) -> str:
    """Human-readable names of the set bits, e.g. ``"OVERHEAT|OVERLOAD"``."""
    names = [b.name for b in ErrorBit if bits & b]
    unknown = bits & ~sum(int(b) for b in ErrorBit) & 0xFF
    if unknown:
        names.append(f"UNKNOWN(0x{unknown:02x})")
    return "|".join(names) if names else "none"


@dataclass(frozen=True)
class Register:
    """One control-table entry.

    ``address`` and ``size`` are in bytes.  ``sign_bit`` is the bit that holds
    the sign in sign-magnitude registers (``None`` = unsigned).  ``valid`` is the
    range of decoded values that make physical sense; the bus refuses to write
    values outside it and treats a read outside it as a corrupt reply.
    """

    name: str
    address: int
    size: int
    sign_bit: int | None = None
    eeprom: bool = False
    valid: tuple[int, int] | None = None

    @property
    def raw_max(self) -> int:
        return (1 << (8 * self.size)) - 1

    def encodable_range(self) -> tuple[int, int]:
        if self.sign_bit is None:
            return 0, self.raw_max
        mag = (1 << self.sign_bit) - 1
        return -mag, mag

    def value_range(self) -> tuple[int, int]:
        return self.valid if self.valid is not None else self.encodable_range()

    def encode(self, value: int) -> bytes:
        """Decoded value -> little-endian register bytes."""
        lo, hi = self.value_range()
        if not lo <= value <= hi:
            raise ValueError(f"{self.name}: value {value} outside {lo}..{hi}")
        raw = value if self.sign_bit is None else encode_sign_magnitude(value, self.sign_bit)
        return raw.to_bytes(self.size, "little")

    def decode(self, data: bytes | bytearray | list[int]) -> int:
        """Little-endian register bytes -> decoded (signed where applicable) value."""
        if len(data) != self.size:
            raise ValueError(f"{self.name}: expected {self.size} bytes, got {len(data)}")
        raw = int.from_bytes(bytes(data), "little")
        return raw if self.sign_bit is None else decode_sign_magnitude(raw, self.sign_bit)


def _reg(name: str, address: int, size: int, **kw) -> Register:
    return Register(name, address, size, **kw)


_POS = (0, STEPS_PER_TURN - 1)

#: STS3215 control table, the subset an SO-101 recorder needs.
REGISTERS: dict[str, Register] = {
    r.name: r
    for r in (
        _reg("Model_Number", 3, 2, eeprom=True),
        _reg("ID", 5, 1, eeprom=True, valid=(0, MAX_ID)),
        _reg("Baud_Rate", 6, 1, eeprom=True),
        _reg("Min_Position_Limit", 9, 2, eeprom=True, valid=_POS),
        _reg("Max_Position_Limit", 11, 2, eeprom=True, valid=_POS),
        _reg("Homing_Offset", 31, 2, sign_bit=11, eeprom=True),
        _reg("Operating_Mode", 33, 1, eeprom=True, valid=(0, 3)),
        # 128 is a real command (it re-centres the encoder); keep it out of reach.
        _reg("Torque_Enable", 40, 1, valid=(0, 1)),
        _reg("Acceleration", 41, 1),
        _reg("Goal_Position", 42, 2, sign_bit=15, valid=_POS),
        _reg("Lock", 55, 1, valid=(0, 1)),
        _reg("Present_Position", 56, 2, valid=_POS),
        _reg("Present_Velocity", 58, 2, sign_bit=15),
        _reg("Present_Load", 60, 2, sign_bit=10),
        _reg("Present_Voltage", 62, 1),
        _reg("Present_Temperature", 63, 1),
        _reg("Present_Current", 69, 2),
    )
}


def register(name: str) -> Register:
    try:
        return REGISTERS[name]
    except KeyError:
        raise KeyError(f"unknown register {name!r}; known: {', '.join(REGISTERS)}") from None


# --------------------------------------------------------------------------- values


def encode_sign_magnitude(value: int, sign_bit: int) -> int:
    """Signed int -> raw register value with the sign in ``sign_bit``."""
    mag = abs(int(value))
    if mag >= 1 << sign_bit:
        raise ValueError(f"|{value}| does not fit below sign bit {sign_bit}")
    return mag | (1 << sign_bit) if value < 0 else mag


def decode_sign_magnitude(raw: int, sign_bit: int) -> int:
    """Raw register value -> signed int (bits above ``sign_bit`` are ignored)."""
    mag = raw & ((1 << sign_bit) - 1)
    return -mag if raw & (1 << sign_bit) else mag


# -------------------------------------------------------------------------- packets


def checksum(body: bytes | bytearray) -> int:
    """Checksum over ID, LEN, INST/ERROR and params (everything but header and CHK)."""
    return ~sum(body) & 0xFF


def encode_packet(servo_id: int, instruction: int, params: bytes | bytearray = b"") -> bytes:
    """Build a complete packet. For a status packet pass the error byte as ``instruction``."""
    if not 0 <= servo_id <= BROADCAST_ID:
        raise ValueError(f"servo id {servo_id} outside 0..{BROADCAST_ID}")
    if len(params) + 2 > MAX_PACKET_LENGTH:
        raise ValueError(f"{len(params)} parameter bytes do not fit in one packet")
    body = bytes((servo_id, len(params) + 2, instruction & 0xFF)) + bytes(params)
    return HEADER + body + bytes((checksum(body),))


def sync_read_packet(address: int, size: int, ids: list[int] | tuple[int, ...]) -> bytes:
    return encode_packet(BROADCAST_ID, Instruction.SYNC_READ, bytes((address, size, *ids)))


@dataclass(frozen=True)
class Packet:
    """One decoded packet. ``code`` is the instruction (requests) or error byte (replies)."""

    servo_id: int
    code: int
    params: bytes

    @property
    def error(self) -> int:
        return self.code

    @property
    def instruction(self) -> int:
        return self.code

    def to_bytes(self) -> bytes:
        return encode_packet(self.servo_id, self.code, self.params)


class PacketParser:
    """Incremental packet parser for a byte stream.

    Feed it whatever arrived; it returns every complete packet with a valid
    checksum.  Garbage before a header is skipped, and after a bad checksum it
    rescans from the byte after the false header, so a packet that follows a
    truncated one is still found.  ``bad_checksums`` and ``discarded_bytes``
    count what it threw away, so a caller can tell "nothing came" from "junk came".
    """

    def __init__(self, max_length: int = MAX_PACKET_LENGTH) -> None:
        self._buf = bytearray()
        self._max_length = max_length
        self.bad_checksums = 0
        self.discarded_bytes = 0
        self.packets = 0

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a packet."""
        return len(self._buf)

    def reset(self) -> None:
        self._buf.clear()

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self.discarded_bytes += n

    def feed(self, data: bytes | bytearray) -> list[Packet]:
        buf = self._buf
        buf.extend(data)
        out: list[Packet] = []
        while True:
            start = buf.find(HEADER)
            if start < 0:
                # Keep a trailing 0xFF: it may be the first half of the next header.
                keep = 1 if buf.endswith(b"\xff") else 0
                self._drop(len(buf) - keep)
                return out
            if start:
                self._drop(start)
            if len(buf) < 4:
                return out
            sid, length = buf[2], buf[3]
            if sid == 0xFF or length < 2 or length > self._max_length:
                # "FF FF FF" is a header shifted by one; a bad LEN is noise.
                self._drop(1)
                continue
            total = length + 4
            if len(buf) < total:
                return out
            if buf[total - 1] != checksum(buf[2 : total - 1]):
                self.bad_checksums += 1
                self._drop(1)
                continue
            out.append(Packet(sid, buf[4], bytes(buf[5 : total - 1])))
            self.packets += 1
            del buf[:total]
