"""MicCheck episode schema: the one place that says what an episode file holds.

One HDF5 file per episode. ``docs/schema.md`` is the field-by-field reference;
this module is its executable twin (writer, reader and validator all use it).

Layout (``*`` = one group per stream, named by the user)::

    /                         root attributes, see ROOT_ATTRS
    /audio/*/pcm              int16 (samples, channels), exactly as captured
    /audio/*/blocks           BLOCK_DTYPE (blocks,): the capture-block table
    /cameras/*/frames         vlen uint8 (frames,) JPEG bytes, or uint8 (frames, H, W, 3) raw RGB
    /cameras/*/time_ns        int64 (frames,)
    /cameras/*/crc32          uint32 (frames,): CRC-32 of each frame's stored bytes (since 1.2)
    /robot/time_ns            int64 (frames,)
    /robot/state              float32 (frames, joints)
    /robot/action             float32 (frames, action_dims)
    /events/time_ns           int64 (events,)
    /events/kind              utf-8 str (events,)
    /events/data              utf-8 JSON object (events,)
    /events/crc32             uint32 (events,): CRC-32 of each event row (since 1.2)

The root and every stream group carry ``attrs_crc32`` (since 1.2), see ``checksums.py``.

All times are int64 nanoseconds on one host monotonic clock. An audio sample's
time comes from its capture block: ``t = host_time_ns + (i - first_sample) * 1e9 // sample_rate``
in integer arithmetic, so no float error accumulates over long recordings.
"""
from __future__ import annotations

import re

import numpy as np

from .errors import MicCheckError

SCHEMA_NAME = "miccheck.episode"
SCHEMA_MAJOR = 1
SCHEMA_MINOR = 2
SCHEMA_VERSION = f"{SCHEMA_MAJOR}.{SCHEMA_MINOR}"

DATASET_FORMAT = "miccheck.dataset"
MANIFEST_NAME = "manifest.json"
EPISODES_DIR = "episodes"
EPISODE_SUFFIX = ".h5"
PARTIAL_SUFFIX = ".partial"

# Capture-block table: one row per block handed over by the audio driver.
BLOCK_DTYPE = np.dtype(
    [
        ("first_sample", "<i8"),  # index of the block's first sample in pcm
        ("host_time_ns", "<i8"),  # host monotonic time of that first sample
        ("n_samples", "<i4"),  # samples in the block
        ("flags", "u1"),  # BLOCK_* bits below
    ]
)
BLOCK_OVERFLOW = 1  # the driver reported an input overflow: samples were lost before this block
BLOCK_GAP = 2  # the recorder saw a time jump before this block: samples are missing

# Label keys every episode carries (empty string when not applicable).
REQUIRED_LABELS = ("object", "interaction", "condition")


def labels_match(labels: dict, where: dict) -> bool:
    """Whether an episode's ``labels`` have every ``key: value`` of ``where`` (a value may be a list, tuple or
    set of allowed values). The one label filter of datasets, views and Hub copies."""
    return all(labels.get(k) in (v if isinstance(v, (list, tuple, set)) else [v]) for k, v in where.items())

# Root attributes: name -> (python type, required).
ROOT_ATTRS = {
    "schema": (str, True),
    "schema_version": (str, True),
    "episode_id": (str, True),
    "created_utc": (str, True),  # ISO 8601, UTC
    "robot_type": (str, True),
    "control_rate_hz": (float, True),
    "task": (str, True),
    "labels": (str, True),  # JSON object of str -> str
    "notes": (str, True),
    "complete": (bool, True),  # False while recording (.partial), True once closed
    "recovered": (bool, True),  # True when `miccheck recover` rebuilt it from a .partial
    "writer": (str, True),  # library and version that wrote the file
    "success": (bool, False),  # absent = unknown
    "recovery_note": (str, False),
    "partial_flushed_rows": (str, False),  # .partial only: JSON rows per dataset as of the last full flush
    "attrs_crc32": (int, False),  # required since 1.2: CRC-32 of the other root attributes (checksums.py)
}



def attr_has_type(value, typ) -> bool:
    """Whether an attribute value as h5py reads it back has the ``ROOT_ATTRS`` type ``typ``
    (bool: a bool; float: any real number; int: an integer; str: a str)."""
    if isinstance(value, (bool, np.bool_)):
        return typ is bool
    if typ is float:
        return isinstance(value, (int, float, np.integer, np.floating))
    if typ is int:
        return isinstance(value, (int, np.integer))
    return isinstance(value, typ)


CAMERA_ENCODINGS = ("jpeg", "raw")

# Stream group attributes. Code names them through these constants (never as string literals), and the
# tables below say which attributes each group carries (besides ``attrs_crc32``, see checksums.py) and the
# Python type each has as h5py reads it back (``attr_has_type``). ``docs/schema.md`` gives their meaning.
SAMPLE_RATE = "sample_rate"  # int, Hz: the device's nominal rate
CHANNELS = "channels"  # int: pcm.shape[1]
DEVICE = "device"  # str: JSON object describing the capture device
WIDTH = "width"  # int, pixels
HEIGHT = "height"  # int, pixels
FPS = "fps"  # float: the requested frame rate
ENCODING = "encoding"  # str: one of CAMERA_ENCODINGS
PIXEL_FORMAT = "pixel_format"  # str: always PIXEL_FORMAT_RGB24
JPEG_QUALITY = "jpeg_quality"  # int, 1-100
JOINT_NAMES = "joint_names"  # str: JSON list, one name per state column
ACTION_NAMES = "action_names"  # str: JSON list, one name per action column (absent in old files: = joint_names)
STATE_UNITS = "state_units"  # str, e.g. "deg"
ACTION_UNITS = "action_units"  # str

