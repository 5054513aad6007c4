"""A trained ACT policy as an action source of the recording session (entry point ``miccheck.policies: act``).

``recorders`` records a rollout (``miccheck rollout RUN OUT``, on the arm or on a simulated rig) by asking
the entry-point group ``miccheck.policies`` for an action source; this module is the ACT one, so neither
``recorders`` nor ``miccheck_models`` imports the other. The protocol::

    load_action_source(run, *, n_action_steps=None, temporal_ensemble=None, mic=None, camera_map=None,
                       threads=None, device=None) -> PolicyActionSource | None   (None: not an ACT run)

    source.next_action(observation) -> float32 (joints,) or None    (None: hold, no fresh state or image yet)
    source.begin_episode(plan, index) / source.reset()               (each episode start; the session's hook)
    source.control_rate_hz, source.audio_rate, source.image_size, source.cameras, source.audio_s, source.task
    source.describe() -> dict                                        (JSON: what ran, for labels and results)
    source.calls, source.mean_step_ms                                (actions chosen, mean inference time)

``observation`` is :class:`recorders.sources.Observation` (duck-typed here): ``state``, ``frames`` (name ->
frame with ``.rgb``), ``audio(name, seconds)`` (newest samples, int16 (n, channels)) and ``elapsed_s``.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from .policy import ACTPolicy
from .runtime import ObservationEncoder


class PolicyActionSource:
    """``next_action(observation)`` from an ACTPolicy: camera frames + follower state + recent pin-mic audio.

    Fed exactly as training fed the policy (``ObservationEncoder``): the run's cameras resized to its image
    size, the joint state (with velocities when the run uses them), and the newest ``audio_window_s`` of
    microphone samples *of this episode*, zero-padded at the start (samples older than the episode start
    are cut off by ``elapsed_s``). ``camera_map`` maps the policy's camera names to the rig's (default:
    same names, or the rig's only camera). Policy and encoder are reset by :meth:`begin_episode` (the
    session calls it before each episode), and also whenever ``elapsed_s`` goes back (a session without
    episode hooks).
    """

    def __init__(self, policy: ACTPolicy, *, camera_map: dict | None = None, mic: str | None = None,
                 run: str | Path | None = None):
        self.policy = policy
        self.encoder = ObservationEncoder(policy)
        self.camera_map = dict(camera_map or {})
        self.mic = mic
        self.run = None if run is None else str(run)
        config = policy.config
        self.control_rate_hz = float(config.control_rate_hz)
        self.audio_rate = int(self.encoder.sample_rate) if self.encoder.use_audio else None
        self.image_size = tuple(self.encoder.image_size)
        self.cameras = tuple(self.encoder.cameras)
        self.audio_s = self.encoder.n_samples / self.encoder.sample_rate if self.encoder.use_audio else 0.0
        self.task = f"rollout:{'vision+audio' if config.use_audio else 'vision'}"
        self._last_elapsed = None
        self.calls = 0
        self._seconds = 0.0

    @property
    def mean_step_ms(self) -> float:
        return round(1000 * self._seconds / self.calls, 3) if self.calls else 0.0

    def describe(self) -> dict:
        c = self.policy.config
        return {"policy": "act", "run": self.run, "device": str(self.policy.device), "use_audio": bool(c.use_audio), "cameras": list(self.cameras),
                "image_size": list(self.image_size), "control_rate_hz": self.control_rate_hz,
                "audio_rate": self.audio_rate, "audio_window_s": c.audio_window_s,
                "n_action_steps": c.n_action_steps, "temporal_ensemble_coeff": c.temporal_ensemble_coeff}

    def reset(self) -> None:
        """Start of an episode: forget queued actions and the previous state."""
        self.policy.reset()
        self.encoder.reset()
        self._last_elapsed = None

    def begin_episode(self, plan=None, index: int = 0) -> None:
        """The recording session's episode hook (``recorders.sources.EpisodeHooks``): :meth:`reset`."""
        self.reset()

    def _episode_audio(self, observation) -> np.ndarray:
        audio = np.asarray(observation.audio(self.mic, self.audio_s))
        if audio.ndim == 1:
            audio = audio[:, None]
        since_start = int(round(max(observation.elapsed_s, 0.0) * self.encoder.sample_rate))
        return audio[len(audio) - min(len(audio), since_start):]

    def next_action(self, observation) -> np.ndarray | None:
        if observation.state is None:
            return None  # no fresh joint reading: hold rather than act on a stale state
        if self._last_elapsed is not None and observation.elapsed_s < self._last_elapsed:
            self.reset()
        images = {}
        for cam in self.cameras:
            frame = observation.frames.get(self.camera_map.get(cam, cam))
            if frame is None and len(observation.frames) == 1:
                frame = next(iter(observation.frames.values()))
            if frame is None or frame.rgb is None:
                return None  # no image yet
            images[cam] = frame.rgb
        self._last_elapsed = observation.elapsed_s
        t0 = time.perf_counter()
        if not self.policy.needs_observation() and not self.encoder.state_velocity:
            # the rest of the last chunk: nothing to encode (with state velocities the encoder must see
            # every step's state)
            action = self.policy.select_action(None)
        else:
            audio = self._episode_audio(observation) if self.encoder.use_audio else None
            action = self.policy.select_action(self.encoder.encode(images, observation.state, audio))
        self._seconds += time.perf_counter() - t0
        self.calls += 1
        return action


def load_action_source(run, *, n_action_steps: int | None = None, temporal_ensemble: float | None = None,
                       mic: str | None = None, camera_map: dict | None = None,
                       threads: int | None = None, device: str | None = None,
                       precision: str = "float32") -> PolicyActionSource | None:
    """The ``miccheck.policies`` entry point ``act``: a :class:`PolicyActionSource` for the ACT run folder
    ``run``, or None when ``run`` is a folder but not an ACT run (another policy's). ``MicCheckError`` for
    a missing folder or a damaged ACT run.

    ``n_action_steps``: actions executed from each chunk before predicting again (default: the run's);
    ``temporal_ensemble``: ACT temporal ensembling with this coefficient instead (one action per chunk);
    ``mic``: the rig's microphone to listen to (default: its first); ``camera_map``: policy camera -> rig
    camera; ``threads``: torch threads for inference (the recorder's threads share the cores); ``device``:
    where the policy runs (None: cuda when present, else cpu; ``MicCheckError`` naming ``--device`` for cuda
    without a GPU); ``precision``: ``ACT.set_inference_precision`` (``MicCheckError`` naming ``--precision``
    where the device has no fast bfloat16).
    """
    from ..device import resolve_device
    from ..run_folder import ACT, kind_of, read_json

    folder = Path(run)
    if folder.is_dir() and (not (folder / "config.json").is_file() or kind_of(read_json(folder / "config.json")) != ACT):
        return None
    if threads is not None:
        import torch

        torch.set_num_threads(max(1, int(threads)))
    policy = ACTPolicy.load(folder, device=resolve_device(device))
    try:
        policy.model.set_inference_precision(precision)
    except ValueError as exc:
        from miccheck_data.errors import MicCheckError

        raise MicCheckError(None, "--precision", str(exc)) from None
    if temporal_ensemble is not None:
        policy.config = dataclasses.replace(policy.config, temporal_ensemble_coeff=float(temporal_ensemble),
                                            n_action_steps=1)
    elif n_action_steps is not None:
        policy.config = dataclasses.replace(policy.config, n_action_steps=int(n_action_steps))
    policy.reset()
    return PolicyActionSource(policy, camera_map=camera_map, mic=mic, run=folder)
