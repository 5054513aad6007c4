"""Cameras: an OpenCV capture thread, a paced looping video-file stand-in, and a stall detector.

Each camera runs its own thread that reads frames as they come, stamps each
with the host monotonic capture time, encodes it to JPEG (so encoding never
runs on the control loop) and publishes it twice: as the *latest* frame (what
a policy looks at) and into a queue the recorder drains into the episode.

* :class:`OpenCVCamera` - a V4L2/OpenCV device. Requested resolution and fps
  are set and verified; a device that does not honour them raises
  :class:`CameraError` saying what it delivers instead. The driver buffer is
  set to one frame so ``read()`` does not hand out stale frames.
* :class:`VideoFileCamera` - plays a video file through ``cv2.VideoCapture``,
  paced to its fps and looping (a file alone is neither paced nor endless).
  Test hooks: :meth:`VideoFileCamera.flash_at` (a bright frame at a host
  time, for alignment checks) and :meth:`VideoFileCamera.stall` (stops
  delivering, like an unplugged camera).
* :class:`StallDetector` - pure logic: "no frame for longer than X" -> stalled,
  and back.
"""
from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from miccheck_data.writer import CameraSpec

__all__ = ["CameraError", "Frame", "CameraBase", "OpenCVCamera", "VideoFileCamera", "StallDetector"]

NS = 1_000_000_000


class CameraError(RuntimeError):
    """A camera could not be opened, or does not deliver what was asked for."""


@dataclass(frozen=True)
class Frame:
    """One captured frame. ``rgb`` is uint8 (H, W, 3); ``jpeg`` the encoded bytes (JPEG cameras)."""

    index: int  # running count of frames this camera delivered
    time_ns: int  # host monotonic capture time
    rgb: np.ndarray | None
    jpeg: bytes | None


class StallDetector:
    """Decide when a stream has stopped delivering, and when it is back (pure logic).

    ``update(now_ns, last_ns)`` returns ``"stalled"`` once when nothing arrived
    for more than ``timeout_ns``, ``"resumed"`` once when data flows again,
    else None. ``last_ns`` is the time of the latest item (None: nothing yet;
    counted from ``started_ns``).
    """

    def __init__(self, timeout_ns: int, started_ns: int | None = None):
        self.timeout_ns = int(timeout_ns)
        self.started_ns = started_ns
        self.stalled = False
        self.stalled_since_ns: int | None = None
        self.stalls = 0
        self.stalled_ns_total = 0
        self._last_seen: int | None = None

    def update(self, now_ns: int, last_ns: int | None) -> str | None:
        if self.started_ns is None:
            self.started_ns = now_ns
        ref = last_ns if last_ns is not None else self.started_ns
        if self.stalled:
            if last_ns is not None and last_ns != self._last_seen:
                self.stalled = False
                self.stalled_ns_total += max(0, last_ns - (self.stalled_since_ns or last_ns))
                self._last_seen = last_ns
                return "resumed"
            return None
        self._last_seen = last_ns
        if now_ns - ref > self.timeout_ns:
            self.stalled = True
            self.stalled_since_ns = ref
            self.stalls += 1
            return "stalled"
        return None


def _encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise CameraError("OpenCV failed to encode a JPEG")
    return buf.tobytes()


