"""Does a trained ACT listen where its paired demonstrations part? An offline probe on the training pairs.

    python benchmarks/probe_act_listening.py RUN DATA [--before 40] [--every 5] [--threshold 1.0] [--name NAME]

DATA holds paired-scene demonstrations (``miccheck synth TASK --paired-scenes``): episodes 2j and 2j+1 show one
scene under the two conditions, identical to the camera and in the joints until the informative contact, after
which the expert's actions part. For each pair, the parting frame is the first control step at which the two
demonstrations' actions differ by more than ``--threshold`` (deg or gripper %); the probe takes every
``--every``-th frame of the ``--before`` frames before it, in both episodes, and predicts the action chunk
(eval mode, latent zero) three ways:

* **own audio**: the frame as recorded;
* **partner's audio**: the same frame with the other condition's audio at the same step (images and state
  are the pair's own, and equal);
* **posterior latent**: own audio, with the latent the VAE encoder gives the true chunk (what training
  sees), instead of zero.

For each it counts how often the prediction's last 10 actions are nearer (mean |difference|, normalised
units) to the episode's own chunk than to its partner's. A policy that listens: near 1 with its own audio,
near 0 with the partner's. Near 0.5 both ways: the audio does not decide. A posterior figure far above the
own-audio one: the latent, not the audio, carries the condition. Wilson 95% intervals over the frames
(which are correlated within a pair: read them as a lower bound on the uncertainty).
Writes ``benchmarks/results/probe_listening_<NAME>.json`` (NAME: the run folder's name by default).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.provenance import stamp, write_result  # noqa: E402


def parting_frame(a: np.ndarray, b: np.ndarray, threshold: float) -> int | None:
    """First step at which actions ``a`` and ``b`` (T, D) differ by more than ``threshold`` in any joint."""
    n = min(len(a), len(b))
    far = np.abs(a[:n] - b[:n]).max(axis=1) > threshold
    return int(np.argmax(far)) if far.any() else None


def main(argv=None) -> int:
    import torch

    from miccheck_data.rollouts import wilson
    from miccheck_models.act.frontend import policy_frames
    from miccheck_models.act.policy import ACTPolicy, normalize_batch

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path)
    ap.add_argument("data", type=Path)
    ap.add_argument("--before", type=int, default=40, help="frames before the parting frame probed")
    ap.add_argument("--every", type=int, default=5)
    ap.add_argument("--threshold", type=float, default=1.0, help="deg or gripper %% at which the pair's actions part")
    ap.add_argument("--name", help="results name (default: the run folder's name)")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()

    policy = ACTPolicy.load(args.run)
    model, stats = policy.model, policy.stats
    if not policy.config.use_audio:
        raise SystemExit(f"miccheck: error: {args.run}: config.json: use_audio: the policy has no audio to probe")
    view = policy_frames(args.data, policy.config)
    where = {(int(e), int(f)): i for i, (e, f) in enumerate(zip(view.episode_index, view.frame_index))}

    def batch(e: int, frames: list[int]) -> dict:
        samples = [view[where[(e, f)]] for f in frames]
        return normalize_batch({k: torch.stack([s[k] for s in samples]) for k, v in samples[0].items()
                                if torch.is_tensor(v)}, stats)

    def nearer_own(pred, own, other) -> list[bool]:
        d_own = (pred - own)[:, -10:].abs().mean((1, 2))
        d_other = (pred - other)[:, -10:].abs().mean((1, 2))
        return (d_own < d_other).tolist()

    def with_posterior(b):  # the latent the VAE encoder gives b's true chunk, through the plain forward
        model.train()
        for m in model.modules():
            if isinstance(m, torch.nn.Dropout | torch.nn.BatchNorm2d | torch.nn.BatchNorm1d):
                m.eval()
        try:
            _, mu, _ = model.encode_latent(b)
            model.encode_latent, plain = (lambda _b: (mu, None, None)), model.encode_latent
            try:
                return model.plain_forward(b)[0]
            finally:
                model.encode_latent = plain
        finally:
            model.eval()

    counts = {"own_audio": [], "partner_audio": [], "posterior_latent": []}
    pairs = skipped = 0
    n_ep = len(view.episodes)
    for a in range(0, n_ep - 1, 2):
        d = parting_frame(view._robot[a][2], view._robot[a + 1][2], args.threshold)
        frames = list(range(max(0, d - args.before), d, args.every)) if d else []
        frames = [f for f in frames if (a, f) in where and (a + 1, f) in where]
        if not frames:
            skipped += 1
            continue
        pairs += 1
        for x, y in ((a, a + 1), (a + 1, a)):
            bx, by = batch(x, frames), batch(y, frames)
            with torch.no_grad():
                counts["own_audio"] += nearer_own(model(bx)[0], bx["action"], by["action"])
                swapped = {**bx, "observation.audio": by["observation.audio"]}
                counts["partner_audio"] += nearer_own(model(swapped)[0], bx["action"], by["action"])
                counts["posterior_latent"] += nearer_own(with_posterior(bx), bx["action"], by["action"])
    figures = {}
    for k, v in counts.items():
        lo, hi = wilson(sum(v), len(v))
        figures[k] = {"nearer_own": int(sum(v)), "frames": len(v), "rate": round(sum(v) / max(1, len(v)), 3),
                      "ci95": [round(lo, 3), round(hi, 3)]}
        print(f"{k}: prediction nearer the episode's own chunk than its partner's in {sum(v)}/{len(v)} "
              f"({figures[k]['rate']:.2f} [{lo:.2f}, {hi:.2f}])")
    print(f"{pairs} pairs probed, {skipped} without a parting frame")
    name = args.name or args.run.name
    write_result(args.results, f"probe_listening_{name}.json", {
        "name": f"probe_listening_{name}", "kind": "probe_listening", **stamp("benchmarks/probe_act_listening.py", argv, load_before),
        "run": str(args.run), "data": str(args.data), "before": args.before, "every": args.every,
        "threshold": args.threshold, "pairs": pairs, "pairs_without_parting": skipped, "probes": figures})
    return 0


if __name__ == "__main__":
    sys.exit(main())
