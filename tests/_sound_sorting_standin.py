"""A stand-in for ``recorders.sim.sound_sorting.rig.run_sound_sorting`` while that rig is not in this tree.

It steps ``SoundSortingSim`` exactly as the old closed-loop harness did (scene i of either condition from
seed ``(seed, i)``; an image rendered at every control step; the microphone's samples in order), asks the
action source for each action with an ``Observation``-shaped object, and writes every rollout as a real
episode (labels ``condition``, ``scene``; the sim's events; an ``outcome`` event; ``success``). Not the
recording session: it tests what stands around the rig (policy source, dispatcher, table, JSON, pictures).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

try:  # after issue 14's move the simulator lives in recorders/sim
    from miccheck_data.sim.sound_sorting import JOINT_NAMES, SoundSortingSim
except ImportError:  # pragma: no cover
    SoundSortingSim = None


@dataclass
class _Frame:
    rgb: np.ndarray


class _Obs:
    def __init__(self, time_ns, state, frames, mic, elapsed_s):
        self.time_ns, self.state, self.frames, self._mic, self.elapsed_s = time_ns, state, frames, mic, elapsed_s

    def audio(self, name=None, seconds=1.0):
        return self._mic(seconds)


def run_sound_sorting(dataset, action_source, *, episodes_per_condition=10, seed=1000,
                      conditions=("has_screw", "no_screw"), max_seconds=15.0, status=False, task=None,
                      image_size=(96, 128), control_rate_hz=50.0, audio_rate=48_000):
    """The real rig's signature (``**rig_kwargs``: ``control_rate_hz``, ``audio_rate`` here)."""
    from miccheck_data import AudioSpec, CameraSpec, RobotSpec

    max_steps = int(round(max_seconds * control_rate_hz))
    for cond in conditions:
        for i in range(int(episodes_per_condition)):
            sim = SoundSortingSim((seed, i), cond == "has_screw", image_size=image_size,
                                  control_rate_hz=control_rate_hz, audio_rate=audio_rate)
            obs = sim.reset()
            action_source.begin_episode(None, i)  # the session's episode hook
            h, w = image_size
            labels = {"task": "sound_sorting", "object": "cap", "interaction": "shake", "condition": cond, "scene": str(i)}
            with dataset.new_episode(task=task or "sound_sorting", labels=labels,
                                     control_rate_hz=control_rate_hz, robot_type="so101_sim",
                                     audio={"pin_mic": AudioSpec(sample_rate=audio_rate, channels=1)},
                                     cameras={"front": CameraSpec(width=w, height=h, fps=control_rate_hz)},
                                     robot=RobotSpec(joint_names=JOINT_NAMES)) as wr:
                pcm = [np.zeros((0, 1), np.int16)]

                def mic(seconds):
                    return np.concatenate(pcm)[-int(round(seconds * audio_rate)):]
                for _ in range(max_steps):
                    wr.append_frame("front", obs["image"], int(obs["time_ns"]))
                    o = _Obs(int(obs["time_ns"]), obs["state"], {"front": _Frame(obs["image"])}, mic,
                             (int(obs["time_ns"]) - sim.t0_ns) / 1e9)
                    action = action_source.next_action(o)
                    action = obs["state"] if action is None else np.asarray(action, np.float32)
                    wr.append_robot(int(obs["time_ns"]), obs["state"], action)
                    obs = sim.step(np.asarray(action, np.float64))
                    wr.append_audio("pin_mic", obs["audio"], int(obs["audio_time_ns"]))
                    pcm.append(obs["audio"])
                    for ev in sim.pop_events():
                        wr.add_event(ev["time_ns"], ev["kind"], **ev["data"])
                    if sim.done():
                        break
                wr.add_event(int(obs["time_ns"]), "outcome", outcome=sim.outcome() or "none")
                wr.success = sim.success()
