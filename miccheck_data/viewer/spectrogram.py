"""Log-Mel spectrograms of a recorded microphone, as pictures: a bare strip aligned to an episode's
timeline (the viewer draws its own axis over it) and a labelled figure (the dataset card's preview).

The spectrogram is ``features.LogMel`` (torchaudio's Mel filterbank, dB, ``top_db`` below the peak) of the
mono float waveform. Columns of the strip are host-clock times, so capture gaps line up with the other
streams: column ``c`` shows the STFT frame nearest the sample at that column's time.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["log_mel_db", "timeline_strip", "preview_figure_png", "PREVIEW_NAME"]

PREVIEW_NAME = "spectrogram_preview.png"  # the card's preview image, next to README.md
MAX_FRAMES = 4000  # STFT frames computed for one microphone, however long the recording


def log_mel_db(pcm: np.ndarray, sample_rate: int, *, n_mels: int = 96) -> tuple[np.ndarray, int]:
    """int16 PCM (samples, channels) -> (log-Mel dB float32 (n_mels, frames), hop in samples). The hop is
    10 ms, longer for recordings that would exceed ``MAX_FRAMES`` frames; frame ``f`` is centred on sample
    ``f * hop``."""
    import torch

    from ..features import LogMel, mono_float

    n = int(pcm.shape[0])
    hop = max(int(round(sample_rate * 0.01)), math.ceil(n / MAX_FRAMES))
    n_fft = max(1024, 1 << math.ceil(math.log2(2 * hop)))
    x = mono_float(torch.from_numpy(np.ascontiguousarray(pcm.T)))  # (1, samples)
    if x.shape[-1] <= n_fft // 2:  # reflect padding needs more samples than half a window
        x = torch.nn.functional.pad(x, (0, n_fft // 2 + 1 - x.shape[-1]))
    mel = LogMel(sample_rate=sample_rate, n_fft=n_fft, hop_length=hop, n_mels=n_mels, top_db=80.0)
    with torch.no_grad():
        db = mel(x)[0].numpy().astype(np.float32)
    return db, hop


def _colour(db: np.ndarray, cmap: str = "magma") -> np.ndarray:
    """dB (rows, cols) -> RGB uint8 (rows, cols, 3), rows flipped so low frequencies are at the bottom;
    the top 80 dB of the array span the colour map."""
    import matplotlib

    hi = float(np.max(db)) if db.size else 0.0
    z = np.clip((db - (hi - 80.0)) / 80.0, 0.0, 1.0)[::-1]
    return (matplotlib.colormaps[cmap](z)[..., :3] * 255).round().astype(np.uint8)


def timeline_strip(db: np.ndarray, hop: int, sample_index: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """The spectrogram resampled to timeline columns: ``sample_index`` (cols,) is the microphone's sample at
    each column's time, ``inside`` (cols,) False where the column lies outside the recording (shown dark
    grey). Returns RGB uint8 (n_mels, cols, 3)."""
    frames = np.clip(np.round(np.asarray(sample_index) / hop).astype(np.int64), 0, db.shape[1] - 1)
    rgb = _colour(db[:, frames])
    rgb[:, ~np.asarray(inside, dtype=bool)] = 40
    return rgb


def preview_figure_png(panels: list[tuple[str, np.ndarray, int, int]], *, width_in: float = 8.0) -> bytes:
    """A labelled figure (matplotlib Agg, no pyplot): one row per panel ``(title, db, hop, sample_rate)``,
    time in seconds across, Mel bin up. Titles are drawn as plain text (no mathtext). Returns PNG bytes."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, 1.6 * len(panels) + 0.4), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(panels), 1, squeeze=False)[:, 0]
    for ax, (title, db, hop, sr) in zip(axes, panels):
        seconds = db.shape[1] * hop / sr
        hi = float(np.max(db)) if db.size else 0.0
        im = ax.imshow(db, origin="lower", aspect="auto", cmap="magma", vmin=hi - 80.0, vmax=hi,
                       extent=(0.0, seconds, 0, db.shape[0]), interpolation="nearest")
        ax.set_title(title, fontsize=9, loc="left", parse_math=False)
        ax.set_ylabel("Mel bin", fontsize=8)
        ax.tick_params(labelsize=7)
        fig.colorbar(im, ax=ax, label="dB", pad=0.01).ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("time (s)", fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})  # no version or date: same data, same bytes
    return buf.getvalue()
