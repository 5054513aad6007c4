"""The real PortAudio input path: PortAudio -> ALSA pulse plugin -> PulseAudio null sink monitor.

Needs the server from ``source .ci/start-pulseaudio``; skipped with the reason otherwise.
"""
from __future__ import annotations

import subprocess
import time

import numpy as np
import pytest

from recorders.audio import NS, MicrophoneStream
from recorders.standins import PULSE_SINK, pulseaudio_status

pytestmark = pytest.mark.pulseaudio

SR = 48_000


@pytest.fixture(scope="module")
def pulse():
    ok, reason = pulseaudio_status()
    if not ok:
        pytest.skip(f"PulseAudio stand-in unavailable: {reason}")
    return True


def test_null_sink_samples_arrive_at_48k(pulse, tmp_path):
    import soundfile

    wav = tmp_path / "tone.wav"
    t = np.arange(int(1.5 * SR)) / SR
    soundfile.write(str(wav), (0.25 * np.sin(2 * np.pi * 1000 * t) * 32767).astype(np.int16), SR, subtype="PCM_16")

    mic = MicrophoneStream("pulse", blocksize=480, compensation="reported").start()
    blocks = []
    try:
        assert mic.reported_latency_s is not None and mic.reported_latency_s > 0
        time.sleep(0.2)
        player = subprocess.Popen(["paplay", f"--device={PULSE_SINK}", str(wav)])
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            blocks += mic.read_blocks()
            time.sleep(0.05)
        player.wait(timeout=5)
    finally:
        mic.stop()
    blocks += mic.flush_blocks()
    assert len(blocks) > 200
    assert all(b.pcm.dtype == np.int16 and b.pcm.shape[1] == 1 for b in blocks)
    # Rate from the host clock: regress callback arrival time on stream position.
    pos = np.array([b.position for b in blocks], dtype=np.float64)
    arr = np.array([b.arrival_ns for b in blocks], dtype=np.float64)
    slope = np.polyfit(pos, arr, 1)[0]  # ns per sample
    rate = NS / slope
    assert abs(rate / SR - 1) < 0.005, rate
    # No samples lost: positions contiguous, and the clock saw no gap.
    assert all(b.position == a.position + a.n_samples for a, b in zip(blocks, blocks[1:]))
    assert not any(b.flags for b in blocks)
    # The tone came through.
    pcm = np.concatenate([b.pcm for b in blocks])[:, 0].astype(np.float64)
    loud = np.flatnonzero(np.abs(pcm) > 4000)
    assert len(loud) > SR // 2
    seg = pcm[loud[0]:loud[0] + 4800]
    spectrum = np.abs(np.fft.rfft(seg * np.hanning(len(seg))))
    assert abs(np.argmax(spectrum) * SR / len(seg) - 1000) < 20
    # Host times are latency-compensated: a block's first sample is older than its callback by
    # (at least) the reported latency, up to the clock's sub-millisecond drift corrections.
    lat = int(mic.reported_latency_s * NS)
    bad = [(i, b.arrival_ns - b.host_time_ns) for i, b in enumerate(blocks) if b.host_time_ns > b.arrival_ns - lat + 1_000_000]
    assert not bad, bad[:10]
