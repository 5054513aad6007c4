"""What the trainers spend between steps: each trainer's rate next to its model-only rate, in one run.

    python benchmarks/bench_train_overhead.py [--act-steps 300] [--act-episodes 4] [--melcnn-epochs 20]
        [--takes-per-class 12] [--repeats 3] [--only act|melcnn] [--device cpu]

Three trainings, each measured against its model-only loop per repeat, alternating, in this process:

* ``act``: ``train_act`` on the sound-sorting preset (``--act-steps`` steps, the in-memory frame cache,
  motion oversampling, logging, checkpoints, progress bar) against the model-only loop: the same model,
  optimiser, gradient clipping and lr schedule on batches drawn and normalised beforehand and held in
  memory, without loader, logging or checkpoints. Demos: ``--act-episodes`` scripted sound-sorting
  episodes (seed 0).
* ``melcnn default``: ``train_melcnn`` with the default recipe (waveform augmentation and a log-Mel per
  batch, validation per epoch, early stopping) against the model-only loop on the same training windows
  as float waveforms in memory (the model's log-Mel front end per batch, as ``MelCNN.forward``: the
  reference of the target), and beside it the model on cached log-Mel features (``ratio_features``:
  what the per-batch front end costs on top).
* ``melcnn paper``: the paper recipe (cached features, no augmentation) against the model on the cached
  features.

Mel-CNN data: ``miccheck synth materials --takes-per-class N --seed 0``. Rates: ACT steps/s, Mel-CNN
training windows/s (``train_result.json`` / ``metrics.json`` of the trainer). The ratio is trainer /
model-only per repeat (target >= 0.90), by elapsed time and by this process's CPU time (steadier
when other processes share the cores; run with ``OMP_WAIT_POLICY=PASSIVE`` then, so that waiting
threads do not spin and count as work). Beside them, from inside each trainer run: ``model_step_share``
(forward to optimiser step) and, for the Mel-CNN, ``in_model_share`` (that plus the log-Mel of each
batch: everything the model-only loop does), the share of the trainer's own time spent where the
model-only loop spends all of its; measured in one loop, it does not move with the machine's speed
between two runs, which on this VM swings the rates' ratio by +-0.1 from one repeat to the next. Writes ``benchmarks/results/train_overhead.json`` (command,
seeds, commit, date, machine, load average before/after). Other work on the cores moves both rates:
read the ratios, and the load average.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from miccheck_data.openmp import set_openmp_wait_policy  # noqa: E402

set_openmp_wait_policy(None)  # as `miccheck train act`: torch's threads own the cores

from benchmarks.provenance import stamp, write_result  # noqa: E402


def act_model_only(dataset, tc, steps: int) -> float:
    """Steps/s of ACT's forward, backward, clipping and AdamW step alone, on pre-drawn normalised batches."""
    import torch

    from miccheck_data.views import InMemoryFrames
    from miccheck_models.act.frontend import policy_frames
    from miccheck_models.act.model import ACT, make_optimizer
    from miccheck_models.act.normalize import ACTNormalizer
    from miccheck_models.act.train import build_config, lr_factor, resolve_device

    tc = tc.resolved()
    device = resolve_device(tc.device)
    if device.type == "cpu":
        torch.set_num_threads(os.cpu_count() or 1)  # as train_act with the frames cached
    config = build_config(dataset, tc)
    view = policy_frames(dataset, config)
    normalizer = ACTNormalizer(config, view.stats()).to(device)
    frames = InMemoryFrames(view, num_workers=tc.num_workers, progress=False)
    gen = torch.Generator().manual_seed(tc.seed)
    batches = [normalizer({k: v.to(device) for k, v in b.items()})
               for b, _ in zip(frames.batches(tc.batch_size, generator=gen), range(min(steps, 32)))]
    torch.manual_seed(tc.seed)
    model = ACT(config).to(device)
    opt = make_optimizer(model, config)
    base = [g["lr"] for g in opt.param_groups]
    model.train()
    t0, c0 = time.perf_counter(), time.process_time()
    for step in range(steps):
        loss, _ = model.compute_loss(batches[step % len(batches)])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip_norm)
        for g, b in zip(opt.param_groups, base):
            g["lr"] = b * lr_factor(step, config, tc.steps)
        opt.step()
    _sync(device)
    return steps / (time.perf_counter() - t0), steps / (time.process_time() - c0)


def act_trainer(dataset, out: Path, tc) -> float:
    from miccheck_models.act.train import train_act

    r = train_act(dataset, out, tc, progress=True)
    return r["steps_per_s"], r["steps"] / r["cpu_seconds"], {"model_step_share": r["model_seconds"] / r["seconds"]}


