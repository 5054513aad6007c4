"""miccheck_data: the MicCheck episode schema, its writer and reader, dataset folders and views.

This package imports neither ``recorders`` nor ``miccheck_models``: everything
else in MicCheck stands on it.
"""
import os as _os

# Busy-waiting OpenMP threads collapse (4-5x slower, measured) when loader workers, recorder threads or
# another process share the cores; passive waiting costs nothing when they do not. Read once, when torch
# loads its OpenMP runtime, so this must run first; a user's own setting wins.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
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
