"""The contact detector (miccheck_data.contacts) and its scores on synthetic signals with known contacts."""
from __future__ import annotations

import numpy as np
import pytest

from miccheck_data.contact_scores import interval_iou, match_onsets, score_take
from miccheck_data.contacts import ContactParams, detect_contacts

SR = 16_000


def _floor(rng, seconds, level=30.0):
    return level * rng.standard_normal(int(seconds * SR))


def _ring(n, f, t60, amp):
    t = np.arange(n) / SR
    return amp * np.exp(-6.91 * t / t60) * np.sin(2 * np.pi * f * t)


def _taps(rng, onsets_s, seconds=4.0):
    x = _floor(rng, seconds)
    for k, t0 in enumerate(onsets_s):
        s = int(t0 * SR)
        seg = _ring(x.size - s, 900.0 + 300 * k, 0.4, 3000.0)
        x[s:] += seg
    return x


def test_taps_over_rings_are_separate_onsets_within_20_ms():
    rng = np.random.default_rng(1)
    onsets = [0.4, 0.9, 1.35, 2.2, 3.1]   # each tap lands while the previous one still rings
    det = detect_contacts(_taps(rng, onsets), SR)
    assert len(det) == len(onsets)
    assert match_onsets([int(t * SR) for t in onsets], [a for a, _ in det], int(0.02 * SR)) == len(onsets)


def test_slow_press_is_one_interval_through_quiet_moments():
    rng = np.random.default_rng(2)
    x = _floor(rng, 4.0)
    a, b = int(1.0 * SR), int(3.0 * SR)
    env = np.ones(b - a)
    ramp = int(0.1 * SR)
    env[:ramp] = np.linspace(0, 1, ramp)
    tt = np.arange(b - a) / SR
    env *= 1.0 - np.exp(-0.5 * ((tt - 1.0) / 0.06) ** 2)   # a drag's speed reversal: quiet for ~0.1 s
    x[a:b] += 600.0 * env * rng.standard_normal(b - a)
    det = detect_contacts(x, SR)
    assert 1 <= len(det) <= 2 and det[0][0] < a + 0.05 * SR and det[-1][1] > b - 0.05 * SR
    assert interval_iou([(a, b)], det, x.size) > 0.9


def test_motor_sweep_is_not_contact():
    rng = np.random.default_rng(3)
    x = _floor(rng, 4.0)
    t = np.arange(x.size) / SR
    # a servo moving the arm in the air: smooth broadband rise and fall, +10 dB, and a gear whine
    env = 3.0 * np.exp(-0.5 * ((t - 2.0) / 0.12) ** 2)
    x += 30.0 * env * rng.standard_normal(x.size) + 60.0 * env * np.sin(2 * np.pi * (600 + 200 * t) * t)
    assert detect_contacts(x, SR) == []
    assert detect_contacts(_floor(rng, 4.0), SR) == []   # steady noise alone


@pytest.mark.parametrize("gain", [0.05, 1.0, 8.0])
def test_no_absolute_level_int16_float_and_stereo_agree(gain):
    rng = np.random.default_rng(4)
    onsets = [0.5, 1.5, 2.5]
    x = _taps(rng, onsets, seconds=3.0) * gain
    ref = detect_contacts(x, SR)
    assert len(ref) == 3
    pcm = np.clip(np.round(x), -32768, 32767).astype(np.int16)
    assert len(detect_contacts(pcm, SR)) == 3
    assert detect_contacts(np.stack([x, x], axis=1), SR) == ref


def test_short_and_silent_inputs():
    assert detect_contacts(np.zeros(10, np.int16), SR) == []
    assert detect_contacts(np.zeros(SR * 2, np.int16), SR) == []


def test_params_change_the_result():
    rng = np.random.default_rng(5)
    x = _taps(rng, [0.5, 1.5])
    assert len(detect_contacts(x, SR)) == 2
    assert detect_contacts(x, SR, ContactParams(onset_db=200.0, on_db=200.0, off_db=190.0)) == []


def test_scores():
    assert match_onsets([100, 1000, 5000], [110, 990, 3000], 20) == 2
    assert match_onsets([100], [90, 110], 20) == 1            # one-to-one
    assert interval_iou([(0, 100)], [(50, 150)], 200) == pytest.approx(50 / 150)
    assert interval_iou([], [], 10) == 1.0
    s = score_take([(0, 100)], [(5, 90), (150, 160)], 200, 20)
    assert (s["true"], s["detected"], s["matched"], s["detected_samples"]) == (1, 2, 1, 95)


def test_intervals_are_sorted_and_disjoint_on_a_busy_signal():
    rng = np.random.default_rng(6)
    x = _taps(rng, [0.3, 0.45, 0.62, 0.8, 1.0, 1.9, 2.05])
    x[int(2.5 * SR):int(3.6 * SR)] += 800.0 * rng.standard_normal(int(3.6 * SR) - int(2.5 * SR))
    det = detect_contacts(x, SR)
    assert len(det) >= 5
    assert all(a < b for a, b in det) and all(b0 <= a1 for (_, b0), (a1, _) in zip(det[:-1], det[1:]))
