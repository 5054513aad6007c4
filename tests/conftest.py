"""Shared test helpers: small synthetic episodes written through the real EpisodeWriter."""
from __future__ import annotations

import numpy as np
import pytest

from miccheck_data import AudioSpec, CameraSpec, Dataset, EpisodeWriter, RobotSpec

from _ci_standins import pytest_runtest_makereport  # noqa: F401  (under CI a stand-in test that skips fails)

T0 = 5_000_000_000  # an arbitrary host monotonic start time (ns)
JOINTS = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")


def write_episode(path_or_writer, *, seconds=1.0, sample_rate=48_000, block=480, fps=30.0, control_hz=50.0,
                  size=(48, 64), encoding="jpeg", seed=0, labels=None, writer_kwargs=None):
    """Write a synthetic episode (noise audio, noisy frames, ramp joints) and return what was written."""
    rng = np.random.default_rng(seed)
    h, w = size
    kwargs = dict(labels=labels or {"object": "glass_cup", "interaction": "tap", "condition": ""},
                  task="test", control_rate_hz=control_hz,
                  audio={"pin_mic": AudioSpec(sample_rate, 1, {"name": "test"})},
                  cameras={"front": CameraSpec(w, h, fps, encoding=encoding)},
                  robot=RobotSpec(joint_names=JOINTS))
    kwargs.update(writer_kwargs or {})
    wr = path_or_writer(**kwargs) if callable(path_or_writer) else EpisodeWriter(path_or_writer, **kwargs)
    written = {"pcm": [], "block_times": [], "frames": [], "frame_times": [], "state": [], "action": [], "robot_times": []}
    n_blocks = int(round(seconds * sample_rate / block))
    next_frame, next_ctrl = T0, T0
    with wr:
        for b in range(n_blocks):
            t = T0 + (b * block * 1_000_000_000) // sample_rate
            pcm = rng.integers(-2000, 2000, size=(block, 1)).astype(np.int16)
            wr.append_audio("pin_mic", pcm, t)
            written["pcm"].append(pcm)
            written["block_times"].append(t)
            while next_frame <= t:
                img = rng.integers(0, 255, size=(h, w, 3)).astype(np.uint8)
                wr.append_frame("front", img, next_frame)
                written["frames"].append(img)
                written["frame_times"].append(next_frame)
                next_frame += int(1e9 / fps)
            while next_ctrl <= t:
                k = len(written["state"])
                s = np.linspace(0, 1, len(JOINTS), dtype=np.float32) + k
                a = s + 0.5
                wr.append_robot(next_ctrl, s, a)
                written["state"].append(s)
                written["action"].append(a)
                written["robot_times"].append(next_ctrl)
                next_ctrl += int(1e9 / control_hz)
        wr.add_event(T0 + 1000, "contact_on", force_n=1.5)
        wr.add_event(T0 + 2000, "note", text="hello")
    written["pcm"] = np.concatenate(written["pcm"])
    written["path"] = wr.path
    return written


@pytest.fixture
def episode_path(tmp_path):
    p = tmp_path / "ep.h5"
    write_episode(p)
    return p


@pytest.fixture
def small_dataset(tmp_path):
    ds = Dataset.create(tmp_path / "ds", name="small")
    objects = ["glass_cup", "plush_toy", "glass_cup"]
    for i, obj in enumerate(objects):
        write_episode(ds.new_episode, seed=i, labels={"object": obj, "interaction": "tap", "condition": ""})
    return Dataset.open(tmp_path / "ds")


def pty_available() -> tuple[bool, str]:
    """Whether a pseudo-terminal (the Feetech simulator's bus) can be opened here, and why not."""
    import os

    try:
        master, slave = os.openpty()
    except OSError as exc:
        return False, f"cannot open a pseudo-terminal for the simulated servo bus ({exc})"
    os.close(master)
    os.close(slave)
    return True, ""


@pytest.fixture
def pty_bus():
    """Skip (a failure under CI, see ``_ci_standins``) when no pseudo-terminal can be opened."""
    ok, reason = pty_available()
    if not ok:
        pytest.skip(reason)


@pytest.fixture
def sound_sorting_rig():
    """The simulated sound-sorting rig behind ``miccheck rollout --sim sound-sorting`` / ``eval act``
    (``recorders.sim.sound_sorting.rig``). Yields the rig function in use."""
    from recorders.sim.tasks import task

    yield task("sound-sorting").rig().run_rollouts
