"""AudioClock (pure block timing), the MicrophoneStream callback path, and the generated audio source."""
from __future__ import annotations

import time
import types

import numpy as np
import pytest

from miccheck_data import AudioSpec, EpisodeReader, EpisodeWriter
from miccheck_data.schema import BLOCK_GAP, BLOCK_OVERFLOW
from recorders.audio import NS, AudioClock, GeneratedAudioSource, MicrophoneStream, dbfs

SR = 48_000
B = 480
DUR = B * NS // SR  # 10 ms
T0 = 7 * NS


def feed(clock, n_blocks, *, arrival, position=None, overflow_at=(), block=B):
    """Push n blocks; arrival(k) -> host arrival ns of block k. Returns (finalized blocks, truth by position)."""
    out = []
    for k in range(n_blocks):
        pcm = np.full((block, 1), k % 100, dtype=np.int16)
        pos = k * block if position is None else position(k)
        out += clock.push(pcm, arrival(k), position=pos, overflow=k in overflow_at)
    out += clock.flush()
    return out


def test_steady_blocks_get_sample_count_times():
    c = AudioClock(SR)
    out = feed(c, 200, arrival=lambda k: T0 + (k + 1) * DUR)
    assert len(out) == 200
    assert [b.flags for b in out] == [0] * 200
    for k, b in enumerate(out):
        assert b.position == k * B
        assert b.host_time_ns == T0 + k * DUR  # first sample = arrival - block duration
    assert c.stats["blocks"] == 200 and c.stats["gaps"] == 0


