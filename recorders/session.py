"""RecordingSession: the control loop that turns devices (or stand-ins) into MicCheck episodes.

One thread runs the control loop at the nominal rate (50 Hz by default): read
the follower, ask the action source (leader arm, policy, script) for a
command, write it, queue the robot row. A second thread, :class:`StreamPump`,
owns the episode writer: it drains the cameras (each at its own rate, already
JPEG-encoded in their threads) and the microphones (blocks timed by
:class:`~recorders.audio.AudioClock`), routes everything captured inside the
episode's time window to the writer, watches for stalled streams, and keeps
the live meters. So the writer is only ever called from one thread and its
once-a-second flush never delays a control tick.

The session never opens a device: it is handed objects with small
interfaces (a follower with ``read_joints``/``write_joints``, an action
source with ``next_action``, cameras with ``latest``/``drain``, audio sources
with ``read_blocks``), so the same code records real hardware and the
stand-ins in :mod:`recorders.standins`.

Episode controls (when stdin is a terminal; keys are read without blocking):
``s``/Enter/Right = stop and save, ``r``/Left = discard and re-record,
``d`` = discard and move on, ``y``/``n`` = mark success/failure, ``q``/Esc =
save and quit; during the reset pause Enter/``s`` starts the next episode at
once. Without a terminal the planned episodes are recorded back to back with
the reset pause, and nothing waits for a key.

Faults: every failed bus attempt (retried or not) becomes a ``fault`` event;
per-bus totals go into the episode's ``notes`` (JSON) and an
``episode_summary`` event. A bus with no successful transaction for
``bus_dead_s`` ends the episode cleanly (everything recorded so far is saved,
the notes say why) and raises :class:`BusDeadError` from :meth:`record`.
"""
from __future__ import annotations

import collections
import json
import math
import os
import queue
import select
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from miccheck_data.errors import DiskFullError, is_disk_full
from miccheck_data.rates import check_rates
from miccheck_data.writer import RobotSpec

from .camera import StallDetector
from .sources import Observation

__all__ = [
    "BusDeadError", "BusMonitor", "EpisodePlan", "EpisodeResult", "KeyReader", "RecorderError",
    "RecordingSession", "StatusLine", "StreamPump",
]

NS = 1_000_000_000


class RecorderError(RuntimeError):
    """A recording could not continue."""


class BusDeadError(RecorderError):
    """A servo bus stopped answering."""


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
    end_reason: str  # completed, stopped, quit, interrupted, error, discarded, rerecord
    saved: bool
    duration_s: float
    error: str | None = None
    summary: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- bus accounting


def _bus_errors():
    try:
        from .so101.bus import BusError

        return (BusError,)
    except Exception:  # scservo_sdk missing: no Feetech bus can exist either
        return ()


class BusMonitor:
    """Turn one bus's statistics into fault events, per-episode totals and a dead-bus verdict (pure logic).

    Call :meth:`record` after every operation on the bus with the exception it
    raised (or None); it returns ``(kind, data)`` events to log.
    """

    def __init__(self, name: str, bus, *, dead_after_s: float = 1.0):
        self.name = name
        self.bus = bus
        self.dead_after_ns = int(dead_after_s * NS)
        self._snap = collections.Counter(bus.stats.faults)
        self._base = self._stats()
        self.last_ok_ns: int | None = None
        self.since_ns: int | None = None
        self.consecutive_failures = 0
        self.failed_ops = 0
        self.fault_events = 0
        self.last_error: str | None = None

    def _stats(self) -> dict:
        return self.bus.stats.as_dict()

    @property
    def port(self) -> str:
        return str(getattr(self.bus, "port", "?"))

    def begin(self, now_ns: int) -> None:
        """Start per-episode totals."""
        self._base = self._stats()
        self._snap = collections.Counter(self.bus.stats.faults)
        self.failed_ops = 0
        self.fault_events = 0
        self.since_ns = now_ns
        if self.last_ok_ns is None:
            self.last_ok_ns = now_ns

    def record(self, now_ns: int, exc: BaseException | None) -> list[tuple[str, dict]]:
        faults = collections.Counter(self.bus.stats.faults)
        new = faults - self._snap
        self._snap = faults
        events = []
        for kind, n in sorted(new.items()):
            for _ in range(n):
                events.append(("fault", {"bus": self.name, "port": self.port, "fault": kind,
                                         "outcome": "failed" if exc is not None else "retried"}))
        if exc is None:
            self.last_ok_ns = now_ns
            self.consecutive_failures = 0
        else:
            self.consecutive_failures += 1
            self.failed_ops += 1
            self.last_error = str(exc)
            data = {"bus": self.name, "port": self.port, "fault": "operation_failed", "outcome": "failed",
                    "error": str(exc), "error_type": type(exc).__name__}
            for attr in ("servo_id", "register", "attempts"):
                if getattr(exc, attr, None) is not None:
                    data[attr] = getattr(exc, attr)
            events.append(("fault", data))
        self.fault_events += len(events)
        return events

    def is_dead(self, now_ns: int) -> bool:
        ref = self.last_ok_ns if self.last_ok_ns is not None else self.since_ns
        return self.consecutive_failures >= 2 and ref is not None and now_ns - ref > self.dead_after_ns

    def totals(self) -> dict:
        """What happened on this bus since :meth:`begin`."""
        now, base = self._stats(), self._base
        out: dict = {}
        for key, value in now.items():  # whatever counters this bus version keeps
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                out[key] = value - base.get(key, 0)
            elif isinstance(value, dict):
                d = collections.Counter(value)
                d.subtract(collections.Counter(base.get(key, {})))
                out[key] = {k: v for k, v in d.items() if v}
        out["port"] = self.port
        out["fault_events"] = self.fault_events
        return out


