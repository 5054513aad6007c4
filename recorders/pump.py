"""StreamPump: drains cameras and microphones into the current episode's writer (the only caller of it).

Its logic is one :meth:`StreamPump.cycle` that takes ``now`` as an argument:
route every frame, block, robot row and event captured inside the episode's
time window to the writer, watch for stalled streams, keep per-episode counts.
Who calls it depends on the clock (:mod:`recorders.clock`):

* a real clock: :meth:`start` runs a thread that cycles every ``period_s``, so
  the writer's once-a-second flush never delays a control tick;
* a stepped clock (tests, simulated rigs): no thread; the session calls
  :meth:`service` after every control tick, and :meth:`detach` services it
  inline, advancing the clock, until the microphones have finalized the episode.

Between episodes it keeps draining (so nothing piles up) and keeps the meters
and stall detectors running. ``attach(writer, start_ns)`` starts routing,
``detach(stop_ns)`` waits until every microphone has finalized blocks past
``stop_ns`` (bounded), writes the rest and stops routing.
"""
from __future__ import annotations

import queue
import threading

import numpy as np

from miccheck_data.schema import BLOCK_GAP, BLOCK_OVERFLOW

from .camera import StallDetector
from .clock import Clock, RealClock
from .errors import RecorderError

__all__ = ["StreamPump"]

NS = 1_000_000_000


