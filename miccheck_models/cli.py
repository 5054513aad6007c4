"""Model subcommands of ``miccheck``: train, eval, classify, demo (``rollout`` is the recorders'; it finds
the policy through the ``miccheck.policies`` entry points)."""
from __future__ import annotations

import time
from pathlib import Path

from miccheck_data.cli_types import finite, fraction, int_list, non_negative, positive

DEVICE_HELP = "where the model runs: cpu, cuda or cuda:N (default: cuda when present, else cpu)"


def cmd_train_melcnn(args) -> int:
    from .melcnn.recipes import recipe
    from .melcnn.report import train_lines
    from .device import resolve_device
    from .melcnn.train import model_config_for, train_melcnn, training_dtype

    training_dtype(args.precision or "float32", resolve_device(args.device))  # a bad --device/--precision first
    # Flags left out (None) take the recipe's value; --no-augment / --no-balance only ever turn off.
    tc, model_overrides = recipe(args.recipe, train=dict(
        epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed, split=args.split,
        val_fraction=args.val_fraction, test_fraction=args.test_fraction, group_by=args.group_by,
        hold_out=args.hold_out, label_key=args.label_key, clip=args.clip, num_workers=args.workers,
        train_split=args.train_split, test_split=args.test_split, augment=False if args.no_augment else None,
        balance=False if args.no_balance else None, patience=args.patience, device=args.device,
        precision=args.precision),
        model=dict(freq_bands=args.freq_bands, pool=args.pool, dropout=args.dropout))
    if tc.patience == 0:
        tc.patience = None  # --patience 0: never stop early
    model_cfg = model_config_for(args.dataset, label_key=args.label_key,
                                 channels=args.channels, kernel_size=args.kernel_size, **model_overrides)
    m = train_melcnn(args.dataset, args.out, train_cfg=tc, model_cfg=model_cfg, resume=args.resume)
    print("\n".join(train_lines(m)))
    print(f"confusion matrix (test, shipped model): {Path(args.out) / 'confusion.png'}; "
          f"metrics: {Path(args.out) / 'metrics.json'}")
    return 0


def cmd_eval_melcnn(args) -> int:
    from .melcnn.report import eval_lines
    from .melcnn.train import evaluate_melcnn

    m = evaluate_melcnn(args.run, args.dataset, split=args.split, all_windows=args.all, out=args.out,
                        hold_out=args.hold_out, group_by=args.group_by, device=args.device)
    print("\n".join(eval_lines(m)))
    for c, r in m["per_class_recall"].items():
        print(f"  {c:>16s} recall {r:.3f}")
    return 0


def train_config_from_args(args):
    """The ``ACTTrainConfig`` of parsed ``train act`` arguments: every flag left out (None) is the preset's."""
    from .act.train import ACTTrainConfig

    return ACTTrainConfig.from_preset(
        args.preset, steps=args.steps, batch_size=args.batch_size, chunk_size=args.chunk_size,
        audio_window_s=args.audio_window, audio_tokens=args.audio_tokens, oversample_motion=args.oversample_motion,
        n_action_steps=args.n_action_steps, image_shift_px=args.image_shift, use_audio=not args.no_audio, camera=args.camera,
        num_workers=args.workers, device=args.device, seed=args.seed)


def cmd_train_act(args, *, quiet: bool = False) -> int:
    from .act.train import train_act

    r = train_act(args.dataset, args.out, train_config_from_args(args), resume=args.resume)
    if not quiet:
        print(f"trained {r['steps']} steps in {r['seconds']} s ({r['steps_per_s']} steps/s), final loss {r['final_loss']:.4f}")
        print(f"policy: {args.out}; loss curves: {Path(args.out) / 'loss.png'}")
    return 0


