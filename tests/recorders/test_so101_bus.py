"""FeetechBus over the real scservo_sdk against the pty simulator."""

import logging
import math
import threading
import time

import pytest
import scservo_sdk as scs

from recorders.so101.bus import BusCorruptError, BusError, BusTimeoutError, FeetechBus, ServoErrorBits
from recorders.so101.protocol import ErrorBit
from recorders.so101.sim_bus import FaultConfig, ServoBusSimulator

IDS = (1, 2, 3, 4, 5, 6)
START = {i: 400 * i + 7 for i in IDS}  # distinct per id, so mix-ups show


pytestmark = pytest.mark.standin


@pytest.fixture
def sim(pty_bus):
    with ServoBusSimulator(positions=START) as s:
        yield s


@pytest.fixture
def bus(sim):
    with FeetechBus(sim.port_path, timeout_s=0.03) as b:
        yield b


def test_ping_read_write_round_trip(sim, bus):
    assert [bus.ping(i) for i in IDS] == [777] * 6
    assert bus.read(3, "Present_Position") == START[3]
    bus.write(2, "Acceleration", 50)
    assert bus.read(2, "Acceleration") == 50
    assert sim.get_register(2, "Acceleration") == 50
    # Sign-magnitude register; the simulator shifts Present_Position by it.
    bus.write(4, "Homing_Offset", -300)
    assert bus.read(4, "Homing_Offset") == -300
    assert bus.read(4, "Present_Position") == START[4] + 300
    assert bus.stats.faults == {}


def test_sync_read_six_servos(sim, bus):
    assert bus.sync_read("Present_Position") == START
    assert bus.sync_read("Present_Voltage", [6, 2]) == {6: 120, 2: 120}
    assert bus.sync_read("Model_Number") == {i: 777 for i in IDS}


def test_sync_write_and_torque_move_toward_goal(sim, bus):
    bus.torque(True)
    goals = {i: 2048 for i in IDS}
    bus.sync_write("Goal_Position", goals)
    before = bus.sync_read("Present_Position")
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        now = bus.sync_read("Present_Position")
        if now == goals:
            break
        time.sleep(0.02)
    assert now == goals
    assert before != goals
    bus.torque(False)
    assert all(sim.get_register(i, "Torque_Enable") == 0 for i in IDS)


def test_sim_reg_write_and_action(sim, bus):
    ph = scs.PacketHandler(0)
    port = bus._port
    result, error = ph.regWriteTxRx(port, 3, 41, 1, [77])  # Acceleration, deferred
    assert (result, error) == (scs.COMM_SUCCESS, 0)
    assert bus.read(3, "Acceleration") == 0
    port.is_using = False
    ph.action(port, 0xFE)  # broadcast ACTION: no reply
    port.is_using = False
    assert bus.read(3, "Acceleration") == 77


def test_bad_values_are_refused_before_sending(bus):
    with pytest.raises(ValueError, match="servo id 1"):
        bus.write(1, "Goal_Position", 5000)
    with pytest.raises(ValueError):
        bus.write(1, "Torque_Enable", 128)
    with pytest.raises(ValueError):
        bus.sync_read("Present_Position", [1, 1])
    assert bus.stats.attempts == 0


def test_unknown_id_times_out_naming_it(bus):
    with pytest.raises(BusTimeoutError, match=r"servo id 9.*Model_Number.*after 3 attempts") as ei:
        bus.ping(9)
    assert ei.value.servo_id == 9 and ei.value.code == scs.COMM_RX_TIMEOUT
    with pytest.raises(BusTimeoutError) as ei:
        bus.sync_read("Present_Position", [1, 2, 9, 3])
    assert ei.value.servo_id == 9


# ---------------------------------------------------------------- stale replies


@pytest.mark.parametrize("delay", [None, 0.15], ids=["until-next-request", "150ms"])
def test_late_reply_not_taken_as_next_answer(sim, delay):
    # None: the late reply lands right after the next request went out - the
    # worst case.  150 ms: it lands while the bus waits for its resync reply
    # (timeout 100 ms: generous, so a loaded machine does not miss real replies).
    sim.faults.late_delay_s = delay
    with FeetechBus(sim.port_path, timeout_s=0.1, retries=0) as bus:
        sim.inject("late")
        with pytest.raises(BusTimeoutError):
            bus.read(1, "Max_Position_Limit")  # 4095, the wrong answer to come
        assert bus.read(1, "Present_Position") == START[1]

        sim.inject("late", servo_id=3)
        with pytest.raises(BusTimeoutError) as ei:
            bus.sync_read("Max_Position_Limit")
        assert ei.value.servo_id == 3
        assert bus.sync_read("Present_Position") == START
        assert bus.read(2, "Max_Position_Limit") == 4095
        if delay is None:
            # 1 single reply + replies 3..6 of the sync read, 8 bytes each.
            assert bus.stats.discarded_bytes == 5 * 8
        assert bus.stats.resyncs == 2
    assert sim.fault_counts["late"] == 2


