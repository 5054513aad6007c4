"""Import existing recordings (WAV/FLAC/... files) as MicCheck episodes, stored exactly as captured.

Every file is checked (labels, header) before anything is written, so a bad file fails the import
without leaving a half-made dataset behind. Audio is streamed one second at a time (memory stays at a
few blocks, whatever the file's length). A file shorter than its header claims (a truncated WAV) or one
whose decoding fails partway is imported up to where its samples end, with a warning on stderr and in
the episode's ``notes``.
"""
from __future__ import annotations

import hashlib
import re
import shutil
import struct
import warnings
from pathlib import Path
from typing import Callable

import numpy as np

from . import schema
from .dataset import Dataset
from .errors import DatasetError, MicCheckError
from .progress import progress_bar
from .writer import AudioSpec

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".aiff", ".aif")
FLUSH_EVERY_S = 10  # write the buffered blocks to the file every this many seconds of audio


def _labels_for(path: Path, root: Path, regex: re.Pattern | None, label_key: str) -> dict:
    if regex is None:  # labels from the parent folder name
        if path.parent == root:
            raise MicCheckError(path, "labels", "no --label-regex given and the file is not inside a label folder")
        return {label_key: path.parent.name}
    m = regex.search(path.name)
    if not m:
        raise MicCheckError(path, "labels", f"file name does not match label regex {regex.pattern!r}")
    labels = {k: v for k, v in m.groupdict().items() if v is not None}
    if not labels:
        if not m.groups():
            raise MicCheckError(path, "labels", "label regex has no group to take the label from")
        labels = {label_key: m.group(1)}
    return labels


def _compile(pattern: str | None, what: str) -> re.Pattern | None:
    if not pattern:
        return None
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise MicCheckError(None, what, f"not a valid regular expression {pattern!r} ({exc})") from None


def episode_ids(files: list[Path], folder: Path) -> list[str]:
    """One distinct episode id per file, from its path under ``folder`` (``a/b.wav`` -> ``a_b``).

    Characters outside the id pattern become ``_``; ids that would clash (``a/b.wav`` and ``a_b.wav``,
    or ``A.wav`` and ``a.wav`` on a case-insensitive disk) get ``_2``, ``_3``, ... in file order, so the
    same folder always gives the same ids. Every id passes ``schema.is_episode_id``."""
    ids, used = [], set()
    for path in files:
        rel = path.relative_to(folder).with_suffix("").as_posix()
        base = re.sub(r"[^A-Za-z0-9_.-]", "_", rel) or "_"
        if base[0] in ".-":
            base = "_" + base[1:]
        if len(base) > 100:  # keep room for a suffix; the hash keeps long names apart
            base = f"{base[:90]}_{hashlib.sha1(rel.encode()).hexdigest()[:8]}"
        candidate, n = base, 1
        while candidate.casefold() in used:
            n += 1
            candidate = f"{base}_{n}"
        schema.check_episode_id(candidate, path=path)
        used.add(candidate.casefold())
        ids.append(candidate)
    return ids


def wav_declared_frames(path: Path) -> int | None:
    """Frames the RIFF/WAVE header's ``data`` chunk declares, or None (not a plain WAV, or streamed)."""
    try:
        with open(path, "rb") as f:
            head = f.read(12)
            if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
                return None
            block_align = None
            while True:
                chunk = f.read(8)
                if len(chunk) < 8:
                    return None
                cid, size = chunk[:4], struct.unpack("<I", chunk[4:])[0]
                if cid == b"fmt ":
                    fmt = f.read(size)
                    if len(fmt) >= 14:
                        block_align = struct.unpack("<H", fmt[12:14])[0]
                    if size % 2:
                        f.seek(1, 1)
                elif cid == b"data":
                    if not block_align or size in (0, 0xFFFFFFFF):
                        return None
                    return size // block_align
                else:
                    f.seek(size + size % 2, 1)
    except OSError:
        return None


