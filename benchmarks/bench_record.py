"""A simulated recording through the stand-ins: control rate, dropped frames, audio count, CPU, alignment.

    python benchmarks/bench_record.py [--seconds 60] [--audio auto|pulse|generator] [--fault-rate 0]
                                      [--sync-every 2] [--mic-latency reported|block|SECONDS] [--json]

One episode of ``--seconds`` is recorded by a RecordingSession from the SimulatedRig (two servo
simulators on ptys driven through the real Feetech bus client, a paced looping video through
OpenCV, the pin mic through PortAudio from the PulseAudio null sink when a server answers, else the
generated source). Every ``--sync-every`` seconds a bright frame and a click are injected at the
same host time (the click through a PortAudio output stream into the null sink, placed using that
stream's reported output latency; the recorder's audio clock compensates the input side as set by
``--mic-latency``: ``block`` by default, ``reported`` for PortAudio's reported input latency).

Reported: achieved control rate vs nominal, dropped camera frames (target 0), audio samples vs
48 kHz x episode duration (target within 0.1 %), process CPU seconds per recorded second (this
process runs the stand-ins too: servo simulators, video decoding, the click player), and the
cross-stream alignment error audio - video of each synchronized event (target <= 10 ms).
Start PulseAudio first for the real audio path: ``source .ci/start-pulseaudio``.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from miccheck_data import Dataset  # noqa: E402
from miccheck_data.reader import decode_jpeg  # noqa: E402
from recorders.session import EpisodePlan  # noqa: E402
from recorders.standins import SimulatedRig  # noqa: E402

NS = 1_000_000_000


def cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def analyse(ep, truths: list[int]) -> dict:
    notes = json.loads(ep.attrs["notes"])
    start = ep.events("episode_start")[0].time_ns
    end = ep.events("episode_end")[0].time_ns
    dur = (end - start) / NS
    rt = ep.robot.time_ns
    dt = np.diff(rt) / 1e6
    cam = ep.camera()
    mic = ep.audio()
    out = {
        "duration_s": round(dur, 3),
        "control": {
            "nominal_hz": ep.control_rate_hz,
            "achieved_hz": round(len(rt) / dur, 3),
            "measured_hz": round((len(rt) - 1) / ((rt[-1] - rt[0]) / NS), 3),
            "interval_ms_p50": round(float(np.percentile(dt, 50)), 3),
            "interval_ms_p99": round(float(np.percentile(dt, 99)), 3),
            "interval_ms_max": round(float(dt.max()), 3),
            "overruns": notes["control"]["overruns"], "missed_ticks": notes["control"]["missed_ticks"],
        },
        "camera": {
            "frames": len(cam), "expected": round(dur * cam.fps, 1),
            "dropped": notes["cameras"][cam.name]["dropped"],
            "measured_fps": round((len(cam) - 1) / ((cam.time_ns[-1] - cam.time_ns[0]) / NS), 3),
        },
        "audio": {
            "samples": mic.n_samples, "expected": int(round(dur * mic.sample_rate)),
            "error_pct": round(100 * (mic.n_samples / (dur * mic.sample_rate) - 1), 4),
            "gaps": int(len(mic.gaps)), "latency_compensation_s": notes["audio"][mic.name]["latency_compensation_s"],
            "device": mic.device.get("name"),
        },
        "faults_total": notes["faults_total"],
    }
    # Alignment: the bright frame and the click of each injected event.
    bright_t = [int(cam.time_ns[i]) for i in range(len(cam)) if decode_jpeg(cam.frame_bytes(i)).mean() > 240]
    pcm = np.abs(mic.read()[:, 0].astype(np.int32))
    onsets = np.flatnonzero((pcm[1:] > 26000) & (pcm[:-1] <= 26000)) + 1
    click_t = [int(t) for t in mic.time_of(onsets)] if len(onsets) else []
    rows = []
    for T in truths:
        v = [t for t in bright_t if 0 <= t - T < 50_000_000]
        a = [t for t in click_t if -60_000_000 < t - T < 60_000_000]
        if v and a:
            rows.append(((v[0] - T) / 1e6, (a[0] - T) / 1e6, (a[0] - v[0]) / 1e6))
    if rows:
        r = np.array(rows)
        out["alignment"] = {
            "events": len(rows), "of": len(truths),
            "video_minus_truth_ms": {"mean": round(float(r[:, 0].mean()), 3), "max_abs": round(float(np.abs(r[:, 0]).max()), 3)},
            "audio_minus_truth_ms": {"mean": round(float(r[:, 1].mean()), 3), "max_abs": round(float(np.abs(r[:, 1]).max()), 3)},
            "audio_minus_video_ms": {"mean": round(float(r[:, 2].mean()), 3), "max_abs": round(float(np.abs(r[:, 2]).max()), 3),
                                     "std": round(float(r[:, 2].std()), 3)},
        }
    else:
        out["alignment"] = {"events": 0, "of": len(truths)}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--audio", choices=("auto", "pulse", "generator"), default="auto")
    ap.add_argument("--fault-rate", type=float, default=0.0)
    ap.add_argument("--sync-every", type=float, default=2.0)
    ap.add_argument("--mic-latency", default="block", help="block (default), reported, or seconds")
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--camera-size", default="640x480")
    ap.add_argument("--out", help="dataset folder to keep (default: a temporary one)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    comp = args.mic_latency if args.mic_latency in ("reported", "block") else float(args.mic_latency)
    w, h = (int(x) for x in args.camera_size.split("x"))

    tmp = None
    if args.out:
        root = Path(args.out)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="bench-record-")
        root = Path(tmp.name) / "ds"
    ds = Dataset.create(root, exist_ok=True)
    truths: list[int] = []
    with SimulatedRig(audio=args.audio, fault_rate=args.fault_rate, mic_compensation=comp,
                      camera_size=(w, h)) as rig:
        session = rig.session(ds, rate_hz=args.rate, status=False, task="bench")
        stop = threading.Event()

        def inject():
            if stop.wait(1.0):
                return
            while not stop.is_set():
                truths.append(rig.inject_sync_event(after_s=0.3))
                if stop.wait(args.sync_every):
                    return

        with session:
            time.sleep(1.0)  # let the audio clock and the click player settle before the episode
            th = threading.Thread(target=inject, daemon=True)
            cpu0, wall0 = cpu_seconds(), time.monotonic()
            th.start()
            [res] = session.record([EpisodePlan(args.seconds, {"object": "bench"})], reset_seconds=0)
            cpu1, wall1 = cpu_seconds(), time.monotonic()
            stop.set()
        backend = rig.audio_backend
    ep = ds.reader(res.episode_id)
    report = analyse(ep, [t for t in truths if t < ep.events("episode_end")[0].time_ns - 100_000_000])
    report["audio"]["backend"] = backend
    report["cpu_s_per_recorded_s"] = round((cpu1 - cpu0) / (wall1 - wall0), 3)
    report["cpus"] = os.cpu_count()
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        c, cam, a, al = report["control"], report["camera"], report["audio"], report["alignment"]
        print(f"simulated recording: {report['duration_s']:.1f} s, audio via {backend} ({a['device']}), "
              f"{report['cpus']} CPUs, fault rate {args.fault_rate:g}")
        print(f"  control rate      {c['achieved_hz']:.2f} Hz achieved / {c['nominal_hz']:g} Hz nominal "
              f"(interval p50 {c['interval_ms_p50']:.2f} ms, p99 {c['interval_ms_p99']:.2f} ms, "
              f"max {c['interval_ms_max']:.2f} ms, {c['overruns']} overruns)")
        print(f"  camera            {cam['frames']} frames / {cam['expected']:.0f} expected, "
              f"{cam['dropped']} dropped (target 0), {cam['measured_fps']:.3f} fps")
        print(f"  audio             {a['samples']} samples / {a['expected']} = 48 kHz x duration "
              f"({a['error_pct']:+.4f} %, target within 0.1 %), {a['gaps']} gap blocks")
        print(f"  CPU               {report['cpu_s_per_recorded_s']:.3f} CPU s per recorded s (stand-ins included)")
        if al["events"]:
            d = al["audio_minus_video_ms"]
            print(f"  alignment         {al['events']}/{al['of']} sync events: audio - video mean {d['mean']:+.2f} ms, "
                  f"max |err| {d['max_abs']:.2f} ms, std {d['std']:.2f} (target <= 10 ms); "
                  f"video - truth {al['video_minus_truth_ms']['mean']:+.2f} ms, "
                  f"audio - truth {al['audio_minus_truth_ms']['mean']:+.2f} ms "
                  f"(mic latency compensation {a['latency_compensation_s'] * 1e3:.1f} ms)")
        else:
            print(f"  alignment         no sync event found in both streams ({al['of']} injected)")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
