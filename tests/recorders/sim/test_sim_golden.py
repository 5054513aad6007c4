"""Golden outputs of both simulators for fixed seeds: moving or refactoring them must not change a bit.

Trained policies are re-measured on the sound-sorting simulator, so its states, audio, images and events
must stay bit-identical; the material synthesis feeds the Mel-CNN benchmark and is held to the same
standard. The digests below were recorded when the sound-sorting world got its condition-independent
sounds and range of screws, and both mic chains their high-pass (issue 15). They depend on floating point results of numpy and on
OpenCV's drawing and JPEG encoder, so they hold for the library versions named in ``RECORDED_WITH``;
with other versions the test is skipped (re-record the digests from a known-good commit then, never from the code under test).
The ``jaws_closed`` events (where the jaws closed, for the rollout table's grasp-miss distances) came later
and are left out of the digests (``ADDED_EVENTS``): adding an observation of the world must not move it.
"""
from __future__ import annotations

import hashlib
import json

import cv2
import numpy as np
import pytest

from recorders.sim.materials import synthesize_take, write_materials_dataset
from recorders.sim.sound_sorting import (
    HOME_POSE,
    ScriptedExpert,
    SoundSortingSim,
    forward_kinematics,
    inverse_kinematics,
    write_demonstrations,
)
from recorders.sim.sound_sorting.rig import ExpertSource, SoundSortingRig, rollout_plans

RECORDED_WITH = {"numpy": "2.4", "cv2": "5.1"}
ADDED_EVENTS = ("jaws_closed",)  # recorded since the digests were: left out of them

GOLDEN = {
    "sim_has_screw": "7774b4799a8c5576fbaa572d2940780265ed399cdf0e42d102e9844c4c756efe",
    "sim_no_screw": "a33fa5bbc7f0118d153949f76efa90e8f557dcf3bd2f87c3c09cb46b91334b36",
    "kinematics": "b74401135d7349925761097f2694cd8d231a9d8f3d64da7f57cd54a3623ffe89",
    "demonstrations": "2e7373516a974143dcf4e7900a3083904b1d776b37ed8c69a8937a0b518c2042",
    "rollout": "d00549e3e07d0cbe51e270084ed00e0eed48f1f0fac7486eaf2c43ecb2d80b3d",
    "materials": "74e044e2f1809cd78dbc0ce81d6ddd100db9c40867dfdf4629d145984f4edb19",
    "materials_dataset": "307b34fc6ae7053e92ee128a11a0e9492ff22d5dfb807746d4b0ec19b4a874e8",
}


def _versions_match() -> bool:
    got = {"numpy": np.__version__, "cv2": cv2.__version__}
    return all(got[k].split(".")[:2] == v.split(".") for k, v in RECORDED_WITH.items())


pytestmark = pytest.mark.skipif(not _versions_match(), reason=f"golden digests recorded with {RECORDED_WITH}")


class _Digest:
    """SHA-256 over arrays (dtype, shape, bytes) and JSON-able values, in the order they are fed."""

    def __init__(self):
        self._h = hashlib.sha256()

    def array(self, a) -> None:
        a = np.ascontiguousarray(a)
        self._h.update(f"{a.dtype.str}{a.shape}".encode())
        self._h.update(a.tobytes())

    def value(self, v) -> None:
        self._h.update(json.dumps(v, sort_keys=True, default=repr).encode())

    def hexdigest(self) -> str:
        return self._h.hexdigest()


def _sim_digest(has_screw: bool) -> str:
    """One scripted episode, every observation, a render between steps and the privileged state."""
    d = _Digest()
    sim = SoundSortingSim((11, 3), has_screw)
    obs = sim.reset()
    expert = ScriptedExpert(sim, np.random.default_rng([11, 3, 1]))
    d.array(obs["image"])
    d.value([expert.n_steps, sim.time_at_step(7), sim.samples_before_step(7), sim.sample_time_ns(12345)])
    while not expert.done:
        action = expert(obs)
        d.array(action)
        d.value(expert.pop_events())
        render = sim.k % 5 == 0
        obs = sim.step(action, render=render)
        d.array(obs["state"])
        d.array(obs["audio"])
        d.value([int(obs["time_ns"]), int(obs["audio_time_ns"]), obs["audio_start_sample"], obs["step"]])
        if render:
            d.array(obs["image"])
        if sim.k % 23 == 0:
            d.array(sim.render_at(int(obs["time_ns"]) - 7_000_000))
        d.value([e for e in sim.pop_events() if e["kind"] not in ADDED_EVENTS])
        d.value([sim.cap_state, sim.grasp_count, sim.n_impacts])
        d.array(sim.cap)
    d.value([sim.outcome(), sim.success(), sim.done(), sim.correct_bin, sim.k])
    d.array(sim.cap_position)
    d.array(sim.tool_position)
    d.array(sim.render())
    return d.hexdigest()


