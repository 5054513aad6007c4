"""Looking at a recorded episode: a strip of evenly spaced camera frames (PNG) and a video (mp4).

A rollout is a recorded episode, so its pictures come from the file: ``episode_frame_strip(path, png)``,
``episode_video(path, mp4)``. ``frame_strip`` / ``save_video`` work on any list of RGB frames.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from .reader import EpisodeReader

__all__ = ["frame_strip", "save_video", "episode_frames", "episode_frame_strip", "episode_video"]


def frame_strip(frames: Sequence[np.ndarray], path: str | Path | None = None, *, n: int = 8,
                scale: int = 2) -> np.ndarray:
    """``n`` evenly spaced RGB uint8 frames (H, W, 3) side by side, ``scale`` times larger, 2 white pixels
    apart; saved as PNG when ``path`` is given. Returns the strip (RGB uint8)."""
    if not len(frames):
        raise ValueError("no frames to show")
    idx = np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int)
    tiles = []
    for i in idx:
        f = cv2.resize(np.ascontiguousarray(frames[i]), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        tiles.append(np.pad(f, ((0, 0), (0, 2), (0, 0)), constant_values=255))
    strip = np.concatenate(tiles, axis=1)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(path), cv2.cvtColor(strip, cv2.COLOR_RGB2BGR))
    return strip


def save_video(frames: Sequence[np.ndarray], path: str | Path, *, fps: float = 30.0, scale: int = 4) -> Path:
    """Write RGB uint8 frames (H, W, 3) to an mp4 (cv2 'mp4v') at ``fps``, upscaled ``scale`` times."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    size = (w * scale, h * scale)
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), size)
    if not vw.isOpened():
        raise OSError(f"cv2.VideoWriter cannot open {path}")
    try:
        for f in frames:
            big = cv2.resize(np.ascontiguousarray(f), size, interpolation=cv2.INTER_NEAREST)
            vw.write(cv2.cvtColor(big, cv2.COLOR_RGB2BGR))
    finally:
        vw.release()
    return path


def episode_frames(path: str | Path, camera: str | None = None, *, every: int = 1) -> tuple[list[np.ndarray], float]:
    """Every ``every``-th frame of a camera (default: the episode's first) as RGB uint8, and its fps."""
    with EpisodeReader(path) as ep:
        cam = ep.camera(camera)
        return [cam.frame(i) for i in range(0, len(cam), max(1, int(every)))], cam.fps


def episode_frame_strip(path: str | Path, png: str | Path | None = None, *, camera: str | None = None,
                        n: int = 8, scale: int = 2) -> np.ndarray:
    """:func:`frame_strip` of ``n`` frames of a recorded episode's camera."""
    with EpisodeReader(path) as ep:
        cam = ep.camera(camera)
        idx = np.linspace(0, len(cam) - 1, min(n, len(cam))).round().astype(int) if len(cam) else []
        frames = [cam.frame(int(i)) for i in idx]
    return frame_strip(frames, png, n=n, scale=scale)


def episode_video(path: str | Path, mp4: str | Path, *, camera: str | None = None, scale: int = 4) -> Path:
    """A recorded episode's camera as an mp4 at the camera's nominal fps."""
    frames, fps = episode_frames(path, camera)
    return save_video(frames, mp4, fps=fps, scale=scale)
