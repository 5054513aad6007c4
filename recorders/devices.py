"""Find the recording hardware, and assemble it into the objects a RecordingSession takes.

* :func:`describe_devices` - audio inputs (PortAudio via python-sounddevice, if it loads), cameras
  (``/dev/video*`` probed with OpenCV), serial ports (pyserial's ``list_ports``), as one dict;
  :func:`format_devices` prints it for ``miccheck devices``.
* :class:`HardwareRig` - leader + follower SO-101 arms on their Feetech buses, OpenCV cameras and a
  PortAudio microphone, built from a config dict (``miccheck record --config FILE.json``).
"""
from __future__ import annotations

import glob
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["HardwareConfig", "HardwareRig", "describe_devices", "format_devices", "list_cameras",
           "list_serial_ports", "load_config"]

# USB-serial adapters seen on SO-101 servo buses (Waveshare/Feetech boards: CH343/CH9102, CH340).
_SERVO_ADAPTERS = {(0x1A86, 0x55D3): "CH343/CH9102 (Feetech/Waveshare bus servo board)",
                   (0x1A86, 0x7523): "CH340 USB-serial", (0x0403, 0x6001): "FTDI FT232R USB-serial",
                   (0x10C4, 0xEA60): "CP210x USB-serial"}


def list_serial_ports() -> list[dict]:
    try:
        from serial.tools import list_ports
    except ImportError:
        return [{"error": "pyserial is not installed (a dependency of miccheck: pip install pyserial)"}]
    out = []
    for p in sorted(list_ports.comports(), key=lambda p: p.device):
        hint = _SERVO_ADAPTERS.get((p.vid, p.pid)) if p.vid is not None else None
        out.append({"device": p.device, "description": p.description, "hwid": p.hwid,
                    "vid_pid": f"{p.vid:04x}:{p.pid:04x}" if p.vid is not None else None,
                    "serial_number": p.serial_number, "manufacturer": p.manufacturer, "hint": hint})
    return out


def _v4l2_name(dev: str) -> str | None:
    try:
        return Path(f"/sys/class/video4linux/{Path(dev).name}/name").read_text().strip()
    except OSError:
        return None


def list_cameras(pattern: str = "/dev/video*") -> list[dict]:
    """Probe each ``/dev/video*`` with OpenCV: can it open, what mode does it default to, one frame?"""
    devices = sorted(glob.glob(pattern), key=lambda d: int(re.sub(r"\D", "", d) or 0))
    if not devices:
        return []
    import cv2

    out = []
    for dev in devices:
        info = {"device": dev, "name": _v4l2_name(dev), "opened": False}
        cap = cv2.VideoCapture(dev, cv2.CAP_V4L2)
        try:
            if cap.isOpened():
                info["opened"] = True
                info["width"] = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
                info["height"] = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
                info["fps"] = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
                ok, frame = cap.read()
                info["frame"] = f"{frame.shape[1]}x{frame.shape[0]}" if ok and frame is not None else None
            else:
                info["note"] = "cannot open (metadata node, in use, or no permission)"
        finally:
            cap.release()
        out.append(info)
    return out


def describe_devices(*, cameras: bool = True) -> dict:
    out: dict = {"audio_inputs": [], "cameras": [], "serial_ports": list_serial_ports()}
    try:
        from .audio import list_input_devices

        out["audio_inputs"] = list_input_devices()
    except Exception as exc:  # AudioUnavailableError: PortAudio missing
        out["audio_error"] = str(exc)
    if cameras:
        try:
            out["cameras"] = list_cameras()
        except Exception as exc:
            out["camera_error"] = f"{type(exc).__name__}: {exc}"
    return out


def format_devices(info: dict) -> str:
    lines = ["audio inputs (use --mic INDEX or a name substring):"]
    if info.get("audio_error"):
        lines.append(f"  unavailable: {info['audio_error']}")
    for d in info["audio_inputs"]:
        lines.append(f"  [{d['index']}] {d['name']} ({d['hostapi']}, {d['max_input_channels']} ch, "
                     f"default {d['default_samplerate']:g} Hz)")
    if not info["audio_inputs"] and not info.get("audio_error"):
        lines.append("  none")
    lines.append("cameras (use --camera DEVICE):")
    if info.get("camera_error"):
        lines.append(f"  probe failed: {info['camera_error']}")
    for c in info["cameras"]:
        if c["opened"]:
            lines.append(f"  {c['device']} {c.get('name') or ''}: {c['width']}x{c['height']} @ {c['fps']:g} fps"
                         f" (frame {c.get('frame') or 'unreadable'})")
        else:
            lines.append(f"  {c['device']} {c.get('name') or ''}: {c.get('note', 'cannot open')}")
    if not info["cameras"] and not info.get("camera_error"):
        lines.append("  none found (/dev/video*)")
    lines.append("serial ports (use --leader-port / --follower-port):")
    for p in info["serial_ports"]:
        if "error" in p:
            lines.append(f"  {p['error']}")
            continue
        hint = f"  <- {p['hint']}" if p.get("hint") else ""
        lines.append(f"  {p['device']}: {p['description']} [{p.get('vid_pid') or p['hwid']}]{hint}")
    if not info["serial_ports"]:
        lines.append("  none")
    return "\n".join(lines)


