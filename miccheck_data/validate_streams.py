"""The checks of each stream group of an episode file (``/audio/*``, ``/cameras/*``, ``/robot``, ``/events``),
and the degraded-rate warnings computed from what they read. Each records problems on a ``Checker``.
"""
from __future__ import annotations

import json

import h5py
import numpy as np

from . import checksums, schema
from .problems import Checker, short_error
from .reader import decode_jpeg

__all__ = ["RATE_TOLERANCE", "check_audio", "check_camera", "check_events", "check_robot", "count_items",
           "warn_degraded"]

RATE_TOLERANCE = 0.02  # block-table rate may differ from the nominal rate by 2% (clock drift is far smaller)


def check_audio(c: Checker, f: h5py.File, g: str) -> None:
    grp = f[g]
    try:
        sr = int(grp.attrs[schema.SAMPLE_RATE])
        channels = int(grp.attrs[schema.CHANNELS])
    except Exception:
        c.add(f"{g}/attrs", "sample_rate and channels attributes required")
        return
    if sr <= 0:
        c.add(f"{g}/attrs/{schema.SAMPLE_RATE}", f"must be positive, found {sr}")
        return
    if "pcm" in grp and isinstance(grp["pcm"], h5py.Dataset):
        ds = grp["pcm"]
        if ds.dtype != np.int16:
            c.add(f"{g}/pcm", f"expected int16 samples, found {ds.dtype}")
        if ds.ndim != 2 or ds.shape[1] != channels:
            c.add(f"{g}/pcm", f"expected shape (samples, {channels}), found {ds.shape}")
    pcm = c.read(f, f"{g}/pcm")
    blocks = c.read(f, f"{g}/blocks")
    if pcm is None or blocks is None:
        return
    if blocks.dtype.names is None or set(schema.BLOCK_DTYPE.names) - set(blocks.dtype.names):
        c.add(f"{g}/blocks", f"expected fields {schema.BLOCK_DTYPE.names}, found {blocks.dtype}")
        return
    c.counts[g] = (len(pcm), float(sr))
    if len(pcm) and len(blocks):
        c.spans.append(tuple(int(x) for x in schema.sample_times_ns(blocks, sr, np.array([0, len(pcm) - 1]))))
    first = blocks["first_sample"].astype(np.int64)
    n = blocks["n_samples"].astype(np.int64)
    t = blocks["host_time_ns"].astype(np.int64)
    if len(blocks) == 0:
        if len(pcm):
            c.add(f"{g}/blocks", f"{len(pcm)} samples but an empty capture-block table")
        return
    if first[0] != 0 or np.any(first[1:] != first[:-1] + n[:-1]) or np.any(n < 0):
        c.add(f"{g}/blocks", "first_sample column is not contiguous (blocks overlap or skip samples)")
    if first[-1] + n[-1] != len(pcm):
        c.add(f"{g}/blocks", f"blocks cover {first[-1] + n[-1]} samples but pcm holds {len(pcm)}")
    if np.any(np.diff(t) < 0):
        c.add(f"{g}/blocks/host_time_ns", f"time goes backwards at block {int(np.argmax(np.diff(t) < 0)) + 1}")
        return
    # Rate implied by the table, over transitions into blocks without a gap flag.
    clean = (blocks["flags"][1:] & (schema.BLOCK_OVERFLOW | schema.BLOCK_GAP)) == 0
    dt = np.diff(t)[clean].sum()
    samples = n[:-1][clean].sum()
    if samples >= sr // 2 and dt > 0:  # need ~0.5 s of clean blocks for a meaningful estimate
        implied = samples * 1e9 / dt
        if abs(implied / sr - 1.0) > RATE_TOLERANCE:
            c.add(f"{g}/attrs/{schema.SAMPLE_RATE}",
                  f"sample rate {sr} Hz disagrees with the capture-block table ({implied:.0f} Hz implied)")


def check_camera(c: Checker, f: h5py.File, g: str, decode: bool) -> None:
    grp = f[g]
    enc = grp.attrs.get(schema.ENCODING)
    try:
        w, h = int(grp.attrs[schema.WIDTH]), int(grp.attrs[schema.HEIGHT])
    except Exception:
        c.add(f"{g}/attrs", "width and height attributes required")
        return
    if enc not in schema.CAMERA_ENCODINGS:
        c.add(f"{g}/attrs/{schema.ENCODING}", f"unknown encoding {enc!r}")
        return
    t = c.read(f, f"{g}/time_ns")
    c.times(f"{g}/time_ns", t)
    if t is not None:
        count_items(c, g, t, grp.attrs.get(schema.FPS))
    if "frames" not in grp:
        c.add(f"{g}/frames", "missing")
        return
    ds = grp["frames"]
    if t is not None and ds.shape[0] != len(t):
        c.add(f"{g}/time_ns", f"{len(t)} times for {ds.shape[0]} frames")
    if enc == "raw":
        if ds.dtype != np.uint8 or ds.shape[1:] != (h, w, 3):
            c.add(f"{g}/frames", f"expected uint8 (frames, {h}, {w}, 3), found {ds.dtype} {ds.shape}")
            return
    elif ds.dtype.kind != "O":
        c.add(f"{g}/frames", f"expected variable-length JPEG bytes, found {ds.dtype}")
        return
    elif not c.heap_ids_ok(f, f"{g}/frames"):
        return
    crc = c.crcs(f, f"{g}/{checksums.CRC_NAME}", ds.shape[0])
    if crc is None and (enc == "raw" or not decode):
        return  # nothing per frame to check (raw frames without checksums: only their chunks' own checks)
    for i in range(ds.shape[0]):
        try:
            item = ds[i]
        except Exception as exc:
            c.add(f"{g}/frames[{i}]", f"unreadable data ({short_error(exc)})")
            continue
        if crc is not None and checksums.crc32(item) != int(crc[i]):
            c.add(f"{g}/frames[{i}]", "checksum mismatch: the frame's stored bytes are damaged")
            continue
        if enc == "raw" or not decode:
            continue
        try:
            img = decode_jpeg(item)
        except Exception:
            c.add(f"{g}/frames[{i}]", "JPEG data does not decode")
            continue
        if img.shape != (h, w, 3):
            c.add(f"{g}/frames[{i}]", f"decodes to {img.shape}, attributes say ({h}, {w}, 3)")


