"""miccheck_data: the MicCheck episode schema, its writer and reader, dataset folders and views.

This package imports neither ``recorders`` nor ``miccheck_models``: everything
else in MicCheck stands on it. Importing it changes nothing in the process (no environment
variable); entry points choose the OpenMP wait policy (``miccheck_data.openmp``).
"""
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