def cmd_eval_act(args) -> int:
    """``miccheck eval act RUN [--sim TASK]``: record the rollouts (``miccheck rollout``), print the table."""
    from miccheck_data.rollouts import format_table

    from .act.evaluate import evaluate_act_sim
    from .device import resolve_device

    resolve_device(args.device)  # a bad --device before any work
    s = evaluate_act_sim(args.run, episodes_per_condition=args.episodes, seed=args.seed, out=args.out,
                         save_frames=not args.no_video, n_action_steps=args.n_action_steps,
                         temporal_ensemble=args.temporal_ensemble, max_seconds=args.max_seconds,
                         swap_audio=args.swap_audio, task=args.sim, device=args.device,
                         precision=args.precision)
    print(format_table(s["table"]))
    from .act.evaluate import default_out_name, results_name

    out = Path(args.out or Path(args.run) / default_out_name(args.seed, args.swap_audio, args.sim))
    print(f"{s['n_action_steps']} actions per chunk; rollouts: {s['dataset']}; results: {out / results_name(args.sim)}")
    return 0


def cmd_classify(args) -> int:
    from .melcnn.train import classify_file

    for w in classify_file(args.run, args.file, hop_s=args.hop):
        tag = w["label"] if w["contact"] else f"{w['label']} (no contact)"
        print(f"{w['start_s']:8.2f} - {w['end_s']:8.2f} s  {tag:<24s} p={w['probability']:.3f}")
    return 0


def cmd_demo(args) -> int:
    from miccheck_data.cli import main as miccheck

    from .melcnn.train import TrainConfig, train_melcnn

    out = Path(args.out)
    data, run = out / "materials", out / "melcnn"
    t0 = time.perf_counter()
    if not (data / "manifest.json").exists():
        print(f"[1/2] synthesising the material benchmark into {data} ...")
        # `miccheck synth materials`, in this process: the simulators are recorders, which models never import.
        rc = miccheck(["synth", "materials", str(data), "--seed", str(args.seed),
                       "--takes-per-class", str(args.takes_per_class)])
        if rc:
            return rc
    else:
        print(f"[1/2] using the existing material benchmark in {data}")
    t1 = time.perf_counter()
    print(f"[2/2] training the Mel-CNN ({args.epochs} epochs, train:val:test grouped by episode, "
          "no augmentation: the default recipe augments for small sets) ...")
    from .melcnn.report import train_lines

    m = train_melcnn(data, run, train_cfg=TrainConfig(epochs=args.epochs, seed=args.seed, augment=False))
    t2 = time.perf_counter()
    print()
    print("\n".join(train_lines(m)))
    worst = sorted(m["per_class_recall"].items(), key=lambda kv: kv[1])[:3]
    print("lowest recall (test): " + ", ".join(f"{c} {r:.2f}" for c, r in worst))
    print(f"confusion matrix: {run / 'confusion.png'}")
    print(f"training curves:  {run / 'curves.png'}")
    print(f"metrics:          {run / 'metrics.json'}")
    print(f"time: synthesis {t1 - t0:.0f} s, training {t2 - t1:.0f} s")
    return 0


def add_train_act_arguments(a) -> None:
    """The arguments of ``miccheck train act`` (also the torchrun entry's, ``act/train.py``)."""
    from .act.presets import DEFAULT_PRESET, PRESETS

    a.add_argument("--dataset", required=True, type=Path)
    a.add_argument("--out", required=True, type=Path)
    a.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET,
                   help="; ".join(f"{p.name}: {p.describe()}" for p in PRESETS.values()) + f" (default: {DEFAULT_PRESET})")
    a.add_argument("--no-audio", action="store_true", help="the paper's ablation: audio tokens removed")
    a.add_argument("--camera", help="train on this camera only (default: every camera)")
    g = a.add_argument_group("preset overrides (default: the preset's value)")
    g.add_argument("--steps", type=positive(int))
    g.add_argument("--batch-size", type=positive(int))
    g.add_argument("--chunk-size", type=positive(int), help="actions per predicted chunk")
    g.add_argument("--audio-window", type=positive(float), help="seconds of audio per observation (paper: 0.2)")
    g.add_argument("--audio-tokens", type=positive(int),
                   help="split the audio window into this many time segments, one token each")
    g.add_argument("--oversample-motion", type=non_negative(float), metavar="K",
                   help="draw frames with weight 1 + K * (chunk acceleration / mean): fast, brief motions more often")
    g.add_argument("--n-action-steps", type=positive(int),
                   help="actions executed from each chunk before predicting again, saved with the policy")
    g.add_argument("--image-shift", type=non_negative(int), metavar="PX",
                   help="shift each training image by a random [-PX, PX] pixels on both axes (0: off)")
    a.add_argument("--workers", type=non_negative(int), default=2)
    a.add_argument("--device", help="cpu, cuda or cuda:N (default: cuda when present, else cpu; on cuda bfloat16 "
                                    "mixed precision; torchrun -m miccheck_models.act.train for several GPUs)")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--resume", action="store_true")


