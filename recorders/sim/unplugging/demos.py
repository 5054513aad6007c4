"""Expert demonstrations of the unplugging task written into a MicCheck dataset (``miccheck synth unplugging``)."""
from __future__ import annotations

from pathlib import Path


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
    from ..plans import write_demonstrations_with
    from .rig import record_demonstrations

    return write_demonstrations_with(record_demonstrations, dataset_root, name=name, episodes=episodes, seed=seed,
                                     image_size=image_size, **rig_kwargs)
