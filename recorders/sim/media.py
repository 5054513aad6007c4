"""Looking at rollouts: RGB frames to an mp4 video or a PNG strip (``miccheck_data.pictures``; a simulated
rollout's video defaults to the 50 Hz control rate)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from miccheck_data.pictures import frame_strip
from miccheck_data.pictures import save_video as _save_video

__all__ = ["frame_strip", "save_video"]


def save_video(frames: Sequence[np.ndarray], path: str | Path, *, fps: float = 50.0, scale: int = 4) -> Path:
    """Write RGB uint8 frames (H, W, 3) to an mp4 (cv2 'mp4v'), upscaled ``scale`` times."""
    return _save_video(frames, path, fps=fps, scale=scale)
