"""``miccheck import-wav`` / ``import_audio_files``: odd files, clashing names, failures that leave nothing."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from miccheck_data.errors import MicCheckError
from miccheck_data.importers import episode_ids, import_audio_files, wav_declared_frames
from miccheck_data.schema import is_episode_id
from miccheck_data.validate import validate_path

RATE = 8000


def tone(path, seconds=1.0, rate=RATE, seed=0):
    path.parent.mkdir(parents=True, exist_ok=True)
    pcm = np.random.default_rng(seed).integers(-8000, 8000, int(seconds * rate)).astype(np.int16)
    sf.write(str(path), pcm, rate, subtype="PCM_16")
    return pcm


def test_truncated_wav_is_imported_with_a_warning(tmp_path):
    src = tmp_path / "wavs"
    pcm = tone(src / "cup" / "a.wav", seconds=3)
    data = (src / "cup" / "a.wav").read_bytes()
    (src / "cup" / "a.wav").write_bytes(data[:44 + len(pcm) * 2 // 3])  # a third of the samples left
    assert wav_declared_frames(src / "cup" / "a.wav") == len(pcm)
    tone(src / "cup" / "b.wav", seed=1)
    seen = []
    ds = import_audio_files(src, tmp_path / "ds", progress=False, warn=seen.append)
    assert len(seen) == 1 and "a.wav" in seen[0] and f"declares {len(pcm)} frames" in seen[0]
    a, b = (ds.reader(i) for i in range(2))
    assert "WARNING: truncated" in a.attrs["notes"] and "WARNING" not in b.attrs["notes"]
    assert np.array_equal(a.audio("mic").read()[:, 0], pcm[: len(pcm) // 3])
    assert not validate_path(ds.root)
    # The CLI puts the warning on stderr.
    r = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "import-wav", str(src), str(tmp_path / "ds2")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "miccheck: warning:" in r.stderr and "truncated" in r.stderr


def test_clashing_names_get_distinct_valid_ids_and_a_rerun_resumes(tmp_path):
    src = tmp_path / "x"
    for i, rel in enumerate(["a/b.wav", "a_b.wav", "-dash.wav", ".hidden.wav", "sp ace/é.wav", "A/B.wav"]):
        tone(src / rel, seconds=0.2, seed=i)
    files = sorted(p for p in src.rglob("*.wav"))
    ids = episode_ids(files, src)
    assert len(set(i.casefold() for i in ids)) == len(ids) and all(is_episode_id(i) for i in ids)
    assert {"A_B", "a_b_2", "a_b_3", "_dash", "_hidden", "sp_ace__"} == set(ids), ids
    ds = import_audio_files(src, tmp_path / "ds", label_regex=r"^(.)", progress=False)
    assert sorted(e["episode_id"] for e in ds.entries) == sorted(ids)
    assert not validate_path(ds.root)
    again = import_audio_files(src, tmp_path / "ds", label_regex=r"^(.)", progress=False)  # nothing new: skipped
    assert len(again) == len(ids)


def test_failed_import_leaves_no_dataset_folder(tmp_path):
    src = tmp_path / "wavs"
    tone(src / "cup" / "good.wav")
    (src / "cup" / "bad.wav").write_text("not audio")
    with pytest.raises(MicCheckError, match="bad.wav"):
        import_audio_files(src, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()
    (tmp_path / "empty_out").mkdir()  # an existing (empty) folder stays, with nothing of ours inside
    with pytest.raises(MicCheckError):
        import_audio_files(src, tmp_path / "empty_out", progress=False)
    assert list((tmp_path / "empty_out").iterdir()) == []
    with pytest.raises(MicCheckError, match="label folder"):
        import_audio_files(src / "cup", tmp_path / "out2", progress=False)  # no label for files at the top
    assert not (tmp_path / "out2").exists()


def test_long_file_is_streamed_block_by_block(tmp_path, monkeypatch):
    """The file is read one second at a time (memory stays flat), and the samples arrive bit-exact."""
    pcm = tone(tmp_path / "wavs" / "cup" / "long.wav", seconds=25)
    sizes = []
    real_read = sf.SoundFile.read

    def read(self, frames=-1, *args, **kwargs):
        sizes.append(frames)
        return real_read(self, frames, *args, **kwargs)

    monkeypatch.setattr(sf.SoundFile, "read", read)
    monkeypatch.setattr("miccheck_data.stats.CHUNK_ROWS", 30_000)  # the manifest stats, merged chunk by chunk
    ds = import_audio_files(tmp_path / "wavs", tmp_path / "ds", progress=False)
    assert sizes and max(sizes) == RATE
    assert np.array_equal(ds.reader(0).audio("mic").read()[:, 0], pcm)
    st = ds.stats("audio/mic")
    assert st.count == len(pcm) and st.min[0] == pcm.min() and st.max[0] == pcm.max()
    assert np.isclose(st.mean[0], pcm.astype(float).mean(), rtol=0, atol=1e-9)
    assert np.isclose(st.std[0], pcm.astype(float).std(), rtol=1e-12)