def check_robot(c: Checker, f: h5py.File) -> None:
    grp = f["robot"]
    try:
        names = json.loads(grp.attrs[schema.JOINT_NAMES])
        action_names = json.loads(grp.attrs.get(schema.ACTION_NAMES, grp.attrs[schema.JOINT_NAMES]))
    except Exception:
        c.add(f"robot/attrs/{schema.JOINT_NAMES}", "missing or not a JSON list")
        return
    t = c.read(f, "robot/time_ns")
    c.times("robot/time_ns", t)
    if t is not None:
        count_items(c, "robot", t, f.attrs.get("control_rate_hz"))
    for key, dims in (("state", len(names)), ("action", len(action_names))):
        x = c.read(f, f"robot/{key}")
        if x is None:
            continue
        if x.dtype != np.float32:
            c.add(f"robot/{key}", f"expected float32, found {x.dtype}")
        if x.ndim != 2 or x.shape[1] != dims:
            c.add(f"robot/{key}", f"expected shape (frames, {dims}), found {x.shape}")
            continue
        if t is not None and len(x) != len(t):
            c.add(f"robot/{key}", f"{len(x)} rows for {len(t)} times")
        if x.dtype.kind == "f" and not np.all(np.isfinite(x)):
            bad = np.argwhere(~np.isfinite(x))[0]
            c.add(f"robot/{key}", f"NaN or inf at frame {int(bad[0])}, joint {names[int(bad[1])] if key == 'state' else int(bad[1])}")


def check_events(c: Checker, f: h5py.File) -> None:
    for name in ("events/kind", "events/data"):
        if name in f and isinstance(f[name], h5py.Dataset) and not c.heap_ids_ok(f, name):
            return
    t = c.read(f, "events/time_ns")
    kinds = c.read(f, "events/kind")
    data = c.read(f, "events/data")
    if t is None or kinds is None or data is None:
        return
    if not len(t) == len(kinds) == len(data):
        c.add("events", f"time_ns, kind and data lengths differ ({len(t)}, {len(kinds)}, {len(data)})")
        return
    crc = c.crcs(f, f"events/{checksums.CRC_NAME}", len(t))
    for i, (ti, k, d) in enumerate(zip(t, kinds, data)):
        if crc is not None and checksums.event_crc32(ti, k, d) != int(crc[i]):
            c.add(f"events[{i}]", "checksum mismatch: the event row is damaged")
            continue
        if checksums.text_problem(k) or checksums.text_problem(d):
            c.add(f"events[{i}]", "kind or data is not valid UTF-8")
            continue
        try:
            json.loads(d)
        except Exception:
            c.add(f"events/data[{i}]", "not JSON")


def count_items(c: Checker, stream: str, t: np.ndarray, nominal_hz) -> None:
    """Note a camera's or the robot's item count, nominal rate and time span for ``warn_degraded``."""
    try:
        rate = float(nominal_hz or 0.0)
    except (TypeError, ValueError):
        rate = 0.0  # not a number: nothing to judge against (the reader refuses such a file anyway)
    c.counts[stream] = (len(t), rate)
    if len(t):
        c.spans.append((int(t[0]), int(t[-1])))


def warn_degraded(c: Checker, f: h5py.File) -> None:
    """A warning per degraded stream, in the reader's order (robot, cameras, audio), over the episode's
    time range (the earliest to the latest time of any stream, as ``EpisodeReader.duration_s``)."""
    from .rates import check_rates

    order = [k for k in c.counts if k == "robot"] + sorted(k for k in c.counts if k.startswith("cameras/")) \
        + sorted(k for k in c.counts if k.startswith("audio/"))
    duration_s = (max(hi for _, hi in c.spans) - min(lo for lo, _ in c.spans)) / 1e9 if c.spans else 0.0
    for d in check_rates({k: c.counts[k] for k in order}, duration_s):
        c.add(d.stream, f"degraded recording: {d.describe()}", level="warning")