def melcnn_model_only(dataset, tc, model_overrides: dict, waveforms: bool = False) -> float:
    """Training windows/s of the Mel-CNN's forward, loss, backward and Adam step alone, on the training
    windows' cached log-Mel features (batches gathered beforehand), as many epochs as ``tc.epochs``.
    ``waveforms``: the model from float waveforms instead (its log-Mel front end per batch, as
    ``MelCNN.forward``): what the model costs when each batch is a new waveform (augmentation)."""
    import torch

    from miccheck_data import Dataset
    from miccheck_data.features import mono_float
    from miccheck_models.melcnn.model import MelCNN
    from miccheck_models.melcnn.train import (_soft_cross_entropy, compute_features, load_waveforms, make_view,
                                               model_config_for, resolve_device)

    device = resolve_device(tc.device)
    ds = Dataset.open(dataset)
    cfg = model_config_for(ds, label_key=tc.label_key, **model_overrides)
    view = make_view(ds, cfg, clip=tc.clip)
    cfg.class_names = list(view.classes)
    k = len(cfg.class_names)
    split = view.split(tc.split, dataset=ds, **tc.split_kwargs())
    torch.manual_seed(tc.seed)
    model = MelCNN(cfg).to(device)
    x, y = compute_features(model, view, split.train, num_workers=tc.num_workers)
    model.frontend.norm.fit([x])
    x, y = x.to(device), y.to(device)
    gen = torch.Generator().manual_seed(tc.seed)
    epoch = [i for i in torch.randperm(len(x), generator=gen).split(tc.batch_size) if len(i) > 1]
    if waveforms:
        waves = mono_float(load_waveforms(view, split.train, num_workers=tc.num_workers)[0]).to(device)
        batches = [(waves[i], torch.nn.functional.one_hot(y[i], k).float()) for i in epoch]
    else:
        batches = [(x[i], torch.nn.functional.one_hot(y[i], k).float()) for i in epoch]
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    model.train()
    windows = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(tc.epochs):
        for feats, target in batches:
            if waveforms:
                with torch.no_grad():
                    feats = model.frontend.logmel_of(feats)
            loss = _soft_cross_entropy(model.classify_features(model.frontend.norm(feats)), target, None)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            windows += len(feats)
    _sync(device)
    return windows / (time.perf_counter() - t0), windows / (time.process_time() - c0)


def melcnn_trainer(dataset, out: Path, tc, model_overrides: dict) -> float:
    from miccheck_models.melcnn.train import model_config_for, train_melcnn

    cfg = model_config_for(dataset, label_key=tc.label_key, **model_overrides)
    m = train_melcnn(dataset, out, train_cfg=tc, model_cfg=cfg, progress=True)
    return (m["train_windows_per_s"], m["train_windows_per_s"] * m["train_seconds"] / m["train_cpu_seconds"],
            {"model_step_share": m["model_seconds"] / m["train_seconds"],  # from log-Mel: forward to Adam step
             # what the model-only loop does (the log-Mel of each batch too): its share of the trainer's own time,
             # measured in one loop, so free of the drift between two runs that moves the rates' ratio
             "in_model_share": (m["model_seconds"] + m.get("frontend_seconds", 0.0)) / m["train_seconds"],
             "validation_share": m["validation_seconds"] / m["train_seconds"]})