def test_raw_sdk_falls_into_the_stale_reply_trap(sim):
    """The simulator reproduces the trap our bus avoids (SDK used as shipped)."""
    sim.faults.late_delay_s = None
    port = scs.PortHandler(sim.port_path)
    assert port.openPort()
    port.ser.timeout = 0.01
    try:
        ph = scs.PacketHandler(0)
        sim.inject("late")
        _, result, _ = ph.read2ByteTxRx(port, 1, 11)  # Max_Position_Limit
        assert result == scs.COMM_RX_TIMEOUT
        value, result, _ = ph.read2ByteTxRx(port, 1, 56)  # Present_Position
        assert result == scs.COMM_SUCCESS
        assert value == 4095 != START[1]  # the previous request's answer
    finally:
        port.closePort()


def test_corrupt_reply_detected(sim):
    with FeetechBus(sim.port_path, timeout_s=0.03, retries=0) as bus:
        cases = [
            ("corrupt", 2, lambda: bus.read(2, "Present_Position")),
            ("corrupt", 4, lambda: bus.sync_read("Present_Position")),
            ("truncated", 6, lambda: bus.sync_read("Present_Position")),
            ("truncated", 5, lambda: bus.read(5, "Present_Position")),
        ]
        for kind, sid, call in cases:
            sim.inject(kind, servo_id=sid)
            with pytest.raises(BusCorruptError, match=f"servo id {sid}") as ei:
                call()
            assert ei.value.code == scs.COMM_RX_CORRUPT
            # Clean again (this also spends the resync after the failure).
            assert bus.sync_read("Present_Position") == START
        assert bus.stats.faults["corrupt"] == 4
        assert sim.fault_counts["corrupt_checksum"] == sim.fault_counts["corrupt_truncated"] == 2


def test_faults_retried_transparently(sim, bus):
    sim.faults.late_delay_s = 0.05  # lands inside the resync exchange
    for kind in ("corrupt", "truncated", "missing", "late"):
        sim.inject(kind, servo_id=3)
        assert bus.sync_read("Present_Position") == START
    assert bus.stats.retries == 4
    assert bus.stats.failures == 0


def test_fatal_error_bits_raise_without_retry(sim, bus):
    sim.faults.error_bits_value = ErrorBit.OVERHEAT | ErrorBit.OVERLOAD
    sim.inject("error_bits", servo_id=5)
    with pytest.raises(ServoErrorBits, match=r"servo id 5.*OVERHEAT\|OVERLOAD") as ei:
        bus.sync_read("Present_Position")
    assert ei.value.error_bits == 36
    assert bus.stats.retries == 0 and bus.stats.faults["error_bits"] == 1
    assert bus.last_error_bits[5] == 36
    assert bus.sync_read("Present_Position") == START
    assert bus.last_error_bits[5] == 0


def test_sync_read_reports_every_servos_bits(sim, bus):
    sim.set_error_bits(2, ErrorBit.VOLTAGE)
    sim.set_error_bits(4, ErrorBit.ANGLE)
    sim.set_error_bits(6, ErrorBit.OVERCURRENT)
    with pytest.raises(ServoErrorBits, match=r"servo id 4 reports ANGLE; servo id 6 reports OVERCURRENT") as ei:
        bus.sync_read("Present_Position")
    assert ei.value.servo_id == 4
    assert bus.last_error_bits == {1: 0, 2: 1, 3: 0, 4: 2, 5: 0, 6: 8}


def test_voltage_bit_is_a_reported_warning(sim, bus, caplog):
    sim.set_error_bits(2, ErrorBit.VOLTAGE)
    with caplog.at_level(logging.WARNING, logger="recorders.so101.bus"):
        assert bus.sync_read("Present_Position") == START
        assert bus.read(2, "Present_Position") == START[2]
    assert bus.last_error_bits[2] == ErrorBit.VOLTAGE
    assert bus.stats.warnings["VOLTAGE"] == 2
    assert sum("VOLTAGE" in r.message for r in caplog.records) == 1  # once per servo and bits
    # Disabling torque on a servo in protection still counts as done.
    sim.set_error_bits(2, ErrorBit.OVERLOAD)
    bus.torque(False, [2])
    with pytest.raises(ServoErrorBits):
        bus.torque(True, [2])


# ---------------------------------------------------------------- dead bus, CPU


def test_dead_bus_raises_in_bounded_time_and_recovers(sim, bus):
    sim.stop_answering()
    t0 = time.monotonic()
    with pytest.raises(BusTimeoutError, match=r"port .*servo id 1.*Present_Position.*no status packet.*3 attempts"):
        bus.sync_read("Present_Position")
    elapsed = time.monotonic() - t0
    # 3 attempts x (30 ms timeout + up to 10 ms poll).
    assert elapsed < 0.4
    sim.resume_answering()
    assert bus.sync_read("Present_Position") == START


