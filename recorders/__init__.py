"""recorders: capture pin-mic audio, cameras and SO-101 joints into MicCheck episodes.

Modules (imported lazily, so ``import recorders`` loads neither OpenCV nor PortAudio):

* :mod:`.audio`    - :class:`AudioClock` (pure block timing), :class:`MicrophoneStream` (PortAudio),
  :class:`GeneratedAudioSource` (WAV/array/generator paced by a thread)
* :mod:`.camera`   - :class:`OpenCVCamera`, :class:`VideoFileCamera`, :class:`StallDetector`
* :mod:`.sources`  - :class:`Observation`, action sources (:class:`LeaderArmSource`, ...)
* :mod:`.session`  - :class:`RecordingSession` (sans-IO: time from :mod:`.clock`), :class:`EpisodePlan`;
  its parts :mod:`.pump` (:class:`StreamPump`), :mod:`.bus_monitor`, :mod:`.terminal`, :mod:`.episode`
* :mod:`.clock`    - :class:`RealClock`, :class:`FakeClock` (the session's injected time)
* :mod:`.sim`      - simulated rigs (:mod:`.sim.sound_sorting.rig`: :class:`SoundSortingRig`, ``run_sound_sorting``)
* :mod:`.standins` - :class:`SimulatedRig` and test media
* :mod:`.devices`  - device listing, :class:`HardwareRig`
* :mod:`.so101`    - Feetech bus, servo simulator, SO-101 arms and calibration
* :mod:`.cli`      - ``miccheck devices | calibrate | record``

This package never imports ``miccheck_models``: policies plug in as action sources.
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "AudioClock": "audio", "MicrophoneStream": "audio", "GeneratedAudioSource": "audio", "TimedBlock": "audio",
    "AudioDeviceError": "audio", "AudioUnavailableError": "audio",
    "OpenCVCamera": "camera", "VideoFileCamera": "camera", "StallDetector": "camera", "CameraError": "camera",
    "Frame": "camera",
    "Observation": "sources", "LeaderArmSource": "sources", "ScriptedActions": "sources", "HoldPosition": "sources",
    "RecordingSession": "session", "EpisodePlan": "session", "EpisodeResult": "session",
    "BusDeadError": "session", "RecorderError": "session", "EpisodeHooks": "sources",
    "RealClock": "clock", "FakeClock": "clock",
    "SimulatedRig": "standins",
    "HardwareRig": "devices", "describe_devices": "devices",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'recorders' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value
