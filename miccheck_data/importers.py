"""Import existing recordings (WAV/FLAC/... files) as MicCheck episodes, stored exactly as captured."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from .dataset import Dataset
from .errors import DatasetError, MicCheckError
from .writer import AudioSpec

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".aiff", ".aif")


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


def import_audio_files(folder: str | Path, out: str | Path, *, label_regex: str | None = None,
                       label_key: str = "object", test_regex: str | None = None, name: str | None = None,
                       progress: bool = True) -> Dataset:
    """Import every audio file under ``folder`` into the dataset ``out`` (created if needed).

    Labels come from ``label_regex`` applied to the file name (named groups become label keys,
    an unnamed first group becomes ``label_key``) or from the parent folder's name. Files whose
    name matches ``test_regex`` form the manifest split ``test``, the others ``train``.
    Samples are stored at their own rate and channel count; 16-bit files bit-exact.
    """
    import soundfile as sf

    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(folder, None, "no such folder")
    files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in AUDIO_SUFFIXES)
    if not files:
        raise DatasetError(folder, None, f"no audio files ({', '.join(AUDIO_SUFFIXES)}) found")
    regex = _compile(label_regex, "--label-regex")
    test = _compile(test_regex, "--test-regex")
    ds = Dataset.create(out, name=name or folder.name, exist_ok=True)
    train_ids, test_ids = [], []
    with ds.deferred():
        for path in tqdm(files, desc="import", unit="file", disable=not progress):
            labels = _labels_for(path, folder, regex, label_key)
            try:
                info = sf.info(str(path))
                data, rate = sf.read(str(path), dtype="int16", always_2d=True)
            except Exception as exc:
                raise MicCheckError(path, None, f"cannot read audio ({exc})") from None
            exact = info.subtype in ("PCM_16",)
            episode_id = re.sub(r"[^A-Za-z0-9_.-]", "_", str(path.relative_to(folder).with_suffix("")))
            w = ds.new_episode(episode_id=episode_id, labels=labels, task="import", robot_type="none",
                               notes=f"imported from {path.name} ({info.format} {info.subtype}"
                                     f"{'' if exact else ', converted to int16'})",
                               audio={"mic": AudioSpec(int(rate), int(data.shape[1]), {"source_file": path.name})})
            with w:
                # One block per second: exact integer times from the file's own sample clock.
                for start in range(0, max(len(data), 1), int(rate)):
                    block = data[start:start + int(rate)]
                    if len(block):
                        w.append_audio("mic", np.ascontiguousarray(block), start * 1_000_000_000 // int(rate))
            (test_ids if test is not None and test.search(path.name) else train_ids).append(episode_id)
    if test is not None:
        ds.set_split("train", train_ids)
        ds.set_split("test", test_ids)
    return Dataset.open(out)
