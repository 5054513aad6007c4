"""Reading ACT run folders saved in format ``miccheck-act-policy/1`` (before ACT owned its front end).

Format 1 kept the front end in an untyped ``feature_config`` dict beside the model config::

    {"format": "miccheck-act-policy/1",
     "act": {..., "audio_n_mels": 32},
     "feature_config": {"audio_window_s", "cameras", "state_velocity", "image_size", "control_rate_hz",
                        "logmel": LogMelConfig dict, "audio_mean": [...], "audio_std": [...]}}

and the audio statistics there instead of in ``stats.safetensors``. ``upgrade_v1`` turns it into
format 2 (the front end as ``ACTConfig`` fields, audio statistics with the others) so that the
upgraded policy computes what the format-1 runtime computed: missing keys take the values that
runtime fell back to (0.2 s audio window, 50 Hz control, no velocities), and the audio std is shifted
so that format 2's epsilon (1e-8) divides by what format 1's (1e-6) did.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from miccheck_data.features import LogMelConfig

from .normalize import AUDIO, STD_EPS

FORMAT_V1 = "miccheck-act-policy/1"
V1_AUDIO_EPS = 1e-6
# What the format-1 runtime used when feature_config lacked a key (act/runtime.py at format 1).
V1_FALLBACKS = {"audio_window_s": 0.2, "control_rate_hz": 50.0, "state_velocity": False}


def upgrade_v1(saved: dict, stats: dict[str, dict[str, np.ndarray]]) -> tuple[dict[str, Any], dict]:
    """(format-2 ``act`` dict, statistics incl. audio) from a format-1 ``config.json`` and its stats."""
    act = dict(saved["act"])
    fc = dict(saved.get("feature_config") or {})
    n_mels = int(act.pop("audio_n_mels"))
    for key, fallback in V1_FALLBACKS.items():
        act[key] = fc.get(key, fallback)
    # The runtime resized to feature_config's image size and read its cameras; training wrote the same
    # values into both places, so any difference is a damaged file.
    for fc_key, act_key in (("cameras", "camera_names"), ("image_size", "image_size")):
        if fc_key in fc and list(fc[fc_key]) != list(act[act_key]):
            raise ValueError(f"feature_config[{fc_key!r}] {fc[fc_key]} differs from act[{act_key!r}] {act[act_key]}")
    stats = dict(stats)
    if "logmel" in fc:
        act["audio_features"] = LogMelConfig(**fc["logmel"]).to_dict()
    else:  # a vision-only run: the audio settings are never used
        act["audio_features"] = LogMelConfig.policy(n_mels=n_mels).to_dict()
    if act["audio_features"]["n_mels"] != n_mels:
        raise ValueError(f"act.audio_n_mels {n_mels} differs from feature_config.logmel.n_mels")
    if act.get("use_audio", True):
        std = np.asarray(fc["audio_std"], np.float32)
        stats[AUDIO] = {"mean": np.asarray(fc["audio_mean"], np.float32),
                        "std": (std.astype(np.float64) + V1_AUDIO_EPS - STD_EPS).astype(np.float32)}
    return act, stats