def test_jittered_callbacks_are_smoothed_without_flags():
    rng = np.random.default_rng(0)
    late = rng.exponential(3e6, size=500).astype(np.int64)  # callbacks only ever arrive late
    late[::7] = 0
    late[100:105] = 40_000_000  # a 40 ms hiccup, then a burst
    c = AudioClock(SR)
    out = feed(c, 500, arrival=lambda k: T0 + (k + 1) * DUR + int(late[k]))
    assert not any(b.flags for b in out)
    err = np.array([b.host_time_ns - (T0 + b.position * NS // SR) for b in out])
    assert np.abs(err).max() < 500_000, err  # < 0.5 ms everywhere
    t = np.array([b.host_time_ns for b in out])
    assert np.all(np.diff(t) > 0)


def test_latency_compensation():
    lat = 25_000_000  # first sample captured 25 ms before the callback runs
    c = AudioClock(SR, latency_ns=lat)
    out = feed(c, 50, arrival=lambda k: T0 + k * DUR + lat)
    assert all(b.host_time_ns == T0 + k * DUR for k, b in enumerate(out))
    # A latency shorter than a block cannot be: a block arrives after its last sample exists.
    c = AudioClock(SR, latency_ns=1_000_000)
    out = feed(c, 50, arrival=lambda k: T0 + (k + 1) * DUR)
    assert out[0].host_time_ns == T0


def test_lost_samples_make_a_gap_flag_and_realign():
    # 50 ms of samples vanish before block 100 (a stalled PulseAudio callback reports nothing),
    # while the running frame count stays contiguous.
    lost = 50_000_000
    c = AudioClock(SR)
    truth = lambda k: T0 + k * DUR + (lost if k >= 100 else 0)
    out = feed(c, 200, arrival=lambda k: truth(k) + DUR)
    flagged = [k for k, b in enumerate(out) if b.flags]
    assert flagged == [100]
    assert out[100].flags == BLOCK_GAP
    for k, b in enumerate(out):
        assert abs(b.host_time_ns - truth(k)) < 100_000


def test_overflow_flag_from_the_driver():
    c = AudioClock(SR)
    lost = 30_000_000
    truth = lambda k: T0 + k * DUR + (lost if k >= 60 else 0)
    out = feed(c, 120, arrival=lambda k: truth(k) + DUR, overflow_at={60})
    assert out[60].flags & BLOCK_OVERFLOW
    assert all(b.flags == 0 for k, b in enumerate(out) if k != 60)
    assert abs(out[61].host_time_ns - truth(61)) < 100_000
    assert c.stats["overflows"] == 1


def test_blocks_dropped_between_callback_and_consumer_are_a_gap():
    c = AudioClock(SR)
    # Block 40 was counted by the callback but never reached the consumer.
    positions = [k * B for k in range(100) if k != 40]
    out = []
    for pos in positions:
        k = pos // B
        out += c.push(np.zeros((B, 1), np.int16), T0 + (k + 1) * DUR, position=pos)
    out += c.flush()
    flagged = [b.position // B for b in out if b.flags]
    assert flagged == [41]
    assert out[40].flags == BLOCK_GAP
    assert all(abs(b.host_time_ns - (T0 + b.position * NS // SR)) < 100_000 for b in out)


def test_slow_device_clock_drift_is_followed():
    ppm = 300  # device runs 0.03 % slow relative to the host
    c = AudioClock(SR)
    truth = lambda k: T0 + int(k * DUR * (1 + ppm * 1e-6))
    out = feed(c, 3000, arrival=lambda k: truth(k) + DUR)  # 30 s
    assert not any(b.flags for b in out)
    err = [abs(b.host_time_ns - truth(b.position // B)) for b in out]
    assert max(err) < 1_000_000, max(err)
    assert c.stats["corrections"] > 0


def test_times_round_trip_through_the_writer(tmp_path):
    c = AudioClock(SR, latency_ns=20_000_000)
    rng = np.random.default_rng(1)
    blocks = feed(c, 150, arrival=lambda k: T0 + k * DUR + 20_000_000 + int(rng.integers(0, 2_000_000)))
    with EpisodeWriter(tmp_path / "ep.h5", audio={"mic": AudioSpec(SR, 1)}) as w:
        for b in blocks:
            w.append_audio("mic", b.pcm, b.host_time_ns, b.flags)
    a = EpisodeReader(tmp_path / "ep.h5").audio("mic")
    idx = np.array([0, 479, 480, 12345, a.n_samples - 1])
    expect = T0 + idx * NS // SR
    assert np.all(np.abs(a.time_of(idx) - expect) < 2_100_000)  # within the 2 ms jitter floor


# ----------------------------------------------------------------- the callback path


def _callback_flags(overflow: bool):
    """sounddevice.CallbackFlags when PortAudio loads, else an equivalent stand-in."""
    try:
        import sounddevice

        flags = sounddevice.CallbackFlags()
        flags.input_overflow = overflow
        return flags
    except OSError:
        return types.SimpleNamespace(input_overflow=overflow)


def test_microphone_callback_marks_overflow_blocks():
    mic = MicrophoneStream("pulse")  # not started: the callback is driven by hand
    mic.clock.reset()
    status_ok, status_overflow = _callback_flags(False), _callback_flags(True)
    assert status_overflow.input_overflow and not status_ok.input_overflow
    t = time.monotonic_ns()
    for k in range(30):
        data = np.full((B, 1), k, dtype=np.int16)
        mic._callback(data, B, None, status_overflow if k == 12 else status_ok)
        data[:] = -1  # PortAudio reuses its buffer: the callback must have copied
    got = mic.read_blocks(now_ns=t + 10 * NS)
    assert len(got) == 30 and mic.callbacks == 30
    assert [k for k, b in enumerate(got) if b.flags & BLOCK_OVERFLOW] == [12]
    assert int(got[5].pcm[0, 0]) == 5
    assert [b.position for b in got] == [k * B for k in range(30)]


# ----------------------------------------------------------------- generated source


def test_generated_source_rate_click_and_gap():
    def tone(start, n):
        t = (np.arange(start, start + n)) / SR
        return 0.1 * np.sin(2 * np.pi * 440 * t)

    src = GeneratedAudioSource(tone, lookahead_s=0.1).start()
    try:
        time.sleep(0.3)
        click_t = src.schedule_click(time.monotonic_ns() + 200_000_000)
        time.sleep(0.5)
        src.stall(0.12, drop=True)  # 120 ms of samples never delivered
        time.sleep(0.5)
    finally:
        src.stop()
    blocks = src.flush_blocks()
    n = sum(b.n_samples for b in blocks)
    span_s = (blocks[-1].arrival_ns - blocks[0].arrival_ns) / NS + DUR / NS
    assert n == pytest.approx(SR * (span_s - 0.12), rel=0.05)  # everything but the stall arrived
    pcm = np.concatenate([b.pcm for b in blocks])[:, 0]
    assert dbfs(pcm[:4800]) == pytest.approx(20 * np.log10(0.1 / np.sqrt(2)), abs=0.5)
    first = np.flatnonzero(np.abs(pcm) > 25000)[0]
    # Host time of that sample from its block.
    starts = np.cumsum([0] + [b.n_samples for b in blocks])
    b = np.searchsorted(starts, first, side="right") - 1
    t_click = blocks[b].host_time_ns + (first - starts[b]) * NS // SR
    assert abs(t_click - click_t) < 2_000_000
    gaps = [b for b in blocks if b.flags & BLOCK_GAP]
    assert len(gaps) == 1
    assert all(np.diff([b.host_time_ns for b in blocks]) > 0)
