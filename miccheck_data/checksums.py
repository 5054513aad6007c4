"""Per-item checksums for what HDF5 itself does not protect (schema 1.2).

HDF5's Fletcher-32 filter covers the chunks of fixed-size datasets (PCM, block tables, joints,
times) and is checked on every read. Variable-length data (JPEG frames, event strings) and
attributes live outside the chunks, in the global heap and object headers, which carry no checksum,
so since schema 1.2 an episode also stores:

* ``cameras/<cam>/crc32``: uint32 ``(frames,)``, Fletcher-32; CRC-32 of each frame's stored bytes
  (the JPEG bytes; for raw cameras the frame's ``(H, W, 3)`` uint8 bytes in C order).
* ``events/crc32``: uint32 ``(events,)``, Fletcher-32; CRC-32 of each event row, see ``event_crc32``.
* attribute ``attrs_crc32`` (uint32) on the root and on every stream group: CRC-32 of all the other
  attributes of that object (names, types and values), see ``attrs_crc32``.

CRC-32 is ``zlib.crc32`` (about 4 GB/s here: 13 us for a 50 KB JPEG frame).
"""
from __future__ import annotations

import struct
import zlib

import h5py
import numpy as np

from . import schema

__all__ = ["CRC_NAME", "ATTRS_CRC_NAME", "crc32", "event_crc32", "attrs_crc32", "seal_attrs", "stream_groups",
           "create_crc_dataset", "add_checksums", "read_attrs", "text_problem"]

CRC_NAME = "crc32"  # per-item checksum dataset beside frames / event columns
ATTRS_CRC_NAME = "attrs_crc32"  # checksum attribute of a group's other attributes
FIRST_VERSION = (1, 2)  # schema version from which the checksums are required


def crc32(data) -> int:
    """CRC-32 of bytes or of a numpy array's bytes (C order)."""
    if isinstance(data, np.ndarray):
        data = np.ascontiguousarray(data).data
    return zlib.crc32(data) & 0xFFFFFFFF


def _as_bytes(text) -> bytes:
    """Stored bytes of a vlen string item: h5py hands datasets back as bytes, attributes as str
    (invalid UTF-8 as lone surrogates, which map back to the bytes; never raises)."""
    if isinstance(text, bytes):
        return text
    text = str(text)
    try:
        return text.encode("utf-8", "surrogateescape")
    except UnicodeError:
        return text.encode("utf-8", "surrogatepass")


def event_crc32(time_ns, kind, data) -> int:
    """CRC-32 of one event row: int64 little-endian time, the kind's UTF-8, NUL, the data's UTF-8."""
    return zlib.crc32(struct.pack("<q", int(time_ns)) + _as_bytes(kind) + b"\0" + _as_bytes(data)) & 0xFFFFFFFF


def _canonical(value) -> bytes:
    """Type-tagged bytes of one attribute value, as h5py reads it back."""
    if isinstance(value, str):
        return b"s" + _as_bytes(value)
    if isinstance(value, bytes):
        return b"b" + value
    a = np.asarray(value)
    if a.dtype.kind == "O":
        return b"o" + b"\0".join(_canonical(v) for v in a.reshape(-1))
    return b"n" + a.dtype.str.encode() + repr(a.shape).encode() + np.ascontiguousarray(a).tobytes()


def attrs_crc32(attrs: h5py.AttributeManager) -> int:
    """CRC-32 over every attribute except ``attrs_crc32`` (and a live ``.partial``'s
    ``schema.PARTIAL_ROWS_ATTR``, which each flush rewrites), in name order (length-prefixed, so that
    no two different attribute sets share an encoding). Raises what h5py raises on damaged attributes."""
    c = 0
    for name in sorted(attrs.keys()):
        if name in (ATTRS_CRC_NAME, schema.PARTIAL_ROWS_ATTR):
            continue
        key, value = _as_bytes(name), _canonical(attrs[name])
        c = zlib.crc32(struct.pack("<II", len(key), len(value)) + key + value, c)
    return c & 0xFFFFFFFF


def seal_attrs(obj) -> None:
    """(Re)write ``attrs_crc32`` of an HDF5 group or file: call after every change of its attributes."""
    obj.attrs[ATTRS_CRC_NAME] = np.uint32(attrs_crc32(obj.attrs))


