"""miccheck_data: the MicCheck episode schema, its writer and reader, dataset folders and views.

This package imports neither ``recorders`` nor ``miccheck_models``: everything
else in MicCheck stands on it.
"""
import os as _os

# Busy-waiting OpenMP threads collapse (4-5x slower, measured) when loader workers, recorder threads or
# another process share the cores; passive waiting costs nothing when they do not. Read once, when torch
# loads its OpenMP runtime, so this must run first; a user's own setting wins.
_OMP_WAIT_POLICY_FROM_USER = "OMP_WAIT_POLICY" in _os.environ
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def allow_openmp_spinning() -> bool:
    """Give back OpenMP's own short spin-wait to a process whose torch threads have the cores to themselves.

    Passive waiting costs a thread wake-up per parallel region: ACT training from the in-memory frame
    cache (no loader workers) ran at 5.3 steps/s passive against 10.7 with libgomp's default, on 2 cores.
    The policy is read once, when torch loads, so this works only before ``import torch``; it does
    nothing if the user chose a policy. Returns whether the default is now in effect.
    Only for a process that owns the cores: with a second busy process beside it (an evaluation run
    alongside), the spinning threads dropped the same training to 1.0 step/s.
    """
    import sys

    if _OMP_WAIT_POLICY_FROM_USER or "torch" in sys.modules:
        return False
    _os.environ.pop("OMP_WAIT_POLICY", None)
    return True


from .dataset import Dataset, episode_stats
from .errors import DatasetError, EpisodeFormatError, MicCheckError, SchemaVersionError, WriterError
from .reader import AudioStream, CameraStream, EpisodeReader, Event, RobotStream
from .schema import BLOCK_GAP, BLOCK_OVERFLOW, SCHEMA_VERSION
from .stats import RunningStats
from .writer import AudioSpec, CameraSpec, EpisodeWriter, RobotSpec

__version__ = "0.1.0"

__all__ = [
    "AudioSpec", "AudioStream", "BLOCK_GAP", "BLOCK_OVERFLOW", "CameraSpec", "CameraStream", "Dataset",
    "DatasetError", "EpisodeFormatError", "EpisodeReader", "EpisodeWriter", "Event", "MicCheckError",
    "RobotSpec", "RobotStream", "RunningStats", "SCHEMA_VERSION", "SchemaVersionError", "WriterError",
    "episode_stats",
]
