"""Find damaged HDF5 global heap collections and heap ids that would make the HDF5 library hang
or allocate gigabytes.

Variable-length data (JPEG frames, event strings, string attributes) lives in global heap
collections (``GCOL``). When HDF5 (2.0.0 as shipped with h5py 3.16) loads a collection it walks the
objects in it, each ``need = header + aligned size`` bytes long; an object whose index and size fields
are both zero (a zeroed block in the file does exactly that) has ``need = 0`` and the walk never ends:
the read hangs in C, where no Python signal can interrupt it. So every reader of an untrusted file
walks the collections itself first, the way HDF5 would, and refuses a file whose walk cannot end.

Collections are found by their signature; a candidate whose version byte is not 1 is left alone
(HDF5 rejects those with an error, it does not hang), and so is one inside a collection already walked
(JPEG bytes that happen to contain ``GCOL``): the search goes on after its end, so the scan reads
the bytes outside collections at C speed (``mmap.find``) and only the object headers inside them.

Each item of a variable-length dataset is a 16-byte heap id in the dataset's chunks (which carry no
checksum: HDF5 allows no filter on them): length, collection address, object index. A damaged id
with a length of billions makes HDF5 allocate that much before it finds the address is wrong (3.4 GB
resident for one damaged event row, measured), so ``bad_heap_id`` checks every id of a dataset against
the collections the scan found before the dataset is read.
"""
from __future__ import annotations

import mmap
import struct
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["HeapMap", "heap_map", "heap_hazards", "bad_heap_id"]

_SIGNATURE = b"GCOL"
_HEADER = 16  # signature 4, version 1, reserved 3, collection size 8 (8-byte lengths, as h5py writes)
_OBJECT_HEADER = 16  # heap object index 2, reference count 2, reserved 4, object size 8
_ENDLESS = 1 << 62  # an object this large would wrap HDF5's pointer arithmetic around
_HEAP_ID = 16  # a variable-length item in a chunk: length 4, collection address 8, object index 4


def _walk(buf, start: int, size: int) -> int | None:
    """Walk the objects of the collection at ``start`` (``size`` bytes) the way HDF5 does: None when
    the walk would never end, else where it stopped (``start + size`` for an intact collection)."""
    end = start + size
    p = start + _HEADER
    while p < end:
        if p + _OBJECT_HEADER > end:
            return end  # the tail is too small for an object: HDF5 takes it as free space
        if p + _OBJECT_HEADER > len(buf):
            return p  # past the end of the file: HDF5 fails to read the collection (an error, no hang)
        idx, _nrefs, _reserved, obj_size = struct.unpack_from("<HHIQ", buf, p)
        need = _OBJECT_HEADER + ((obj_size + 7) & ~7) if idx > 0 else obj_size
        if need == 0 or need >= _ENDLESS:
            return None
        p += need
    return p


@dataclass(frozen=True)
class HeapMap:
    """What the scan found: ``hazards`` (offsets of collections whose walk would not end) and
    ``collections`` (offset -> size of every other collection)."""

    hazards: tuple = ()
    collections: dict = field(default_factory=dict)


def heap_map(path: str | Path) -> HeapMap:
    """Scan ``path`` (an empty map for an unreadable or empty file, whose errors HDF5 reports itself)."""
    try:
        with open(path, "rb") as fh:
            if fh.seek(0, 2) == 0:
                return HeapMap()
            with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                return _scan(buf)
    except (OSError, ValueError):
        return HeapMap()


def heap_hazards(path: str | Path) -> list[int]:
    """Byte offsets of the global heap collections in ``path`` whose walk would not end."""
    return list(heap_map(path).hazards)


def _scan(buf) -> HeapMap:
    bad, found = [], {}
    pos = buf.find(_SIGNATURE)
    while pos >= 0:
        after = pos + 1
        if pos + _HEADER <= len(buf) and buf[pos + 4] == 1:
            (size,) = struct.unpack_from("<Q", buf, pos + 8)
            stop = _walk(buf, pos, size)
            if stop is None:
                bad.append(pos)
            elif size >= _HEADER:
                found[pos] = size
                if stop == pos + size <= len(buf):  # intact: its objects tile it exactly
                    after = stop  # skip them (JPEG bytes may contain the signature)
        pos = buf.find(_SIGNATURE, after)
    return HeapMap(tuple(bad), found)


def bad_heap_id(ds, heap: HeapMap) -> int | None:
    """Index of the first item of the variable-length dataset ``ds`` (1-byte base type: bytes or
    UTF-8 text) whose heap id names no collection found by the scan, or more bytes than that
    collection holds; None when every id is plausible or the chunks cannot be read raw (HDF5 then
    reports its own error when the data is read)."""
    n = ds.shape[0]
    if n == 0 or not ds.chunks:
        return None
    per_chunk = ds.chunks[0]
    try:
        for c in range(ds.id.get_num_chunks()):
            info = ds.id.get_chunk_info(c)
            first = info.chunk_offset[0]
            _, raw = ds.id.read_direct_chunk(info.chunk_offset)
            for j in range(min(per_chunk, n - first, len(raw) // _HEAP_ID)):
                length, address, _index = struct.unpack_from("<IQI", raw, j * _HEAP_ID)
                if length and length > heap.collections.get(address, 0):
                    return first + j
    except Exception:
        return None
    return None
