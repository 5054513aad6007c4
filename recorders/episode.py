"""One recorded episode: its plan, its result, the summary stored with it, and what a failed save means."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from miccheck_data.errors import DiskFullError, is_disk_full
from miccheck_data.rates import check_rates

from .errors import RecorderError

__all__ = ["EpisodePlan", "EpisodeResult", "degraded_streams", "episode_summary", "raise_save_failed"]


@dataclass
class EpisodePlan:
    """One episode to record: length, labels, optional task override and free notes."""

    seconds: float
    labels: dict = field(default_factory=dict)
    task: str | None = None
    notes: str = ""


@dataclass
class EpisodeResult:
    index: int  # position in the plan
    episode_id: str | None
    path: Path | None
    end_reason: str  # completed, stopped, quit, interrupted, error, discarded, rerecord, or a hook's reason
    saved: bool
    duration_s: float
    error: str | None = None
    summary: dict = field(default_factory=dict)
    success: bool | None = None
    labels: dict = field(default_factory=dict)  # as stored (plan labels + those a hook added at the end)


def episode_summary(*, outcome: str, error, duration_s: float, plan: EpisodePlan, ctl: dict, monitors: dict,
                    streams: dict, rate_hz: float, state_units: str | None) -> dict:
    """The JSON summary stored in the episode's ``notes`` and ``episode_summary`` event.

    ``ctl``: the control loop's counters (ticks, rows, missed, overruns, max_tick_ns);
    ``monitors``: bus name -> :class:`~recorders.bus_monitor.BusMonitor`; ``streams``: the pump's
    per-stream statistics (:meth:`~recorders.pump.StreamPump.detach`).
    """
    dur = max(1e-9, duration_s)
    buses = {n: m.totals() for n, m in monitors.items()}
    return {
        "recorder": "recorders.session",
        "end_reason": outcome,
        "error": None if error is None else str(error),
        "duration_s": round(dur, 3),
        "user_notes": plan.notes,
        "state_units": state_units,
        "control": {
            "nominal_hz": rate_hz,
            "achieved_hz": round(ctl.get("rows", 0) / dur, 3),
            "ticks": ctl.get("ticks", 0), "rows": ctl.get("rows", 0),
            "missed_ticks": ctl.get("missed", 0), "overruns": ctl.get("overruns", 0),
            "max_tick_ms": round(ctl.get("max_tick_ns", 0) / 1e6, 3),
        },
        "buses": buses,
        "faults_total": sum(b["fault_events"] for b in buses.values()),
        "bus_errors": sum(m.failed_ops for m in monitors.values()),
        "cameras": streams["cameras"],
        "audio": streams["audio"],
    }


def degraded_streams(summary: dict, streams: dict, robot_hz: float | None) -> list:
    """Streams that delivered below the degraded threshold (see miccheck_data.rates); no robot when None."""
    counts = {}
    if robot_hz is not None:
        counts["robot"] = (summary["control"]["rows"], robot_hz)
    for n, c in streams["cameras"].items():
        counts[f"cameras/{n}"] = (c["frames"], c["fps_nominal"])
    for n, a in streams["audio"].items():
        counts[f"audio/{n}"] = (a["samples"], a["sample_rate"])
    return check_rates(counts, summary["duration_s"])


def raise_save_failed(writer, root, exc: Exception) -> None:
    """Closing (or registering) the episode failed: keep what is on disk and raise a clear error.

    A failed write (a full disk) leaves the ``.partial`` as of its last flush, never deleted:
    ``miccheck recover`` rebuilds it. A file saved but not registered is registered by
    ``recover`` too. Raises :class:`~miccheck_data.errors.DiskFullError` for a full disk (the
    CLI prints it as ``miccheck: error: <file>: disk full ...``), else :class:`RecorderError`.
    """
    if writer.failed is not None:
        writer.abort()
        raise writer.failed from None
    if writer.closed:  # saved as .h5, the manifest update failed
        where = f"episode {writer.episode_id} was saved as {writer.path} but not registered"
        if is_disk_full(exc):
            raise DiskFullError(root, "manifest.json", f"disk full (No space left on device); {where}: "
                                f"run `miccheck recover {root}` once there is free space") from None
        raise RecorderError(f"{where} ({exc}): run `miccheck recover {root}`") from exc
    kept = writer.abort()
    raise RecorderError(f"episode {writer.episode_id}: could not be saved: {exc}; the recording up to its last "
                        f"flush is kept in {kept}: run `miccheck recover` on it") from exc