class CameraBase:
    """Shared frame publishing: latest frame, recorder queue, drop counting, JPEG in the camera thread."""

    kind = "camera"

    def __init__(self, name: str, width: int, height: int, fps: float, *, encoding: str = "jpeg",
                 jpeg_quality: int = 90, max_queue: int = 120):
        if encoding not in ("jpeg", "raw"):
            raise ValueError(f"encoding must be 'jpeg' or 'raw', not {encoding!r}")
        self.name = name
        self.width, self.height, self.fps = int(width), int(height), float(fps)
        self.encoding = encoding
        self.jpeg_quality = int(jpeg_quality)
        self._lock = threading.Lock()
        self._latest: Frame | None = None
        self._queue: collections.deque[Frame] = collections.deque()
        self._max_queue = int(max_queue)
        self.delivered = 0
        self.dropped = 0  # frames missed by the camera (time gaps) or lost from a full queue
        self.queue_dropped = 0
        self.read_failures = 0
        self.last_frame_ns: int | None = None
        self.error: str | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    @property
    def period_ns(self) -> int:
        return int(NS / self.fps)

    @property
    def spec(self) -> CameraSpec:
        return CameraSpec(self.width, self.height, self.fps, encoding=self.encoding,
                          jpeg_quality=self.jpeg_quality, device=self.device_info())

    def device_info(self) -> dict:
        return {"source": type(self).__name__}

    def _publish(self, rgb: np.ndarray, time_ns: int) -> Frame:
        """Camera thread: encode, store as latest, queue for the recorder, count missed frames."""
        jpeg = _encode_jpeg(rgb, self.jpeg_quality) if self.encoding == "jpeg" else None
        with self._lock:
            last = self.last_frame_ns
            if last is not None:
                missed = int(round((time_ns - last) / self.period_ns)) - 1
                if missed > 0:
                    self.dropped += missed
            frame = Frame(self.delivered, int(time_ns), rgb, jpeg)
            self.delivered += 1
            self.last_frame_ns = int(time_ns)
            self._latest = frame
            if len(self._queue) >= self._max_queue:
                self._queue.popleft()
                self.queue_dropped += 1
                self.dropped += 1
            # The queue keeps only what the episode needs: bytes for JPEG, pixels for raw.
            self._queue.append(Frame(frame.index, frame.time_ns, None if jpeg is not None else rgb, jpeg))
        return frame

    def latest(self) -> Frame | None:
        """The most recent frame (RGB and JPEG), or None before the first."""
        with self._lock:
            return self._latest

    def drain(self) -> list[Frame]:
        """Every frame captured since the last call, oldest first."""
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out

    def stats(self) -> dict:
        return {"delivered": self.delivered, "dropped": self.dropped, "queue_dropped": self.queue_dropped,
                "read_failures": self.read_failures, "error": self.error}

    # -- lifecycle
    def _open(self) -> None:
        pass

    def _run(self) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        pass

    def _thread_main(self) -> None:
        try:
            self._run()
        except Exception as exc:  # a dying camera thread must say why, not vanish
            self.error = f"{type(exc).__name__}: {exc}"

    def start(self) -> "CameraBase":
        if self._thread is not None:
            return self
        self._open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._thread_main, name=f"camera-{self.name}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=3.0)
            self._thread = None
        self._close()

    def close(self) -> None:
        self.stop()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


