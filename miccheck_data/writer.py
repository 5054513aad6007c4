"""EpisodeWriter: streams append at their own rates into one crash-safe HDF5 file.

Why the file survives ``kill -9``: HDF5 leaves an unreadable file when a process
dies with dirty metadata in memory. The writer therefore creates the whole
layout (every group, dataset and attribute) and flushes before the first
sample, then buffers appends in memory and writes + flushes them about once a
second. A killed writer leaves ``<name>.partial`` readable up to its last
flush; ``miccheck recover`` turns that into a valid episode. The specs and the layout are in
``layout.py``; this module appends, flushes and closes.
"""
from __future__ import annotations

import json
import os
import threading
import time
import uuid
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from . import checksums, layout, partial, schema
from .errors import DiskFullError, EpisodeExistsError, MicCheckError, WriterError, is_disk_full
from .layout import AudioSpec, CameraSpec, RobotSpec  # noqa: F401 (the specs' public home is here too)

__all__ = ["AudioSpec", "CameraSpec", "RobotSpec", "EpisodeWriter"]

# Root attribute of a ``.partial`` only (removed at close): JSON {dataset HDF5 path: rows} as of
# the last flush that fully succeeded. A failed flush (a full disk) can leave shapes on disk that
# point past the data actually written; recovery keeps no row beyond these counts.
FLUSHED_ROWS = schema.PARTIAL_ROWS_ATTR


def encode_jpeg(image_rgb: np.ndarray, quality: int = 90) -> bytes:
    """RGB uint8 (H, W, 3) -> JPEG bytes (OpenCV, which releases the GIL while encoding)."""
    import cv2

    return _encode_bgr(cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR), quality)


def _encode_bgr(image_bgr: np.ndarray, quality: int) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".jpg", image_bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise WriterError(None, "frame", "OpenCV failed to encode a JPEG")
    return buf.tobytes()


