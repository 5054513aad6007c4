"""Looking at rollouts: RGB frames to an mp4 video or a PNG strip."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import cv2
import numpy as np


def save_video(frames: Sequence[np.ndarray], path: str | Path, *, fps: float = 50.0, scale: int = 4) -> Path:
    """Write RGB uint8 frames (H, W, 3) to an mp4 (cv2 'mp4v'), upscaled ``scale`` times."""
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


def frame_strip(frames: Sequence[np.ndarray], path: str | Path | None = None, *, n: int = 8,
                scale: int = 2) -> np.ndarray:
    """``n`` evenly spaced frames side by side (RGB uint8); saved as PNG when ``path`` is given."""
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
