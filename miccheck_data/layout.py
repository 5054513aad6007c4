"""What a new episode file starts as: the stream specs, and the layout made from them.

The writer creates the whole layout (every group, dataset and attribute, see ``schema.py`` and
``docs/schema.md``) and flushes it before the first sample, so that a killed writer leaves a readable
``.partial``. ``create_layout`` is that step; ``EpisodeWriter`` (``writer.py``) appends, flushes and closes.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import h5py
import numpy as np

from . import checksums, schema
from .errors import WriterError

__all__ = ["AudioSpec", "CameraSpec", "RobotSpec", "create_layout", "library_version", "utc_now"]


@dataclass(frozen=True)
class AudioSpec:
    """One microphone: int16 PCM at ``sample_rate`` Hz with ``channels`` channels."""

    sample_rate: int = 48_000
    channels: int = 1
    device: dict = field(default_factory=dict)  # name, index, host API, latency ...


@dataclass(frozen=True)
class CameraSpec:
    """One RGB camera. ``encoding`` is "jpeg" (default, compact) or "raw" (lossless uint8)."""

    width: int = 640
    height: int = 480
    fps: float = 30.0
    encoding: str = "jpeg"
    jpeg_quality: int = 90
    device: dict = field(default_factory=dict)


@dataclass(frozen=True)
class RobotSpec:
    """Joint streams: observation state and commanded action, one row per control frame."""

    joint_names: tuple = ()
    state_units: str = "deg"
    action_names: tuple | None = None  # defaults to joint_names
    action_units: str | None = None  # defaults to state_units


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def library_version() -> str:
    try:
        from importlib.metadata import version

        return f"miccheck {version('miccheck')}"
    except Exception:  # not installed as a distribution (source checkout)
        return "miccheck (source)"


def create_layout(f: h5py.File, path: Path, *, episode_id: str, labels: dict, notes: str, task: str,
                  robot_type: str, control_rate_hz: float, audio: dict[str, AudioSpec],
                  cameras: dict[str, CameraSpec], robot: RobotSpec | None) -> tuple[int, int] | None:
    """Create every group, dataset and attribute of an empty episode in the open file ``f`` (named ``path``
    in errors), with the attribute checksums sealed. Returns the robot's (state, action) widths, or None
    without a robot. Raises ``WriterError`` for a spec that cannot be written."""
    dims = None
    a = f.attrs
    a["schema"] = schema.SCHEMA_NAME
    a["schema_version"] = schema.SCHEMA_VERSION
    a["episode_id"] = episode_id
    a["created_utc"] = utc_now()
    a["robot_type"] = robot_type
    a["control_rate_hz"] = float(control_rate_hz)
    a["task"] = task
    a["labels"] = json.dumps(labels, sort_keys=True)
    a["notes"] = notes
    a["complete"] = False
    a["recovered"] = False
    a["writer"] = library_version()

    audio_group = f.create_group("audio")
    for name, spec in audio.items():
        if spec.channels < 1 or spec.sample_rate <= 0:
            raise WriterError(path, f"audio/{name}", "sample_rate and channels must be positive")
        g = audio_group.create_group(name)
        # ~0.1 s chunks: small enough for cheap random access, large enough for throughput.
        chunk = max(1024, spec.sample_rate // 10)
        g.create_dataset("pcm", shape=(0, spec.channels), maxshape=(None, spec.channels),
                         dtype="<i2", chunks=(chunk, spec.channels), fletcher32=True)
        g.create_dataset("blocks", shape=(0,), maxshape=(None,), dtype=schema.BLOCK_DTYPE, chunks=(1024,), fletcher32=True)
        g.attrs[schema.SAMPLE_RATE] = int(spec.sample_rate)
        g.attrs[schema.CHANNELS] = int(spec.channels)
        g.attrs[schema.DEVICE] = json.dumps(spec.device, sort_keys=True, default=str)

    cams = f.create_group("cameras")
    for name, spec in cameras.items():
        if spec.encoding not in schema.CAMERA_ENCODINGS:
            raise WriterError(path, f"cameras/{name}", f"unknown encoding {spec.encoding!r}")
        g = cams.create_group(name)
        if spec.encoding == "jpeg":
            g.create_dataset("frames", shape=(0,), maxshape=(None,), dtype=h5py.vlen_dtype(np.uint8), chunks=(64,))
        else:
            g.create_dataset("frames", shape=(0, spec.height, spec.width, 3),
                             maxshape=(None, spec.height, spec.width, 3), dtype="u1",
                             chunks=(1, spec.height, spec.width, 3))
        g.create_dataset("time_ns", shape=(0,), maxshape=(None,), dtype="<i8", chunks=(1024,), fletcher32=True)
        checksums.create_crc_dataset(g)  # CRC-32 of each frame's stored bytes (schema 1.2)
        g.attrs[schema.WIDTH] = int(spec.width)
        g.attrs[schema.HEIGHT] = int(spec.height)
        g.attrs[schema.FPS] = float(spec.fps)
        g.attrs[schema.ENCODING] = spec.encoding
        g.attrs[schema.PIXEL_FORMAT] = schema.PIXEL_FORMAT_RGB24
        g.attrs[schema.JPEG_QUALITY] = int(spec.jpeg_quality)
        g.attrs[schema.DEVICE] = json.dumps(spec.device, sort_keys=True, default=str)

    if robot is not None:
        r = robot
        names = tuple(r.joint_names)
        action_names = tuple(r.action_names) if r.action_names is not None else names
        if not names:
            raise WriterError(path, "robot", "joint_names must not be empty")
        g = f.create_group("robot")
        g.create_dataset("time_ns", shape=(0,), maxshape=(None,), dtype="<i8", chunks=(1024,), fletcher32=True)
        g.create_dataset("state", shape=(0, len(names)), maxshape=(None, len(names)), dtype="<f4",
                         chunks=(1024, len(names)), fletcher32=True)
        g.create_dataset("action", shape=(0, len(action_names)), maxshape=(None, len(action_names)),
                         dtype="<f4", chunks=(1024, len(action_names)), fletcher32=True)
        g.attrs[schema.JOINT_NAMES] = json.dumps(list(names))
        g.attrs[schema.ACTION_NAMES] = json.dumps(list(action_names))
        g.attrs[schema.STATE_UNITS] = r.state_units
        g.attrs[schema.ACTION_UNITS] = r.action_units or r.state_units
        dims = (len(names), len(action_names))

    ev = f.create_group("events")
    str_dt = h5py.string_dtype("utf-8")
    ev.create_dataset("time_ns", shape=(0,), maxshape=(None,), dtype="<i8", chunks=(256,), fletcher32=True)
    ev.create_dataset("kind", shape=(0,), maxshape=(None,), dtype=str_dt, chunks=(256,))
    ev.create_dataset("data", shape=(0,), maxshape=(None,), dtype=str_dt, chunks=(256,))
    checksums.create_crc_dataset(ev)  # CRC-32 of each event row (schema 1.2)
    for group in checksums.stream_groups(f):
        checksums.seal_attrs(f[group])
    return dims
