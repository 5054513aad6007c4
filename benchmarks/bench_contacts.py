"""Automatic contact annotation against the material simulator's true contact events, per interaction.

    python benchmarks/bench_contacts.py [--seeds 0 1 2] [--tune-seeds 0] [--takes-per-class 8]
                                        [--melcnn-epochs 0]

For each seed, through the commands a user runs (each its own process):

    miccheck synth materials DATA --seed S --takes-per-class K
    miccheck annotate contacts DATA

then compares, per episode, the automatic contact events (data ``source="auto"``) with the recorded
ones (the simulator's ground truth): onsets matched one-to-one within 20 ms (precision, recall, F1,
pooled over the takes of an interaction) and the interval IoU over the take's samples (mean over
takes). 95% intervals: percentile bootstrap over takes (2000 resamples). Blank takes (the arm moves in
the air: motor noise only) report the share of takes with any automatic contact and the seconds of
it. The detector was tuned on seed 0 (``--tune-seeds``); the other seeds are the report.

``--melcnn-epochs N`` also trains the Mel-CNN twice on the first report seed's set, through
``miccheck train melcnn`` with the same split and seed: once on windows labelled from the true events
(a copy without the automatic ones) and once from the automatic events (a copy without the true
ones), and scores both runs with ``miccheck eval melcnn`` on the true-labelled copy (same test
episodes); it also counts the 1 s windows whose label the automatic events change. Writes ``benchmarks/results/contacts_materials_seeds<...>_takes<K>.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.provenance import MICCHECK, run, stamp, write_result  # noqa: E402
from miccheck_data.annotate import is_auto_contact  # noqa: E402
from miccheck_data.contact_scores import score_take  # noqa: E402
from miccheck_data.contacts import DETECTOR_VERSION, ContactParams  # noqa: E402
from miccheck_data.dataset import Dataset  # noqa: E402
from miccheck_data.events_rewrite import replace_events  # noqa: E402

TOL_S = 0.02


def _intervals(events, audio) -> list[tuple[int, int]]:
    """contact_on/off events (in time order) -> sample intervals of ``audio``."""
    out, on = [], None
    for e in sorted(events, key=lambda e: e.time_ns):
        if e.kind == "contact_on" and on is None:
            on = e.time_ns
        elif e.kind == "contact_off" and on is not None:
            out.append((on, e.time_ns))
            on = None
    if on is not None:
        out.append((on, int(audio.time_of(audio.n_samples - 1)) + 1))
    return [(int(audio.index_at(a)), int(audio.index_at(b))) for a, b in out]


def score_dataset(root: Path) -> list[dict]:
    """One row per episode: interaction, object, and ``score_take`` of auto against recorded events."""
    rows = []
    for ep in Dataset.open(root):
        with ep:
            a = ep.audio()
            evs = [e for e in ep.events() if e.kind in ("contact_on", "contact_off")]
            true = _intervals([e for e in evs if not is_auto_contact(e)], a)
            det = _intervals([e for e in evs if is_auto_contact(e)], a)
            s = score_take(true, det, a.n_samples, int(round(TOL_S * a.sample_rate)))
            rows.append({**s, "interaction": ep.labels["interaction"], "object": ep.labels["object"],
                         "sample_rate": a.sample_rate})
    return rows


def _f1(rows) -> tuple[float, float, float]:
    t = sum(r["true"] for r in rows)
    d = sum(r["detected"] for r in rows)
    m = sum(r["matched"] for r in rows)
    p = m / d if d else 0.0
    rc = m / t if t else 0.0
    return p, rc, (2 * p * rc / (p + rc) if p + rc else 0.0)


def _boot(rows, stat, n=2000, seed=0) -> list[float]:
    rng = np.random.default_rng(seed)
    vals = [stat([rows[i] for i in rng.integers(0, len(rows), len(rows))]) for _ in range(n)]
    return [round(float(np.percentile(vals, 2.5)), 3), round(float(np.percentile(vals, 97.5)), 3)]


def summarise(rows: list[dict]) -> dict:
    """Per interaction: onset precision / recall / F1 and mean IoU with bootstrap 95% intervals, and blank
    takes' false contacts."""
    out = {}
    for inter in sorted({r["interaction"] for r in rows}):
        obj = [r for r in rows if r["interaction"] == inter and r["object"] != "blank"]
        blank = [r for r in rows if r["interaction"] == inter and r["object"] == "blank"]
        if not obj:
            continue
        p, rc, f1 = _f1(obj)
        iou = float(np.mean([r["iou"] for r in obj]))
        out[inter] = {
            "takes": len(obj), "true_onsets": sum(r["true"] for r in obj),
            "detected_onsets": sum(r["detected"] for r in obj), "matched_onsets": sum(r["matched"] for r in obj),
            "onset_precision": round(p, 3), "onset_recall": round(rc, 3), "onset_f1": round(f1, 3),
            "onset_f1_ci95": _boot(obj, lambda s: _f1(s)[2]),
            "iou": round(iou, 3), "iou_ci95": _boot(obj, lambda s: float(np.mean([r["iou"] for r in s]))),
            "blank_takes": len(blank),
            "blank_takes_with_contact": sum(r["detected"] > 0 for r in blank),
            "blank_contact_s": round(sum(r["detected_samples"] / r["sample_rate"] for r in blank), 3),
        }
    return out


