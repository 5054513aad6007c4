"""Reading a run folder (``config.json`` + ``*.safetensors``) with one clear ``MicCheckError`` per problem.

A Mel-CNN run has ``config.json`` with ``"model": "miccheck-melcnn"`` and ``model.safetensors``; an ACT
run ``config.json`` with ``"format": "miccheck-act-policy/<n>"``, ``model.safetensors`` and
``stats.safetensors``. Missing, damaged or mismatched files, and a run of the other model type, become
``<folder or file>: <field>: <problem>`` instead of a ``KeyError`` or ``SafetensorError``.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Callable, TypeVar

from miccheck_data.errors import MicCheckError

__all__ = ["MELCNN", "ACT", "kind_of", "read_json", "read_config", "load_tensors", "built", "loaded"]

MELCNN, ACT = "melcnn", "act"
_NAMES = {MELCNN: "Mel-CNN", ACT: "ACT"}
_A = {MELCNN: "a Mel-CNN", ACT: "an ACT"}
T = TypeVar("T")


def kind_of(config: dict) -> str | None:
    """``"melcnn"``, ``"act"`` or None for the contents of a ``config.json``."""
    if config.get("model") == "miccheck-melcnn":
        return MELCNN
    if str(config.get("format", "")).startswith("miccheck-act-policy/"):
        return ACT
    return None


def read_json(path: str | Path) -> dict:
    """A JSON object from ``path``; ``MicCheckError`` when it is missing, not UTF-8, not JSON or not an object."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MicCheckError(path, None, "missing") from None
    except IsADirectoryError:
        raise MicCheckError(path, None, "is a folder, not a JSON file") from None
    except (ValueError, RecursionError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise MicCheckError(path, None, f"not valid JSON ({' '.join(str(exc).split())[:200]})") from None
    if not isinstance(data, dict):
        raise MicCheckError(path, None, f"expected a JSON object, found {type(data).__name__}")
    return data


def read_config(folder: str | Path, kind: str) -> dict:
    """The ``config.json`` of a ``kind`` run folder, checked to be that kind of run."""
    folder = Path(folder)
    name, a_name = _NAMES[kind], _A[kind]
    if not folder.exists():
        raise MicCheckError(folder, None, f"no such {name} run folder")
    if not folder.is_dir():
        raise MicCheckError(folder, None, f"not {a_name} run folder (a file, not a folder)")
    if not (folder / "config.json").is_file():
        raise MicCheckError(folder, "config.json", f"missing: not {a_name} run folder")
    config = read_json(folder / "config.json")
    found = kind_of(config)
    if found != kind:
        what = f"{_A[found]} run" if found else "no MicCheck run"
        raise MicCheckError(folder / "config.json", None, f"describes {what}, not {a_name} run")
    return config


def load_tensors(path: str | Path, device: str = "cpu") -> dict:
    """``safetensors.torch.load_file(path)``; a missing or damaged file is a ``MicCheckError``."""
    from safetensors.torch import load_file

    path = Path(path)
    if not path.is_file():
        raise MicCheckError(path.parent, path.name, "missing: the run has no saved weights")
    try:
        return load_file(str(path), device=device)
    except Exception as exc:  # SafetensorError, a header that is not JSON, a truncated file
        raise MicCheckError(path, None, f"damaged or not a safetensors file ({' '.join(str(exc).split())[:200]})") from None


def built(config_path: Path, what: str, make: Callable[[], T]) -> T:
    """``make()``, with a config that does not describe a valid ``what`` as a ``MicCheckError`` on ``config_path``."""
    try:
        return make()
    except (TypeError, KeyError, ValueError, AttributeError, IndexError) as exc:
        raise MicCheckError(config_path, None, f"does not describe a valid {what} ({type(exc).__name__}: {exc})") from None


def loaded(weights_path: Path, load: Callable[[], T]) -> T:
    """``load()`` (a ``load_state_dict``), with weights that do not fit the config as a ``MicCheckError``."""
    try:
        return load()
    except (RuntimeError, KeyError, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [""])[0]
        raise MicCheckError(weights_path, None, f"weights do not match config.json ({first[:200]})") from None
