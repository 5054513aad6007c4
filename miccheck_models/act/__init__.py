"""ACT (Action Chunking with Transformers) policy with audio tokens from the gripper's pin microphone."""
from .config import ACTConfig
from .model import ACT, count_parameters, make_optimizer
from .policy import ACTPolicy, TemporalEnsembler, normalize_batch

__all__ = [
    "ACT",
    "ACTConfig",
    "ACTPolicy",
    "TemporalEnsembler",
    "count_parameters",
    "make_optimizer",
    "normalize_batch",
]
