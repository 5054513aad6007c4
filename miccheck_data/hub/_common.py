"""Helpers shared by the Hub export, import, publish and LeRobot code.

Nothing here imports ``datasets`` or ``huggingface_hub`` at module level, so importing
``miccheck_data.hub`` stays cheap (the views import the adapter lazily).
"""
from __future__ import annotations

import fcntl
import glob
import io
import json
import os
import re
import shutil
import socket
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import DatasetError, MicCheckError, is_disk_full
from ..manifest import sha256_file  # noqa: F401  (the one SHA-256 helper; export and import use it from here)

EXPORT_FORMAT = "miccheck.hf_export"
EXPORT_FORMAT_VERSION = 1
MARKER_NAME = "miccheck_export.json"  # written last: its presence means the export is complete
CARD_NAME = "README.md"
DATA_DIR = "data"
EPISODES_CONFIG = "episodes"
FRAMES_CONFIG = "frames"
CAMERA_CONFIG_SUFFIX = "_frames"
SPLIT = "train"  # every config has one HF split; MicCheck manifest splits are a column

_REPO_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*/[A-Za-z0-9][A-Za-z0-9._-]*$")


def camera_config(camera: str) -> str:
    return f"{camera}{CAMERA_CONFIG_SUFFIX}"


def looks_like_repo_id(text: str) -> bool:
    return bool(_REPO_ID.match(str(text)))


def schema_tag(schema_version: str) -> str:
    """Git tag naming the episode schema a Hub copy was written with (``schema-v1.2``)."""
    return f"schema-v{schema_version}"


def hf_list(feature, length: int = -1):
    """``datasets``' list feature: ``List`` (datasets >= 4); on 3.x a Python list (``[feature]``) or a
    fixed-length ``Sequence``, which mean the same Arrow list types there."""
    import datasets

    if hasattr(datasets, "List"):
        return datasets.List(feature, length=length)
    return datasets.Sequence(feature, length=length) if length >= 0 else [feature]


# ---------------------------------------------------------------------------------------- attributes
_TYPES = {"str": str, "float": float, "int": int, "bool": bool}


def attrs_to_json(attrs) -> str:
    """HDF5 attributes -> JSON text that keeps each value's type (str/float/int/bool)."""
    out = {}
    for key in sorted(attrs.keys()):
        value = attrs[key]
        if hasattr(value, "item") and getattr(value, "ndim", 0) == 0:
            value = value.item()
        if isinstance(value, bytes):
            value = value.decode()
        if isinstance(value, bool) or isinstance(value, np.bool_):
            out[key] = {"type": "bool", "value": bool(value)}
        elif isinstance(value, (int, np.integer)):
            out[key] = {"type": "int", "value": int(value)}
        elif isinstance(value, (float, np.floating)):
            out[key] = {"type": "float", "value": float(value)}
        elif isinstance(value, str):
            out[key] = {"type": "str", "value": value}
        else:
            raise MicCheckError(None, f"attrs/{key}", f"cannot export attribute of type {type(value).__name__}")
    return json.dumps(out, sort_keys=True)


def attrs_from_json(text: str, *, where: str = "attrs") -> dict:
    """Inverse of ``attrs_to_json``: name -> numpy/python value ready for ``h5py`` attrs."""
    try:
        raw = json.loads(text) if text else {}
    except (json.JSONDecodeError, TypeError, RecursionError) as exc:
        raise DatasetError(None, where, f"not valid JSON ({exc})"[:200]) from None
    if not isinstance(raw, dict):
        raise DatasetError(None, where, "expected a JSON object of name -> {type, value}")
    out = {}
    for key, item in raw.items():
        kind = item.get("type") if isinstance(item, dict) else None
        if kind not in _TYPES:
            raise DatasetError(None, f"{where}/{key}", f"unknown attribute type {kind!r}")
        value = item.get("value")
        if not (isinstance(value, _TYPES[kind]) or (kind == "float" and isinstance(value, int))) \
                or (kind in ("int", "float") and isinstance(value, bool)):
            raise DatasetError(None, f"{where}/{key}", f"value {value!r} is not of type {kind}"[:200])
        out[key] = {"bool": np.bool_, "int": np.int64, "float": np.float64, "str": str}[kind](value)
    return out


def write_attrs(h5obj, attrs: dict) -> None:
    """Replace every attribute of an HDF5 object with ``attrs``."""
    for key in list(h5obj.attrs.keys()):
        if key not in attrs:
            del h5obj.attrs[key]
    for key, value in attrs.items():
        h5obj.attrs[key] = value


# ------------------------------------------------------------------------------------------- audio
def encode_audio(pcm: np.ndarray, sample_rate: int) -> tuple[bytes | None, str]:
    """int16 ``(n, channels)`` -> (bytes, format). FLAC (lossless for int16) where FLAC can hold it,
    WAV otherwise (more than 8 channels or a rate FLAC refuses). Every encoding is decoded again and
    compared sample for sample (libsndfile writes unreadable FLAC for some inputs without an error).
    An empty stream has no bytes: ``(None, "none")``."""
    import soundfile as sf

    pcm = np.ascontiguousarray(pcm, dtype=np.int16)
    if len(pcm) == 0:
        return None, "none"
    for fmt in ("FLAC", "WAV"):
        buf = io.BytesIO()
        try:
            sf.write(buf, pcm, int(sample_rate), format=fmt, subtype="PCM_16")
            back, _ = sf.read(io.BytesIO(buf.getvalue()), dtype="int16", always_2d=True)
        except Exception:
            continue
        if back.shape == pcm.shape and np.array_equal(back, pcm):
            return buf.getvalue(), fmt.lower()
    raise MicCheckError(None, "audio", f"cannot encode {pcm.shape} samples at {sample_rate} Hz losslessly as FLAC or WAV")


