"""Packet format, parser and value encoding, checked against known bytes and the SDK."""

import pytest
import scservo_sdk as scs

from recorders.so101.protocol import (
    REGISTERS,
    ErrorBit,
    Instruction,
    PacketParser,
    checksum,
    decode_sign_magnitude,
    describe_error_bits,
    encode_packet,
    encode_sign_magnitude,
    register,
    sync_read_packet,
)

PING_1 = bytes.fromhex("ffff010201fb")
PING_1_REPLY = bytes.fromhex("ffff010200fc")
SYNC_READ_POS = bytes.fromhex("fffffe0a82380201020304050626")


def test_known_packets():
    assert encode_packet(1, Instruction.PING) == PING_1
    assert encode_packet(1, 0) == PING_1_REPLY
    assert sync_read_packet(56, 2, [1, 2, 3, 4, 5, 6]) == SYNC_READ_POS
    assert checksum(bytes((1, 2, 1))) == 0xFB


class _CapturePort:
    """Just enough of a PortHandler for the SDK to build packets into."""

    is_using = False

    def __init__(self):
        self.sent = b""

    def clearPort(self):
        pass

    def writePort(self, packet):
        self.sent = bytes(packet)
        return len(packet)

    def setPacketTimeout(self, n):
        pass


def test_packets_match_sdk():
    ph = scs.PacketHandler(0)
    port = _CapturePort()
    ph.syncReadTx(port, 56, 2, [1, 2, 3, 4, 5, 6], 6)
    assert port.sent == SYNC_READ_POS
    port.is_using = False
    ph.write2ByteTxOnly(port, 3, 42, 0x0123)
    assert port.sent == encode_packet(3, Instruction.WRITE, bytes((42, 0x23, 0x01)))
    port.is_using = False
    ph.syncWriteTxOnly(port, 42, 2, [1, 0x10, 0x02, 2, 0x20, 0x03], 6)
    assert port.sent == encode_packet(0xFE, Instruction.SYNC_WRITE, bytes((42, 2, 1, 0x10, 0x02, 2, 0x20, 0x03)))


def test_parser_byte_by_byte_and_garbage():
    p = PacketParser()
    stream = b"\x00\x13\xff" + PING_1_REPLY + b"\xfe" + encode_packet(2, 0, b"\x34\x12")
    got = []
    for b in stream:
        got += p.feed(bytes((b,)))
    assert [(x.servo_id, x.error, x.params) for x in got] == [(1, 0, b""), (2, 0, b"\x34\x12")]
    assert p.discarded_bytes == 4 and p.bad_checksums == 0 and p.pending == 0


def test_parser_rejects_bad_checksum_and_resyncs():
    bad = bytearray(encode_packet(1, 0, b"\x00\x08"))
    bad[-1] ^= 0x40
    good = encode_packet(2, 0, b"\x00\x09")
    p = PacketParser()
    got = p.feed(bytes(bad) + good)
    assert [x.servo_id for x in got] == [2]
    assert p.bad_checksums == 1


def test_parser_finds_packet_after_truncated_one():
    truncated = encode_packet(3, 0, b"\x10\x0a")[:5]
    good = encode_packet(4, 0, b"\x20\x0b")
    p = PacketParser()
    got = p.feed(truncated + good)
    assert [(x.servo_id, x.params) for x in got] == [(4, b"\x20\x0b")]
    assert p.bad_checksums == 1


def test_parser_shifted_header_and_bad_length():
    p = PacketParser()
    got = p.feed(b"\xff\xff\xff" + PING_1_REPLY + b"\xff\xff\x01\x01" + PING_1_REPLY)
    assert len(got) == 2


def test_parser_waits_for_rest_of_packet():
    p = PacketParser()
    pkt = encode_packet(5, 0, b"\x01\x02")
    assert p.feed(pkt[:6]) == []
    assert p.pending == 6
    assert [x.servo_id for x in p.feed(pkt[6:])] == [5]


def test_sign_magnitude():
    assert encode_sign_magnitude(-100, 11) == 0x800 | 100
    assert decode_sign_magnitude(0x800 | 100, 11) == -100
    assert decode_sign_magnitude(100, 11) == 100
    assert decode_sign_magnitude(0x400 | 7, 10) == -7
    for v in (-2047, -1, 0, 1, 2047):
        assert decode_sign_magnitude(encode_sign_magnitude(v, 11), 11) == v
    with pytest.raises(ValueError):
        encode_sign_magnitude(2048, 11)


def test_sdk_sign_helpers_agree():
    for v in (-2047, -5, 0, 5, 2047):
        assert scs.SCS_TOSCS(v, 11) == encode_sign_magnitude(v, 11)
        assert scs.SCS_TOHOST(encode_sign_magnitude(v, 11), 11) == v


def test_registers():
    assert (register("Present_Position").address, register("Present_Position").size) == (56, 2)
    assert register("Homing_Offset").encode(-300) == (0x800 | 300).to_bytes(2, "little")
    assert register("Homing_Offset").decode((0x800 | 300).to_bytes(2, "little")) == -300
    with pytest.raises(ValueError):
        register("Goal_Position").encode(4096)
    with pytest.raises(ValueError):
        register("Torque_Enable").encode(128)
    with pytest.raises(KeyError, match="Present_Position"):
        register("Present_Positon")
    assert len({r.address for r in REGISTERS.values()}) == len(REGISTERS)


def test_describe_error_bits():
    assert describe_error_bits(0) == "none"
    assert describe_error_bits(ErrorBit.OVERHEAT | ErrorBit.OVERLOAD) == "OVERHEAT|OVERLOAD"
    assert "UNKNOWN(0x10)" in describe_error_bits(0x10)
