"""The ``.partial`` file of a live writer: reserved exclusively, locked while recording, abandoned safely.

One protocol shared by the writer and ``recover``:

- :func:`reserve` creates ``<name>.partial`` with ``O_CREAT | O_EXCL`` (two writers can never pick the
  same file) and takes an exclusive ``flock`` on a descriptor the writer keeps open until it has renamed
  (or deleted) the file. h5py opens the file through its own descriptor with ``locking=False``; the
  ``flock`` lives on ours, so the two do not interfere. A killed writer's lock goes with its process.
- :func:`try_lock` is how ``recover`` asks "is a writer still recording this?" without waiting.
- :func:`abandon_h5` closes an h5py file after a failed write without writing anything more.
"""
from __future__ import annotations

import fcntl
import os
import weakref
from pathlib import Path

import h5py

from .errors import DiskFullError, EpisodeExistsError, WriterError, is_disk_full

__all__ = ["PartialLock", "reserve", "try_lock", "abandon_h5"]


class PartialLock:
    """The open, ``flock``-ed descriptor of a reserved ``.partial``; :meth:`release` drops it (once)."""

    def __init__(self, fd: int):
        self.fd = fd
        self._close = weakref.finalize(self, os.close, fd)  # dropped unreleased: the lock still goes

    def release(self) -> None:
        self._close()

    def fsync(self) -> None:
        os.fsync(self.fd)


def reserve(partial: Path, final: Path) -> PartialLock:
    """Create ``partial`` exclusively and lock it; raises EpisodeExistsError when it (or ``final``) exists."""
    try:
        fd = os.open(partial, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
    except FileExistsError:
        raise EpisodeExistsError(partial, None, "another writer is recording this episode (its .partial exists)") from None
    except OSError as exc:
        if is_disk_full(exc):
            raise DiskFullError(partial, None, "disk full (No space left on device): cannot create the episode file") from None
        raise WriterError(partial, None, f"cannot create episode file: {exc}") from None
    fcntl.flock(fd, fcntl.LOCK_EX)  # blocking: a `recover` that opened the new, empty file holds it a moment
    lock = PartialLock(fd)
    if final.exists():  # finished by another writer between the caller's check and our create
        partial.unlink(missing_ok=True)
        lock.release()
        raise EpisodeExistsError(final, None, "episode file already exists; refusing to overwrite")
    return lock


def try_lock(partial: Path) -> int | None:
    """An open descriptor holding ``partial``'s lock, or None when a live writer holds it.
    Raises FileNotFoundError when the file is gone (its writer renamed it). Close the descriptor to unlock."""
    fd = os.open(partial, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return fd


def abandon_h5(f: h5py.File | None) -> None:
    """Close ``f`` and every object in it now, writing nothing more to its file.

    After a failed write (ENOSPC) HDF5 still holds dirty metadata and chunks. A plain ``close()``
    tries to write them, fails again while releasing object ids ("Can't decrement id ref count"),
    leaves those ids half-released, and the interpreter crashes (SIGSEGV) when the garbage collector
    later frees the Python objects that refer to them. So HDF5's descriptor is first pointed at an
    in-memory sink (``dup2``): the close succeeds, and the file on disk stays as it was after the
    last successful flush, which is what ``recover`` reads.
    """
    if f is None:
        return
    try:
        if f.id.valid:
            fd = f.id.get_vfd_handle()
            sink = os.memfd_create("miccheck-abandoned") if hasattr(os, "memfd_create") \
                else os.open(os.devnull, os.O_RDWR)
            try:
                os.dup2(sink, fd)
            finally:
                os.close(sink)
            f.close()
    except Exception:
        pass