class StreamPump:
    """Route cameras, microphones, robot rows and events into the attached episode writer.

    ``cameras``/``audio``: name -> source (see :mod:`recorders.camera`, :mod:`recorders.audio`).
    ``clock``: where ``now`` comes from (default :class:`~recorders.clock.RealClock`).
    """

    def __init__(self, cameras: dict, audio: dict, *, clock: Clock | None = None, period_s: float = 0.01,
                 stall_s: float = 0.5):
        self.cameras = dict(cameras)
        self.audio = dict(audio)
        self.clock = clock if clock is not None else RealClock()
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
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.cam_stall = {n: StallDetector(max(int(stall_s * NS), 5 * c.period_ns)) for n, c in self.cameras.items()}
        self.mic_stall = {n: StallDetector(int(stall_s * NS)) for n in self.audio}
        self._cam_error_reported: set = set()
        self._ep: dict = {}
        self.totals = {"audio_gaps": 0, "audio_overflows": 0}

    # -- control-side API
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
            self._detach_deadline = self.clock.now_ns() + int(timeout_s * NS)
        if self._thread is None:  # stepped clock: finish inline, letting (simulated) time pass
            period = max(1, int(self.period_s * NS))
            for _ in range(int(timeout_s * NS) // period + 3):  # bounded even if the clock stood still
                self.service(self.clock.now_ns())
                if self._detached.is_set():
                    break
                self.clock.sleep_until(self.clock.now_ns() + period)
            else:
                with self._lock:
                    self._writer = None
                if self.error is None:
                    self.error = RecorderError("stream pump did not finish the episode: the clock did not advance")
        elif not self._detached.wait(timeout_s + 2.0):
            # The pump thread is wedged (or died): take the writer back anyway.
            with self._lock:
                self._writer = None
            if self.error is None:
                self.error = RecorderError("stream pump did not finish the episode in time")
        return self._episode_stats()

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

    # -- drivers
    def start(self) -> "StreamPump":
        """With a real clock, run :meth:`cycle` in a thread; with a stepped clock do nothing (see :meth:`service`)."""
        if self._thread is None and not self.clock.stepped:
            self._halt.clear()
            self._thread = threading.Thread(target=self._run, name="stream-pump", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._halt.set()
        if self._thread is not None:
            self._thread.join(timeout=3.0)
            self._thread = None
        else:
            self.service(self.clock.now_ns())

    def service(self, now_ns: int) -> None:
        """One cycle; an exception is kept in :attr:`error` (the session checks it) and ends the routing."""
        try:
            self.cycle(now_ns)
        except Exception as exc:  # never die silently: the control loop checks .error
            self.error = self.error or exc
            with self._lock:
                self._writer = None
            self._detached.set()

    def _run(self) -> None:
        while not self._halt.is_set():
            t0 = self.clock.now_ns()
            self.service(t0)
            dt = (self.clock.now_ns() - t0) / NS
            self._halt.wait(max(0.0, self.period_s - dt))
        self.service(self.clock.now_ns())

    # -- the logic
    def _in_window(self, t: int) -> bool:
        return t >= self._start_ns and (self._stop_ns is None or t < self._stop_ns)

    def cycle(self, now: int) -> None:
        """Route everything captured so far; ``now`` is the clock's time (ns)."""
        with self._lock:
            writer, stop_ns, deadline, ep = self._writer, self._stop_ns, self._detach_deadline, self._ep
        # Robot rows (queued by the control loop).
        while True:
            try:
                t, state, action = self._robot_q.get_nowait()
            except queue.Empty:
                break
            if writer is not None:
                writer.append_robot(t, state, action)
        for n, cam in self.cameras.items():
            self._camera(n, cam, now, writer, ep)
        mics_done = True
        for n, src in self.audio.items():
            if not self._microphone(n, src, now, writer, ep, stop_ns):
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

    def _camera(self, n: str, cam, now: int, writer, ep: dict) -> None:
        frames = cam.drain()
        if writer is not None:
            for fr in frames:
                if self._in_window(fr.time_ns):
                    if fr.jpeg is not None:
                        writer.append_frame(n, None, fr.time_ns, jpeg=fr.jpeg)
                    else:
                        writer.append_frame(n, fr.rgb, fr.time_ns)
                    ep["cameras"][n]["frames"] += 1
        det = self.cam_stall[n]
        change = det.update(now, cam.last_frame_ns)
        if change == "stalled":
            self.put_event(now, "camera_stall", camera=n, last_frame_ns=cam.last_frame_ns,
                           frames_so_far=cam.delivered, timeout_s=det.timeout_ns / NS)
            if writer is not None:
                ep["cameras"][n]["stalls"] += 1
        elif change == "resumed":
            stalled_s = (cam.last_frame_ns - (det.stalled_since_ns or cam.last_frame_ns)) / NS
            self.put_event(now, "camera_resume", camera=n, stalled_s=round(stalled_s, 3))
            if writer is not None:
                ep["cameras"][n]["stalled_s"] += stalled_s
        if cam.error and n not in self._cam_error_reported:
            self._cam_error_reported.add(n)
            self.put_event(now, "camera_error", camera=n, error=cam.error)

    def _microphone(self, n: str, src, now: int, writer, ep: dict, stop_ns: int | None) -> bool:
        """Route one microphone's finalized blocks; True when it is finished up to ``stop_ns``."""
        for b in src.read_blocks(now):
            gap, overflow = bool(b.flags & BLOCK_GAP), bool(b.flags & BLOCK_OVERFLOW)
            if b.flags:
                self.totals["audio_gaps" if gap else "audio_overflows"] += 1
            if writer is not None and self._in_window(b.host_time_ns):
                writer.append_audio(n, b.pcm, b.host_time_ns, b.flags)
                a = ep["audio"][n]
                a["blocks"] += 1
                a["samples"] += b.n_samples
                a["gap_blocks"] += gap
                a["overflow_blocks"] += overflow
                a["first_ns"] = a["first_ns"] if a["first_ns"] is not None else b.host_time_ns
                a["last_ns"] = b.host_time_ns
                if b.flags:
                    self.put_event(b.host_time_ns, "audio_gap", mic=n, flags=int(b.flags), overflow=overflow, gap=gap)
        det = self.mic_stall[n]
        change = det.update(now, src.last_arrival_ns)
        if change == "stalled":
            self.put_event(now, "audio_stall", mic=n, last_callback_ns=src.last_arrival_ns,
                           timeout_s=det.timeout_ns / NS)
            if writer is not None:
                ep["audio"][n]["stalls"] += 1
        elif change == "resumed":
            self.put_event(now, "audio_resume", mic=n)
        fin = src.finalized_until_ns
        return not (stop_ns is not None and (fin is None or fin < stop_ns) and not det.stalled)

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
