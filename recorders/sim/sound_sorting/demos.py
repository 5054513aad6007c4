"""Expert demonstrations of the sound-sorting task written into a MicCheck dataset."""
from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

from ..pin_mic import CAPTURE_BLOCK, SAMPLE_RATE, STREAM, CaptureBlocks
from .env import SoundSortingSim
from .expert import ScriptedExpert
from .world import JOINT_NAMES, LABELS_BASE


def write_demonstrations(dataset_root: str | Path, *, episodes: int = 20, seed: int = 0,
                         image_size: tuple[int, int] = (96, 128), camera_fps: float = 30.0,
                         control_rate_hz: float = 50.0, audio_rate: int = SAMPLE_RATE, audio_block: int = CAPTURE_BLOCK,
                         name: str = "sound-sorting", camera: str = "front", mic: str = STREAM,
                         log_impacts: bool = True, paired: bool = False) -> dict:
    """Record ``episodes`` expert demonstrations into a MicCheck dataset (created or appended to).

    Episode i has a screw when i is even (half each, as in the paper: 20 demos,
    10 per condition) and its own scene from seed ``(seed, i)``. With ``paired``
    episodes 2j and 2j+1 share scene ``(seed, j)`` and the expert's variation:
    each scene is demonstrated once with and once without the screw, so nothing
    but the sound (and what the expert does after listening) tells the two apart,
    and a policy cannot learn the bin from what a scene looks like. Streams, each at
    its own rate on the simulated monotonic clock:

    * ``audio/<mic>``: int16 mono at ``audio_rate`` Hz, in capture blocks of
      ``audio_block`` samples (host time of each block's first sample);
    * ``cameras/<camera>``: frames at ``camera_fps`` rendered at their own times
      (joints interpolated between control steps), JPEG;
    * ``robot``: state before and action of every control step (deg, gripper %);
    * events: grasp, release, shake_start, shake_end, decision, cap_landed and
      one ``rattle_impact`` per screw impact (``log_impacts``).

    Returns a summary: ``episodes`` (list of dicts: episode_id, condition,
    success, steps, duration_s, impacts), ``success_rate`` and ``root``.
    """
    from miccheck_data import AudioSpec, CameraSpec, Dataset, RobotSpec

    root = Path(dataset_root)
    ds = Dataset.open(root) if Dataset.is_dataset(root) else Dataset.create(root, name=name)
    h, w = int(image_size[0]), int(image_size[1])
    frame_ns = Fraction(10 ** 9) / Fraction(float(camera_fps))
    summary = []
    for i in range(int(episodes)):
        has_screw = i % 2 == 0
        condition = "has_screw" if has_screw else "no_screw"
        scene = i // 2 if paired else i
        sim = SoundSortingSim((seed, scene), has_screw, image_size=image_size,
                              control_rate_hz=control_rate_hz, audio_rate=audio_rate)
        obs = sim.reset()
        # The expert's own stream: the same variation whichever the condition.
        expert = ScriptedExpert(sim, np.random.default_rng([seed, scene, 1]))
        labels = {**LABELS_BASE, "condition": condition}
        with ds.new_episode(task="sound_sorting", labels=labels, control_rate_hz=control_rate_hz,
                            robot_type="so101_sim",
                            audio={mic: AudioSpec(sample_rate=audio_rate, channels=1)},
                            cameras={camera: CameraSpec(width=w, height=h, fps=float(camera_fps))},
                            robot=RobotSpec(joint_names=JOINT_NAMES, state_units="deg", action_units="deg"),
                            notes="simulated; gripper joint in percent (0 closed, 100 open)") as wr:
            cam_t0 = int(obs["time_ns"])

            def frame_time(j: int) -> int:  # the camera's own clock, exact
                return cam_t0 + (j * frame_ns.numerator) // frame_ns.denominator
            wr.append_frame(camera, obs["image"], frame_time(0))  # frame 0 at the episode start
            cam_j = 1
            blocks = CaptureBlocks(audio_rate, sim.sample_time_ns(0), audio_block)
            n_impacts = 0
            while not expert.done:
                action = expert(obs)
                wr.append_robot(int(obs["time_ns"]), obs["state"], action)
                for kind, data in expert.pop_events():
                    wr.add_event(int(obs["time_ns"]), kind, **data)
                obs = sim.step(action, render=False)
                t_now = int(obs["time_ns"])
                for ev in sim.pop_events():
                    if ev["kind"] == "rattle_impact":
                        n_impacts += 1
                        if not log_impacts:
                            continue
                    wr.add_event(ev["time_ns"], ev["kind"], **ev["data"])
                # Camera frames whose exposure time fell within this control step.
                while frame_time(cam_j) <= t_now:
                    wr.append_frame(camera, sim.render_at(frame_time(cam_j)), frame_time(cam_j))
                    cam_j += 1
                # Audio arrives in the driver's fixed blocks, not in control steps.
                for t_ns, block in blocks.push(obs["audio"]):
                    wr.append_audio(mic, block, t_ns)
            for t_ns, block in blocks.flush():
                wr.append_audio(mic, block, t_ns)
            wr.success = sim.success()
            episode_id = wr.episode_id
        summary.append({"episode_id": episode_id, "condition": condition, "success": sim.success(),
                        "outcome": sim.outcome(), "steps": sim.k, "duration_s": sim.k / control_rate_hz,
                        "impacts": n_impacts})
    return {"root": str(root), "episodes": summary,
            "success_rate": float(np.mean([e["success"] for e in summary])) if summary else float("nan")}