class EpisodeWriter:
    """Write one episode. Use as a context manager; see ``docs/schema.md`` for the layout.

    Example::

        with EpisodeWriter("ep.h5", labels={"object": "glass_cup"},
                           audio={"pin_mic": AudioSpec(48_000, 1)},
                           cameras={"front": CameraSpec(640, 480, 30.0)},
                           robot=RobotSpec(joint_names=("j1", "j2"))) as w:
            w.append_audio("pin_mic", pcm_block, host_time_ns)   # int16 (n, channels)
            w.append_frame("front", rgb, time_ns)                # uint8 (H, W, 3)
            w.append_robot(time_ns, state, action)               # float32 (joints,)
            w.add_event(time_ns, "contact_on")

    The file is ``ep.h5.partial`` until ``close()``, which writes the final
    attributes and renames it atomically to ``ep.h5``. An exception inside the
    ``with`` block still closes the episode (nothing recorded is lost) and notes
    the error; call ``discard()`` to drop an episode instead.

    The ``.partial`` is created with ``O_CREAT | O_EXCL`` (two writers can never
    share one; the loser gets :class:`EpisodeExistsError`) and stays locked
    (``flock`` on a descriptor the writer keeps open) while the writer lives, so
    ``miccheck recover`` leaves live recordings alone. A failed write (a full
    disk: :class:`DiskFullError`) closes every HDF5 handle at once, without
    writing anything more, and keeps the ``.partial`` as of its last flush for
    ``recover``; the writer is then closed and re-raises that error.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        episode_id: str | None = None,
        task: str = "",
        robot_type: str = "so101",
        control_rate_hz: float = 50.0,
        labels: dict[str, str] | None = None,
        notes: str = "",
        audio: dict[str, AudioSpec] | None = None,
        cameras: dict[str, CameraSpec] | None = None,
        robot: RobotSpec | None = None,
        flush_interval_s: float = 1.0,
        fsync: bool = False,
        encoder_threads: int = 2,
    ):
        self.path = Path(path)
        self.partial_path = self.path.with_name(self.path.name + schema.PARTIAL_SUFFIX)
        if self.path.exists():
            raise EpisodeExistsError(self.path, None, "episode file already exists; refusing to overwrite")
        labels = {k: str(v) for k, v in (labels or {}).items()}
        for key in schema.REQUIRED_LABELS:
            labels.setdefault(key, "")
        self.labels = labels
        self.episode_id = episode_id or uuid.uuid4().hex[:12]
        self.flush_interval_s = float(flush_interval_s)
        self.fsync = bool(fsync)
        self.success: bool | None = None
        self.notes = notes
        self._audio = dict(audio or {})
        self._cameras = dict(cameras or {})
        self._robot = robot
        self._lock = threading.Lock()  # streams may be fed from several threads
        self._flush_lock = threading.Lock()  # one flush at a time: resize-and-write must not interleave
        self._closed = False
        self._failed: MicCheckError | None = None  # set when a write failed; the file is abandoned
        self._file: h5py.File | None = None
        self._handles: list = []  # every dataset, held open (see _hold_handles)
        self._partial_lock: partial.PartialLock | None = None
        self._last_flush = time.monotonic()

        # In-memory buffers, drained at each flush.
        self._audio_buf: dict[str, list] = {n: [] for n in self._audio}
        self._audio_count: dict[str, int] = {n: 0 for n in self._audio}
        self._frame_buf: dict[str, list] = {n: [] for n in self._cameras}
        self._frame_last_t: dict[str, int] = {}
        self._robot_buf: list = []
        self._robot_last_t: int | None = None
        self._event_buf: list = []
        self._encoder = ThreadPoolExecutor(max(1, encoder_threads)) if any(
            c.encoding == "jpeg" for c in self._cameras.values()
        ) else None

        self.partial_path.parent.mkdir(parents=True, exist_ok=True)
        self._partial_lock = partial.reserve(self.partial_path, self.path)  # exclusive create + flock, see partial.py
        try:
            self._create_layout(task, robot_type, control_rate_hz)
            self._hold_handles()
            self._file.attrs[FLUSHED_ROWS] = self._row_counts()
            self._sync_to_disk()
        except BaseException as exc:
            # Nothing was recorded yet: drop the half-made file and give the id back.
            self._abandon()
            self.partial_path.unlink(missing_ok=True)
            self._release_lock()
            if isinstance(exc, WriterError):
                raise
            if is_disk_full(exc):
                raise DiskFullError(self.partial_path, None, "disk full (No space left on device): "
                                    "cannot create the episode file") from None
            if not isinstance(exc, Exception):
                raise
            raise WriterError(self.partial_path, None, f"cannot create episode file: {exc}") from exc

    # ------------------------------------------------------- reservation/lock
    def _release_lock(self) -> None:
        if self._partial_lock is not None:
            self._partial_lock.release()
            self._partial_lock = None

    def _hold_handles(self) -> None:
        """Keep one open handle on every dataset for the writer's lifetime.

        HDF5 writes a dataset's cached chunks when its last handle closes. Without a held
        handle that happens whenever a temporary ``group[name]`` object is garbage-collected,
        where a failed write (ENOSPC) is only printed ("Exception ignored ... Can't decrement
        id ref count") and lost; with it, chunks are written in ``File.flush()``, which raises.
        """
        found: list = []
        self._file.visititems(lambda _name, obj: found.append(obj) if isinstance(obj, h5py.Dataset) else None)
        self._handles = found

    def _abandon(self) -> None:
        """Close every HDF5 handle now, writing nothing more (see :func:`partial.abandon_h5`)."""
        f, self._file = self._file, None
        partial.abandon_h5(f)
        self._handles = []
        self._closed = True
        if self._encoder is not None:
            self._encoder.shutdown(wait=True, cancel_futures=True)

    def _fail(self, exc: BaseException) -> MicCheckError:
        """Abandon the file after a failed write; returns the error to raise (also kept)."""
        self._abandon()
        self._release_lock()
        keep = "the recording up to its last flush is kept in this file: run `miccheck recover` on it"
        if is_disk_full(exc):
            err: MicCheckError = DiskFullError(self.partial_path, None,
                                               f"disk full (No space left on device); {keep} once there is free space")
        elif isinstance(exc, MicCheckError):
            err = exc
        else:
            err = WriterError(self.partial_path, None, f"writing failed ({type(exc).__name__}: {exc}); {keep}")
        self._failed = err
        return err

    # ------------------------------------------------------------------ layout
    def _create_layout(self, task: str, robot_type: str, control_rate_hz: float) -> None:
        f = self._file = h5py.File(self.partial_path, "w", locking=False)
        self._robot_dims = layout.create_layout(
            f, self.partial_path, episode_id=self.episode_id, labels=self.labels, notes=self.notes, task=task,
            robot_type=robot_type, control_rate_hz=control_rate_hz, audio=self._audio, cameras=self._cameras,
            robot=self._robot)
        self._sync_to_disk()

    # ----------------------------------------------------------------- appends
    def _check_open(self) -> None:
        if self._failed is not None:
            raise self._failed
        if self._closed:
            raise WriterError(self.path, None, "writer is closed")

    def append_audio(self, name: str, pcm: np.ndarray, host_time_ns: int, flags: int = 0) -> None:
        """Append one capture block: int16 ``(n, channels)`` (or ``(n,)`` for mono),
        ``host_time_ns`` = host monotonic time of its first sample, ``flags`` = BLOCK_* bits."""
        self._check_open()
        spec = self._audio.get(name)
        if spec is None:
            raise WriterError(self.path, f"audio/{name}", "no such audio stream was declared")
        pcm = np.asarray(pcm)
        if pcm.dtype != np.int16:
            raise WriterError(self.path, f"audio/{name}/pcm", f"expected int16 samples, got {pcm.dtype}")
        if pcm.ndim == 1 and spec.channels == 1:
            pcm = pcm[:, None]
        if pcm.ndim != 2 or pcm.shape[1] != spec.channels:
            raise WriterError(self.path, f"audio/{name}/pcm",
                              f"expected shape (n, {spec.channels}), got {pcm.shape}")
        with self._lock:
            buf = self._audio_buf[name]
            if buf and host_time_ns < buf[-1][1]:
                raise WriterError(self.path, f"audio/{name}/blocks", "host time went backwards")
            buf.append((pcm.copy(), int(host_time_ns), int(flags), self._audio_count[name]))
            self._audio_count[name] += len(pcm)
        self._maybe_flush()

    def append_frame(self, name: str, image: np.ndarray | None, time_ns: int, *, jpeg: bytes | None = None) -> None:
        """Append one camera frame: RGB uint8 ``(H, W, 3)``, or already-encoded ``jpeg`` bytes."""
        self._check_open()
        spec = self._cameras.get(name)
        if spec is None:
            raise WriterError(self.path, f"cameras/{name}", "no such camera was declared")
        field_name = f"cameras/{name}/frames"
        if jpeg is None:
            image = np.asarray(image)
            if image.dtype != np.uint8 or image.shape != (spec.height, spec.width, 3):
                raise WriterError(self.path, field_name,
                                  f"expected uint8 ({spec.height}, {spec.width}, 3), got {image.dtype} {image.shape}")
        elif spec.encoding != "jpeg":
            raise WriterError(self.path, field_name, "JPEG bytes given for a raw camera")
        with self._lock:
            last = self._frame_last_t.get(name)
            if last is not None and time_ns < last:
                raise WriterError(self.path, f"cameras/{name}/time_ns", "frame time went backwards")
            self._frame_last_t[name] = int(time_ns)
            if spec.encoding == "raw":
                payload: Any = image.copy()
            elif jpeg is not None:
                payload = np.frombuffer(jpeg, dtype=np.uint8)
            else:
                import cv2

                # The channel swap doubles as the copy that frees the caller's buffer.
                payload = self._encoder.submit(_encode_bgr, cv2.cvtColor(image, cv2.COLOR_RGB2BGR), spec.jpeg_quality)
            self._frame_buf[name].append((payload, int(time_ns)))
        self._maybe_flush()

    def append_robot(self, time_ns: int, state: np.ndarray, action: np.ndarray) -> None:
        """Append one control frame: observed joint ``state`` and commanded ``action`` (float32)."""
        self._check_open()
        if self._robot is None:
            raise WriterError(self.path, "robot", "no robot stream was declared")
        state = np.asarray(state, dtype=np.float32).reshape(-1)
        action = np.asarray(action, dtype=np.float32).reshape(-1)
        if (len(state), len(action)) != self._robot_dims:
            raise WriterError(self.path, "robot/state",
                              f"expected {self._robot_dims} values for (state, action), got {(len(state), len(action))}")
        with self._lock:
            if self._robot_last_t is not None and time_ns < self._robot_last_t:
                raise WriterError(self.path, "robot/time_ns", "control frame time went backwards")
            self._robot_last_t = int(time_ns)
            self._robot_buf.append((int(time_ns), state, action))
        self._maybe_flush()

    def add_event(self, time_ns: int, kind: str, **data: Any) -> None:
        """Record a time-stamped event (``contact_on``, ``key``, ``fault``, ``note`` ...)."""
        self._check_open()
        payload = json.dumps(data, sort_keys=True, default=str)
        with self._lock:
            self._event_buf.append((int(time_ns), str(kind), payload))

    # ---------------------------------------------------------------- flushing
    def _maybe_flush(self) -> None:
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    @staticmethod
    def _extend(ds: h5py.Dataset, values) -> None:
        n = len(values)
        if n == 0:
            return
        start = ds.shape[0]
        ds.resize(start + n, axis=0)
        ds[start:] = values

    def flush(self) -> None:
        """Write everything buffered so far and flush the file (about once a second)."""
        with self._flush_lock:
            if self._failed is not None:
                raise self._failed
            if self._file is None:
                return
            try:
                self._flush()
                self._commit_rows()
            except Exception as exc:
                raise self._fail(exc) from None

    def _commit_rows(self) -> None:
        """Second phase of a flush: record the row counts the flush just made durable."""
        self._file.attrs.modify(FLUSHED_ROWS, self._row_counts())
        self._sync_to_disk()

    def _row_counts(self) -> str:
        return json.dumps({d.name: int(d.shape[0]) for d in self._handles}, sort_keys=True)

    def _flush(self) -> None:
        with self._lock:
            audio = {n: b for n, b in self._audio_buf.items()}
            self._audio_buf = {n: [] for n in self._audio}
            frames = self._frame_buf
            self._frame_buf = {n: [] for n in self._cameras}
            robot, self._robot_buf = self._robot_buf, []
            events, self._event_buf = self._event_buf, []
        f = self._file
        for name, blocks in audio.items():
            if not blocks:
                continue
            g = f["audio"][name]
            table = np.array([(first, t, len(p), fl) for p, t, fl, first in blocks], dtype=schema.BLOCK_DTYPE)
            # pcm before blocks: a crash between the two leaves samples without a block, which
            # recovery trims, never a block pointing at samples that do not exist.
            self._extend(g["pcm"], np.concatenate([p for p, *_ in blocks]))
            self._extend(g["blocks"], table)
        for name, items in frames.items():
            if not items:
                continue
            g = f["cameras"][name]
            payloads = [p.result() if isinstance(p, Future) else p for p, _ in items]
            if self._cameras[name].encoding == "jpeg":
                ds = g["frames"]
                start = ds.shape[0]
                ds.resize(start + len(payloads), axis=0)
                # One item at a time: h5py would turn equal-length byte arrays into a 2-D block.
                for i, p in enumerate(payloads):
                    ds[start + i] = p if isinstance(p, np.ndarray) else np.frombuffer(p, dtype=np.uint8)
            else:
                self._extend(g["frames"], np.stack(payloads))
            # After the frames: a crash in between leaves frames without a checksum, which recovery trims.
            self._extend(g[checksums.CRC_NAME], np.array([checksums.crc32(p) for p in payloads], dtype="<u4"))
            self._extend(g["time_ns"], np.array([t for _, t in items], dtype=np.int64))
        if robot:
            g = f["robot"]
            self._extend(g["state"], np.stack([s for _, s, _ in robot]))
            self._extend(g["action"], np.stack([a for _, _, a in robot]))
            self._extend(g["time_ns"], np.array([t for t, _, _ in robot], dtype=np.int64))
        if events:
            g = f["events"]
            self._extend(g["data"], [d for _, _, d in events])
            self._extend(g["kind"], [k for _, k, _ in events])
            self._extend(g["time_ns"], np.array([t for t, _, _ in events], dtype=np.int64))
            self._extend(g[checksums.CRC_NAME], np.array([checksums.event_crc32(*e) for e in events], dtype="<u4"))
        self._sync_to_disk()
        self._last_flush = time.monotonic()

    def _sync_to_disk(self) -> None:
        self._file.flush()  # raises when a write fails (see _hold_handles)
        if self.fsync:
            os.fsync(self._file.id.get_vfd_handle())

    # ----------------------------------------------------------------- closing
    def close(self, *, success: bool | None = None, notes: str | None = None,
              labels: dict | None = None) -> Path:
        """Flush, write final attributes, and atomically rename ``.partial`` -> final path.

        ``labels`` are merged into the episode's labels (known only at the end, e.g. an outcome).
        """
        if self._failed is not None:
            raise self._failed
        if self._closed:
            return self.path
        if success is not None:
            self.success = success
        if notes is not None:
            self.notes = notes
        if labels:
            self.labels.update({str(k): str(v) for k, v in labels.items()})
        self.flush()
        try:
            a = self._file.attrs
            if labels:
                a["labels"] = json.dumps(self.labels, sort_keys=True)
            if self.success is not None:
                a["success"] = bool(self.success)
            a["notes"] = self.notes
            if FLUSHED_ROWS in a:
                del a[FLUSHED_ROWS]
            a["complete"] = True
            checksums.seal_attrs(self._file)
            self._file.flush()
            self._file.close()
            self._file = None
            self._handles = []
            if self.fsync:
                self._partial_lock.fsync()
        except Exception as exc:
            raise self._fail(exc) from None
        self._shutdown_encoder()
        self._closed = True
        os.replace(self.partial_path, self.path)
        self._release_lock()  # after the rename: `recover` never sees an unlocked live .partial
        return self.path

    def abort(self) -> Path:
        """Stop without finishing: close the file, keep the ``.partial`` for ``recover``."""
        if not self._closed:
            self._abandon()
        self._release_lock()
        return self.partial_path

    def discard(self) -> None:
        """Drop this episode: close and delete the partial file."""
        if self._closed and self._failed is None:
            return
        self._abandon()
        self.partial_path.unlink(missing_ok=True)
        self._release_lock()

    def _shutdown_encoder(self) -> None:
        if self._encoder is not None:
            self._encoder.shutdown(wait=True)

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def failed(self) -> MicCheckError | None:
        """The error that abandoned this writer (a full disk...), or None."""
        return self._failed

    def __enter__(self) -> "EpisodeWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._closed or self._failed is not None:
            return
        if exc is not None:
            # Keep what was recorded; say why the episode ended.
            self.notes = (self.notes + "\n" if self.notes else "") + f"ended by {exc_type.__name__}: {exc}"
        self.close()
