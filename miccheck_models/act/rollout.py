"""Run a trained ACT policy on the follower arm at the control rate and record the rollout.

The recording session of ``recorders`` takes its actions from a *source*; this
module provides one backed by a policy, so ``recorders`` never imports models.
The same code drives the real arm and the simulated stand-ins (``--sim``).
"""
from __future__ import annotations

import numpy as np

from .policy import ACTPolicy
from .runtime import ObservationEncoder


class PolicyActionSource:
    """``next_action(observation)`` from an ACTPolicy: camera frames + follower state + recent pin-mic audio.

    ``camera_map`` maps the policy's camera names to the rig's (default: same names, or the rig's only
    camera). The policy's action queue is reset whenever a new episode starts.
    """

    def __init__(self, policy: ACTPolicy, *, camera_map: dict | None = None, mic: str | None = None):
        self.policy = policy
        self.encoder = ObservationEncoder(policy)
        self.camera_map = dict(camera_map or {})
        self.mic = mic
        self._last_elapsed = None
        self.calls = 0

    def next_action(self, observation) -> np.ndarray | None:
        if observation.state is None:
            return None  # no fresh joint reading: hold rather than act on a stale state
        if self._last_elapsed is None or observation.elapsed_s < self._last_elapsed:
            self.policy.reset()
            self.encoder.reset()
        self._last_elapsed = observation.elapsed_s
        images = {}
        for cam in self.encoder.cameras:
            src = self.camera_map.get(cam, cam)
            frame = observation.frames.get(src)
            if frame is None and len(observation.frames) == 1:
                frame = next(iter(observation.frames.values()))
            if frame is None or frame.rgb is None:
                return None  # no image yet
            images[cam] = frame.rgb
        audio = None
        if self.encoder.use_audio:
            audio = observation.audio(self.mic, self.encoder.n_samples / self.encoder.sample_rate)
        self.calls += 1
        return self.policy.select_action(self.encoder.encode(images, observation.state, audio))


def cmd_rollout(args) -> int:
    """``miccheck rollout RUN OUT``: record policy rollouts (``--sim`` for the stand-ins)."""
    import sys

    from miccheck_data import Dataset

    from recorders.session import EpisodePlan

    import torch

    # The recorder's own threads (cameras, audio, writer) share the cores: spinning OpenMP threads would stall them.
    torch.set_num_threads(max(1, args.threads))
    policy = ACTPolicy.load(args.run)
    if args.temporal_ensemble is not None:
        import dataclasses

        policy.config = dataclasses.replace(policy.config, temporal_ensemble_coeff=args.temporal_ensemble,
                                            n_action_steps=1)
        policy.reset()
    source = PolicyActionSource(policy, mic=args.mic_name)
    ds = Dataset.create(args.out, exist_ok=True)
    if args.sim:
        from recorders.standins import SimulatedRig

        rig = SimulatedRig(audio=args.sim_audio, seed=args.seed)
        robot_type = "so101_sim"
    else:
        from recorders.devices import HardwareRig, hardware_config_from, load_config

        if not args.config:
            print("miccheck: error: rollout: give --config FILE.json (the rig of `miccheck record --config`) or --sim",
                  file=sys.stderr)
            return 2
        rig = HardwareRig(hardware_config_from(load_config(args.config)))
        robot_type = "so101"
    try:
        rig.start()
        rig.action_source = source  # the policy drives the follower instead of the leader arm
        session = rig.session(ds, rate_hz=args.rate or policy.config.control_rate_hz, task=f"rollout:{policy.config.use_audio and 'vision+audio' or 'vision'}",
                              robot_type=robot_type, status=not args.quiet)
        labels = {"policy": str(args.run), "object": "", "interaction": "rollout", "condition": args.condition}
        with session:
            results = session.record([EpisodePlan(seconds=args.seconds, labels=labels) for _ in range(args.episodes)],
                                     reset_seconds=args.reset_seconds)
    finally:
        rig.close()
    saved = [r for r in results if r.saved]
    print(f"recorded {len(saved)} rollout(s) into {args.out}; the policy chose {source.calls} actions", file=sys.stderr)
    return 0 if len(saved) == args.episodes else 1
