"""Argument types for the ``miccheck`` parsers: a bad value is argparse's one-line error, not a crash later.

    p.add_argument("--seconds", type=positive(float))       # 0 or -1: "argument --seconds: must be > 0"
    p.add_argument("--takes-per-class", type=positive(int))
    p.add_argument("--val-fraction", type=fraction)          # 0 < x < 1
"""
from __future__ import annotations

import argparse
import math
from typing import Callable

__all__ = ["finite", "positive", "non_negative", "fraction", "int_list"]


def _number(kind: Callable, text: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid {kind.__name__} value: {text!r}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def finite(kind: Callable = float) -> Callable[[str], float]:
    """A type that accepts any finite number (negative too)."""
    def parse(text: str):
        return _number(kind, text)

    parse.__name__ = f"finite {kind.__name__}"
    return parse


def positive(kind: Callable = float) -> Callable[[str], float]:
    """A type that accepts numbers > 0."""
    def parse(text: str):
        value = _number(kind, text)
        if value <= 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
        return value

    parse.__name__ = f"positive {kind.__name__}"
    return parse


def non_negative(kind: Callable = float) -> Callable[[str], float]:
    """A type that accepts numbers >= 0."""
    def parse(text: str):
        value = _number(kind, text)
        if value < 0:
            raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
        return value

    parse.__name__ = f"non-negative {kind.__name__}"
    return parse


def fraction(text: str) -> float:
    """A number strictly between 0 and 1."""
    value = _number(float, text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1 (exclusive), got {text!r}")
    return value


def int_list(text: str) -> tuple[int, ...]:
    """``"16,32,64"`` -> ``(16, 32, 64)``, each > 0."""
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers such as 16,32,64, got {text!r}") from None
    if not values or min(values) <= 0:
        raise argparse.ArgumentTypeError(f"every value must be > 0, got {text!r}")
    return values
