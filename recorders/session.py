"""RecordingSession: the control loop that turns devices (or stand-ins, or a simulator) into MicCheck episodes.

At the nominal rate (50 Hz by default) it reads the follower, asks the action
source (leader arm, policy, script) for a command, writes it and queues the
robot row. A :class:`~recorders.pump.StreamPump` owns the episode writer: it
drains the cameras (each at its own rate) and the microphones (blocks timed by
:class:`~recorders.audio.AudioClock`) into the episode's time window.

Sans-IO: the episode logic (timing, buffering, key handling, outcomes, fault
accounting) takes time only from the injected ``clock`` (:mod:`recorders.clock`)
and never sleeps itself; it calls ``clock.sleep_until``. With the default
:class:`~recorders.clock.RealClock` the pump runs in its own thread (devices
deliver on theirs); with a stepped clock (a :class:`~recorders.clock.FakeClock`
in tests, a simulated rig whose clock advances with its steps) the session
services the pump inline after every tick: no thread, deterministic, as fast
as the computer allows.

The session never opens a device: it is handed objects with small
interfaces (a follower with ``read_joints``/``write_joints``, an action
source with ``next_action``, cameras with ``latest``/``drain``, audio sources
with ``read_blocks``), so the same code records real hardware, the stand-ins
in :mod:`recorders.standins` and the simulated rig in :mod:`recorders.sim`.
Rigs and action sources take part in episodes through optional hooks
(:class:`~recorders.sources.EpisodeHooks`: ``begin_episode``, ``episode_done``,
``pop_events``, ``end_episode``): reset a scene, end an episode from code, add
their own events, store success and extra labels.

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

import numpy as np

from miccheck_data.writer import RobotSpec

from .bus_monitor import BusMonitor, bus_errors
from .clock import Clock, RealClock
from .episode import EpisodePlan, EpisodeResult, degraded_streams, episode_summary, raise_save_failed
from .errors import BusDeadError, RecorderError
from .pump import StreamPump
from .sources import Observation
from .terminal import KeyReader, StatusLine, fmt_db

__all__ = [
    "BusDeadError", "BusMonitor", "EpisodePlan", "EpisodeResult", "KeyReader", "RecorderError",
    "RecordingSession", "StatusLine", "StreamPump",
]

NS = 1_000_000_000


class RecordingSession:
    """Record episodes into a :class:`~miccheck_data.Dataset` from a follower, an action source,
    cameras and microphones (any of them may be absent).

    ``follower``: ``read_joints() -> float32 (J,)``, ``write_joints(goal) -> sent``, ``joint_names``,
    ``bus``. ``action_source``: ``next_action(observation)`` (a ``.bus`` is monitored too).
    ``cameras``/``audio``: name -> source (see :mod:`recorders.camera`, :mod:`recorders.audio`);
    the session starts and stops them. ``clock``: see the module docstring (default real time).
    ``hooks``: objects with optional :class:`~recorders.sources.EpisodeHooks` methods (a simulated
    rig); the action source's hook methods are called too, after these.

    Example::

        with RecordingSession(ds, follower=f, action_source=LeaderArmSource(leader),
                              cameras={"front": cam}, audio={"pin_mic": mic}) as s:
            results = s.record([EpisodePlan(10, {"object": "glass_cup"})] * 5, reset_seconds=5)
    """

    def __init__(self, dataset, *, follower=None, action_source=None, cameras: dict | None = None,
                 audio: dict | None = None, rate_hz: float = 50.0, task: str = "", robot_type: str = "so101",
                 interactive: bool | None = None, status_stream=None, status: bool = True,
                 bus_dead_s: float = 1.0, stall_s: float = 0.5, state_units: str = "deg",
                 flush_interval_s: float = 1.0, key_reader: KeyReader | None = None,
                 clock: Clock | None = None, hooks=()):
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
        self.clock = clock if clock is not None else RealClock()
        self.hooks = list(hooks)
        self.keys = key_reader or KeyReader(enabled=interactive)
        self.interactive = self.keys.enabled
        self.status = StatusLine(status_stream, enabled=status)
        self.monitors: dict[str, BusMonitor] = {}
        for name, obj in (("follower", follower), ("leader", action_source)):
            bus = getattr(obj, "bus", None)
            if bus is not None and hasattr(bus, "stats"):
                self.monitors[name] = BusMonitor(name, bus, dead_after_s=bus_dead_s)
        self.pump = StreamPump(self.cameras, self.audio, clock=self.clock, stall_s=stall_s)
        self._bus_errors = bus_errors()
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

    # -- hooks
    def _call_hooks(self, name: str, *args) -> list:
        out = []
        for obj in [*self.hooks, self.action_source]:
            fn = getattr(obj, name, None) if obj is not None else None
            if callable(fn):
                out.append(fn(*args))
        return out

    def _hook_end_reason(self) -> str | None:
        return next((r for r in self._call_hooks("episode_done") if r), None)

    def _hook_events(self) -> None:
        for events in self._call_hooks("pop_events"):
            for t_ns, kind, data in events or ():
                if self._recording:
                    self.pump.put_event(int(t_ns), kind, **data)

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
        now = self.clock.now_ns()
        for m in self.monitors.values():
            m.begin(now)
        outcome = self._loop(end_ns=now + int(seconds * NS), writer=None, label=f"reset before {next_index + 1}/{total}")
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
        if self._call_hooks("begin_episode", plan, index):
            self._last_sent = None  # a hook reset the world: the goal is where the follower now is
        labels = {k: str(v) for k, v in plan.labels.items()}
        writer = self.dataset.new_episode(
            task=plan.task if plan.task is not None else self.task, robot_type=self.robot_type,
            control_rate_hz=self.rate_hz, labels=labels,
            audio={n: s.spec for n, s in self.audio.items()},
            cameras={n: c.spec for n, c in self.cameras.items()},
            robot=self._robot_spec(), flush_interval_s=self.flush_interval_s,
        )
        start_ns = self.clock.now_ns()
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
        stop_ns = self.clock.now_ns()
        if self.pump.error is not None and error is None:
            outcome, error = "error", RecorderError(f"writing the episode failed: {self.pump.error}")
        success, extra = self._ctl["success"], {}
        try:
            for end in self._call_hooks("end_episode", outcome):
                if end:
                    if success is None and end.get("success") is not None:
                        success = bool(end["success"])
                    extra.update({k: str(v) for k, v in (end.get("labels") or {}).items()})
            self._hook_events()  # what hooks saw during the last step, and at the end
        except Exception as exc:
            if error is None:
                outcome, error = "error", exc
        self._recording = False
        discard = outcome in ("discarded", "rerecord")
        self.pump.put_event(stop_ns, "episode_end", reason=outcome, error=None if error is None else str(error))
        streams = self.pump.detach(stop_ns)
        summary = episode_summary(
            outcome=outcome, error=error, duration_s=(stop_ns - start_ns) / NS, plan=plan, ctl=self._ctl,
            monitors=self.monitors, streams=streams, rate_hz=self.rate_hz,
            state_units=f"{self.state_units} (gripper: % of its calibrated range)" if self.follower else None)
        degraded = degraded_streams(summary, streams, self.rate_hz if self.follower is not None else None)
        summary["degraded"] = [d.to_json() for d in degraded]
        if extra:
            summary["labels_added"] = extra
        path = None
        saved = False
        try:
            if discard:
                writer.discard()
            else:
                writer.add_event(stop_ns, "episode_summary", **summary)
                path = writer.close(success=success, notes=json.dumps(summary, sort_keys=True, default=str),
                                    labels=extra or None)
                saved = True
        except Exception as exc:
            raise_save_failed(writer, self.dataset.root, exc)
        dur = (stop_ns - start_ns) / NS
        verb = {"rerecord": "discarded, re-recording", "discarded": "discarded"}.get(outcome, f"saved ({outcome})")
        msg = (f"episode {index + 1}/{total} {writer.episode_id}: {verb}, {dur:.1f} s, "
               f"{summary['control']['achieved_hz']:.1f} Hz, {summary['faults_total']} faults, "
               f"{sum(c['dropped'] for c in streams['cameras'].values())} dropped frames, "
               f"{sum(a['gap_blocks'] + a['overflow_blocks'] for a in streams['audio'].values())} audio gaps")
        if extra:
            msg += ", " + ",".join(f"{k}={v}" for k, v in extra.items())
        self.status.message(msg)
        for d in degraded if saved else ():
            self.status.message(f"warning: episode {writer.episode_id} is degraded: {d}")
        if error is not None:
            self.status.message(f"error: {error}")
        result = EpisodeResult(index, writer.episode_id, path, outcome, saved, dur,
                               None if error is None else str(error), summary, success, {**labels, **extra})
        if interrupted is not None:
            self.results.append(result)
            raise interrupted
        if isinstance(error, BusDeadError):
            self.results.append(result)
            raise error
        return result

    # -- the control loop
    def _bus_op(self, name: str, fn, *args):
        """Run one bus operation; returns (value, exception), logging its faults as events."""
        mon = self.monitors.get(name)
        try:
            value, exc = fn(*args), None
        except self._bus_errors as e:
            value, exc = None, e
        if mon is not None:
            now = self.clock.now_ns()
            for kind, data in mon.record(now, exc):
                if self._recording:
                    self.pump.put_event(now, kind, **data)
            if mon.is_dead(now):
                silent = (now - (mon.last_ok_ns or now)) / NS
                raise BusDeadError(f"{name} bus on {mon.port} stopped answering: no successful transaction "
                                   f"for {silent:.1f} s; last error: {mon.last_error}")
        return value, exc

    def _loop(self, *, end_ns: int, writer, label: str, start_ns: int | None = None) -> str:
        """Run control ticks until ``end_ns``, a key or a hook's end; records when ``writer`` is set.

        Tick ``k`` is due at ``t_start + k / rate``; late ticks that missed whole periods are skipped
        and counted as ``overruns``. Returns the outcome (an end reason).
        """
        clock = self.clock
        self._recording = writer is not None
        period = int(NS / self.rate_hz)
        t_start = start_ns if start_ns is not None else clock.now_ns()
        c = self._ctl if writer is not None else {}
        c.update(ticks=0, rows=0, missed=0, overruns=0, max_tick_ns=0)
        rate_window: collections.deque = collections.deque(maxlen=int(self.rate_hz) + 1)
        k = 0
        while True:
            deadline = t_start + k * period
            now = clock.now_ns()
            if now >= end_ns:
                return "completed"
            if now < deadline:
                clock.sleep_until(min(deadline, end_ns))
                continue
            if writer is not None:
                reason = self._hook_end_reason()
                if reason:
                    return reason
            if now - deadline >= period:
                skipped = (now - deadline) // period
                c["overruns"] += int(skipped)
                k += int(skipped)
            k += 1
            tick0 = clock.now_ns()
            self._tick(c, t_start)
            tick_ns = clock.now_ns() - tick0
            c["max_tick_ns"] = max(c["max_tick_ns"], tick_ns)
            rate_window.append(tick0)
            self._hook_events()
            if clock.stepped:
                self.pump.service(clock.now_ns())
            if self.pump.error is not None and writer is not None:
                raise RecorderError(f"writing the episode failed: {self.pump.error}")
            outcome = self._keys(writer is not None)
            if outcome:
                return outcome
            self._show_status(label, t_start, end_ns, rate_window, c)

    def _tick(self, c: dict, t_start: int) -> None:
        c["ticks"] += 1
        state = None
        t_state = self.clock.now_ns()
        if self.follower is not None:
            t0 = t_state
            state, exc = self._bus_op("follower", self.follower.read_joints)
            t_state = (t0 + self.clock.now_ns()) // 2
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
                    self.pump.put_event(self.clock.now_ns(), "bad_action", error=str(exc))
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
        now = self.clock.now_ns()
        elapsed = (now - t_start) / NS
        total = (end_ns - t_start) / NS
        rate = (len(window) - 1) / ((window[-1] - window[0]) / NS) if len(window) > 1 and window[-1] > window[0] else 0.0
        levels = " ".join(f"{n} {fmt_db(v)} dBFS" for n, v in self.pump.level_dbfs().items()) or "no mic"
        bus_err = sum(m.failed_ops for m in self.monitors.values())
        faults = sum(m.fault_events for m in self.monitors.values())
        dropped = self.pump.episode_dropped_frames() if self._recording else 0
        text = (f"{label} {elapsed:5.1f}/{total:.1f} s | {rate:5.1f}/{self.rate_hz:g} Hz | {levels} | "
                f"dropped {dropped} | bus errors {bus_err} ({faults} faults)")
        if self._recording and self._ctl.get("success") is not None:
            text += " | success" if self._ctl["success"] else " | failure"
        self.status.update(text)
