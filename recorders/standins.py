"""A full simulated rig: two SO-101 arms on pty servo simulators, a paced video camera, a microphone.

* arms: two :class:`~recorders.so101.ServoBusSimulator` buses served on
  pseudo-terminals and driven through the *real* :class:`FeetechBus`; the
  leader follows a scripted human trajectory (torque off), the follower has
  torque on and moves toward its goals; optional fault injection;
* camera: :class:`~recorders.camera.VideoFileCamera` playing a video (a small
  test video is generated with ``cv2.VideoWriter`` when none is given),
  paced and looping, with bright flash frames on request;
* microphone: through PulseAudio when a server answers (``pactl info``): a
  generated WAV looped with ``paplay`` into the ``virt_out`` null sink, captured
  by :class:`~recorders.audio.MicrophoneStream` from ``virt_out.monitor``
  through PortAudio, and clicks at known host times through a PortAudio output
  stream; otherwise :class:`~recorders.audio.GeneratedAudioSource` plays the
  same WAV from a thread.

``SimulatedRig.inject_sync_event()`` puts a flash frame and a click at the
same host time, for alignment measurements.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from .audio import NS, AudioSourceBase, GeneratedAudioSource, MicrophoneStream, import_sounddevice
from .camera import VideoFileCamera

__all__ = [
    "ClickPlayer", "PaplayLoop", "SimulatedRig", "make_test_video", "make_test_wav", "pulse_environment",
    "pulseaudio_status", "sim_calibration",
]

PULSE_SINK = "virt_out"
PULSE_SOURCE = "virt_out.monitor"


# --------------------------------------------------------------------------- media


def make_test_video(path: str | Path, *, width: int = 320, height: int = 240, fps: float = 30.0,
                    seconds: float = 2.0, flash_frames: tuple[int, ...] = ()) -> Path:
    """Write a small MJPG test video (moving square, frame counter); ``flash_frames`` are all white."""
    import cv2

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fourcc = "MJPG" if path.suffix.lower() == ".avi" else "mp4v"
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), float(fps), (int(width), int(height)))
    if not out.isOpened():
        raise RuntimeError(f"{path}: OpenCV cannot write {fourcc} video")
    n = max(1, int(round(seconds * fps)))
    yy, xx = np.mgrid[0:height, 0:width]
    base = np.stack([(xx * 255 // max(1, width - 1)), (yy * 255 // max(1, height - 1)),
                     np.full_like(xx, 60)], axis=-1).astype(np.uint8)
    for i in range(n):
        img = base.copy()
        if i in flash_frames:
            img[:] = 255
        else:
            s = max(8, min(width, height) // 5)
            x = int((width - s) * (0.5 + 0.5 * np.sin(2 * np.pi * i / n)))
            y = int((height - s) * (0.5 + 0.5 * np.cos(2 * np.pi * i / n)))
            img[y:y + s, x:x + s] = (40, 40, 200)
            cv2.putText(img, str(i), (4, height - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
        out.write(img)
    out.release()
    return path


def make_test_wav(path: str | Path, *, seconds: float = 4.0, sample_rate: int = 48_000, taps_per_s: float = 1.5,
                  noise_dbfs: float = -50.0, tap_peak: float = 0.3, seed: int = 0) -> Path:
    """A mono int16 WAV: a low noise floor with decaying "contact" taps (peaks below ``tap_peak``)."""
    import soundfile

    rng = np.random.default_rng(seed)
    n = int(seconds * sample_rate)
    x = rng.normal(0.0, 10 ** (noise_dbfs / 20.0), size=n)
    t = np.arange(int(0.08 * sample_rate)) / sample_rate
    for start in rng.uniform(0.1, max(0.2, seconds - 0.2), size=max(1, int(seconds * taps_per_s))):
        f0 = rng.uniform(800, 5000)
        tap = tap_peak * rng.uniform(0.4, 1.0) * np.exp(-t * rng.uniform(30, 80)) * np.sin(2 * np.pi * f0 * t)
        i = int(start * sample_rate)
        m = min(len(tap), n - i)
        x[i:i + m] += tap[:m]
    pcm = np.clip(np.round(x * 32767), -32768, 32767).astype(np.int16)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    soundfile.write(str(path), pcm, sample_rate, subtype="PCM_16")
    return path


# --------------------------------------------------------------------------- arms


# Scripted-hand sweep of recorders.so101.sweep_trajectory: centre and half span (steps) per servo.
_SWEEP_RANGES = {1: (2048, 1000), 2: (2048, 900), 3: (2048, 900), 4: (2048, 900), 5: (2048, 1500), 6: (2500, 500)}


def sim_calibration(margin: int = 50):
    """A calibration matching the simulators (homing offset 0, ranges covering the scripted sweep)."""
    from .so101 import JOINT_NAMES, Calibration, JointCalibration

    joints = {}
    for name, sid in zip(JOINT_NAMES, range(1, 7)):
        c, a = _SWEEP_RANGES[sid]
        joints[name] = JointCalibration(id=sid, drive_mode=0, homing_offset=0,
                                        range_min=max(0, c - a - margin), range_max=min(4095, c + a + margin))
    return Calibration(joints)


def fault_config(rate: float):
    """Per-reply fault probabilities summing to ``rate``: mostly lost and corrupt replies, some late ones
    and some fatal error bits (which fail the operation instead of being retried)."""
    from .so101 import FaultConfig

    rate = float(rate)
    return FaultConfig(missing=0.4 * rate, corrupt=0.3 * rate, late=0.1 * rate, error_bits=0.2 * rate)


# --------------------------------------------------------------------------- PulseAudio


def pulse_environment() -> dict:
    """Point this process at the server ``.ci/start-pulseaudio`` starts when the environment does not say.

    Returns the PULSE/XDG variables now in effect.
    """
    if not os.environ.get("PULSE_SERVER"):
        d = Path(os.environ.get("MICCHECK_PULSE_DIR") or Path(tempfile.gettempdir()) / f"miccheck-pulse-{os.getuid()}")
        sock = d / "pulse" / "native"
        if sock.exists():
            os.environ.setdefault("XDG_RUNTIME_DIR", str(d))
            os.environ.setdefault("PULSE_RUNTIME_PATH", str(d / "pulse"))
            os.environ["PULSE_SERVER"] = f"unix:{sock}"
    return {k: v for k, v in os.environ.items() if k.startswith(("PULSE_", "XDG_RUNTIME"))}


def pulseaudio_status(*, need_portaudio: bool = True) -> tuple[bool, str]:
    """(usable, reason): a PulseAudio server answers, has the virt_out null sink, and PortAudio sees ``pulse``."""
    pulse_environment()
    if shutil.which("pactl") is None:
        return False, "pactl not found (apt-get install pulseaudio-utils); start the server with `source .ci/start-pulseaudio`"
    try:
        info = subprocess.run(["pactl", "info"], capture_output=True, text=True, timeout=3)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return False, f"pactl info failed ({exc})"
    if info.returncode != 0:
        return False, ("no PulseAudio server answers `pactl info` "
                       f"({(info.stderr or info.stdout).strip()[:120]}); run `source .ci/start-pulseaudio`")
    sinks = subprocess.run(["pactl", "list", "short", "sinks"], capture_output=True, text=True, timeout=3).stdout
    if PULSE_SINK not in sinks:
        return False, f"PulseAudio runs but has no {PULSE_SINK} null sink; run `source .ci/start-pulseaudio`"
    if shutil.which("paplay") is None:
        return False, "paplay not found (apt-get install pulseaudio-utils)"
    if need_portaudio:
        try:
            sd = import_sounddevice()
        except Exception as exc:
            return False, str(exc)
        names = [d["name"] for d in sd.query_devices()]
        if "pulse" not in names:
            return False, "PortAudio has no 'pulse' device (apt-get install libasound2-plugins)"
    return True, "ok"


class PaplayLoop:
    """Play a WAV file into a PulseAudio sink with ``paplay``, over and over, until stopped."""

    def __init__(self, wav: str | Path, *, device: str = PULSE_SINK):
        self.wav = str(wav)
        self.device = device
        self._stop = threading.Event()
        self._proc: subprocess.Popen | None = None
        self._thread: threading.Thread | None = None
        self.plays = 0
        self.error: str | None = None

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._proc = subprocess.Popen(["paplay", f"--device={self.device}", self.wav],
                                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            except OSError as exc:
                self.error = str(exc)
                return
            _, err = self._proc.communicate()
            self.plays += 1
            if self._proc.returncode not in (0, -15) and not self._stop.is_set():
                self.error = (err or b"").decode(errors="replace").strip()[:200] or f"paplay exit {self._proc.returncode}"
                self._stop.wait(0.5)

    def start(self) -> "PaplayLoop":
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="paplay-loop", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.terminate()
        if self._thread is not None:
            self._thread.join(timeout=3.0)
            self._thread = None


class ClickPlayer:
    """Clicks at chosen host times, through a PortAudio output stream into the PulseAudio null sink.

    The play time of output sample ``j`` is estimated as ``anchor + j / rate +
    reported output latency``, with ``anchor`` the lower envelope of
    ``callback time - j / rate`` (a late callback leaves less queued, it does
    not delay what it writes), ignoring the first callbacks (PortAudio fills
    the buffer with several back-to-back callbacks at start). ``played[T]`` is the host time a click asked
    for ``T`` was actually placed at (they differ only when scheduled too late).
    """

    def __init__(self, *, device: str = "pulse", sink: str = PULSE_SINK, sample_rate: int = 48_000,
                 blocksize: int = 480, latency: str | float = "low", amplitude: float = 0.99, length: int = 24):
        self.device, self.sink = device, sink
        self.sample_rate, self.blocksize, self.latency = sample_rate, blocksize, latency
        self.amplitude, self.length = amplitude, length
        self._stream = None
        self._pos = 0
        self._anchor: int | None = None
        self._lock = threading.Lock()
        self._pending: list[int] = []
        self._tail: list[int] = []  # samples left of a click crossing a block edge
        self._callbacks = 0
        self.settle_callbacks = 10
        self.played: dict[int, int] = {}
        self.latency_ns = 0

    def _callback(self, outdata, frames, time_info, status) -> None:
        now = time.monotonic_ns()
        sr = self.sample_rate
        pos = self._pos
        self._pos += frames
        outdata.fill(0)
        self._callbacks += 1
        if self._callbacks <= self.settle_callbacks:
            return  # start-up prefill: these callbacks run early, back to back, and say nothing about timing
        a = now - pos * NS // sr
        self._anchor = a if self._anchor is None else min(self._anchor, a)
        start = self._anchor + pos * NS // sr + self.latency_ns
        amp = int(self.amplitude * 32767)
        with self._lock:
            for t in list(self._pending):
                k = (t - start) * sr // NS
                if k < frames:
                    k = max(0, int(k))
                    m = min(self.length, frames - k)
                    outdata[k:k + m] = amp
                    if m < self.length:
                        self._tail.append(self.length - m)
                    self._pending.remove(t)
                    self.played[t] = start + k * NS // sr
            tails, self._tail = self._tail, []
        for left in tails:
            outdata[:min(left, frames)] = amp

    def start(self) -> "ClickPlayer":
        if self._stream is not None:
            return self
        sd = import_sounddevice()
        old = os.environ.get("PULSE_SINK")
        os.environ["PULSE_SINK"] = self.sink  # the ALSA pulse plugin connects to this sink
        try:
            self._stream = sd.OutputStream(device=self.device, samplerate=self.sample_rate, channels=1,
                                           dtype="int16", blocksize=self.blocksize, latency=self.latency,
                                           callback=self._callback)
        finally:
            if old is None:
                os.environ.pop("PULSE_SINK", None)
            else:
                os.environ["PULSE_SINK"] = old
        self.latency_ns = int(self._stream.latency * NS)
        self._stream.start()
        return self

    def schedule(self, at_ns: int) -> None:
        with self._lock:
            self._pending.append(int(at_ns))

    def stop(self) -> None:
        if self._stream is not None:
            try:
                self._stream.stop()
            finally:
                self._stream.close()
                self._stream = None


# --------------------------------------------------------------------------- the rig


class SimulatedRig:
    """Everything a recording needs, simulated. Use as a context manager; see the module docstring.

    ``audio``: ``"auto"`` (PulseAudio when usable, else generated), ``"pulse"``, ``"generator"`` or
    ``"none"``. ``fault_rate``: per-reply fault probability on both servo buses (enabled after the
    arms connect). ``video``: a file to play instead of the generated one.
    """

    def __init__(self, *, fault_rate: float = 0.0, video: str | Path | None = None,
                 camera_size: tuple[int, int] = (320, 240), fps: float = 30.0, audio: str = "auto",
                 wav: str | Path | None = None, seed: int = 0, workdir: str | Path | None = None,
                 leader_period_s: float = 4.0, camera_name: str = "front", mic_name: str = "pin_mic",
                 mic_compensation: str | float = "block", quiet: bool = False):
        if audio not in ("auto", "pulse", "generator", "none"):
            raise ValueError(f"audio must be auto, pulse, generator or none, not {audio!r}")
        self.fault_rate = float(fault_rate)
        self.video = video
        self.camera_size = camera_size
        self.fps = fps
        self.audio_mode = audio
        self.wav = wav
        self.seed = seed
        self.leader_period_s = leader_period_s
        self.camera_name, self.mic_name = camera_name, mic_name
        self.mic_compensation = mic_compensation
        self.quiet = quiet
        self._own_workdir = workdir is None
        self.workdir = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="miccheck-sim-"))
        self.leader_sim = self.follower_sim = None
        self.leader = self.follower = self.action_source = None
        self.cameras: dict = {}
        self.audio: dict[str, AudioSourceBase] = {}
        self.player: PaplayLoop | None = None
        self.clicks: ClickPlayer | None = None
        self.audio_backend = "none"
        self.audio_note = ""
        self._buses = []
        self._started = False

    def start(self) -> "SimulatedRig":
        if self._started:
            return self
        from .so101 import FeetechBus, ServoBusSimulator, SO101Follower, SO101Leader, sweep_trajectory

        from .sources import LeaderArmSource

        try:
            self.leader_sim = ServoBusSimulator(trajectory=sweep_trajectory(self.leader_period_s), seed=self.seed).start()
            self.follower_sim = ServoBusSimulator(speed=8000.0, seed=self.seed + 1).start()
            calib = sim_calibration()
            lbus = FeetechBus(self.leader_sim.port_path).open()
            self._buses.append(lbus)
            fbus = FeetechBus(self.follower_sim.port_path).open()
            self._buses.append(fbus)
            self.leader = SO101Leader(lbus, calib)
            self.leader.connect()
            self.follower = SO101Follower(fbus, calib)
            self.follower.connect()
            self.follower.enable_torque()
            if self.fault_rate > 0:
                # After connecting: a fatal fault during the handshake would only test the handshake.
                self.leader_sim.faults = fault_config(self.fault_rate)
                self.follower_sim.faults = fault_config(self.fault_rate)
            self.action_source = LeaderArmSource(self.leader)

            video = self.video or make_test_video(self.workdir / "sim_camera.avi", width=self.camera_size[0],
                                                  height=self.camera_size[1], fps=self.fps, seconds=2.0)
            self.cameras = {self.camera_name: VideoFileCamera(video, name=self.camera_name, fps=self.fps,
                                                              size=self.camera_size)}
            self._setup_audio()
        except BaseException:
            self.close()
            raise
        self._started = True
        return self

    def _setup_audio(self) -> None:
        mode = self.audio_mode
        if mode == "none":
            return
        wav = Path(self.wav) if self.wav else make_test_wav(self.workdir / "sim_audio.wav", seed=self.seed)
        if mode in ("auto", "pulse"):
            ok, reason = pulseaudio_status()
            if ok:
                mic = MicrophoneStream("pulse", name=self.mic_name, compensation=self.mic_compensation)
                os.environ.setdefault("PULSE_SOURCE", PULSE_SOURCE)
                self.audio = {self.mic_name: mic}
                self.player = PaplayLoop(wav).start()
                self.audio_backend = "pulse"
                return
            if mode == "pulse":
                raise RuntimeError(f"PulseAudio stand-in unavailable: {reason}")
            self.audio_note = f"PulseAudio unavailable ({reason}); using the generated audio source"
        self.audio = {self.mic_name: GeneratedAudioSource(wav, name=self.mic_name)}
        self.audio_backend = "generator"

    # -- alignment and fault hooks
    def inject_sync_event(self, after_s: float = 0.3) -> int:
        """Flash frame + click at the same host time (the camera's next frame slot ``after_s`` from now).

        Returns that host time. Needs the camera and microphone started (a session does that).
        """
        cam = self.cameras[self.camera_name]
        t = cam.next_slot_ns(time.monotonic_ns() + int(after_s * NS))
        cam.flash_at(t)
        src = self.audio.get(self.mic_name)
        if isinstance(src, GeneratedAudioSource):
            src.schedule_click(t, amplitude=0.99)
        elif isinstance(src, MicrophoneStream):
            if self.clicks is None:
                self.clicks = ClickPlayer().start()
                time.sleep(0.3)  # let the output stream's envelope settle before the first click
                t = cam.next_slot_ns(time.monotonic_ns() + int(after_s * NS))
                cam.flash_at(t)
            self.clicks.schedule(t)
        return t

    def kill_bus(self, which: str = "follower") -> None:
        """The servo bus stops answering (unplugged adapter, power loss)."""
        sim = self.follower_sim if which == "follower" else self.leader_sim
        sim.stop_answering()

    def stall_camera(self) -> None:
        self.cameras[self.camera_name].stall()

    def session(self, dataset, **kwargs):
        """A :class:`~recorders.session.RecordingSession` wired to this rig."""
        from .session import RecordingSession

        self.start()
        kwargs.setdefault("robot_type", "so101_sim")
        return RecordingSession(dataset, follower=self.follower, action_source=self.action_source,
                                cameras=self.cameras, audio=self.audio, **kwargs)

    def describe(self) -> dict:
        return {"servo_buses": {"leader": getattr(self.leader_sim, "port_path", None),
                                "follower": getattr(self.follower_sim, "port_path", None)},
                "fault_rate": self.fault_rate, "camera": {n: c.device_info() for n, c in self.cameras.items()},
                "audio": self.audio_backend, "audio_note": self.audio_note}

    def close(self) -> None:
        for obj in [self.clicks, self.player, *self.cameras.values(), *self.audio.values()]:
            if obj is not None:
                try:
                    obj.stop()
                except Exception:
                    pass
        self.clicks = self.player = None
        for bus in self._buses:
            try:
                bus.close()
            except Exception:
                pass
        self._buses = []
        for sim in (self.leader_sim, self.follower_sim):
            if sim is not None:
                sim.stop()
        if self._own_workdir:
            shutil.rmtree(self.workdir, ignore_errors=True)
        self._started = False

    def __enter__(self) -> "SimulatedRig":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
