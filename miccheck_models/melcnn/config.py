"""Mel-CNN configuration: everything needed to rebuild the model and its audio features."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

from miccheck_data.features import LogMelConfig


@dataclass
class MelCNNConfig:
    """Paper: 1 s log-Mel windows, three Conv-BN-ReLU blocks, adaptive average pooling, linear classifier."""

    class_names: list = field(default_factory=list)
    window_s: float = 1.0
    features: LogMelConfig = field(default_factory=LogMelConfig.classification)
    channels: tuple = (16, 32, 64)  # widths of the three Conv-BN-ReLU blocks
    kernel_size: int = 3
    pool: int = 2  # max-pool after the first two blocks (keeps CPU training fast)
    freq_bands: int = 4  # the adaptive average pool keeps this many Mel bands (1 = global pooling)
    dropout: float = 0.2
    label_key: str = "object"
    # Which classifier a run folder holds: "cnn" (this network) or "linear" (LogMelLinear, the baseline
    # that `train melcnn` ships instead when the CNN does not beat it on validation).
    classifier: str = "cnn"
    blank_label: str = "blank"

    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "MelCNNConfig":
        d = dict(d)
        d["features"] = LogMelConfig(**d["features"])
        d["channels"] = tuple(d["channels"])
        return cls(**d)