# --------------------------------------------------------------------------- terminal


class KeyReader:
    """Non-blocking single-key reads from a terminal (termios cbreak + select).

    Disabled (``poll()`` returns nothing) when the stream is not a TTY.
    Keys come back as names: letters, ``enter``, ``space``, ``esc``, ``left``, ``right``.
    """

    _SEQ = {"\x1b[C": "right", "\x1b[D": "left", "\x1b[A": "up", "\x1b[B": "down"}

    def __init__(self, stream=None, enabled: bool | None = None):
        self.stream = stream if stream is not None else sys.stdin
        try:
            self.fd = self.stream.fileno()
            tty = os.isatty(self.fd)
        except (AttributeError, OSError, ValueError):
            self.fd, tty = None, False
        self.enabled = tty if enabled is None else (enabled and tty)
        self._old = None

    def __enter__(self) -> "KeyReader":
        if self.enabled:
            import termios
            import tty

            self._old = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._old)
            self._old = None

    def poll(self) -> list[str]:
        if not self.enabled:
            return []
        data = b""
        while select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, 64)
            if not chunk:
                break
            data += chunk
        return self.parse(data.decode("utf-8", "replace"))

    @classmethod
    def parse(cls, text: str) -> list[str]:
        keys, i = [], 0
        while i < len(text):
            if text[i] == "\x1b":
                seq = text[i:i + 3]
                if seq in cls._SEQ:
                    keys.append(cls._SEQ[seq])
                    i += 3
                    continue
                keys.append("esc")
            elif text[i] in "\r\n":
                keys.append("enter")
            elif text[i] == " ":
                keys.append("space")
            else:
                keys.append(text[i].lower())
            i += 1
        return keys


