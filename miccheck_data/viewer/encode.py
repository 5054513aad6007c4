"""Bytes a self-contained page embeds: ``data:`` URIs, a WAV of the audio (resampled to fit a size
budget), small JPEG thumbnails and PNG images.

Nothing here reads an episode; ``episode_data.py`` hands in arrays.
"""
from __future__ import annotations

import base64
import io
import wave

import numpy as np

__all__ = ["data_uri", "wav_bytes", "wav_rate_for", "jpeg_bytes", "png_bytes", "thumbnail"]


def data_uri(mime: str, payload: bytes) -> str:
    """``data:<mime>;base64,...`` (4/3 of the payload's size)."""
    return f"data:{mime};base64," + base64.b64encode(payload).decode("ascii")


def wav_rate_for(n_samples: int, sample_rate: int, *, max_rate: int, budget_bytes: int, min_rate: int = 1000) -> int:
    """The sample rate (Hz) at which ``n_samples`` mono int16 samples recorded at ``sample_rate`` fit
    ``budget_bytes``: at most ``max_rate`` and the native rate, at least ``min_rate``."""
    seconds = n_samples / sample_rate if sample_rate else 0.0
    rate = min(int(max_rate), int(sample_rate))
    if seconds > 0 and 2 * seconds * rate > budget_bytes:
        rate = int(budget_bytes / (2 * seconds))
    return max(int(min_rate), rate)


def wav_bytes(pcm: np.ndarray, sample_rate: int, out_rate: int) -> bytes:
    """int16 PCM (samples, channels) -> a mono 16-bit WAV at ``out_rate`` Hz (channels averaged, band-limited
    resampling by ``features.Resample`` when the rates differ)."""
    x = np.asarray(pcm, dtype=np.float32)
    x = x.mean(axis=1) if x.ndim == 2 else x
    if out_rate != sample_rate and len(x):
        import torch

        from ..features import Resample

        with torch.no_grad():
            x = Resample(sample_rate, out_rate)(torch.from_numpy(np.ascontiguousarray(x))[None])[0].numpy()
    pcm16 = np.clip(np.round(x), -32768, 32767).astype("<i2")
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(out_rate))
        w.writeframes(pcm16.tobytes())
    return buf.getvalue()


def thumbnail(rgb: np.ndarray, max_width: int) -> np.ndarray:
    """An RGB uint8 frame (H, W, 3) scaled down (area interpolation) to at most ``max_width`` pixels wide."""
    import cv2

    h, w = rgb.shape[:2]
    if w <= max_width:
        return rgb
    return cv2.resize(rgb, (max_width, max(1, round(h * max_width / w))), interpolation=cv2.INTER_AREA)


def jpeg_bytes(rgb: np.ndarray, quality: int = 75) -> bytes:
    """RGB uint8 (H, W, 3) -> JPEG bytes."""
    import cv2

    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("cv2 could not encode the frame as JPEG")
    return buf.tobytes()


def png_bytes(rgb: np.ndarray) -> bytes:
    """RGB uint8 (H, W, 3) -> PNG bytes (lossless)."""
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("cv2 could not encode the image as PNG")
    return buf.tobytes()
