"""``miccheck listen`` on the real PortAudio path: a clip played with ``paplay`` into the PulseAudio null sink,
heard through its monitor (the default source), labelled by a tiny trained Mel-CNN, recorded with
``--record``. Checks that labels arrive and are right for each part of the clip (not timing-strict: the
latency is measured by benchmarks/bench_listen_latency.py).

Needs the server from ``source .ci/start-pulseaudio``; skipped with the reason otherwise.
"""
from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections import Counter

import numpy as np
import pytest

from listen_helpers import SR, classifier_entry_point_env, clip_with_onsets, locate, train_tiny_run, write_wav
from recorders.standins import PULSE_SINK, pulseaudio_status

pytestmark = pytest.mark.pulseaudio


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    ok, reason = pulseaudio_status()
    if not ok:
        pytest.skip(f"PulseAudio stand-in unavailable: {reason}")
    return train_tiny_run(tmp_path_factory.mktemp("listen_model"), epochs=1, takes=3, seconds=1.5)


def test_listen_labels_a_played_clip_and_records_it(tiny_run, tmp_path):
    from miccheck_data import Dataset, EpisodeReader
    from miccheck_data.validate import validate_episode

    clip, onsets = clip_with_onsets(["glass_cup", "wooden_table"], lead_s=1.5, sound_s=2.0, gap_s=1.5)
    wav = write_wav(tmp_path / "clip.wav", clip)
    out = tmp_path / "heard"
    seconds = len(clip) / SR + 2.0
    cmd = [sys.executable, "-m", "miccheck_data.cli", "listen", str(tiny_run), "--mic", "pulse", "--hop", "0.25",
           "--seconds", f"{seconds:.2f}", "--record", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=classifier_entry_point_env(tmp_path))
    lines: list[str] = []
    ready = threading.Event()

    def read_stderr():
        for line in proc.stderr:
            lines.append(line.rstrip("\n"))
            if line.startswith("listening:"):
                ready.set()

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    try:
        assert ready.wait(120), "\n".join(lines[-20:])
        time.sleep(0.3)
        subprocess.run(["paplay", f"--device={PULSE_SINK}", str(wav)], check=True, timeout=60)
        rc = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(timeout=5)
    assert rc == 0, "\n".join(lines[-30:])
    assert "glass_cup, wooden_table, blank" in lines[0] or "blank, glass_cup, wooden_table" in lines[0]
    assert any("p=" in ln and "dBFS" in ln for ln in lines), lines  # the live line (a plain line a second here)
    assert any("predictions" in ln and "saved" in ln for ln in lines), lines

    ds = Dataset.open(out)
    assert len(ds.entries) == 1
    path = ds.root / "episodes" / f"{ds.entries[0]['episode_id']}.h5"
    assert not [p for p in validate_episode(path) if p.level == "error"]
    ep = EpisodeReader(path)
    try:
        audio = ep.audio("pin_mic")
        pcm = audio.read()[:, 0]
        events = ep.events("prediction")
        assert ep.labels["interaction"] == "listen"
        start = locate(clip, pcm)  # where the clip landed in the recorded stream
        t_clip = int(audio.time_of(start))  # host time of the clip's first sample
    finally:
        ep.close()
    assert len(events) >= int((seconds - 1.5) / 0.25)
    # What was said about each part of the clip.
    assert np.abs(pcm[start + onsets[0][0]:start + onsets[0][0] + SR].astype(float)).max() > 3000

    def said(lo, hi):  # labels of the windows (1 s) lying wholly in [lo, hi) samples of the clip
        return Counter(e.data["label"] for e in events if lo + SR <= (e.time_ns - t_clip) * SR // 1_000_000_000 <= hi)

    for (onset, kind) in onsets:
        heard = said(onset, onset + 2 * SR)
        assert heard and heard.most_common(1)[0][0] == kind, (kind, heard)
    before = said(0, onsets[0][0])
    assert before and before.most_common(1)[0][0] == "blank", before