def stream_groups(f: h5py.File) -> list[str]:
    """Paths of the objects that carry ``attrs_crc32``: the root ("/") and every stream group
    (groups whose name is not a valid stream name are left out: validate reports those)."""
    out = ["/"]
    for top in ("audio", "cameras"):
        if top in f:
            out += [f"{top}/{name}" for name in f[top] if schema.is_stream_name(name)]
    out += [top for top in ("robot", "events") if top in f]
    return out


def create_crc_dataset(group: h5py.Group, values=()) -> h5py.Dataset:
    """The ``crc32`` dataset of a camera or the events group: uint32 (items,), resizable, Fletcher-32."""
    values = np.asarray(values, dtype="<u4")
    return group.create_dataset(CRC_NAME, data=values, maxshape=(None,), dtype="<u4", chunks=(1024,),
                                fletcher32=True)


def frame_crcs(frames: h5py.Dataset) -> np.ndarray:
    """CRC-32 of every stored frame of a ``frames`` dataset (vlen JPEG or raw), uint32 (frames,)."""
    return np.array([crc32(frames[i]) for i in range(frames.shape[0])], dtype="<u4")


def event_crcs(events: h5py.Group) -> np.ndarray:
    """CRC-32 of every row of an ``events`` group, uint32 (events,)."""
    t, k, d = (events[key][()] for key in ("time_ns", "kind", "data"))
    return np.array([event_crc32(*row) for row in zip(t, k, d)], dtype="<u4")


def add_checksums(f: h5py.File) -> None:
    """Compute every schema-1.2 checksum of an open, writable file from its current content
    (replacing any there): the migration 1.1 -> 1.2 and ``import hf`` use it."""
    for name in f.get("cameras", {}):
        g = f["cameras"][name]
        if CRC_NAME in g:
            del g[CRC_NAME]
        create_crc_dataset(g, frame_crcs(g["frames"]))
    if "events" in f:
        g = f["events"]
        if CRC_NAME in g:
            del g[CRC_NAME]
        create_crc_dataset(g, event_crcs(g))
    for path in stream_groups(f):
        seal_attrs(f[path])


def read_attrs(obj, *, verify: bool) -> tuple[dict, list[tuple[str, str]]]:
    """Every attribute of ``obj`` (a group or the file) as Python values, ``attrs_crc32`` left out
    (0-d numpy values as Python scalars, valid UTF-8 bytes as str), and what is wrong with them:
    ``(name, problem)`` for a name or string value that is not valid UTF-8 and, with ``verify``, for a
    missing or mismatching ``attrs_crc32``. Raises what h5py raises when they cannot be read at all."""
    raw = {k: obj.attrs[k] for k in obj.attrs.keys()}
    crc = attrs_crc32(obj.attrs) if verify else None
    out, problems = {}, []
    for key, value in raw.items():
        if text_problem(key):
            problems.append((repr(key), "attribute name is not valid UTF-8"))
            continue
        value = value.item() if hasattr(value, "item") and getattr(value, "ndim", 1) == 0 else value
        problem = text_problem(value)
        if problem:
            problems.append((key, problem))
        elif isinstance(value, bytes):
            value = value.decode("utf-8")
        out[key] = value
    stored = out.pop(ATTRS_CRC_NAME, None)
    if verify:
        if stored is None:
            problems.append((ATTRS_CRC_NAME, "checksum missing (required since schema 1.2)"))
        elif not isinstance(stored, (int, np.integer)) or int(stored) != crc:
            problems.append((ATTRS_CRC_NAME, "checksum mismatch: the attributes are damaged"))
    return out, problems


def text_problem(value) -> str | None:
    """Why a string attribute value is not valid UTF-8 text (None when it is).

    h5py decodes a vlen UTF-8 attribute with ``surrogateescape``, so invalid bytes come back as lone
    surrogates in a str; fixed-length or ASCII attributes come back as bytes."""
    try:
        if isinstance(value, bytes):
            value.decode("utf-8")
        elif isinstance(value, str):
            value.encode("utf-8")
    except UnicodeError:
        return "not valid UTF-8 text"
    return None