def test_sound_sorting_sim_is_unchanged():
    assert _sim_digest(True) == GOLDEN["sim_has_screw"]
    assert _sim_digest(False) == GOLDEN["sim_no_screw"]


def _kinematics_digest() -> str:
    d = _Digest()
    for q in (HOME_POSE, HOME_POSE + [10, -20, 15, 5, 30, 40], np.array([-40.0, 30, 60, 70, -90, 100])):
        for key, value in sorted(forward_kinematics(q).items()):
            d.value(key)
            d.array(value)
    for xyz, pitch, roll in (([0.19, 0.02, 0.011], 180.0, 10.0), ([0.12, 0.165, 0.09], 160.0, -12.0)):
        d.array(inverse_kinematics(xyz, pitch_deg=pitch, roll_deg=roll, gripper=55.0))
    return d.hexdigest()


def _demonstrations_digest(root) -> str:
    from miccheck_data import Dataset

    summary = write_demonstrations(root, episodes=2, seed=5)
    d = _Digest()
    d.value([{k: v for k, v in e.items() if k != "episode_id"} for e in summary["episodes"]])
    d.value(summary["success_rate"])
    ds = Dataset.open(root)
    for ep in ds:
        d.value([ep.labels, ep.success, ep.task, ep.control_rate_hz])
        mic, cam, robot = ep.audio("pin_mic"), ep.camera("front"), ep.robot
        d.array(mic.read())
        d.array(mic.blocks)
        d.array(cam.time_ns)
        for i in range(len(cam)):
            d.value(hashlib.sha256(cam.frame_bytes(i)).hexdigest())
        d.array(robot.time_ns)
        d.array(robot.state())
        d.array(robot.action())
        d.value([[e.time_ns, e.kind, e.data] for e in ep.events() if e.kind not in ADDED_EVENTS])
    return d.hexdigest()


def _rollout_digest(root) -> str:
    """The listening expert's recorded rollouts, one scene per condition (rig, session, writer)."""
    from miccheck_data import Dataset

    rig = SoundSortingRig(seed=77)
    ds = Dataset.create(root)
    with rig.session(ds, ExpertSource(rig, decision="audio"), status=False) as s:
        results = s.record(rollout_plans(episodes_per_condition=1, seed=77), reset_seconds=0)
    d = _Digest()
    for r in results:
        ep = ds.reader(r.episode_id)
        d.value([r.labels, r.success, r.end_reason])
        d.array(ep.audio("pin_mic").read())
        cam = ep.camera("front")
        d.array(cam.time_ns)
        for i in range(0, len(cam), 10):
            d.value(hashlib.sha256(cam.frame_bytes(i)).hexdigest())
        d.array(ep.robot.state())
        d.array(ep.robot.action())
        d.value([[e.kind, e.data] for e in ep.events() if e.kind not in ("episode_start", "episode_end", "episode_summary", *ADDED_EVENTS)])
    return d.hexdigest()


def _materials_digest() -> str:
    d = _Digest()
    pairs = [("glass_cup", "knock"), ("wooden_table", "tap"), ("leather_case", "drag"),
             ("plush_toy", "drag"), ("human_skin", "slow_press"), ("notebook", "drag"),
             ("steel_tumbler", "drag"), ("blank", "slow_press")]
    for i, (material, interaction) in enumerate(pairs):
        take = synthesize_take(material, interaction, np.random.default_rng([4, i]), duration_s=1.5)
        d.value([take.material, take.interaction, take.sample_rate, take.contact_intervals, take.params])
        d.array(take.pcm)
    return d.hexdigest()


def _materials_dataset_digest(root) -> str:
    ds = write_materials_dataset(root, seed=6, takes_per_class=1, duration_s=1.0, workers=1, progress=False)
    d = _Digest()
    for ep in ds:
        d.value([ep.labels, ep.task, str(ep.attrs.get("notes", ""))])
        d.array(ep.audio("pin_mic").read())
        d.array(ep.audio("pin_mic").blocks)
        d.value([[e.time_ns, e.kind, e.data] for e in ep.events()])
    return d.hexdigest()


def test_kinematics_are_unchanged():
    assert _kinematics_digest() == GOLDEN["kinematics"]


def test_write_demonstrations_is_unchanged(tmp_path):
    assert _demonstrations_digest(tmp_path / "ds") == GOLDEN["demonstrations"]


def test_recorded_rollout_of_the_listening_expert_is_unchanged(tmp_path):
    assert _rollout_digest(tmp_path / "ro") == GOLDEN["rollout"]


def test_material_synthesis_is_unchanged():
    assert _materials_digest() == GOLDEN["materials"]


def test_materials_dataset_is_unchanged(tmp_path):
    assert _materials_dataset_digest(tmp_path / "m") == GOLDEN["materials_dataset"]