def _stream_audio(w, path: Path, snd, info) -> tuple[int, str | None]:
    """Copy ``snd`` (an open ``soundfile.SoundFile``) into ``w`` one second at a time; frames written and a
    warning when the file ends before its header says it should."""
    rate = int(snd.samplerate)
    expected = max(int(info.frames), wav_declared_frames(path) or 0)
    start, problem = 0, None
    while True:
        try:
            block = snd.read(rate, dtype="int16", always_2d=True)
        except Exception as exc:  # libsndfile gives up partway (a damaged FLAC frame, a truncated chunk)
            problem = f"decoding failed after {start} frames ({exc})"
            break
        if not len(block):
            break
        # One block per second: exact integer times from the file's own sample clock.
        w.append_audio("mic", np.ascontiguousarray(block), start * 1_000_000_000 // rate)
        start += len(block)
        if (start // rate) % FLUSH_EVERY_S == 0:
            w.flush()
    if problem is None and start < expected:
        problem = f"truncated: the header declares {expected} frames, the file holds {start}"
    return start, problem


def import_audio_files(folder: str | Path, out: str | Path, *, label_regex: str | None = None,
                       label_key: str = "object", test_regex: str | None = None, name: str | None = None,
                       progress: bool = True, warn: Callable[[str], None] | None = None) -> Dataset:
    """Import every audio file under ``folder`` into the dataset ``out`` (created if needed).

    Labels come from ``label_regex`` applied to the file name (named groups become label keys,
    an unnamed first group becomes ``label_key``) or from the parent folder's name. Files whose
    name matches ``test_regex`` form the manifest split ``test``, the others ``train``.
    Samples are stored at their own rate and channel count; 16-bit files bit-exact. Ids come from
    ``episode_ids``; a file whose id is already in ``out`` was imported by an earlier run and is
    skipped, so an interrupted import can be run again. ``warn(message)`` (default:
    ``warnings.warn``) hears about truncated files.
    """
    import soundfile as sf

    warn = warn or (lambda message: warnings.warn(message, stacklevel=3))
    folder, out = Path(folder), Path(out)
    if not folder.is_dir():
        raise DatasetError(folder, None, "no such folder")
    files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in AUDIO_SUFFIXES and p.is_file())
    if not files:
        raise DatasetError(folder, None, f"no audio files ({', '.join(AUDIO_SUFFIXES)}) found")
    regex = _compile(label_regex, "--label-regex")
    test = _compile(test_regex, "--test-regex")
    # Everything that can be checked before writing is checked first: no half-made dataset for a bad file.
    plan = []
    for path, episode_id in zip(files, episode_ids(files, folder)):
        labels = _labels_for(path, folder, regex, label_key)
        try:
            info = sf.info(str(path))
        except Exception as exc:
            raise MicCheckError(path, None, f"cannot read audio ({exc})") from None
        plan.append((path, episode_id, labels, info))

    created = not (out / schema.MANIFEST_NAME).exists()
    made_root = not out.exists()
    ds = Dataset.create(out, name=name or folder.name, exist_ok=True)
    known = {e["episode_id"] for e in ds.entries}
    train_ids, test_ids, written = [], [], 0
    try:
        with ds.deferred():
            for path, episode_id, labels, info in progress_bar(plan, desc="import", unit="file", disable=not progress):
                (test_ids if test is not None and test.search(path.name) else train_ids).append(episode_id)
                if episode_id in known:
                    continue
                exact = info.subtype in ("PCM_16",)
                notes = (f"imported from {path.name} ({info.format} {info.subtype}"
                         f"{'' if exact else ', converted to int16'})")
                try:
                    snd = sf.SoundFile(str(path))
                except Exception as exc:
                    raise MicCheckError(path, None, f"cannot read audio ({exc})") from None
                with snd:
                    w = ds.new_episode(episode_id=episode_id, labels=labels, task="import", robot_type="none",
                                       notes=notes, audio={"mic": AudioSpec(int(snd.samplerate), int(snd.channels),
                                                                            {"source_file": path.name})})
                    with w:
                        frames, problem = _stream_audio(w, path, snd, info)
                        if problem:
                            warn(f"{path}: {problem}; imported {frames} frames")
                            w.notes = f"{notes}; WARNING: {problem}"
                written += 1
    except BaseException:
        if created and written == 0:  # nothing of ours in it: leave no empty dataset behind
            if made_root:
                shutil.rmtree(out, ignore_errors=True)
            else:
                (out / schema.MANIFEST_NAME).unlink(missing_ok=True)
                try:
                    (out / schema.EPISODES_DIR).rmdir()
                except OSError:
                    pass
        raise
    if test is not None:
        ds.set_split("train", train_ids)
        ds.set_split("test", test_ids)
    return Dataset.open(out)
