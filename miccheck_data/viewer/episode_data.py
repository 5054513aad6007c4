"""What an episode page shows, read from the file into one JSON-safe dict (the page's embedded data).

Every time on the page is seconds since the episode's start (its earliest sample of any stream, host
clock). The timeline has ``COLUMNS`` columns; the waveform envelope and spectrogram strip are computed per
column from the samples whose host time falls in it (``AudioStream.index_at``), so a capture gap shows as
a gap and every lane lines up. Strings from the file (labels, task, names, event kinds and data) pass
through ``text.printable`` here; the page sets them as text, never as markup.

Size budget (the page is one file): audio as a mono 16-bit WAV at up to ``Budget.audio_rate`` Hz (24 kHz),
lower when the recording would exceed ``Budget.audio_bytes`` (3 MB, about 62 s at 24 kHz); at most
``Budget.frames`` frames per camera (evenly spaced), each at most ``Budget.frame_width`` pixels wide;
at most ``Budget.robot_points`` joint samples. A typical 10 s sound-sorting episode (128x96 camera, 48 kHz mic) is about 1.5 MB.
"""
from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from ..reader import EpisodeReader
from ..text import printable
from .encode import data_uri, jpeg_bytes, thumbnail, wav_bytes, wav_rate_for
from .spectrogram import log_mel_db, timeline_strip

__all__ = ["Budget", "episode_data", "episode_thumbnail"]

COLUMNS = 1200  # timeline columns of the waveform envelope and the spectrogram strip


@dataclass(frozen=True)
class Budget:
    """Bounds on what one page embeds (see the module docstring)."""

    audio_rate: int = 24_000
    audio_bytes: int = 3_000_000
    frames: int = 150
    frame_width: int = 320
    robot_points: int = 1500


def _seconds(t_ns, start_ns: int):
    return (np.asarray(t_ns, dtype=np.int64) - start_ns) / 1e9


def _frame_jpeg(cam, i: int, max_width: int) -> bytes:
    """Frame ``i`` as JPEG bytes: the stored bytes when the camera is JPEG and narrow enough, else re-encoded."""
    if cam.encoding == "jpeg" and cam.width <= max_width:
        return cam.frame_bytes(i)
    return jpeg_bytes(thumbnail(cam.frame(i), max_width))


def _audio(ep: EpisodeReader, start_ns: int, duration_s: float, budget: Budget) -> tuple[dict, str | None]:
    """The first microphone's lane data and its spectrogram strip (a JPEG data URI)."""
    a = ep.audio()
    pcm = a.read()
    mono = pcm.astype(np.float32).mean(axis=1) / 32768.0
    edges_ns = start_ns + np.round(np.linspace(0.0, duration_s, COLUMNS + 1) * 1e9).astype(np.int64)
    idx = np.asarray(a.index_at(edges_ns), dtype=np.int64)  # first sample at or after each column edge
    lo, hi = idx[:-1], idx[1:]
    env = np.zeros((COLUMNS, 2), dtype=np.float32)
    has = hi > lo
    if has.any():  # columns are contiguous (hi[c] == lo[c + 1]): one reduceat over the samples they cover
        covered, starts = mono[: idx[-1]], lo[has]
        env[has, 0] = np.minimum.reduceat(covered, starts)
        env[has, 1] = np.maximum.reduceat(covered, starts)
    # Knots of the piecewise-linear map from the WAV's time to episode time: one per capture block that
    # does not follow on from the previous block at the nominal rate (gaps, drift over 0.5 ms).
    knots: list[list[float]] = []
    for first, t in zip(a._block_first, a._block_time):
        a_s, t_s = int(first) / a.sample_rate, (int(t) - start_ns) / 1e9
        if not knots or abs(knots[-1][1] + (a_s - knots[-1][0]) - t_s) > 5e-4:
            knots.append([round(a_s, 6), round(t_s, 6)])
    rate = wav_rate_for(a.n_samples, a.sample_rate, max_rate=budget.audio_rate, budget_bytes=budget.audio_bytes)
    centres = (lo + hi) // 2
    inside = (idx[1:] > 0) & (idx[:-1] < a.n_samples)
    strip = None
    if a.n_samples:
        db, hop = log_mel_db(pcm, a.sample_rate)
        strip = data_uri("image/jpeg", jpeg_bytes(timeline_strip(db, hop, centres, inside), 85))
    lane = {
        "name": printable(a.name), "sample_rate": a.sample_rate, "channels": a.channels, "samples": a.n_samples,
        "wav_rate": rate, "gaps": int(len(a.gaps)),
        "src": data_uri("audio/wav", wav_bytes(pcm, a.sample_rate, rate)) if a.n_samples else None,
        "envelope": np.round(env, 4).tolist(), "map": knots,
    }
    return lane, strip


def _camera(ep: EpisodeReader, name: str, start_ns: int, budget: Budget) -> dict:
    cam = ep.camera(name)
    step = max(1, -(-len(cam) // budget.frames))
    picks = range(0, len(cam), step)
    times = _seconds(cam.time_ns, start_ns)
    return {"name": printable(name), "width": cam.width, "height": cam.height, "total": len(cam),
            "fps": cam.fps, "frames": [{"index": i, "t": round(float(times[i]), 6),
                                        "src": data_uri("image/jpeg", _frame_jpeg(cam, i, budget.frame_width))}
                                       for i in picks]}


def _robot(ep: EpisodeReader, start_ns: int, budget: Budget) -> dict:
    r = ep.robot
    step = max(1, -(-len(r) // budget.robot_points))
    state = r.state()[::step].astype(np.float64)
    return {"joints": [printable(j) for j in r.joint_names], "units": printable(r.state_units),
            "t": np.round(_seconds(r.time_ns[::step], start_ns), 5).tolist(),
            "state": [np.round(state[:, j], 4).tolist() for j in range(state.shape[1])]}


def episode_data(ep: EpisodeReader, budget: Budget = Budget()) -> dict:
    """The page's data for an open episode (see the module docstring for units and bounds)."""
    rng = ep.time_range_ns()
    start_ns, end_ns = (int(rng[0]), int(rng[1])) if rng else (0, 0)
    duration = max((end_ns - start_ns) / 1e9, 1e-3)
    out = {
        "episode_id": printable(ep.episode_id), "task": printable(ep.task),
        "labels": {printable(k): printable(v) for k, v in sorted(ep.labels.items())},
        "success": None if ep.success is None else bool(ep.success), "start_ns": str(start_ns),
        "duration_s": round(duration, 6), "columns": COLUMNS, "audio": None, "spectrogram": None,
        "cameras": [_camera(ep, n, start_ns, budget) for n in ep.camera_names], "robot": None,
        "events": [{"t": round(float(_seconds(e.time_ns, start_ns)), 6), "kind": printable(e.kind),
                    "data": printable(json.dumps(e.data, sort_keys=True, ensure_ascii=False)) if e.data else ""}
                   for e in ep.events()],
    }
    if ep.audio_names:
        out["audio"], out["spectrogram"] = _audio(ep, start_ns, duration, budget)
    if ep.has_robot and len(ep.robot):
        out["robot"] = _robot(ep, start_ns, budget)
    return out


def episode_thumbnail(ep: EpisodeReader, width: int = 160) -> str | None:
    """The first camera's middle frame as a JPEG data URI at most ``width`` pixels wide (None: no frames)."""
    if not ep.camera_names or not len(ep.camera()):
        return None
    cam = ep.camera()
    return data_uri("image/jpeg", jpeg_bytes(thumbnail(cam.frame(len(cam) // 2), width), 70))
