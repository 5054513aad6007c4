"""Microphone capture: PortAudio input streams and a generated stand-in (the block clock: ``audio_clock``).

Sans-IO split:

* :class:`~recorders.audio_clock.AudioClock` (in ``audio_clock.py``) is pure logic: fed what a capture
  callback saw, it decides each block's host time and ``BLOCK_*`` flags.
* :class:`MicrophoneStream` is the thin device adapter: its PortAudio callback
  copies the block, ``time.monotonic_ns()``, the running frame count and the
  overflow flag into a queue, nothing else.
* :class:`GeneratedAudioSource` produces blocks from a WAV file, an array or a
  generator function, paced by a thread, for machines without PulseAudio.

Both sources share one consumer API (:class:`AudioSourceBase`): ``start()``,
``read_blocks()`` (timed blocks ready to append to an episode), ``stop()``.

Timing model: see :mod:`recorders.audio_clock` (the lower-envelope fit, drift tracking, gaps).
"""
from __future__ import annotations

import time

from .audio_clock import NS, AudioClock, TimedBlock
from .audio_source import AudioDeviceError, AudioSourceBase, AudioUnavailableError, SampleRing, dbfs

__all__ = [
    "AudioClock",
    "AudioDeviceError",
    "AudioSourceBase",
    "AudioUnavailableError",
    "GeneratedAudioSource",
    "SampleRing",
    "MicrophoneStream",
    "TimedBlock",
    "dbfs",
    "find_input_device",
    "import_sounddevice",
    "list_input_devices",
]


def import_sounddevice():
    """Import python-sounddevice lazily, with an actionable message when it cannot load.

    Its Linux wheel does not bundle PortAudio: without the system library the
    import raises ``OSError('PortAudio library not found')``.
    """
    try:
        import sounddevice
    except OSError as exc:
        raise AudioUnavailableError(
            f"python-sounddevice cannot load the PortAudio library ({exc}); "
            "install it with `sudo apt-get install libportaudio2` (Debian/Ubuntu), "
            "`sudo dnf install portaudio` (Fedora) or `brew install portaudio` (macOS)"
        ) from None
    except ImportError:
        raise AudioUnavailableError(
            "sounddevice is not installed (pip install 'miccheck[record]'; "
            "it also needs the PortAudio system library, libportaudio2 on Debian/Ubuntu)"
        ) from None
    return sounddevice


# --------------------------------------------------------------------------- PortAudio


def list_input_devices() -> list[dict]:
    """PortAudio devices with input channels: index, name, host API, channels, default rate."""
    sd = import_sounddevice()
    apis = sd.query_hostapis()
    out = []
    for i, d in enumerate(sd.query_devices()):
        if d["max_input_channels"] > 0:
            out.append({
                "index": i, "name": d["name"], "hostapi": apis[d["hostapi"]]["name"],
                "max_input_channels": d["max_input_channels"],
                "default_samplerate": d["default_samplerate"],
                "default_low_input_latency": d["default_low_input_latency"],
            })
    return out


def find_input_device(device: int | str | None) -> int | None:
    """Resolve a device index or a case-insensitive name substring to a PortAudio index.

    ``None`` means PortAudio's default input. Raises :class:`AudioDeviceError`
    listing the inputs when nothing (or more than one thing) matches.
    """
    if device is None:
        return None
    devices = list_input_devices()
    listing = "; ".join(f"[{d['index']}] {d['name']} ({d['hostapi']})" for d in devices) or "none"
    if isinstance(device, int) or (isinstance(device, str) and device.strip().isdigit()):
        idx = int(device)
        if not any(d["index"] == idx for d in devices):
            raise AudioDeviceError(f"no audio input with index {idx}; inputs: {listing}")
        return idx
    exact = [d for d in devices if d["name"] == device]
    if exact:
        return exact[0]["index"]
    matches = [d for d in devices if device.lower() in d["name"].lower()]
    if not matches:
        raise AudioDeviceError(f"no audio input matches {device!r}; inputs: {listing}")
    if len(matches) > 1:
        names = ", ".join(f"[{d['index']}] {d['name']}" for d in matches)
        raise AudioDeviceError(f"audio input name {device!r} is ambiguous ({names}); give an index or a longer name")
    return matches[0]["index"]


