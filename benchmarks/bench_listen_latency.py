"""Latency of ``miccheck listen`` from a sound's onset to its label, on the real PortAudio path.

Clips of known onsets (synthetic ``glass_cup`` / ``wooden_table`` sounds between stretches of ``blank``
noise, one clip per seed) are played with ``paplay`` into the PulseAudio null sink whose monitor is the
microphone (``source .ci/start-pulseaudio`` first). The listener runs in this process exactly as the
command runs it (``recorders.listen_cli.listen``: MicrophoneStream -> tap -> StreamListener -> classifier),
with a tiny Mel-CNN run trained here on the same synthetic classes (or ``--run``).

For each onset: where the clip landed in the captured stream (cross-correlation of the captured samples
with the clip), hence the onset's stream position and, through the listener's sample-clock time line, its
host time; the latency is the host time the first prediction *with the right label* was ready, minus that.
It includes what a user waits for: filling enough of the window with the sound, waiting for the next hop,
the capture buffering, the read loop's polling and the classifier. Target: median <= window + 50 ms.

    python benchmarks/bench_listen_latency.py [--seeds 0 1 2] [--onsets 6] [--hop 0.25] [--record] [--run RUN]

Writes ``benchmarks/results/listen_latency_pulse-null-sink_hop<hop>.json``.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "tests" / "recorders"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from benchmarks.provenance import stamp, write_result  # noqa: E402
from listen_helpers import SR, clip_with_onsets, locate, train_tiny_run, write_wav  # noqa: E402

NS = 1_000_000_000


def measure_clip(classifier, seed: int, n_onsets: int, hop_s: float, record_dir: Path | None, tmp: Path) -> dict:
    from miccheck_data import Dataset
    from recorders.audio import MicrophoneStream
    from recorders.listen_cli import listen
    from recorders.standins import PULSE_SINK

    rng = np.random.default_rng(seed)
    kinds = [str(k) for k in rng.permutation(["glass_cup", "wooden_table"] * ((n_onsets + 1) // 2))[:n_onsets]]
    clip, onsets = clip_with_onsets(kinds, lead_s=1.5, sound_s=1.5, gap_s=1.5, jitter_s=hop_s, seed=1000 + seed)
    wav = write_wav(tmp / f"clip_{seed}.wav", clip)
    mic = MicrophoneStream("pulse", sample_rate=SR)
    captured: list[tuple[int, np.ndarray, int]] = []
    mic.taps.append(lambda pcm, pos, arrival: captured.append((pos, pcm[:, 0].copy(), arrival)))
    played: dict = {}

    def play():
        time.sleep(0.5)
        played["launch_ns"] = time.monotonic_ns()
        subprocess.run(["paplay", f"--device={PULSE_SINK}", str(wav)], check=True, timeout=120)

    player = threading.Thread(target=play, daemon=True)
    ds = Dataset.create(record_dir / f"seed{seed}", exist_ok=True) if record_dir else None
    hook, result = listen(mic, classifier, hop_s=hop_s, seconds=len(clip) / SR + 1.5, dataset=ds,
                          started=player.start)
    player.join(timeout=60)
    stream = np.zeros(captured[-1][0] + len(captured[-1][1]), dtype=np.int16)
    for pos, pcm, _ in captured:
        stream[pos:pos + len(pcm)] = pcm
    start = locate(clip, stream)
    lis = hook.listener
    # Host time of stream position 0: the lower envelope of (arrival - samples so far / rate) over the whole
    # run (the null sink runs on the host clock: no drift to follow).
    t0 = min(arrival - (pos + len(pcm)) * NS // SR for pos, pcm, arrival in captured)

    def time_of(position: int) -> int:
        return t0 + position * NS // SR

    preds = list(hook.history)
    rows = []
    for onset, kind in onsets:
        pos_on = start + onset
        t_on = time_of(pos_on)
        horizon = pos_on + int(3.0 * SR)  # the sound and the gap after it
        after = [p for p in preds if pos_on < p.end_position <= horizon]
        right = next((p for p in after if p.label == kind), None)
        rows.append({
            "kind": kind, "onset_position": int(pos_on),
            "latency_ms": None if right is None else round((right.decided_ns - t_on) / 1e6, 1),
            "window_end_after_onset_ms": None if right is None else round((right.end_position - pos_on) * 1000 / SR, 1),
            "pipeline_ms": None if right is None else round(right.latency_ms, 1),
            "first_prediction_after_onset": None if not after else after[0].label,
        })
    pipeline = [p.latency_ms for p in preds]
    return {"seed": seed, "onsets": rows, "predictions": len(preds), "skipped_hops": lis.skipped,
            "gap_samples": lis.gap_samples, "clip_start_position": int(start),
            "paplay_launch_to_clip_start_ms": round((time_of(start) - played["launch_ns"]) / 1e6, 1) if played else None,
            "pipeline_ms_median": round(float(np.median(pipeline)), 1) if pipeline else None,
            "pipeline_ms_max": round(float(np.max(pipeline)), 1) if pipeline else None,
            "compute_ms_median": round(float(np.median([p.compute_ms for p in preds])), 1) if preds else None,
            "episode_saved": None if result is None else bool(result.saved)}


def summarise(values: list[float], seed: int = 0, n_boot: int = 10_000) -> dict:
    x = np.asarray(values, dtype=np.float64)
    rng = np.random.default_rng(seed)
    boot = np.median(rng.choice(x, size=(n_boot, len(x)), replace=True), axis=1)
    return {"n": int(len(x)), "median": round(float(np.median(x)), 1),
            "median_ci95_bootstrap": [round(float(np.percentile(boot, 2.5)), 1), round(float(np.percentile(boot, 97.5)), 1)],
            "central_95_percent_range": [round(float(np.percentile(x, 2.5)), 1), round(float(np.percentile(x, 97.5)), 1)],
            "min": round(float(x.min()), 1), "max": round(float(x.max()), 1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--onsets", type=int, default=6, help="onsets per clip (one clip per seed)")
    ap.add_argument("--hop", type=float, default=0.25)
    ap.add_argument("--run", type=Path, default=None, help="a Mel-CNN run (default: train the tiny one here)")
    ap.add_argument("--record", action="store_true", help="listen through the recording session (--record path)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    from miccheck_models.melcnn.live import load_classifier
    from recorders.standins import pulseaudio_status

    ok, reason = pulseaudio_status()
    if not ok:
        print(f"bench_listen_latency: {reason}", file=sys.stderr)
        return 2
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_listen_") as tmp:
        tmp = Path(tmp)
        run = args.run or train_tiny_run(tmp / "model", epochs=4)
        classifier = load_classifier(run, sample_rate=SR, threads=args.threads)
        clips = [measure_clip(classifier, s, args.onsets, args.hop, tmp / "rec" if args.record else None, tmp)
                 for s in args.seeds]
    onsets = [o for c in clips for o in c["onsets"]]
    lat = [o["latency_ms"] for o in onsets if o["latency_ms"] is not None]
    target = classifier.window_s * 1000 + 50
    out = {
        "name": f"listen_latency_pulse-null-sink_hop{args.hop:g}", "kind": "listen_latency",
        **stamp("benchmarks/bench_listen_latency.py", argv, load_before),
        "seeds": args.seeds, "seconds": round(time.perf_counter() - t0, 1),
        "path": "paplay -> PulseAudio null sink virt_out -> monitor -> ALSA pulse plugin -> PortAudio (sounddevice, "
                "480-sample blocks) -> StreamListener" + (" inside the recording session (--record)" if args.record else ""),
        "classifier": {k: v for k, v in classifier.describe().items() if k != "run"},
        "trained_here": args.run is None, "hop_s": args.hop, "window_s": classifier.window_s,
        "definition": "host time the first prediction with the right label was ready, minus the onset's host time "
                      "(the onset located in the captured stream by cross-correlation with the played clip)",
        "target_ms": target,
        "latency_ms": summarise(lat) if lat else None,
        "missed": sum(o["latency_ms"] is None for o in onsets), "onsets_total": len(onsets),
        "meets_target": bool(lat) and float(np.median(lat)) <= target,
        "clips": clips,
    }
    dest = args.out or ROOT / "benchmarks" / "results" / f"{out['name']}{'_record' if args.record else ''}.json"
    write_result(dest.parent, dest.name, out)
    s = out["latency_ms"]
    print(f"{len(lat)}/{len(onsets)} onsets labelled; latency median {s and s['median']} ms "
          f"(95% CI {s and s['median_ci95_bootstrap']}, central 95% {s and s['central_95_percent_range']}); "
          f"target {target:g} ms; load {load_before[0]:.1f}; wrote {dest.relative_to(ROOT) if dest.is_relative_to(ROOT) else dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