def test_blocking_timeout_does_not_busy_wait(sim, bus):
    sim.stop_answering()
    wall0, cpu0 = time.monotonic(), time.process_time()
    for call in (lambda: bus.sync_read("Present_Position"), lambda: bus.read(1, "Present_Position")):
        with pytest.raises(BusTimeoutError):
            call()
    wall, cpu = time.monotonic() - wall0, time.process_time() - cpu0
    assert wall > 0.15
    # Busy-waiting would burn ~100 % of a core; allow generous noise.
    assert cpu < 0.2 * wall, f"cpu {cpu:.3f}s over {wall:.3f}s wall"


def test_exception_mid_transaction_does_not_leave_port_busy(sim, bus, monkeypatch):
    ser = bus._port.ser

    def boom(n=1):
        raise OSError("cable pulled")

    monkeypatch.setattr(ser, "read", boom)
    with pytest.raises(OSError):
        bus.read(1, "Present_Position")
    monkeypatch.undo()
    assert bus._port.is_using is False
    assert bus.read(1, "Present_Position") == START[1]


def test_errors_pickle():
    import pickle

    err = BusTimeoutError("no status packet", port="/dev/ttyACM0", servo_id=3, register="Present_Position", code=-6, attempts=3)
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is BusTimeoutError and str(back) == str(err) and back.servo_id == 3


def test_errors_name_port_and_state(sim):
    with pytest.raises(BusError, match="/dev/does-not-exist"):
        FeetechBus("/dev/does-not-exist").open()
    b = FeetechBus(sim.port_path)
    with pytest.raises(BusError, match="not open"):
        b.read(1, "Present_Position")


def test_threads_share_one_bus(sim, bus):
    errors, results = [], []

    def worker():
        try:
            for _ in range(100):
                results.append(bus.sync_read("Present_Position") == START)
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=worker) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(results) == 300 and all(results)


# ---------------------------------------------------------------- soak with faults


RATE = 200.0  # steps/s of the ramp
BASE = {i: 100 + 650 * (i - 1) for i in IDS}


def _ramp(t):
    # Monotonic per id, id ranges disjoint: a stale or mixed-up value is out of bounds.
    return {i: BASE[i] + min(RATE * t, 600.0) for i in IDS}


def test_one_percent_faults_never_yield_stale_or_zero_values(pty_bus):
    faults = FaultConfig(missing=0.0025, late=0.0025, corrupt=0.0025, error_bits=0.0025, late_delay_s=0.03)
    with ServoBusSimulator(trajectory=_ramp, faults=faults, seed=1234) as sim, FeetechBus(
        sim.port_path, timeout_s=0.02, retries=2
    ) as bus:
        ok = raised = 0
        for n in range(1000):
            t0 = sim.elapsed()
            single = n % 10 == 0
            try:
                values = {1 + n % 6: bus.read(1 + n % 6, "Present_Position")} if single else bus.sync_read(
                    "Present_Position"
                )
            except BusError:
                raised += 1
                continue
            t1 = sim.elapsed()
            for i, v in values.items():
                lo, hi = math.floor(_ramp(t0)[i]), math.ceil(_ramp(t1)[i])
                assert lo <= v <= hi, f"servo {i}: got {v}, truth was {lo}..{hi} (read #{n})"
            ok += 1
        injected = sum(sim.fault_counts.values())
        assert injected >= 10, sim.fault_counts
        assert len(sim.fault_counts) >= 3
        assert bus.stats.retries > 0
        assert raised <= sim.fault_counts["error_bits"] + 3
        assert ok + raised == 1000
        assert not sim.errors
        print(f"\nsoak: injected {dict(sim.fault_counts)}; bus {bus.stats.as_dict()}; raised {raised}")


# ---------------------------------------------------------------- timing


def _mean_sync_read_ms(bus, n):
    bus.sync_read("Present_Position")
    t0 = time.perf_counter()
    for _ in range(n):
        bus.sync_read("Present_Position")
    return (time.perf_counter() - t0) / n * 1e3


def test_sync_read_round_trip_time(sim, bus, capsys):
    fast = _mean_sync_read_ms(bus, 300)
    sim.pace_bytes = True
    paced = _mean_sync_read_ms(bus, 100)
    with capsys.disabled():
        print(f"\n6-servo sync read over pty: {fast:.3f} ms, paced at 1 Mbaud: {paced:.3f} ms")
    assert fast < 10.0  # ~0.1-0.3 ms here; generous for loaded CI machines
    assert paced >= 6 * 8 * 10 / 1e3  # replies' wire time: 48 bytes at 10 us each
