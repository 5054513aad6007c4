"""Fuzzing episode files: every corruption that changes what the reader returns is reported by validate.

A recorded episode (audio, JPEG camera frames, robot rows, events, notes) and an audio-only take are
corrupted 265 times, seeded: single-byte XORs anywhere, single-byte XORs outside the dataset chunks
(object headers, B-trees, the global heap that holds JPEG bytes, event strings and string attributes),
random and zero blocks of 16-4096 B, truncations. ``_fuzz_episodes_child.py`` judges every copy in one
separate process (a hang inside HDF5 or a crash cannot take the test run with it).
"""
from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from miccheck_data import AudioSpec, EpisodeWriter

from conftest import T0, write_episode

CHILD = Path(__file__).resolve().parents[1] / "_fuzz_episodes_child.py"
SEED = 12
# per base file: single-byte XOR anywhere, XOR outside chunks, random blocks, zero blocks, truncations
RECORDED = (90, 45, 35, 20, 25)  # 215
AUDIO_ONLY = (20, 15, 5, 5, 5)  # 50


def _audio_only(path: Path) -> None:
    rng = np.random.default_rng(3)
    with EpisodeWriter(path, labels={"object": "blank"}, robot_type="none", notes="take 3, café",
                       audio={"mic": AudioSpec(16_000, 1, {"source_file": "x.wav"})}) as w:
        for b in range(20):
            w.append_audio("mic", rng.integers(-9000, 9000, (800, 1)).astype(np.int16), T0 + b * 50_000_000)
        w.add_event(T0 + 100_000_000, "contact_on", force_n=2.0)


def test_fuzzed_episodes_are_reported_never_crash_never_hang(tmp_path):
    rec = tmp_path / "rec" / "rec.h5"
    rec.parent.mkdir()
    write_episode(rec, seconds=2.0, size=(24, 32), writer_kwargs={"notes": "recorded by the fuzz test"})
    mat = tmp_path / "mat" / "mat.h5"
    mat.parent.mkdir()
    _audio_only(mat)
    out = tmp_path / "rows.jsonl"
    specs = [f"{rec}:" + ":".join(map(str, RECORDED)), f"{mat}:" + ":".join(map(str, AUDIO_ONLY))]
    try:  # a hang inside HDF5 cannot be interrupted in the child: this timeout is the last word
        proc = subprocess.run([sys.executable, str(CHILD), str(out), str(SEED), *specs],
                              capture_output=True, text=True, timeout=240)
        rc, stderr = proc.returncode, proc.stderr
    except subprocess.TimeoutExpired as exc:
        rc, stderr = "timeout (a hang)", (exc.stderr or b"").decode(errors="replace")
    rows = [json.loads(line) for line in out.read_text().splitlines()] if out.exists() else []
    assert rc == 0, f"child stopped after {len(rows)} cases (rc {rc}): {stderr[-3000:]}"
    assert len(rows) == sum(RECORDED) + sum(AUDIO_ONLY) >= 200

    changed = [r for r in rows if r["changed"]]
    missed = [r for r in changed if not r["detected"]]
    tracebacks = [t for r in rows for t in r["tracebacks"]]
    hangs = [r for r in rows if r["hang"]]
    wrong_reads = [r for r in rows if r["verified_read"] == "wrong"]
    print(f"\nfuzz (seed {SEED}): tried {len(rows)}, content changed {len(changed)}, "
          f"detected {len(changed) - len(missed)} of them (+{sum(r['detected'] and not r['changed'] for r in rows)} "
          f"harmless byte changes also reported), tracebacks {len(tracebacks)}, hangs {len(hangs)}, "
          f"verify=True reads that returned changed data {len(wrong_reads)}, "
          f"slowest case {max(r['seconds'] for r in rows):.2f} s")
    print("  by kind (tried/changed/detected):", {k: (n, sum(r['changed'] for r in rows if r['kind'] == k),
                                                      sum(r['detected'] for r in rows if r['kind'] == k))
                                                  for k, n in Counter(r["kind"] for r in rows).items()})
    assert not tracebacks, tracebacks[:3]
    assert not hangs
    assert not missed, [(r["base"], r["kind"], r["what"]) for r in missed[:10]]
    # The verifying reader either returns exactly the original or raises MicCheckError.
    assert not wrong_reads, [(r["base"], r["kind"], r["what"]) for r in wrong_reads[:10]]
    assert len(changed) >= 100  # the corruptions reach the content (not only slack bytes)