def _sync(device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def summary(rows: list[dict], unit: str, reference: str) -> dict:
    """Each rate per repeat (``rows``: {"trainer": (wall, cpu, shares), <model-only name>: (wall, cpu), ...}; wall:
    per second of elapsed time, cpu: per CPU second of this process) and trainer / each model-only rate
    per repeat with median, min and max; ``reference``: the model-only rate the target is on."""
    out = {"unit": unit, "reference": reference}
    for name in rows[0]:
        out[name] = [round(r[name][0], 2) for r in rows]
        out[name + "_per_cpu_s"] = [round(r[name][1], 2) for r in rows]
    for key in rows[0]["trainer"][2]:  # shares of the trainer's own time (its timers)
        out["trainer_" + key] = [round(r["trainer"][2][key], 3) for r in rows]
    for name in rows[0]:
        if name == "trainer":
            continue
        for clock, i in (("", 0), ("_cpu", 1)):
            ratios = [r["trainer"][i] / r[name][i] for r in rows]
            key = "ratio" + ("" if name == reference else "_" + name.removeprefix("model_only_")) + clock
            out[key] = [round(q, 3) for q in ratios]
            out[key + "_median"] = round(statistics.median(ratios), 3)
            out[key + "_min"], out[key + "_max"] = round(min(ratios), 3), round(max(ratios), 3)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--act-steps", type=int, default=300)
    ap.add_argument("--act-episodes", type=int, default=4)
    ap.add_argument("--melcnn-epochs", type=int, default=20)
    ap.add_argument("--takes-per-class", type=int, default=12)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--only", choices=("act", "melcnn"))
    ap.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present, else cpu)")
    ap.add_argument("--data", type=Path, default=ROOT / "runs" / "train_overhead", help="where the data sets are made")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)

    from miccheck_data import Dataset
    from miccheck_data.cli import main as miccheck
    from miccheck_models.act.train import ACTTrainConfig, resolve_device
    from miccheck_models.melcnn.recipes import recipe

    device = str(resolve_device(args.device))
    demos, materials = args.data / f"demos{args.act_episodes}", args.data / f"materials{args.takes_per_class}"
    if args.only != "melcnn" and not Dataset.is_dataset(demos):
        from recorders.sim.sound_sorting import write_demonstrations

        write_demonstrations(demos, episodes=args.act_episodes, seed=0)
    if args.only != "act" and not Dataset.is_dataset(materials):
        miccheck(["synth", "materials", str(materials), "--seed", "0", "--takes-per-class", str(args.takes_per_class)])

    load_before = os.getloadavg()
    print(f"load average before: {load_before}; device {device}", flush=True)
    # name -> (unit, the model-only rates to measure (the first is the target's reference), trainer)
    runs = {}
    if args.only != "melcnn":
        act_tc = ACTTrainConfig.from_preset("sound-sorting", steps=args.act_steps, device=device)
        runs["act sound-sorting"] = ("steps/s", {"model_only": lambda: act_model_only(demos, act_tc, args.act_steps)},
                                     lambda out: act_trainer(demos, out, act_tc))
    if args.only != "act":
        for name in ("default", "paper"):
            tc, o = recipe(name, train={"epochs": args.melcnn_epochs, "device": device})
            only = {"model_only": lambda tc=tc, o=o: melcnn_model_only(materials, tc, o, waveforms=tc.augment)}
            if tc.augment:  # also against the model on cached features: what the per-batch log-Mel costs
                only["model_only_features"] = lambda tc=tc, o=o: melcnn_model_only(materials, tc, o)
            runs[f"melcnn {name}"] = ("windows/s", only, lambda out, tc=tc, o=o: melcnn_trainer(materials, out, tc, o))
    figures = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, (unit, model_only, trainer) in runs.items():
            rows = []
            for r in range(args.repeats):
                row = {key: fn() for key, fn in model_only.items()}
                row["trainer"] = trainer(Path(tmp) / f"{name.replace(' ', '_')}_{r}")
                rows.append(row)
                print(f"{name:<18s} repeat {r}: " + ", ".join(f"{k} {v[0]:.2f} ({v[1]:.2f}/cpu-s)" for k, v in row.items())
                      + f" {unit}; trainer / model-only {row['trainer'][0] / row['model_only'][0]:.3f} "
                        f"(per CPU second {row['trainer'][1] / row['model_only'][1]:.3f}; load {os.getloadavg()[0]:.2f})"
                      + "".join(f"; {k} {v:.1%}" for k, v in row["trainer"][2].items()),
                      flush=True)
            figures[name] = summary(rows, unit, "model_only")
    load_after = os.getloadavg()
    print()
    for name, f in figures.items():
        print(f"{name:<18s} trainer / model-only {f['ratio_median']:.3f} (min {f['ratio_min']:.3f}, "
              f"max {f['ratio_max']:.3f}, {args.repeats} repeats); per CPU second {f['ratio_cpu_median']:.3f} "
              f"({f['ratio_cpu_min']:.3f}-{f['ratio_cpu_max']:.3f}); target >= 0.90")
    print(f"load average after: {load_after}")
    result = {
        "name": "train_overhead", "kind": "train_overhead",
        **stamp("benchmarks/bench_train_overhead.py", argv, load_before),
        # the command as run, with the OpenMP wait policy it ran under
        "command": " ".join([*([f"OMP_WAIT_POLICY={os.environ['OMP_WAIT_POLICY']}"] if "OMP_WAIT_POLICY" in os.environ else []),
                             "python", "benchmarks/bench_train_overhead.py", *(argv if argv is not None else sys.argv[1:])]),
        "seeds": {"act_demos": 0, "materials": 0, "training": 0}, "device": device,
        "act": {"preset": "sound-sorting", "episodes": args.act_episodes, "steps": args.act_steps},
        "melcnn": {"takes_per_class": args.takes_per_class, "epochs": args.melcnn_epochs},
        "load_average_after": load_after,  # when the measurements ended, before the summary was printed
        "target_ratio": 0.9, "figures": figures,
    }
    write_result(args.results, "train_overhead.json", result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
