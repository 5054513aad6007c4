"""When does a trained ACT's prediction follow the audio, on its own closed-loop rollouts? An offline probe.

    python benchmarks/probe_rollout_listening.py RUN ROLLOUTS [--joint 0] [--before 60] [--after 60] [--every 10]
        [--moved 5.0] [--name NAME]

ROLLOUTS: recorded rollouts of RUN (``miccheck eval act RUN --sim TASK``: ``RUN/eval_.../rollouts``) with two
conditions per scene (episode j and j + n/2 share scene j). The policy is deterministic and both conditions
of a scene look the same, so each pair's rollouts are identical until their audio differs and the policy's
actions part (the parting step). At every ``--every``-th step from ``--before`` steps before the parting to
``--after`` after it, the probe predicts each episode's chunk twice, with its own audio and with its partner's
at the same step (images and state its own), and compares ``--joint`` (default 0, shoulder pan: which bin) at
the chunk's end. A pair "moved" at a step when swapping the audio moved that joint by more than ``--moved``
(deg). Listening shows as pairs moved around the parting; where the count falls back to zero the audio window
no longer holds what told the conditions apart. Writes ``benchmarks/results/probe_rollouts_<NAME>.json``
(NAME: the run folder's name by default).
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


def main(argv=None) -> int:
    import torch

    from miccheck_models.act.frontend import policy_frames
    from miccheck_models.act.policy import ACTPolicy, normalize_batch

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path)
    ap.add_argument("rollouts", type=Path)
    ap.add_argument("--joint", type=int, default=0)
    ap.add_argument("--before", type=int, default=60)
    ap.add_argument("--after", type=int, default=60)
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--moved", type=float, default=5.0, help="deg (or %%) the joint must move to count")
    ap.add_argument("--name")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()

    policy = ACTPolicy.load(args.run)
    if not policy.config.use_audio:
        raise SystemExit(f"miccheck: error: {args.run}: config.json: use_audio: the policy has no audio to probe")
    view = policy_frames(args.rollouts, policy.config)
    where = {(int(e), int(f)): i for i, (e, f) in enumerate(zip(view.episode_index, view.frame_index))}
    half = len(view.episodes) // 2

    def chunk_end(e: int, f: int, audio_of: tuple[int, int]) -> float:
        s = view[where[(e, f)]]
        b = {k: v[None] for k, v in s.items() if torch.is_tensor(v)}
        b["observation.audio"] = view[where[audio_of]]["observation.audio"][None]
        with torch.no_grad():
            a = policy.model(normalize_batch(b, policy.stats))[0][0]
        return float(policy.normalizer.unnormalize("action", a)[-1, args.joint])

    offsets = list(range(-args.before, args.after + 1, args.every))
    moved = {o: [] for o in offsets}
    pairs = 0
    for a in range(half):
        b = a + half
        ra, rb = view._robot[a][2], view._robot[b][2]
        n = min(len(ra), len(rb))
        far = np.abs(ra[:n] - rb[:n]).max(axis=1) > 1e-6
        if not far.any():
            continue
        part, pairs = int(np.argmax(far)), pairs + 1
        for o in offsets:
            f = part + o
            if f < 0 or any((e, f) not in where for e in (a, b)):
                continue
            for x, y in ((a, b), (b, a)):
                moved[o].append(abs(chunk_end(x, f, (x, f)) - chunk_end(x, f, (y, f))) > args.moved)
    rows = {str(o): {"moved": int(sum(v)), "probed": len(v)} for o, v in moved.items()}
    print(f"{pairs} pairs parted; swapping the audio moved joint {args.joint} at the chunk's end by > {args.moved:g}:")
    for o, r in rows.items():
        print(f"  {int(o):+4d} steps from the parting: {r['moved']}/{r['probed']}")
    name = args.name or args.run.name
    write_result(args.results, f"probe_rollouts_{name}.json", {
        "name": f"probe_rollouts_{name}", "kind": "probe_rollouts",
        **stamp("benchmarks/probe_rollout_listening.py", argv, load_before),
        "run": str(args.run), "rollouts": str(args.rollouts), "joint": args.joint, "moved_threshold": args.moved,
        "pairs_parted": pairs, "probes": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
