"""ACT (Action Chunking with Transformers) policy with audio tokens from the gripper's pin microphone.

Names are imported on first use, so that ``miccheck_models.act.presets`` (read by the ``miccheck``
parser) loads without torch.
"""
from importlib import import_module

_EXPORTS = {
    "ACT": ".model",
    "ACTConfig": ".config",
    "ACTNormalizer": ".normalize",
    "ACTPolicy": ".policy",
    "ACTPreset": ".presets",
    "PRESETS": ".presets",
    "TemporalEnsembler": ".policy",
    "count_parameters": ".model",
    "make_optimizer": ".model",
    "normalize_batch": ".policy",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(_EXPORTS[name], __name__), name)