class StatusLine:
    """One live status line on a terminal (rewritten in place), or plain lines every ``interval_s``."""

    def __init__(self, stream=None, *, interval_s: float | None = None, enabled: bool = True):
        self.stream = stream if stream is not None else sys.stderr
        try:
            self.tty = self.stream.isatty()
        except (AttributeError, ValueError):
            self.tty = False
        self.interval_s = interval_s if interval_s is not None else (0.2 if self.tty else 1.0)
        self.enabled = enabled
        self._last = 0.0
        self._shown = False

    def update(self, text: str, *, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < self.interval_s:
            return
        self._last = now
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
            self._shown = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def message(self, text: str) -> None:
        """A line that stays (ends the live line first)."""
        if not self.enabled:
            return
        if self.tty and self._shown:
            self.stream.write("\r\x1b[K")
            self._shown = False
        self.stream.write(text + "\n")
        self.stream.flush()


def _fmt_db(x: float) -> str:
    return " -inf" if not math.isfinite(x) else f"{x:5.1f}"


# --------------------------------------------------------------------------- stream pump


class StreamPump(threading.Thread):
    """Drains cameras and microphones, feeds the current episode's writer (the only thread that does).

    Between episodes it keeps draining (so nothing piles up) and keeps the
    meters and stall detectors running. ``attach(writer, start_ns)`` starts
    routing, ``detach(stop_ns)`` waits until every microphone has finalized
    blocks past ``stop_ns`` (bounded), writes the rest and stops routing.
    """

    def __init__(self, cameras: dict, audio: dict, *, period_s: float = 0.01, stall_s: float = 0.5):
        super().__init__(name="stream-pump", daemon=True)
        self.cameras = dict(cameras)
        self.audio = dict(audio)
        self.period_s = period_s
        self._lock = threading.Lock()
        self._robot_q: queue.SimpleQueue = queue.SimpleQueue()
        self._event_q: queue.SimpleQueue = queue.SimpleQueue()
        self._writer = None
        self._start_ns = 0
        self._stop_ns: int | None = None
        self._detach_deadline = 0
        self._detached = threading.Event()
        self._halt = threading.Event()
        self.error: BaseException | None = None
        self.cam_stall = {n: StallDetector(max(int(stall_s * NS), 5 * c.period_ns)) for n, c in self.cameras.items()}
        self.mic_stall = {n: StallDetector(int(stall_s * NS)) for n in self.audio}
        self._cam_error_reported: set = set()
        self._ep: dict = {}
        self.totals = {"audio_gaps": 0, "audio_overflows": 0}

    # -- control-thread API
    def put_robot(self, t_ns: int, state, action) -> None:
        self._robot_q.put((t_ns, state, action))

    def put_event(self, t_ns: int, kind: str, **data) -> None:
        self._event_q.put((t_ns, kind, data))

    def attach(self, writer, start_ns: int) -> None:
        with self._lock:
            self._writer = writer
            self._start_ns = int(start_ns)
            self._stop_ns = None
            self._detached.clear()
            self._ep = {
                "cameras": {n: {"frames": 0, "dropped_at_start": c.dropped, "stalls": 0, "stalled_s": 0.0}
                            for n, c in self.cameras.items()},
                "audio": {n: {"blocks": 0, "samples": 0, "gap_blocks": 0, "overflow_blocks": 0, "stalls": 0,
                              "first_ns": None, "last_ns": None} for n in self.audio},
            }
        for n, det in self.cam_stall.items():
            if det.stalled:
                self.put_event(start_ns, "camera_stall", camera=n, since_ns=det.stalled_since_ns,
                               note="camera was not delivering when the episode started")
        for n, det in self.mic_stall.items():
            if det.stalled:
                self.put_event(start_ns, "audio_stall", mic=n, since_ns=det.stalled_since_ns)

    def detach(self, stop_ns: int, *, timeout_s: float = 1.5) -> dict:
        """Finish the episode's streams up to ``stop_ns``; returns per-stream episode statistics."""
        with self._lock:
            self._stop_ns = int(stop_ns)
            self._detach_deadline = time.monotonic_ns() + int(timeout_s * NS)
        if not self._detached.wait(timeout_s + 2.0):
            # The pump thread is wedged (or died): take the writer back anyway.
            with self._lock:
                self._writer = None
            if self.error is None:
                self.error = RecorderError("stream pump did not finish the episode in time")
        return self._episode_stats()

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=3.0)

    def level_dbfs(self) -> dict[str, float]:
        return {n: s.level_dbfs for n, s in self.audio.items()}

    def audio_window(self, name: str | None, seconds: float) -> np.ndarray:
        """Newest samples of a microphone (the first when ``name`` is None), for observations."""
        if not self.audio:
            return np.zeros((0, 1), dtype=np.int16)
        src = self.audio[name] if name is not None else next(iter(self.audio.values()))
        return src.latest_samples(seconds)

    def episode_dropped_frames(self) -> int:
        ep = self._ep.get("cameras", {})
        return sum(max(0, c.dropped - ep[n]["dropped_at_start"]) for n, c in self.cameras.items() if n in ep)

    def episode_audio_gaps(self) -> int:
        return sum(a["gap_blocks"] + a["overflow_blocks"] for a in self._ep.get("audio", {}).values())

    # -- the thread
    def run(self) -> None:
        while not self._halt.is_set():
            t0 = time.monotonic()
            try:
                self._cycle()
            except Exception as exc:  # never die silently: the control loop checks .error
                self.error = exc
                with self._lock:
                    self._writer = None
                self._detached.set()
            dt = time.monotonic() - t0
            self._halt.wait(max(0.0, self.period_s - dt))
        try:
            self._cycle()
        except Exception as exc:
            self.error = self.error or exc

    def _in_window(self, t: int) -> bool:
        return t >= self._start_ns and (self._stop_ns is None or t < self._stop_ns)

    def _cycle(self) -> None:
        with self._lock:
            writer, stop_ns, deadline, ep = self._writer, self._stop_ns, self._detach_deadline, self._ep
        now = time.monotonic_ns()
        # Robot rows and events (queued by the control loop).
        while True:
            try:
                t, state, action = self._robot_q.get_nowait()
            except queue.Empty:
                break
            if writer is not None:
                writer.append_robot(t, state, action)
        # Cameras.
        for n, cam in self.cameras.items():
            frames = cam.drain()
            if writer is not None:
                for fr in frames:
                    if self._in_window(fr.time_ns):
                        if fr.jpeg is not None:
                            writer.append_frame(n, None, fr.time_ns, jpeg=fr.jpeg)
                        else:
                            writer.append_frame(n, fr.rgb, fr.time_ns)
                        ep["cameras"][n]["frames"] += 1
            change = self.cam_stall[n].update(now, cam.last_frame_ns)
            if change == "stalled":
                self.put_event(now, "camera_stall", camera=n, last_frame_ns=cam.last_frame_ns,
                               frames_so_far=cam.delivered, timeout_s=self.cam_stall[n].timeout_ns / NS)
                if writer is not None:
                    ep["cameras"][n]["stalls"] += 1
            elif change == "resumed":
                stalled_s = (cam.last_frame_ns - (self.cam_stall[n].stalled_since_ns or cam.last_frame_ns)) / NS
                self.put_event(now, "camera_resume", camera=n, stalled_s=round(stalled_s, 3))
                if writer is not None:
                    ep["cameras"][n]["stalled_s"] += stalled_s
            if cam.error and n not in self._cam_error_reported:
                self._cam_error_reported.add(n)
                self.put_event(now, "camera_error", camera=n, error=cam.error)
        # Microphones.
        mics_done = True
        for n, src in self.audio.items():
            blocks = src.read_blocks(now)
            for b in blocks:
                if b.flags:
                    self.totals["audio_gaps" if b.flags & 2 else "audio_overflows"] += 1
                if writer is not None and self._in_window(b.host_time_ns):
                    writer.append_audio(n, b.pcm, b.host_time_ns, b.flags)
                    a = ep["audio"][n]
                    a["blocks"] += 1
                    a["samples"] += b.n_samples
                    a["gap_blocks"] += bool(b.flags & 2)
                    a["overflow_blocks"] += bool(b.flags & 1)
                    a["first_ns"] = a["first_ns"] if a["first_ns"] is not None else b.host_time_ns
                    a["last_ns"] = b.host_time_ns
                    if b.flags:
                        self.put_event(b.host_time_ns, "audio_gap", mic=n, flags=int(b.flags),
                                       overflow=bool(b.flags & 1), gap=bool(b.flags & 2))
            change = self.mic_stall[n].update(now, src.last_arrival_ns)
            if change == "stalled":
                self.put_event(now, "audio_stall", mic=n, last_callback_ns=src.last_arrival_ns,
                               timeout_s=self.mic_stall[n].timeout_ns / NS)
                if writer is not None:
                    ep["audio"][n]["stalls"] += 1
            elif change == "resumed":
                self.put_event(now, "audio_resume", mic=n)
            fin = src.finalized_until_ns
            if stop_ns is not None and (fin is None or fin < stop_ns) and not self.mic_stall[n].stalled:
                mics_done = False
        while True:
            try:
                t, kind, data = self._event_q.get_nowait()
            except queue.Empty:
                break
            if writer is not None:
                writer.add_event(t, kind, **data)
        if writer is not None and stop_ns is not None and (mics_done or now >= deadline):
            if not mics_done:
                self.put_event(stop_ns, "note", text="audio not finalized up to the episode end in time")
            with self._lock:
                self._writer = None
            self._detached.set()

    def _episode_stats(self) -> dict:
        ep = self._ep
        out = {"cameras": {}, "audio": {}}
        for n, cam in self.cameras.items():
            c = dict(ep["cameras"][n])
            c["dropped"] = max(0, cam.dropped - c.pop("dropped_at_start"))
            c["stalled_s"] = round(c["stalled_s"], 3)
            c["stalled_at_end"] = self.cam_stall[n].stalled
            c["fps_nominal"] = cam.fps
            if cam.error:
                c["error"] = cam.error
            out["cameras"][n] = c
        for n, src in self.audio.items():
            a = dict(ep["audio"][n])
            first, last = a.pop("first_ns"), a.pop("last_ns")
            span = (last - first) / NS if first is not None and last is not None and last > first else 0.0
            a["span_s"] = round(span, 3)
            a["sample_rate"] = src.sample_rate
            a["latency_compensation_s"] = src.latency_ns / NS
            a["stalled_at_end"] = self.mic_stall[n].stalled
            out["audio"][n] = a
        return out