class MicrophoneStream(AudioSourceBase):
    """A PortAudio input stream (int16) through python-sounddevice.

    ``device``: index, name substring, or None for the default input; use
    ``"pulse"`` for the PulseAudio stand-in. ``compensation`` says how much
    older than its callback a block's first sample is taken to be:

    * ``"block"`` (default): the block's own duration. The clock fits the
      lower envelope of the arrival times, i.e. the callbacks that ran as soon
      as their block was complete, so queueing delay is already removed and
      what remains is the block itself (measured through the PulseAudio null
      sink: audio vs. a flash frame +0.3 ms).
    * ``"reported"``: the stream's reported input latency. PortAudio's ALSA
      back end reports the whole ALSA buffer (``bufferSize / rate``, here two
      periods = 20 ms), an upper bound that only a late callback sees; with
      the envelope fit it counts the buffering twice (measured: -9.6 ms).
    * seconds: measured for your device (e.g. a clap in front of the camera),
      for hardware delay in the ADC and USB transport beyond the block.

    The callback only copies the block, ``time.monotonic_ns()``, the running
    frame count and the overflow flag; timing is done by :class:`AudioClock`
    in :meth:`read_blocks`.
    """

    def __init__(self, device: int | str | None = None, *, name: str = "pin_mic", sample_rate: int = 48_000,
                 channels: int = 1, blocksize: int = 480, latency: str | float = "low",
                 compensation: str | float = "block", lookahead_s: float = 0.2,
                 gap_tolerance_ns: int | None = None):
        super().__init__(name, sample_rate, channels, blocksize, lookahead_s=lookahead_s,
                         gap_tolerance_ns=gap_tolerance_ns)
        self.device = device
        self.latency = latency
        self.compensation = compensation
        self._stream = None
        self._device_index = None
        self._device_name = str(device)
        self.reported_latency_s: float | None = None

    def _callback(self, indata, frames, time_info, status) -> None:
        # Runs on PortAudio's thread: copy, timestamp, count. Nothing that can block.
        self._deliver(indata.copy(), time.monotonic_ns(), bool(status.input_overflow))

    def start(self) -> "MicrophoneStream":
        if self._stream is not None:
            return self
        sd = import_sounddevice()
        if isinstance(self.device, str) and self.device in ("pulse", "default"):
            self._device_index = self.device  # ALSA virtual devices: pass the name through
        else:
            self._device_index = find_input_device(self.device)
        try:
            info = sd.query_devices(self._device_index, "input")
            self._device_name = info["name"]
            stream = sd.InputStream(
                device=self._device_index, samplerate=self.sample_rate, channels=self.channels, dtype="int16",
                blocksize=self.blocksize, latency=self.latency, callback=self._callback,
            )
        except (sd.PortAudioError, ValueError) as exc:
            raise AudioDeviceError(
                f"cannot open audio input {self.device!r} at {self.sample_rate} Hz, {self.channels} channel(s), "
                f"int16: {exc}"
            ) from None
        if int(round(stream.samplerate)) != self.sample_rate:
            stream.close()
            raise AudioDeviceError(f"audio input {self._device_name!r} runs at {stream.samplerate} Hz, "
                                   f"not the requested {self.sample_rate} Hz")
        self.reported_latency_s = float(stream.latency)
        if self.compensation == "reported":
            comp = self.reported_latency_s
        elif self.compensation == "block":
            comp = 0.0  # the clock always subtracts at least the block's own duration
        else:
            comp = float(self.compensation)
        self.clock.latency_ns = int(comp * NS)
        self.clock.reset()
        self._pos = 0
        self._raw.clear()
        self._stream = stream
        stream.start()
        self.running = True
        return self

    def stop(self) -> None:
        if self._stream is None:
            return
        try:
            self._stream.stop()
        finally:
            self._stream.close()
            self._stream = None
            self.running = False

    def device_info(self) -> dict:
        info = super().device_info()
        info.update(name=self._device_name, requested=str(self.device), reported_latency_s=self.reported_latency_s,
                    compensation=self.compensation, portaudio_latency=str(self.latency))
        return info




from .audio_generated import GeneratedAudioSource  # noqa: E402  (re-exported: its old home)
