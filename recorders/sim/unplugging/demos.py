"""Expert demonstrations of the unplugging task written into a MicCheck dataset (``miccheck synth unplugging``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def write_demonstrations(dataset_root: str | Path, *, episodes: int = 20, seed: int = 0,
                         image_size: tuple[int, int] = (96, 128), name: str = "unplugging", **rig_kwargs) -> dict:
    """Record ``episodes`` demonstrations of the listening expert into a dataset (created or appended to).

    Episode i is tight when i is even (the paper's protocol: 20 demonstrations, 10 per condition), scene
    ``(seed, i)``. They are recorded through the simulated rig and the recording session
    (``rig.record_demonstrations``), so ``miccheck synth unplugging`` and ``miccheck record --sim
    unplugging`` write the same episodes: ``audio/pin_mic`` (int16, 48 kHz, 1024-sample blocks),
    ``cameras/front`` (30 fps), ``robot`` (50 Hz state and action, deg and gripper %) and the events
    (grasp, pull_start, release, pull_stop, lift_start, gave_up, yank, sim_outcome ...).

    Returns a summary: ``root``, ``episodes`` (episode_id, condition, success, outcome, duration_s) and
    ``success_rate``.
    """
    from miccheck_data import Dataset

    from .rig import record_demonstrations

    root = Path(dataset_root)
    ds = Dataset.open(root) if Dataset.is_dataset(root) else Dataset.create(root, name=name)
    results = record_demonstrations(ds, episodes=episodes, seed=seed, image_size=image_size, **rig_kwargs)
    summary = [{"episode_id": r.episode_id, "condition": r.labels["condition"], "success": bool(r.success),
                "outcome": r.labels.get("outcome"), "duration_s": round(r.duration_s, 3)} for r in results if r.saved]
    return {"root": str(root), "episodes": summary,
            "success_rate": float(np.mean([e["success"] for e in summary])) if summary else float("nan")}