def decode_audio(data: bytes, channels: int, n_samples: int | None = None, *, where: str = "audio") -> np.ndarray:
    """FLAC/WAV bytes -> int16 ``(n, channels)``, exactly the samples that were encoded."""
    import soundfile as sf

    if data is None or len(data) == 0:
        if n_samples:  # an empty stream is stored without bytes; anything else must have them
            raise DatasetError(None, where, f"no audio bytes for {n_samples} samples")
        return np.zeros((0, int(channels)), np.int16)
    try:
        pcm, _ = sf.read(io.BytesIO(data), dtype="int16", always_2d=True)
    except Exception as exc:
        raise DatasetError(None, where, f"audio bytes do not decode ({exc})") from None
    if pcm.shape[1] != int(channels):
        raise DatasetError(None, where, f"decoded {pcm.shape[1]} channels, expected {channels}")
    if n_samples is not None and len(pcm) != int(n_samples):
        raise DatasetError(None, where, f"decoded {len(pcm)} samples, expected {n_samples}")
    return np.ascontiguousarray(pcm)


# ----------------------------------------------------------------------------------------- folders
def check_out(out: Path, *, what: str) -> None:
    """Refuse an output folder that exists (unless empty) or is a symlink (the result would land elsewhere)."""
    out = Path(out)
    if out.is_symlink():
        raise DatasetError(out, None, f"is a symlink; give the folder itself ({os.path.realpath(out)}) "
                                      f"or a new path for the {what}")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise DatasetError(out, None, f"already exists; refusing to overwrite it with a {what}")


STAGING_SUFFIX = ".partial"
STAGING_OWNER = ".miccheck_staging"  # inside a staging folder: owner pid/host, flock-ed while it is built


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def clean_stale_staging(out: str | Path) -> list[Path]:
    """Remove staging folders of ``out`` left by killed runs; returns the removed folders.

    Only folders that are provably ours and dead: named ``.<out name>.*.partial`` next to ``out``,
    holding an owner file written by :func:`staged_folder` on this host, whose process is gone
    and whose lock nobody holds. Anything else (an older unmarked folder, one from another host,
    one being built right now) is left alone.
    """
    out = Path(out)
    removed = []
    if not out.parent.is_dir():
        return removed
    for tmp in out.parent.glob(f".{glob.escape(out.name)}.*{STAGING_SUFFIX}"):
        owner = tmp / STAGING_OWNER
        if tmp.is_symlink() or not tmp.is_dir() or not owner.is_file():
            continue
        try:
            info = json.loads(owner.read_text())
            fd = os.open(owner, os.O_RDONLY)
        except (OSError, ValueError):
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue  # its run is alive
            if info.get("host") != socket.gethostname() or _pid_alive(int(info.get("pid", 0))):
                continue
            shutil.rmtree(tmp, ignore_errors=True)
            removed.append(tmp)
        finally:
            os.close(fd)
    return removed


@contextmanager
def staged_folder(out: str | Path, *, what: str) -> Iterator[Path]:
    """Build a folder under a temporary name next to ``out`` and rename it into place at the end.

    ``out`` must not exist (or be an empty folder). On any error the temporary folder is removed,
    so nothing half-written is ever left where a complete result is expected. A run that is
    killed cannot remove it: the folder holds an owner file (pid, host) locked while it is built,
    and the next run for the same ``out`` removes such folders whose owner is gone.
    """
    out = Path(out)
    check_out(out, what=what)
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_staging(out)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=STAGING_SUFFIX))
    owner = tmp / STAGING_OWNER
    fd = None
    try:
        fd = os.open(owner, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "what": what}).encode())
        yield tmp
        owner.unlink()  # never part of the result
        os.close(fd)
        fd = None
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o777 & ~mask)  # mkdtemp made it private; give it the usual folder permissions
        if out.exists():
            out.rmdir()  # the empty folder the check above allowed
        os.replace(tmp, out)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(exc, Exception) and is_disk_full(exc):
            raise DatasetError(out, None, f"disk full (No space left on device): the {what} was not written "
                                          "(its staging folder was removed)") from None
        raise
    finally:
        if fd is not None:
            os.close(fd)


def read_marker(folder: Path) -> dict:
    """The export's ``miccheck_export.json``; a clear error when the folder is not a complete export."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(folder, None, "no such folder")
    marker = folder / MARKER_NAME
    if not marker.exists():
        hint = ("it has data files but no completion marker: the export or upload was interrupted; "
                "run it again" if (folder / DATA_DIR).exists() else "no miccheck_export.json")
        raise DatasetError(folder, MARKER_NAME, f"not a complete MicCheck Hub export ({hint})")
    try:
        meta = json.loads(marker.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError, OSError) as exc:
        raise DatasetError(marker, None, f"not valid JSON ({exc})"[:200]) from None
    if not isinstance(meta, dict):
        raise DatasetError(marker, None, "not a JSON object")
    if meta.get("format") != EXPORT_FORMAT:
        raise DatasetError(marker, "format", f"expected {EXPORT_FORMAT!r}, found {meta.get('format')!r}")
    if not isinstance(meta.get("format_version"), int) or isinstance(meta.get("format_version"), bool):
        raise DatasetError(marker, "format_version", f"expected an integer, found {meta.get('format_version')!r}")
    if meta["format_version"] > EXPORT_FORMAT_VERSION:
        raise DatasetError(marker, "format_version",
                           f"export format {meta.get('format_version')} is newer than this library reads "
                           f"({EXPORT_FORMAT_VERSION}); upgrade miccheck")
    return meta