PIXEL_FORMAT_RGB24 = "rgb24"

AUDIO_ATTRS = {SAMPLE_RATE: int, CHANNELS: int, DEVICE: str}
CAMERA_ATTRS = {WIDTH: int, HEIGHT: int, FPS: float, ENCODING: str, PIXEL_FORMAT: str, JPEG_QUALITY: int, DEVICE: str}
ROBOT_ATTRS = {JOINT_NAMES: str, ACTION_NAMES: str, STATE_UNITS: str, ACTION_UNITS: str}
STREAM_ATTRS = {"audio": AUDIO_ATTRS, "cameras": CAMERA_ATTRS, "robot": ROBOT_ATTRS}  # top-level group -> table

# Top-level groups: name -> schema version from which it is required (None: optional). No others exist.
TOP_GROUPS = {"audio": (1, 0), "cameras": (1, 0), "robot": None, "events": (1, 1)}


def top_group_problems(names, version: tuple[int, int]) -> list[tuple[str, str]]:
    """``(group, problem)`` for every top-level group of a file of ``version`` that is unknown or
    missing (a damaged link name shows up as both; h5py gives a name that is not UTF-8 as bytes)."""
    out = [(n if isinstance(n, str) and n.isprintable() else repr(n), "unknown group (not in the schema)")
           for n in sorted(names, key=repr) if n not in TOP_GROUPS]
    for name, since in TOP_GROUPS.items():
        if since is not None and version >= since and name not in names:
            out.append((name, "missing group" + (f" (required since schema {since[0]}.{since[1]})" if since > (1, 0) else "")))
    return out

# Root attribute of a live ``.partial`` only (the writer's two-phase flush; removed at close, never copied
# by recovery). It changes at every flush, so ``attrs_crc32`` does not cover it.
PARTIAL_ROWS_ATTR = "partial_flushed_rows"

# Names that become file names (episode ids) or HDF5 group names (streams). Every id or name that
# comes from outside (an export, a Hub repo, a manifest, a label, a user) is checked here before use:
# one path component, no separators, no NUL, no leading dot (so never "." or ".."), printable ASCII.
EPISODE_ID_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}")
STREAM_NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,63}")


def is_episode_id(value) -> bool:
    """True when ``value`` is a str that is safe as an episode id (and so as a file name stem)."""
    return isinstance(value, str) and EPISODE_ID_PATTERN.fullmatch(value) is not None


def is_stream_name(value) -> bool:
    """True when ``value`` is a str that is safe as an audio/camera stream name (an HDF5 group name)."""
    return isinstance(value, str) and STREAM_NAME_PATTERN.fullmatch(value) is not None


def check_episode_id(value, *, path=None, field: str = "episode_id") -> str:
    """Return ``value`` if it is a safe episode id, else raise MicCheckError naming ``path`` and ``field``."""
    if not is_episode_id(value):
        raise MicCheckError(path, field, f"{value!r} is not a valid episode id "
                                         f"(1-128 of A-Z a-z 0-9 _ . -, not starting with '.' or '-')")
    return value


def check_stream_name(value, *, path=None, field: str = "stream") -> str:
    """Return ``value`` if it is a safe stream name, else raise MicCheckError naming ``path`` and ``field``."""
    if not is_stream_name(value):
        raise MicCheckError(path, field, f"{value!r} is not a valid stream name "
                                         f"(1-64 of A-Z a-z 0-9 _ -, not starting with '-')")
    return value


def parse_version(text: str) -> tuple[int, int]:
    """'1.1' -> (1, 1); raises ValueError for anything else."""
    major, minor = str(text).split(".")
    return int(major), int(minor)


def sample_times_ns(blocks: np.ndarray, sample_rate: int, index: np.ndarray) -> np.ndarray:
    """Host times (int64 ns) of the given sample indices, from the capture-block table."""
    index = np.asarray(index, dtype=np.int64)
    b = np.searchsorted(blocks["first_sample"], index, side="right") - 1
    b = np.clip(b, 0, len(blocks) - 1)
    offset = index - blocks["first_sample"][b]
    return blocks["host_time_ns"][b] + (offset * 1_000_000_000) // int(sample_rate)


def samples_before_ns(blocks: np.ndarray, sample_rate: int, t_ns: np.ndarray) -> np.ndarray:
    """Number of samples whose time is strictly before ``t_ns`` (vectorised, exact).

    Sample j of a block has time ``t0 + floor(j * 1e9 / sr)``; it is before ``t``
    exactly when ``j < (t - t0) * sr / 1e9``, so the count is a ceiling division.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    if len(blocks) == 0:
        return np.zeros_like(t_ns)
    b = np.searchsorted(blocks["host_time_ns"], t_ns, side="left") - 1
    before_all = b < 0
    b = np.clip(b, 0, len(blocks) - 1)
    dt = t_ns - blocks["host_time_ns"][b]
    count = -((-dt * int(sample_rate)) // 1_000_000_000)
    count = np.clip(count, 0, blocks["n_samples"][b].astype(np.int64))
    out = blocks["first_sample"][b] + count
    return np.where(before_all, 0, out)
