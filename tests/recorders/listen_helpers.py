"""Helpers for the ``miccheck listen`` tests and benchmark: a tiny trained Mel-CNN on synthetic tones, clips
with known onsets, and a ``miccheck.classifiers`` registration for a worktree whose installed metadata
predates the entry point.

Classes: ``glass_cup`` (a ringing ~3.2 kHz partial, taps every 0.5 s), ``wooden_table`` (a ~180 Hz thump,
taps every 0.5 s) and ``blank`` (faint noise), all at 48 kHz like the microphone.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

SR = 48_000
CLASSES = ("glass_cup", "wooden_table", "blank")


def tone(kind: str, rng, n: int, *, noise: float = 30.0) -> np.ndarray:
    """int16 (n,) of one class (taps every 0.5 s from sample 0)."""
    t = np.arange(n) / SR
    if kind == "glass_cup":
        x = 0.3 * np.sin(2 * np.pi * rng.uniform(3000, 3400) * t) * np.exp(-3 * (t % 0.5))
    elif kind == "wooden_table":
        x = 0.5 * np.sin(2 * np.pi * rng.uniform(150, 220) * t) * np.exp(-8 * (t % 0.5))
    else:
        x = 0.002 * rng.normal(size=n)
    return np.clip(x * 32767 + rng.normal(0, noise, n), -32768, 32767).astype(np.int16)


def make_tone_dataset(root: Path, *, takes: int = 5, seconds: float = 2.0, seed: int = 0):
    from miccheck_data import AudioSpec, Dataset

    ds = Dataset.create(root)
    rng = np.random.default_rng(seed)
    with ds.deferred():
        for kind in CLASSES:
            for _ in range(takes):
                with ds.new_episode(labels={"object": kind, "interaction": "tap"},
                                    audio={"mic": AudioSpec(SR, 1)}) as w:
                    w.append_audio("mic", tone(kind, rng, int(seconds * SR))[:, None], 5_000_000_000)
    return Dataset.open(root)


def train_tiny_run(root: Path, *, epochs: int = 4, seed: int = 1, takes: int = 5, seconds: float = 2.0) -> Path:
    """A Mel-CNN run folder trained on :func:`make_tone_dataset` (``miccheck train melcnn``'s path; with so
    few windows the linear baseline is what it ships, same interface)."""
    from miccheck_models.melcnn.train import TrainConfig, train_melcnn

    ds = make_tone_dataset(root / "tones", takes=takes, seconds=seconds)
    run = root / "run"
    train_melcnn(ds.root, run, train_cfg=TrainConfig(epochs=epochs, num_workers=0, seed=seed, augment=False,
                                                     patience=None), progress=False)
    return run


def clip_with_onsets(kinds, *, lead_s: float = 1.5, sound_s: float = 1.5, gap_s: float = 1.5,
                     jitter_s: float = 0.0, seed: int = 7):
    """int16 (n,) of silence-ish noise with a ``sound_s`` stretch of each kind after ``lead_s`` and between
    gaps of ``gap_s`` (each longer by a uniform random share of ``jitter_s``, so that onsets fall at every
    phase of a listener's hop); returns (pcm, [(onset sample, kind), ...])."""
    rng = np.random.default_rng(seed)
    lead = int((lead_s + rng.uniform(0, jitter_s)) * SR)
    parts, onsets, pos = [tone("blank", rng, lead)], [], lead
    for kind in kinds:
        onsets.append((pos, kind))
        gap = int((gap_s + rng.uniform(0, jitter_s)) * SR)
        parts.append(tone(kind, rng, int(sound_s * SR)))
        parts.append(tone("blank", rng, gap))
        pos += int(sound_s * SR) + gap
    return np.concatenate(parts), onsets


def classifier_entry_point_env(tmp: Path) -> dict:
    """Environment for a ``miccheck`` subprocess: this checkout first on PYTHONPATH. The ``melcnn``
    classifier comes from the installed package's ``miccheck.classifiers`` entry point (pyproject.toml)."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def locate(clip: np.ndarray, captured: np.ndarray) -> int:
    """Position in ``captured`` (int16 (n,)) where ``clip`` (int16 (m,)) starts: the peak of their
    cross-correlation (FFT), for finding where a played WAV landed in the recorded stream."""
    a = captured.astype(np.float64)
    b = clip.astype(np.float64)
    n = 1 << int(np.ceil(np.log2(len(a) + len(b))))
    corr = np.fft.irfft(np.fft.rfft(a, n) * np.conj(np.fft.rfft(b, n)), n)[: len(a)]
    return int(np.argmax(corr))


def write_wav(path: Path, pcm: np.ndarray) -> Path:
    import soundfile

    soundfile.write(str(path), pcm, SR, subtype="PCM_16")
    return path
