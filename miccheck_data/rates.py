"""Degraded recordings: streams that delivered well below their nominal rate.

A stream is *degraded* when it holds fewer than ``DEGRADED_BELOW`` (80 %) of the
items its nominal rate promises over the episode's duration:

- ``robot``: control rows vs ``control_rate_hz`` x duration;
- ``cameras/<name>``: frames vs ``fps`` x duration;
- ``audio/<name>``: samples vs ``sample_rate`` x duration.

80 % leaves room for the normal losses of a healthy rig (a late first frame, a
retried servo reply, a 1-block audio gap) while catching a bus that answers one
read in ten or a camera that stalls for a fifth of the episode. Streams too short
to judge (fewer than ``MIN_EXPECTED`` items expected) are never flagged.

The recorder writes the result into the episode's notes at close (key
``degraded``); ``miccheck info`` shows it and ``miccheck validate`` warns (a
warning, not a problem: a degraded episode is intact, just thin). All three use
:func:`check_rates`.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["DEGRADED_BELOW", "MIN_EXPECTED", "StreamRate", "check_rates", "episode_rates", "degraded_streams"]

DEGRADED_BELOW = 0.8  # fraction of the nominal item count under which a stream is degraded
MIN_EXPECTED = 10  # streams expected to hold fewer items than this are not judged


@dataclass(frozen=True)
class StreamRate:
    """One stream's delivery: ``count`` items where ``nominal_hz`` x ``duration_s`` were expected."""

    stream: str  # "robot", "cameras/front", "audio/pin_mic"
    count: int
    nominal_hz: float
    duration_s: float

    @property
    def expected(self) -> float:
        return self.nominal_hz * self.duration_s

    @property
    def ratio(self) -> float:
        return self.count / self.expected if self.expected > 0 else 1.0

    def to_json(self) -> dict:
        return {"stream": self.stream, "count": int(self.count), "expected": round(self.expected, 1),
                "nominal_hz": self.nominal_hz, "ratio": round(self.ratio, 4)}

    def describe(self) -> str:
        unit = {"robot": "control rows"}.get(self.stream, "samples" if self.stream.startswith("audio/") else "frames")
        return (f"{self.count} {unit} in {self.duration_s:.2f} s, {self.ratio:.0%} of the nominal "
                f"{self.nominal_hz:g} Hz (degraded: below {DEGRADED_BELOW:.0%})")

    def __str__(self) -> str:
        return f"{self.stream}: {self.describe()}"


def check_rates(counts: dict[str, tuple[int, float]], duration_s: float, *,
                threshold: float = DEGRADED_BELOW) -> list[StreamRate]:
    """The degraded streams among ``counts`` (stream -> (items, nominal Hz)) over ``duration_s``."""
    out = []
    for stream, (count, nominal_hz) in counts.items():
        r = StreamRate(stream, int(count), float(nominal_hz), float(duration_s))
        if nominal_hz and nominal_hz > 0 and r.expected >= MIN_EXPECTED and r.ratio < threshold:
            out.append(r)
    return out


def episode_rates(ep) -> tuple[dict[str, tuple[int, float]], float]:
    """Item counts with their nominal rates, and the duration, of an open :class:`EpisodeReader`."""
    counts: dict[str, tuple[int, float]] = {}
    if ep.has_robot:
        counts["robot"] = (len(ep.robot), float(ep.control_rate_hz or 0.0))
    for name in ep.camera_names:
        c = ep.camera(name)
        counts[f"cameras/{name}"] = (len(c), float(c.fps or 0.0))
    for name in ep.audio_names:
        a = ep.audio(name)
        counts[f"audio/{name}"] = (a.n_samples, float(a.sample_rate))
    return counts, ep.duration_s


def degraded_streams(ep, *, threshold: float = DEGRADED_BELOW) -> list[StreamRate]:
    """The degraded streams of an open :class:`EpisodeReader` (see the module docstring)."""
    counts, duration_s = episode_rates(ep)
    return check_rates(counts, duration_s, threshold=threshold)