class OpenCVCamera(CameraBase):
    """A camera device through ``cv2.VideoCapture`` (V4L2 on Linux).

    ``device``: an index or a path such as ``/dev/video0``. Requested
    ``width``/``height``/``fps`` are verified after opening (``fps_tolerance``
    in frames/s); ``fourcc`` (default MJPG: most USB cameras only reach 30 fps
    at 640x480 and above in MJPG) is requested but not enforced.
    ``latency_s`` is subtracted from the read time to estimate the capture time
    (measure it for your camera; 0 by default). ``capture_factory`` replaces
    ``cv2.VideoCapture`` (tests).
    """

    def __init__(self, device: int | str = 0, *, name: str = "front", width: int = 640, height: int = 480,
                 fps: float = 30.0, fourcc: str | None = "MJPG", fps_tolerance: float = 1.0,
                 latency_s: float = 0.0, encoding: str = "jpeg", jpeg_quality: int = 90,
                 backend: int | None = None, capture_factory: Callable | None = None):
        super().__init__(name, width, height, fps, encoding=encoding, jpeg_quality=jpeg_quality)
        self.device = int(device) if isinstance(device, str) and device.isdigit() else device
        self.fourcc = fourcc
        self.fps_tolerance = float(fps_tolerance)
        self.latency_ns = int(latency_s * NS)
        self.backend = backend
        self._factory = capture_factory
        self._cap = None
        self.actual: dict = {}

    def device_info(self) -> dict:
        return {"source": "OpenCVCamera", "device": str(self.device), "fourcc": self.fourcc,
                "latency_s": self.latency_ns / NS, "actual": self.actual}

    def _open(self) -> None:
        import cv2

        factory = self._factory or cv2.VideoCapture
        backend = self.backend
        if backend is None and self._factory is None:
            import sys

            v4l2 = sys.platform.startswith("linux") and (
                isinstance(self.device, int) or str(self.device).startswith("/dev/video"))
            backend = cv2.CAP_V4L2 if v4l2 else cv2.CAP_ANY
        cap = factory(self.device, backend) if backend is not None else factory(self.device)
        if not cap.isOpened():
            raise CameraError(f"camera {self.device!r}: cannot open (no such device, no permission, "
                              "or in use by another program); `miccheck devices` lists cameras")
        if self.fourcc:
            cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*self.fourcc))
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        cap.set(cv2.CAP_PROP_FPS, self.fps)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # newest frame, not one queued seconds ago
        w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.actual = {"width": w, "height": h, "fps": fps}
        problems = []
        if (w, h) != (self.width, self.height):
            problems.append(f"{w}x{h} instead of the requested {self.width}x{self.height}")
        if fps > 0 and abs(fps - self.fps) > self.fps_tolerance:
            problems.append(f"{fps:g} fps instead of the requested {self.fps:g} fps")
        if not problems:
            ok, bgr = cap.read()
            if not ok or bgr is None:
                problems.append("no frame could be read")
            elif bgr.shape[:2] != (self.height, self.width):
                problems.append(f"frames of {bgr.shape[1]}x{bgr.shape[0]} although it reports {w}x{h}")
        if problems:
            cap.release()
            raise CameraError(f"camera {self.device!r} does not honour the requested mode: " + "; ".join(problems)
                              + f" (list its modes with `v4l2-ctl -d {self.device} --list-formats-ext`)")
        self._cap = cap

    def _run(self) -> None:
        import cv2

        cap = self._cap
        fails = 0
        while not self._stop.is_set():
            ok, bgr = cap.read()
            t = time.monotonic_ns() - self.latency_ns
            if not ok or bgr is None:
                self.read_failures += 1
                fails += 1
                # Back off a little: a vanished device returns failures instantly.
                self._stop.wait(min(0.1, 0.005 * fails))
                continue
            fails = 0
            self._publish(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), t)

    def _close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class VideoFileCamera(CameraBase):
    """A video file played as a camera: paced to ``fps`` (default the file's), looping.

    Frames are stamped with the host time the pacing thread produced them.
    ``size=(width, height)`` resizes. If the thread falls behind, slots are
    skipped and counted as dropped, as a real camera would drop them.
    """

    def __init__(self, path: str | Path, *, name: str = "front", fps: float | None = None,
                 size: tuple[int, int] | None = None, loop: bool = True, encoding: str = "jpeg",
                 jpeg_quality: int = 90):
        import cv2

        self.path = Path(path)
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise CameraError(f"{self.path}: cannot open as a video file")
        file_fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        self.file_frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        cap.release()
        fps = float(fps or file_fps or 30.0)
        if size is not None:
            w, h = int(size[0]), int(size[1])
        super().__init__(name, w, h, fps, encoding=encoding, jpeg_quality=jpeg_quality)
        self.loop = loop
        self.file_fps = file_fps
        self._flash_lock = threading.Lock()
        self._flashes: list[int] = []
        self._stalled = threading.Event()
        self.t0_ns: int | None = None
        self.loops = 0
        self.ended = False

    def device_info(self) -> dict:
        return {"source": "VideoFileCamera", "path": str(self.path), "file_fps": self.file_fps, "loop": self.loop}

    # -- test hooks
    def next_slot_ns(self, after_ns: int) -> int:
        """Host time of the first frame slot at or after ``after_ns``."""
        if self.t0_ns is None:
            raise RuntimeError("camera not started")
        p = self.period_ns
        k = max(0, -(-(int(after_ns) - self.t0_ns) // p))
        return self.t0_ns + k * p

    def flash_at(self, t_ns: int) -> None:
        """Deliver a bright (white) frame as the first frame captured at or after host time ``t_ns``."""
        with self._flash_lock:
            self._flashes.append(int(t_ns))
            self._flashes.sort()

    def stall(self) -> None:
        """Stop delivering frames (the thread keeps running), like an unplugged camera."""
        self._stalled.set()

    def resume(self) -> None:
        self._stalled.clear()

    # -- the thread
    def _open(self) -> None:
        import cv2

        self._cap = cv2.VideoCapture(str(self.path))
        if not self._cap.isOpened():
            raise CameraError(f"{self.path}: cannot open as a video file")

    def _read(self):
        import cv2

        ok, bgr = self._cap.read()
        if not ok:
            if not self.loop:
                return None
            self.loops += 1
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, bgr = self._cap.read()
            if not ok:  # some containers do not seek: reopen
                self._cap.release()
                self._cap = cv2.VideoCapture(str(self.path))
                ok, bgr = self._cap.read()
                if not ok:
                    raise CameraError(f"{self.path}: no frame after rewinding")
        if bgr.shape[1] != self.width or bgr.shape[0] != self.height:
            bgr = cv2.resize(bgr, (self.width, self.height), interpolation=cv2.INTER_AREA)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def _run(self) -> None:
        p = self.period_ns
        self.t0_ns = time.monotonic_ns()
        k = 0
        while not self._stop.is_set():
            due = self.t0_ns + k * p
            now = time.monotonic_ns()
            if now < due:
                self._stop.wait((due - now) / NS)
                continue
            behind = (now - due) // p
            if behind > 0:
                k += int(behind)  # late: skip the slots a real camera would have dropped
                continue
            k += 1
            if self._stalled.is_set():
                continue
            t = time.monotonic_ns()  # capture time of this frame
            rgb = self._read()
            if rgb is None:
                self.ended = True
                return
            with self._flash_lock:
                if self._flashes and self._flashes[0] <= t:
                    self._flashes = [f for f in self._flashes if f > t]
                    rgb = np.full_like(rgb, 255)
            self._publish(rgb, t)

    def _close(self) -> None:
        cap = getattr(self, "_cap", None)
        if cap is not None:
            cap.release()
            self._cap = None