def _strip_copy(src: Path, dst: Path, *, drop_auto: bool) -> None:
    """A copy of dataset ``src`` keeping only the true (``drop_auto``) or only the automatic contact events."""
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    ds = Dataset.open(dst)
    for e in ds.entries:
        keep = (lambda ev: not is_auto_contact(ev)) if drop_auto else \
            (lambda ev: ev.kind not in ("contact_on", "contact_off") or is_auto_contact(ev))
        replace_events(ds.episode_path(e), keep=keep)
    ds.refresh_entries()


def melcnn_auto_vs_true(data: Path, work: Path, epochs: int, log: list[dict]) -> dict:
    true_ds, auto_ds = work / "labels_true", work / "labels_auto"
    _strip_copy(data, true_ds, drop_auto=True)
    _strip_copy(data, auto_ds, drop_auto=False)
    out = {}
    for name, ds in (("true_events", true_ds), ("auto_events", auto_ds)):
        run_dir = work / f"melcnn_{name}"
        if run_dir.exists():
            shutil.rmtree(run_dir)
        run([*MICCHECK, "train", "melcnn", "--dataset", str(ds), "--out", str(run_dir), "--epochs", str(epochs),
             "--seed", "0", "--workers", "0"], log)
        ev = run_dir / "eval_on_true"
        run([*MICCHECK, "eval", "melcnn", str(run_dir), "--dataset", str(true_ds), "--out", str(ev)], log)
        m = json.loads((ev / "metrics.json").read_text())
        out[name] = {"shipped": m["shipped"], "eval_on_true_labels": {
            k: {f: v[f] for f in ("accuracy", "accuracy_ci95", "balanced_accuracy", "correct", "n")}
            for k, v in m["models"].items()}}
    out["window_labels"] = window_agreement(true_ds, auto_ds)
    return out


def window_agreement(true_ds: Path, auto_ds: Path) -> dict:
    """How many 1 s ``AudioWindows`` labels (the Mel-CNN's windows) the automatic events change."""
    from miccheck_data.views.audio_windows import AudioWindows

    t, a = AudioWindows(true_ds), AudioWindows(auto_ds)
    nt, na = [t.classes[y] for y in t.labels], [a.classes[y] for y in a.labels]
    return {"windows": len(nt), "differ": sum(x != y for x, y in zip(nt, na)),
            "blank_true": nt.count("blank"), "blank_auto": na.count("blank")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--tune-seeds", type=int, nargs="*", default=[0], help="seeds the detector was tuned on")
    ap.add_argument("--takes-per-class", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--melcnn-epochs", type=int, default=0, help="0: skip the Mel-CNN comparison")
    ap.add_argument("--reuse-data", action="store_true",
                    help="keep sets synthesised by an earlier run in --work (same seeds and sizes); annotate again")
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_contacts")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)

    load_before = os.getloadavg()
    log: list[dict] = []
    per_seed, annotate_s = {}, {}
    for s in args.seeds:
        data = args.work / f"materials_seed{s}"
        if not (args.reuse_data and (data / "manifest.json").exists()):
            if data.exists():
                shutil.rmtree(data)
            run([*MICCHECK, "synth", "materials", str(data), "--seed", str(s), "--takes-per-class",
                 str(args.takes_per_class), "--seconds", str(args.seconds)], log)
        t0 = time.perf_counter()
        run([*MICCHECK, "annotate", "contacts", str(data)], log)
        annotate_s[str(s)] = round(time.perf_counter() - t0, 1)
        per_seed[s] = score_dataset(data)
    report_seeds = [s for s in args.seeds if s not in args.tune_seeds]
    tune_seeds = [s for s in args.seeds if s in args.tune_seeds]
    result = {
        "kind": "contacts",
        "seeds": args.seeds, "tune_seeds": tune_seeds, "report_seeds": report_seeds,
        "takes_per_class": args.takes_per_class, "seconds": args.seconds, "onset_tolerance_s": TOL_S,
        "detector_version": DETECTOR_VERSION, "params": ContactParams().to_json(),
        "targets": {"onset_f1": {"tap": 0.9, "knock": 0.9}, "iou": {"slow_press": 0.8, "drag": 0.8}},
        "tune": summarise([r for s in tune_seeds for r in per_seed[s]]) if tune_seeds else {},
        "report": summarise([r for s in report_seeds for r in per_seed[s]]) if report_seeds else {},
        "annotate_seconds": annotate_s,
    }
    filename = f"contacts_materials_seeds{'-'.join(map(str, args.seeds))}_takes{args.takes_per_class}.json"

    def write() -> Path:
        result.update(**stamp("benchmarks/bench_contacts.py", argv, load_before), commands=log)
        return write_result(args.results, filename, result)

    out = write()  # the annotation scores stand even if the Mel-CNN part fails
    if args.melcnn_epochs and report_seeds:
        result["melcnn"] = {"dataset_seed": report_seeds[0], "epochs": args.melcnn_epochs,
                            **melcnn_auto_vs_true(args.work / f"materials_seed{report_seeds[0]}", args.work,
                                                  args.melcnn_epochs, log)}
        write()
    for part in ("tune", "report"):
        for inter, r in result[part].items():
            print(f"{part:6s} {inter:10s} onset P {r['onset_precision']:.3f} R {r['onset_recall']:.3f} "
                  f"F1 {r['onset_f1']:.3f} {r['onset_f1_ci95']}  IoU {r['iou']:.3f} {r['iou_ci95']}  "
                  f"blank with contact {r['blank_takes_with_contact']}/{r['blank_takes']}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
