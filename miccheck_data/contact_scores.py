"""Scores of detected contact intervals against true ones: onset precision / recall within a tolerance
and interval IoU. Pure numpy; intervals are ``[(start, stop), ...)`` in samples."""
from __future__ import annotations

import numpy as np

__all__ = ["match_onsets", "interval_iou", "score_take"]


def match_onsets(true_on, det_on, tol: int) -> int:
    """Number of one-to-one matches between true and detected onsets (samples) within ``tol`` samples
    (greedy by distance, which is optimal for 1-D points with one tolerance)."""
    t = np.asarray(sorted(true_on), np.int64)
    d = np.asarray(sorted(det_on), np.int64)
    if not t.size or not d.size:
        return 0
    pairs = sorted((abs(int(a) - int(b)), i, j) for i, a in enumerate(t) for j, b in enumerate(d)
                   if abs(int(a) - int(b)) <= tol)
    used_t, used_d, n = set(), set(), 0
    for _, i, j in pairs:
        if i not in used_t and j not in used_d:
            used_t.add(i); used_d.add(j); n += 1
    return n


def _mask(intervals, n: int) -> np.ndarray:
    m = np.zeros(n, bool)
    for a, b in intervals:
        m[max(0, int(a)):max(0, min(n, int(b)))] = True
    return m


def interval_iou(true_iv, det_iv, n: int) -> float:
    """Intersection over union of the two sets of intervals over ``n`` samples (1.0 when both empty)."""
    t, d = _mask(true_iv, n), _mask(det_iv, n)
    union = int((t | d).sum())
    return 1.0 if union == 0 else float((t & d).sum()) / union


def score_take(true_iv, det_iv, n: int, tol: int) -> dict:
    """One take: true / detected / matched onsets, IoU, and detected seconds-as-samples of contact."""
    tp = match_onsets([a for a, _ in true_iv], [a for a, _ in det_iv], tol)
    return {"true": len(true_iv), "detected": len(det_iv), "matched": tp,
            "iou": interval_iou(true_iv, det_iv, n), "detected_samples": int(_mask(det_iv, n).sum())}