def train_act_parser():
    """A stand-alone parser with the arguments of ``miccheck train act``."""
    from miccheck_data.cli_errors import ArgumentParser

    p = ArgumentParser(prog="python -m miccheck_models.act.train",
                       description="Train ACT (the arguments of `miccheck train act`; use with torchrun for several processes)")
    add_train_act_arguments(p)
    return p


def add_split_arguments(p, default: str | None = "episode") -> None:
    """``--split``, ``--group-by`` and ``--hold-out`` (``miccheck_data.splits``)."""
    p.add_argument("--split", choices=("episode", "held-out", "manifest", "window"), default=default,
                   help="episode: whole episodes (or --group-by values) on one side, train:val:test (default); "
                        "held-out: --hold-out KEY=VALUE is the test side; manifest: the dataset's test split, "
                        "untouched, validation from its train split; window: the paper's window-level split "
                        "(overstates accuracy)" + ("" if default else " (default: the run's own split)"))
    p.add_argument("--group-by", metavar="KEY", help="keep whole values of this label on one side (e.g. speaker, take)")
    p.add_argument("--hold-out", metavar="KEY=VALUE", help="with --split held-out: the test side (e.g. interaction=drag)")


def register(sub) -> None:
    p = sub.add_parser("train", help="train a model from a dataset")
    ts = p.add_subparsers(dest="model", metavar="MODEL")
    ts.required = True
    m = ts.add_parser("melcnn", help="Mel-spectrogram CNN classifier")
    m.add_argument("--dataset", required=True, type=Path)
    m.add_argument("--out", required=True, type=Path)
    m.add_argument("--recipe", choices=("default", "paper"), default="default",
                   help="the settings every flag left out takes (miccheck_models/melcnn/recipes.py): default = the "
                        "shipped recipe; paper = 2000 epochs, no early stopping, no augmentation (cached log-Mel), "
                        "plain loss, global pooling (--freq-bands 1)")
    m.add_argument("--epochs", type=positive(int), help="at most (early stopping, --patience); default 200, paper 2000")
    m.add_argument("--batch-size", type=positive(int), help="default 32 (as the paper)")
    m.add_argument("--lr", type=positive(float), help="Adam learning rate; default 3e-4 (as the paper)")
    m.add_argument("--seed", type=int, default=0)
    add_split_arguments(m)
    m.add_argument("--val-fraction", type=fraction, default=0.2, help="validation share (of the rest, for held-out/manifest)")
    m.add_argument("--test-fraction", type=fraction, default=0.2, help="test share (episode and window splits)")
    m.add_argument("--train-split", default="train", help="manifest split to train (and validate) on")
    m.add_argument("--test-split", default="test", help="manifest split reported as test, untouched")
    m.add_argument("--label-key", default="object")
    m.add_argument("--clip", action="store_true", help="one window per episode (short clips)")
    m.add_argument("--no-augment", action="store_true",
                   help="no waveform augmentation (default: time shift, gain, added noise, mixing)")
    m.add_argument("--no-balance", action="store_true", help="plain loss (default: class-balanced)")
    m.add_argument("--patience", type=non_negative(int),
                   help="stop after this many epochs without a better validation balanced accuracy (0: never); "
                        "default 20, paper never")
    m.add_argument("--freq-bands", type=positive(int),
                   help="Mel bands the final average pooling keeps (1: global pooling); default 4, paper 1")
    m.add_argument("--pool", type=positive(int), help="max-pool size after blocks 1-2 (1: none); default 2")
    m.add_argument("--dropout", type=non_negative(float), help="dropout before the classifier; default 0.2")
    m.add_argument("--channels", type=int_list, default=(16, 32, 64), help="widths of the three Conv-BN-ReLU blocks")
    m.add_argument("--kernel-size", type=positive(int), default=3)
    m.add_argument("--workers", type=non_negative(int), default=2)
    m.add_argument("--device", help=DEVICE_HELP)
    m.add_argument("--precision", choices=("float32", "bfloat16"),
                   help="the training forward's precision: bfloat16 autocast (weights, loss and optimiser float32; "
                        "validation and test float32) where the device has fast bfloat16 (CPUs with AVX512-BF16 or "
                        "AMX); default float32")
    m.add_argument("--resume", action="store_true")
    m.set_defaults(func=cmd_train_melcnn)

    a = ts.add_parser("act", help="ACT policy (vision + audio + proprioception)",
                      description="Train ACT with a named preset; every flag left out is the preset's value.")
    add_train_act_arguments(a)
    a.set_defaults(func=cmd_train_act, omp_wait_policy=None)  # spinning OpenMP: training has the cores

    p = sub.add_parser("eval", help="evaluate a trained model")
    es = p.add_subparsers(dest="model", metavar="MODEL")
    es.required = True
    m = es.add_parser("melcnn")
    m.add_argument("run", type=Path)
    m.add_argument("--dataset", required=True, type=Path)
    add_split_arguments(m, default=None)
    m.add_argument("--all", action="store_true", help="every window of the dataset")
    m.add_argument("--out", type=Path)
    m.add_argument("--device", help=DEVICE_HELP)
    m.set_defaults(func=cmd_eval_melcnn)

    a = es.add_parser("act", help="closed loop in a simulated task's rig, recorded as rollouts",
                      description="Record --episodes rollouts per condition with `miccheck rollout RUN OUT/rollouts "
                                  "--sim TASK` and print their success table; writes OUT/eval_<task>.json "
                                  "(OUT default: RUN/eval_seed<SEED> for sound-sorting, RUN/eval_<TASK>_seed<SEED> else).")
    a.add_argument("run", type=Path)
    a.add_argument("--sim", default="sound-sorting", metavar="TASK",
                   help="the simulated task (a `miccheck rollout --sim` name; default sound-sorting)")
    a.add_argument("--episodes", type=positive(int), default=10, help="episodes per condition")
    a.add_argument("--seed", type=int, default=1000, help="scene i of either condition has seed (SEED, i)")
    a.add_argument("--out", type=Path, help="results folder (default: RUN/eval_seed<SEED>)")
    a.add_argument("--n-action-steps", type=positive(int), default=None,
                   help="actions executed from each chunk before predicting again (default: the run's, set by its preset)")
    a.add_argument("--temporal-ensemble", type=finite(float), default=None, metavar="COEFF",
                   help="ACT temporal ensembling (e.g. 0.01; below 0 the newest chunks weigh most): predict every "
                        "step and average (default: the run's)")
    a.add_argument("--max-seconds", type=positive(float), default=None,
                   help="episode length limit (default: the rig's, 15 s)")
    a.add_argument("--no-video", action="store_true", help="no frame strip and video of each condition's first rollout")
    a.add_argument("--swap-audio", action="store_true",
                   help="the swapped-audio control: each episode hears the same scene under the other condition "
                        "(OUT default: RUN/eval_seed<SEED>_swapped_audio); the table counts decisions that follow "
                        "the audio")
    a.add_argument("--device", help="where the policy runs: " + DEVICE_HELP.split(": ", 1)[1])
    a.add_argument("--precision", choices=("float32", "bfloat16"), default=None,
                   help="the policy's image backbone precision (miccheck rollout --precision; default float32)")
    a.set_defaults(func=cmd_eval_act)

    p = sub.add_parser("classify", help="label each window of an audio file with a trained Mel-CNN")
    p.add_argument("run", type=Path)
    p.add_argument("file", type=Path)
    p.add_argument("--hop", type=positive(float), default=None, help="hop between windows in seconds (default: window length)")
    p.set_defaults(func=cmd_classify)

    from .hub import register as register_hub

    register_hub(sub)

    p = sub.add_parser("demo", help="synthesise the material benchmark and train the Mel-CNN on it")
    p.add_argument("--out", type=Path, default=Path("runs/demo"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--takes-per-class", type=positive(int), default=40)
    p.add_argument("--epochs", type=positive(int), default=40)
    p.set_defaults(func=cmd_demo)