# --------------------------------------------------------------------------- hardware rig


@dataclass
class CameraConfig:
    device: str | int = 0
    width: int = 640
    height: int = 480
    fps: float = 30.0
    fourcc: str | None = "MJPG"
    latency_s: float = 0.0


@dataclass
class HardwareConfig:
    """What ``miccheck record`` needs to build a real rig (CLI flags or a JSON file)."""

    leader_port: str | None = None
    follower_port: str | None = None
    calibration: str | None = None  # follower calibration JSON
    leader_calibration: str | None = None  # defaults to ``calibration``
    cameras: dict[str, CameraConfig] = field(default_factory=dict)
    mic: str | int | None = None
    mic_name: str = "pin_mic"
    mic_compensation: str | float = "block"
    mic_channels: int = 1
    mic_blocksize: int = 480
    keep_torque: bool = False


def _camera_config(value) -> CameraConfig:
    if isinstance(value, (str, int)):
        return CameraConfig(device=value)
    if not isinstance(value, dict):
        raise ValueError(f"camera entry must be a device or an object, not {value!r}")
    unknown = set(value) - set(CameraConfig.__dataclass_fields__)
    if unknown:
        raise ValueError(f"unknown camera key(s) {sorted(unknown)}")
    return CameraConfig(**value)


def load_config(path: str | Path) -> dict:
    """Read a ``--config`` JSON file: hardware keys plus optional session keys
    (``task``, ``labels``, ``episodes``, ``seconds``, ``reset_seconds``, ``rate_hz``)."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: config file not found") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object")
    return data


def hardware_config_from(data: dict) -> HardwareConfig:
    keys = set(HardwareConfig.__dataclass_fields__)
    hw = {k: v for k, v in data.items() if k in keys}
    cams = hw.pop("cameras", {}) or {}
    if isinstance(cams, list):
        cams = {("front" if i == 0 else f"cam{i}"): c for i, c in enumerate(cams)}
    cfg = HardwareConfig(**hw)
    cfg.cameras = {name: _camera_config(c) for name, c in cams.items()}
    return cfg


class HardwareRig:
    """Open the configured arms, cameras and microphone (cameras and mic start with the session)."""

    def __init__(self, config: HardwareConfig):
        self.config = config
        self.follower = self.leader = self.action_source = None
        self.cameras: dict = {}
        self.audio: dict = {}
        self._buses = []

    def start(self) -> "HardwareRig":
        from .audio import MicrophoneStream
        from .camera import OpenCVCamera

        cfg = self.config
        try:
            if cfg.follower_port or cfg.leader_port:
                from .so101 import Calibration, FeetechBus, SO101Follower, SO101Leader
                from .sources import LeaderArmSource

                if not cfg.calibration:
                    raise ValueError("--calibration FILE is required with arms (create it with `miccheck calibrate`)")
                calib = Calibration.load(cfg.calibration)
                if cfg.follower_port:
                    bus = FeetechBus(cfg.follower_port, ids=calib.ids).open()
                    self._buses.append(bus)
                    self.follower = SO101Follower(bus, calib)
                    self.follower.connect()
                    self.follower.enable_torque()
                if cfg.leader_port:
                    lcal = Calibration.load(cfg.leader_calibration) if cfg.leader_calibration else calib
                    bus = FeetechBus(cfg.leader_port, ids=lcal.ids).open()
                    self._buses.append(bus)
                    self.leader = SO101Leader(bus, lcal)
                    self.leader.connect()
                    self.action_source = LeaderArmSource(self.leader)
            for name, c in cfg.cameras.items():
                self.cameras[name] = OpenCVCamera(c.device, name=name, width=c.width, height=c.height, fps=c.fps,
                                                  fourcc=c.fourcc, latency_s=c.latency_s)
            if cfg.mic is not None:
                comp = cfg.mic_compensation
                if comp not in ("reported", "block"):
                    comp = float(comp)
                self.audio[cfg.mic_name] = MicrophoneStream(cfg.mic, name=cfg.mic_name, compensation=comp,
                                                            channels=cfg.mic_channels, blocksize=cfg.mic_blocksize)
        except BaseException:
            self.close()
            raise
        return self

    def session(self, dataset, **kwargs):
        from .session import RecordingSession

        return RecordingSession(dataset, follower=self.follower, action_source=self.action_source,
                                cameras=self.cameras, audio=self.audio, **kwargs)

    def describe(self) -> dict:
        c = self.config
        return {"leader_port": c.leader_port, "follower_port": c.follower_port, "calibration": c.calibration,
                "cameras": {n: str(v.device) for n, v in c.cameras.items()}, "mic": c.mic}

    def close(self) -> None:
        for src in [*self.cameras.values(), *self.audio.values()]:
            try:
                src.stop()
            except Exception:
                pass
        if self.follower is not None and not self.config.keep_torque:
            try:
                self.follower.disable_torque()
            except Exception:
                pass
        for bus in self._buses:
            try:
                bus.close()
            except Exception:
                pass
        self._buses = []

    def __enter__(self) -> "HardwareRig":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
