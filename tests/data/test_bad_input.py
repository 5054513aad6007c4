"""Each kind of bad input is reported by validate (file, field, problem) and raises a typed reader error."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from miccheck_data import EpisodeReader, MicCheckError
from miccheck_data.validate import validate_episode, validate_path


def _fields(problems):
    return [p.field for p in problems]


def _read_everything(path):
    """Touch every stream the way a user would; must raise MicCheckError or succeed."""
    ep = EpisodeReader(path)
    for name in ep.audio_names:
        a = ep.audio(name)
        a.read()
    for name in ep.camera_names:
        c = ep.camera(name)
        for i in range(len(c)):
            c.frame(i)
    if ep.has_robot:
        ep.robot.state()
        ep.robot.action()
    ep.events()


def test_valid_file_has_no_problems(episode_path):
    assert validate_episode(episode_path) == []
    _read_everything(episode_path)


def test_truncated_file(episode_path):
    data = episode_path.read_bytes()
    episode_path.write_bytes(data[: len(data) // 2])
    problems = validate_episode(episode_path)
    assert problems and all(p.file == str(episode_path) for p in problems)
    with pytest.raises(MicCheckError) as err:
        _read_everything(episode_path)
    assert str(episode_path) in str(err.value)


def _flip_bits(path, name, offset, mask):
    """XOR one byte of the first chunk of dataset ``name``, ``offset`` bytes into it."""
    with h5py.File(path, "r") as f:
        pos = f[name].id.get_chunk_info(0).byte_offset + offset
    with open(path, "r+b") as fh:
        fh.seek(pos)
        b = fh.read(1)
        fh.seek(pos)
        fh.write(bytes([b[0] ^ mask]))


def test_bit_flip_in_samples_is_detected(episode_path):
    _flip_bits(episode_path, "audio/pin_mic/pcm", 100, 0x10)
    problems = validate_episode(episode_path)
    assert "audio/pin_mic/pcm" in _fields(problems)
    with pytest.raises(MicCheckError, match="audio/pin_mic/pcm"):
        EpisodeReader(episode_path).audio().read()


def test_bit_flip_in_joint_data_is_detected(episode_path):
    _flip_bits(episode_path, "robot/state", 7, 0x01)
    assert "robot/state" in _fields(validate_episode(episode_path))
    with pytest.raises(MicCheckError, match="robot/state"):
        EpisodeReader(episode_path).robot.state()


def test_random_bit_flips_never_crash_or_hang(episode_path, tmp_path):
    rng = np.random.default_rng(0)
    original = episode_path.read_bytes()
    for trial in range(25):
        data = bytearray(original)
        for pos in rng.integers(0, len(data), size=3):
            data[pos] ^= 1 << int(rng.integers(0, 8))
        p = tmp_path / f"flip{trial}.h5"
        p.write_bytes(bytes(data))
        problems = validate_episode(p)  # must not raise
        try:
            _read_everything(p)
        except MicCheckError:
            assert problems, "reader failed but validate saw nothing"


def test_missing_stream(episode_path):
    with h5py.File(episode_path, "r+") as f:
        del f["robot/state"]
    assert "robot/state" in _fields(validate_episode(episode_path))
    with pytest.raises(MicCheckError, match="robot/state"):
        EpisodeReader(episode_path).robot


def test_wrong_dtype(episode_path):
    with h5py.File(episode_path, "r+") as f:
        pcm = f["audio/pin_mic/pcm"][()]
        del f["audio/pin_mic/pcm"]
        f["audio/pin_mic/pcm"] = pcm.astype(np.float32)
    problems = validate_episode(episode_path)
    assert any(p.field == "audio/pin_mic/pcm" and "int16" in p.problem for p in problems)
    with pytest.raises(MicCheckError, match="int16"):
        EpisodeReader(episode_path).audio()


def test_wrong_shape(episode_path):
    with h5py.File(episode_path, "r+") as f:
        s = f["robot/state"][()]
        del f["robot/state"]
        f["robot/state"] = s[:, :4]
    problems = validate_episode(episode_path)
    assert any(p.field == "robot/state" and "shape" in p.problem for p in problems)


def test_times_going_backwards(episode_path):
    with h5py.File(episode_path, "r+") as f:
        t = f["robot/time_ns"]
        t[10] = t[5]
        c = f["cameras/front/time_ns"]
        c[3] = c[0] - 1
    problems = validate_episode(episode_path)
    assert any(p.field == "robot/time_ns" and "backwards" in p.problem for p in problems)
    assert any(p.field == "cameras/front/time_ns" and "backwards" in p.problem for p in problems)


def test_nan_and_inf_in_joints(episode_path):
    with h5py.File(episode_path, "r+") as f:
        f["robot/state"][4, 2] = np.nan
        f["robot/action"][7, 0] = np.inf
    problems = validate_episode(episode_path)
    msgs = {p.field: p.problem for p in problems}
    assert "NaN or inf at frame 4, joint elbow_flex" in msgs["robot/state"]
    assert "frame 7" in msgs["robot/action"]


@pytest.mark.parametrize("version,needle", [("2.0", "2.0"), ("1.9", "1.9"), ("banana", "unreadable")])
def test_unknown_or_newer_schema(episode_path, version, needle):
    with h5py.File(episode_path, "r+") as f:
        f.attrs["schema_version"] = version
    problems = validate_episode(episode_path)
    assert problems[0].field == "schema_version" and needle in problems[0].problem
    with pytest.raises(MicCheckError, match=needle):
        EpisodeReader(episode_path)


def test_not_a_miccheck_file(tmp_path):
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as f:
        f["x"] = 1
    assert _fields(validate_episode(p)) == ["schema"]
    with pytest.raises(MicCheckError, match="not a MicCheck episode"):
        EpisodeReader(p)
    q = tmp_path / "text.h5"
    q.write_text("hello")
    assert _fields(validate_episode(q)) == ["file"]
    with pytest.raises(MicCheckError, match="unreadable HDF5"):
        EpisodeReader(q)


def test_sample_rate_disagrees_with_block_table(episode_path):
    with h5py.File(episode_path, "r+") as f:
        f["audio/pin_mic"].attrs["sample_rate"] = 44_100
    problems = validate_episode(episode_path)
    assert any(p.field == "audio/pin_mic/attrs/sample_rate" and "disagrees" in p.problem for p in problems)


def test_blocks_not_covering_pcm(episode_path):
    with h5py.File(episode_path, "r+") as f:
        b = f["audio/pin_mic/blocks"]
        b.resize(b.shape[0] - 3, axis=0)
    assert any(p.field == "audio/pin_mic/blocks" and "cover" in p.problem for p in validate_episode(episode_path))


def test_corrupt_jpeg_frame(episode_path):
    with h5py.File(episode_path, "r+") as f:
        f["cameras/front/frames"][2] = np.frombuffer(b"not a jpeg at all", dtype=np.uint8)
    assert "cameras/front/frames[2]" in _fields(validate_episode(episode_path))
    with pytest.raises(MicCheckError, match=r"frames\[2\]"):
        EpisodeReader(episode_path).camera().frame(2)


def test_bad_labels(episode_path):
    with h5py.File(episode_path, "r+") as f:
        f.attrs["labels"] = "{not json"
    assert "labels" in _fields(validate_episode(episode_path))
    with pytest.raises(MicCheckError, match="labels"):
        EpisodeReader(episode_path)


def test_validate_cli_exit_codes_and_lines(episode_path, tmp_path):
    ok = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "validate", str(episode_path)],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    bad = tmp_path / "bad.h5"
    shutil.copy(episode_path, bad)
    with h5py.File(bad, "r+") as f:
        f["robot/state"][0, 0] = np.nan
        f["robot/time_ns"][3] = 0
    out = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "validate", str(bad)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 2 and all(line.startswith(f"{bad}: robot/") for line in lines)
    js = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "validate", "--json", str(bad)],
                        capture_output=True, text=True, timeout=60)
    assert js.returncode == 1 and not json.loads(js.stdout)["valid"]


def test_validate_dataset_folder(small_dataset):
    assert validate_path(small_dataset.root) == []
    (small_dataset.root / "episodes" / "ep_000001.h5").unlink()
    (small_dataset.root / "episodes" / "stray.h5.partial").write_bytes(b"")
    fields = {(p.file.split("/")[-1], p.problem.split(" ")[0]) for p in validate_path(small_dataset.root)}
    assert ("ep_000001.h5", "listed") in fields and ("stray.h5.partial", "unfinished") in fields


def test_info_cli(small_dataset):
    out = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "info", "--json", str(small_dataset.root)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    info = json.loads(out.stdout)
    assert info["episodes"] == 3 and info["labels"]["object"] == {"glass_cup": 2, "plush_toy": 1}
    ep = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "info", str(small_dataset.root / "episodes/ep_000000.h5")],
                        capture_output=True, text=True, timeout=60)
    assert ep.returncode == 0 and "audio pin_mic: 48000 samples" in ep.stdout
    missing = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "info", "/nonexistent/x.h5"],
                             capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and "no such file" in missing.stderr and "Traceback" not in missing.stderr