# --------------------------------------------------------------------------- the session


class RecordingSession:
    """Record episodes into a :class:`~miccheck_data.Dataset` from a follower, an action source,
    cameras and microphones (any of them may be absent).

    ``follower``: ``read_joints() -> float32 (J,)``, ``write_joints(goal) -> sent``, ``joint_names``,
    ``bus``. ``action_source``: ``next_action(observation)`` (a ``.bus`` is monitored too).
    ``cameras``/``audio``: name -> source (see :mod:`recorders.camera`, :mod:`recorders.audio`);
    the session starts and stops them.

    Example::

        with RecordingSession(ds, follower=f, action_source=LeaderArmSource(leader),
                              cameras={"front": cam}, audio={"pin_mic": mic}) as s:
            results = s.record([EpisodePlan(10, {"object": "glass_cup"})] * 5, reset_seconds=5)
    """

    def __init__(self, dataset, *, follower=None, action_source=None, cameras: dict | None = None,
                 audio: dict | None = None, rate_hz: float = 50.0, task: str = "", robot_type: str = "so101",
                 interactive: bool | None = None, status_stream=None, status: bool = True,
                 bus_dead_s: float = 1.0, stall_s: float = 0.5, state_units: str = "deg",
                 flush_interval_s: float = 1.0, key_reader: KeyReader | None = None):
        if rate_hz <= 0:
            raise ValueError("rate_hz must be positive")
        self.dataset = dataset
        self.follower = follower
        self.action_source = action_source
        self.cameras = dict(cameras or {})
        self.audio = dict(audio or {})
        self.rate_hz = float(rate_hz)
        self.task = task
        self.robot_type = robot_type
        self.state_units = state_units
        self.flush_interval_s = flush_interval_s
        self.keys = key_reader or KeyReader(enabled=interactive)
        self.interactive = self.keys.enabled
        self.status = StatusLine(status_stream, enabled=status)
        self.monitors: dict[str, BusMonitor] = {}
        for name, obj in (("follower", follower), ("leader", action_source)):
            bus = getattr(obj, "bus", None)
            if bus is not None and hasattr(bus, "stats"):
                self.monitors[name] = BusMonitor(name, bus, dead_after_s=bus_dead_s)
        self.pump = StreamPump(self.cameras, self.audio, stall_s=stall_s)
        self._bus_errors = _bus_errors()
        self._started = False
        self._recording = False
        self._ctl: dict = {"success": None}
        self._last_sent: np.ndarray | None = None
        self.results: list[EpisodeResult] = []

    # -- lifecycle
    def start(self) -> "RecordingSession":
        if self._started:
            return self
        started = []
        try:
            for src in list(self.audio.values()) + list(self.cameras.values()):
                src.start()
                started.append(src)
        except Exception:
            for src in started:
                try:
                    src.stop()
                except Exception:
                    pass
            raise
        self.pump.start()
        self._started = True
        return self

    def close(self) -> None:
        if not self._started:
            return
        self._started = False
        self.pump.stop()
        for src in list(self.cameras.values()) + list(self.audio.values()):
            try:
                src.stop()
            except Exception:
                pass

    def __enter__(self) -> "RecordingSession":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- recording
    def record(self, plans: list[EpisodePlan], *, reset_seconds: float = 5.0) -> list[EpisodeResult]:
        """Record the planned episodes with a reset pause between them; returns one result per attempt.

        Raises :class:`BusDeadError` (after saving the episode) when a bus stops answering,
        and re-raises KeyboardInterrupt after saving the current episode.
        """
        self.start()
        with self.keys:
            if self.interactive:
                self.status.message("keys: s/Enter stop+save  r re-record  d discard  y/n success  q quit")
            i = 0
            first = True
            while i < len(plans):
                if not first and reset_seconds > 0:
                    if self._reset_pause(reset_seconds, i, len(plans)) == "quit":
                        break
                first = False
                res = self.record_episode(plans[i], index=i, total=len(plans))
                self.results.append(res)
                if res.end_reason == "rerecord":
                    continue
                i += 1
                if res.end_reason in ("quit", "interrupted", "error"):
                    break
        return self.results

    def _reset_pause(self, seconds: float, next_index: int, total: int) -> str | None:
        self.status.message(f"reset: {seconds:g} s before episode {next_index + 1}/{total}"
                            + (" (Enter to start now, q to quit)" if self.interactive else ""))
        end = time.monotonic_ns() + int(seconds * NS)
        for m in self.monitors.values():
            m.begin(time.monotonic_ns())
        outcome = self._loop(end_ns=end, writer=None, label=f"reset before {next_index + 1}/{total}")
        return "quit" if outcome == "quit" else None

    def _robot_spec(self) -> RobotSpec | None:
        if self.follower is None:
            return None
        return RobotSpec(joint_names=tuple(getattr(self.follower, "joint_names", ())), state_units=self.state_units)

    def record_episode(self, plan: EpisodePlan, *, index: int = 0, total: int = 1) -> EpisodeResult:
        """Record one episode (no reset pause). See :meth:`record` for errors."""
        self.start()
        if self.pump.error is not None:
            raise RecorderError(f"stream pump failed: {self.pump.error}")
        labels = {k: str(v) for k, v in plan.labels.items()}
        writer = self.dataset.new_episode(
            task=plan.task if plan.task is not None else self.task, robot_type=self.robot_type,
            control_rate_hz=self.rate_hz, labels=labels,
            audio={n: s.spec for n, s in self.audio.items()},
            cameras={n: c.spec for n, c in self.cameras.items()},
            robot=self._robot_spec(), flush_interval_s=self.flush_interval_s,
        )
        start_ns = time.monotonic_ns()
        for m in self.monitors.values():
            m.begin(start_ns)
        self.pump.attach(writer, start_ns)
        label_text = ",".join(f"{k}={v}" for k, v in labels.items() if v) or "-"
        self.status.message(f"episode {index + 1}/{total} ({writer.episode_id}, {label_text}): "
                            f"recording {plan.seconds:g} s")
        self.pump.put_event(start_ns, "episode_start", index=index, seconds=plan.seconds, labels=labels)
        self._ctl = {"success": None}
        outcome, error, interrupted = "completed", None, None
        try:
            outcome = self._loop(end_ns=start_ns + int(plan.seconds * NS), writer=writer,
                                 label=f"ep {index + 1}/{total}", start_ns=start_ns)
        except BusDeadError as exc:
            outcome, error = "error", exc
        except KeyboardInterrupt as exc:
            outcome, interrupted = "interrupted", exc
        except Exception as exc:  # a policy, a writer error...: save what we have, say why
            outcome, error = "error", exc
        stop_ns = time.monotonic_ns()
        if self.pump.error is not None and error is None:
            outcome, error = "error", RecorderError(f"writing the episode failed: {self.pump.error}")
        discard = outcome in ("discarded", "rerecord")
        self.pump.put_event(stop_ns, "episode_end", reason=outcome, error=None if error is None else str(error))
        streams = self.pump.detach(stop_ns)
        summary = self._summary(outcome, error, start_ns, stop_ns, streams, plan)
        degraded = self._degraded(summary, streams)
        summary["degraded"] = [d.to_json() for d in degraded]
        path = None
        saved = False
        try:
            if discard:
                writer.discard()
            else:
                writer.add_event(stop_ns, "episode_summary", **summary)
                path = writer.close(success=self._ctl["success"], notes=json.dumps(summary, sort_keys=True, default=str))
                saved = True
        except Exception as exc:
            self._save_failed(writer, exc)
        dur = (stop_ns - start_ns) / NS
        verb = {"rerecord": "discarded, re-recording", "discarded": "discarded"}.get(outcome, f"saved ({outcome})")
        msg = (f"episode {index + 1}/{total} {writer.episode_id}: {verb}, {dur:.1f} s, "
               f"{summary['control']['achieved_hz']:.1f} Hz, {summary['faults_total']} faults, "
               f"{sum(c['dropped'] for c in streams['cameras'].values())} dropped frames, "
               f"{sum(a['gap_blocks'] + a['overflow_blocks'] for a in streams['audio'].values())} audio gaps")
        self.status.message(msg)
        for d in degraded if saved else ():
            self.status.message(f"warning: episode {writer.episode_id} is degraded: {d}")
        if error is not None:
            self.status.message(f"error: {error}")
        result = EpisodeResult(index, writer.episode_id, path, outcome, saved, dur,
                               None if error is None else str(error), summary)
        if interrupted is not None:
            self.results.append(result)
            raise interrupted
        if isinstance(error, BusDeadError):
            self.results.append(result)
            raise error
        return result

    def _save_failed(self, writer, exc: Exception) -> None:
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
                raise DiskFullError(self.dataset.root, "manifest.json", f"disk full (No space left on device); {where}: "
                                    f"run `miccheck recover {self.dataset.root}` once there is free space") from None
            raise RecorderError(f"{where} ({exc}): run `miccheck recover {self.dataset.root}`") from exc
        kept = writer.abort()
        raise RecorderError(f"episode {writer.episode_id}: could not be saved: {exc}; the recording up to its last "
                            f"flush is kept in {kept}: run `miccheck recover` on it") from exc

    def _degraded(self, summary: dict, streams: dict) -> list:
        """Streams that delivered below the degraded threshold (see miccheck_data.rates)."""
        counts = {}
        if self.follower is not None:
            counts["robot"] = (summary["control"]["rows"], self.rate_hz)
        for n, c in streams["cameras"].items():
            counts[f"cameras/{n}"] = (c["frames"], c["fps_nominal"])
        for n, a in streams["audio"].items():
            counts[f"audio/{n}"] = (a["samples"], a["sample_rate"])
        return check_rates(counts, summary["duration_s"])

    def _summary(self, outcome, error, start_ns, stop_ns, streams, plan) -> dict:
        c = self._ctl
        dur = max(1e-9, (stop_ns - start_ns) / NS)
        buses = {n: m.totals() for n, m in self.monitors.items()}
        return {
            "recorder": "recorders.session",
            "end_reason": outcome,
            "error": None if error is None else str(error),
            "duration_s": round(dur, 3),
            "user_notes": plan.notes,
            "state_units": f"{self.state_units} (gripper: % of its calibrated range)" if self.follower else None,
            "control": {
                "nominal_hz": self.rate_hz,
                "achieved_hz": round(c.get("rows", 0) / dur, 3),
                "ticks": c.get("ticks", 0), "rows": c.get("rows", 0),
                "missed_ticks": c.get("missed", 0), "overruns": c.get("overruns", 0),
                "max_tick_ms": round(c.get("max_tick_ns", 0) / 1e6, 3),
            },
            "buses": buses,
            "faults_total": sum(b["fault_events"] for b in buses.values()),
            "bus_errors": sum(m.failed_ops for m in self.monitors.values()),
            "cameras": streams["cameras"],
            "audio": streams["audio"],
        }

    # -- the control loop
    def _bus_op(self, name: str, fn, *args):
        """Run one bus operation; returns (value, exception), logging its faults as events."""
        mon = self.monitors.get(name)
        try:
            value, exc = fn(*args), None
        except self._bus_errors as e:
            value, exc = None, e
        if mon is not None:
            now = time.monotonic_ns()
            for kind, data in mon.record(now, exc):
                if self._recording:
                    self.pump.put_event(now, kind, **data)
            if mon.is_dead(now):
                silent = (now - (mon.last_ok_ns or now)) / NS
                raise BusDeadError(f"{name} bus on {mon.port} stopped answering: no successful transaction "
                                   f"for {silent:.1f} s; last error: {mon.last_error}")
        return value, exc

    def _loop(self, *, end_ns: int, writer, label: str, start_ns: int | None = None) -> str:
        """Run control ticks until ``end_ns`` or a key; records when ``writer`` is set. Returns the outcome."""
        self._recording = writer is not None
        period = int(NS / self.rate_hz)
        t_start = start_ns if start_ns is not None else time.monotonic_ns()
        c = self._ctl if writer is not None else {}
        c.update(ticks=0, rows=0, missed=0, overruns=0, max_tick_ns=0)
        rate_window: collections.deque = collections.deque(maxlen=int(self.rate_hz) + 1)
        k = 0
        while True:
            deadline = t_start + k * period
            now = time.monotonic_ns()
            if now >= end_ns:
                return "completed"
            if now < deadline:
                time.sleep((deadline - now) / NS)
                continue
            if now - deadline >= period:
                skipped = (now - deadline) // period
                c["overruns"] += int(skipped)
                k += int(skipped)
            k += 1
            tick0 = time.monotonic_ns()
            self._tick(c, t_start)
            tick_ns = time.monotonic_ns() - tick0
            c["max_tick_ns"] = max(c["max_tick_ns"], tick_ns)
            rate_window.append(tick0)
            if self.pump.error is not None and writer is not None:
                raise RecorderError(f"writing the episode failed: {self.pump.error}")
            outcome = self._keys(writer is not None)
            if outcome:
                return outcome
            self._show_status(label, t_start, end_ns, rate_window, c)

    def _tick(self, c: dict, t_start: int) -> None:
        c["ticks"] += 1
        state = None
        t_state = time.monotonic_ns()
        if self.follower is not None:
            t0 = time.monotonic_ns()
            state, exc = self._bus_op("follower", self.follower.read_joints)
            t_state = (t0 + time.monotonic_ns()) // 2
        frames = {}
        for n, cam in self.cameras.items():
            f = cam.latest()
            if f is not None:
                frames[n] = f
        obs = Observation(t_state, state, frames, self.pump.audio_window, (t_state - t_start) / NS)
        action = None
        if self.action_source is not None:
            if "leader" in self.monitors:
                action, _ = self._bus_op("leader", self.action_source.next_action, obs)
            else:
                action = self.action_source.next_action(obs)
        sent = None
        if action is not None and self.follower is not None:
            try:
                sent, _ = self._bus_op("follower", self.follower.write_joints, action)
            except ValueError as exc:  # wrong shape or NaN from a policy: do not move, say so
                if self._recording:
                    self.pump.put_event(time.monotonic_ns(), "bad_action", error=str(exc))
        if sent is not None:
            self._last_sent = np.asarray(sent, dtype=np.float32)
        if state is None:
            c["missed"] += 1
            return
        if self._last_sent is None:
            self._last_sent = np.asarray(state, dtype=np.float32)  # holding: the goal is where it is
        if self._recording:
            self.pump.put_robot(t_state, state, self._last_sent)
            c["rows"] += 1

    def _keys(self, recording: bool) -> str | None:
        for key in self.keys.poll():
            if key in ("q", "esc"):
                return "quit"
            if not recording:
                if key in ("enter", "space", "s", "right"):
                    return "skip"
                continue
            if key in ("s", "enter", "right"):
                return "stopped"
            if key in ("r", "left"):
                return "rerecord"
            if key == "d":
                return "discarded"
            if key in ("y", "n"):
                self._ctl["success"] = key == "y"
                self.status.message(f"marked {'success' if key == 'y' else 'failure'}")
        return None

    def _show_status(self, label: str, t_start: int, end_ns: int, window, c: dict) -> None:
        now = time.monotonic_ns()
        elapsed = (now - t_start) / NS
        total = (end_ns - t_start) / NS
        rate = (len(window) - 1) / ((window[-1] - window[0]) / NS) if len(window) > 1 and window[-1] > window[0] else 0.0
        levels = " ".join(f"{n} {_fmt_db(v)} dBFS" for n, v in self.pump.level_dbfs().items()) or "no mic"
        bus_err = sum(m.failed_ops for m in self.monitors.values())
        faults = sum(m.fault_events for m in self.monitors.values())
        dropped = self.pump.episode_dropped_frames() if self._recording else 0
        text = (f"{label} {elapsed:5.1f}/{total:.1f} s | {rate:5.1f}/{self.rate_hz:g} Hz | {levels} | "
                f"dropped {dropped} | bus errors {bus_err} ({faults} faults)")
        if self._recording and self._ctl.get("success") is not None:
            text += " | success" if self._ctl["success"] else " | failure"
        self.status.update(text)
