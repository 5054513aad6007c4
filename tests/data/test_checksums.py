"""Schema 1.2 checksums: damaged JPEG frames, events and attributes are found by validate and refused by
the reader; stream names and UTF-8 are checked; migrate 1.1 -> 1.2 adds the checksums; recovery keeps
them consistent; migrate refuses files that do not open."""
from __future__ import annotations

import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from miccheck_data import AudioSpec, CameraSpec, EpisodeFormatError, EpisodeReader, EpisodeWriter
from miccheck_data import checksums
from miccheck_data.migrations import migrate_file
from miccheck_data.recover import recover_partial
from miccheck_data.validate import errors, validate_episode

from conftest import T0, write_episode


@pytest.fixture
def ep(tmp_path):
    p = tmp_path / "ep.h5"
    write_episode(p, size=(48, 64), writer_kwargs={"notes": "hello world, recorded for the checksum tests"})
    return p


def _flip_in_file(path, needle: bytes, start: int, n: int) -> None:
    """XOR ``n`` bytes from ``start`` within every occurrence of ``needle`` in the file (the writer
    leaves the first value of a rewritten string attribute behind as unused heap bytes)."""
    data = bytearray(path.read_bytes())
    at = data.find(needle)
    assert at >= 0
    while at >= 0:
        for i in range(at + start, at + start + n):
            data[i] ^= 0xFF
        at = data.find(needle, at + 1)
    path.write_bytes(bytes(data))


def _fields(problems):
    return [p.field for p in problems]


def test_new_files_carry_checksums_that_match(ep):
    with h5py.File(ep, "r") as f:
        frames = f["cameras/front/frames"]
        assert f["cameras/front/crc32"].fletcher32 and f["events/crc32"].fletcher32 and f["events/time_ns"].fletcher32
        assert list(f["cameras/front/crc32"][()]) == [checksums.crc32(frames[i]) for i in range(frames.shape[0])]
        assert list(f["events/crc32"][()]) == list(checksums.event_crcs(f["events"]))
        for path in checksums.stream_groups(f):
            assert int(f[path].attrs["attrs_crc32"]) == checksums.attrs_crc32(f[path].attrs), path
    assert validate_episode(ep) == []


def test_256_bytes_flipped_in_one_jpeg_frame(ep):
    k = 7
    with EpisodeReader(ep) as r:
        jpeg = r.camera().frame_bytes(k)
        n = len(r.camera())
    assert len(jpeg) > 1024
    _flip_in_file(ep, jpeg, len(jpeg) // 2 - 128, 256)
    problems = validate_episode(ep)
    assert _fields(problems) == [f"cameras/front/frames[{k}]"] and "checksum" in problems[0].problem
    r = EpisodeReader(ep)
    cam = r.camera()
    for read in (cam.frame, cam.frame_bytes):
        with pytest.raises(EpisodeFormatError) as err:
            read(k)
        assert str(ep) in str(err.value) and f"cameras/front/frames[{k}]" in str(err.value)
    assert cam.frame(k + 1).shape == (48, 64, 3) and len(cam) == n  # the other frames still read
    raw = EpisodeReader(ep, verify=False).camera()
    assert raw.frame_bytes(k) != jpeg and len(raw.frame_bytes(k)) == len(jpeg)  # what is there, unverified


def test_changed_event_row_is_reported_with_its_index(ep):
    with h5py.File(ep, "r+") as f:
        f["events/data"][1] = '{"text": "hellp"}'  # still valid JSON: only the checksum can tell
    assert _fields(validate_episode(ep)) == ["events[1]"]
    with pytest.raises(EpisodeFormatError, match=r"events\[1\]: checksum mismatch"):
        EpisodeReader(ep).events()
    assert EpisodeReader(ep, verify=False).events()[1].data == {"text": "hellp"}


def test_changed_attribute_is_reported(ep):
    with h5py.File(ep, "r+") as f:
        f["audio/pin_mic"].attrs["device"] = '{"name": "tost"}'
    assert _fields(validate_episode(ep)) == ["audio/pin_mic/attrs/attrs_crc32"]
    with pytest.raises(EpisodeFormatError, match="audio/pin_mic/attrs/attrs_crc32"):
        EpisodeReader(ep).audio()


def test_invalid_utf8_notes(ep):
    _flip_in_file(ep, b"hello world, recorded", 2, 2)
    problems = validate_episode(ep)
    assert ("notes", "not valid UTF-8 text") in [(p.field, p.problem) for p in problems]
    with pytest.raises(EpisodeFormatError, match="notes: not valid UTF-8 text"):
        EpisodeReader(ep)


def test_renamed_stream_is_refused(ep):
    with h5py.File(ep, "r+") as f:
        f.move("audio/pin_mic", "audio/pin_mic|\x01")
    assert "audio/'pin_mic|\\x01'" in _fields(validate_episode(ep))
    with pytest.raises(EpisodeFormatError, match="not a valid stream name"):
        EpisodeReader(ep)


def test_unknown_or_mistyped_root_attribute(ep):
    with h5py.File(ep, "r+") as f:
        f.attrs["nptes"] = "x"
        f.attrs["control_rate_hz"] = "fifty"
        checksums.seal_attrs(f)
    fields = _fields(validate_episode(ep))
    assert "nptes" in fields and "control_rate_hz" in fields
    with pytest.raises(EpisodeFormatError):
        EpisodeReader(ep)


def _downgrade_to_1_1(path) -> None:
    """Rewrite a 1.2 file the way a 1.1 writer laid it out: no checksum datasets or attributes."""
    with h5py.File(path, "r+") as f:
        del f["cameras/front/crc32"], f["events/crc32"]
        for p in checksums.stream_groups(f):
            del f[p].attrs["attrs_crc32"]
        f.attrs["schema_version"] = "1.1"


def test_migration_1_1_to_1_2_round_trip(ep, tmp_path):
    with h5py.File(ep, "r") as f:
        frame_crc, event_crc = f["cameras/front/crc32"][()], f["events/crc32"][()]
        root_crc = int(f.attrs["attrs_crc32"])
    _downgrade_to_1_1(ep)
    problems = validate_episode(ep)
    assert errors(problems) == [] and [p.level for p in problems] == ["note"] and "checksums" in problems[0].problem
    old = EpisodeReader(ep)
    assert old.version == (1, 1) and not old.checksummed and len(old.events()) == 2
    pixels = [old.camera().frame(i) for i in range(len(old.camera()))]

    assert migrate_file(ep) == ["1.1 -> 1.2"]
    with h5py.File(ep, "r") as f:
        np.testing.assert_array_equal(f["cameras/front/crc32"][()], frame_crc)
        np.testing.assert_array_equal(f["events/crc32"][()], event_crc)
        assert int(f.attrs["attrs_crc32"]) == root_crc  # same attributes as the file written as 1.2
    assert validate_episode(ep) == [] and migrate_file(ep) == []
    new = EpisodeReader(ep)
    assert new.version == (1, 2) and new.checksummed and len(new.events()) == 2
    for i, px in enumerate(pixels):
        np.testing.assert_array_equal(new.camera().frame(i), px)


def test_migrate_refuses_damaged_and_non_hdf5_files(ep, tmp_path):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not an hdf5 file at all" * 100)
    truncated = tmp_path / "cut.h5"
    truncated.write_bytes(ep.read_bytes()[:5000])
    for p in (junk, truncated, tmp_path / "missing.h5"):
        with pytest.raises(EpisodeFormatError):
            migrate_file(p)
    _downgrade_to_1_1(ep)
    with h5py.File(ep, "r+") as f:
        f["robot/state"][3, 0] = np.nan  # damage that validate finds: not sealed under fresh checksums
    with pytest.raises(EpisodeFormatError, match="not migrating a damaged file"):
        migrate_file(ep)
    proc = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "migrate", str(junk)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.startswith("miccheck: error:") and "Traceback" not in proc.stderr
    assert "already current" not in proc.stdout


def test_validate_cli_passes_old_files_with_a_note(ep):
    _downgrade_to_1_1(ep)
    proc = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "validate", str(ep)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "note: " in proc.stdout and proc.stdout.strip().endswith("valid")


def test_recovery_trims_frames_to_their_checksums(tmp_path):
    w = EpisodeWriter(tmp_path / "p.h5", audio={"m": AudioSpec(8000, 1)}, cameras={"c": CameraSpec(32, 24, 10.0)})
    rng = np.random.default_rng(0)
    for i in range(5):
        w.append_audio("m", np.ones((800, 1), np.int16), T0 + i * 100_000_000)
        w.append_frame("c", rng.integers(0, 255, (24, 32, 3)).astype(np.uint8), T0 + i * 100_000_000)
    w.flush()
    partial = tmp_path / "q.h5.partial"
    shutil.copy(w.partial_path, partial)
    w.discard()
    with h5py.File(partial, "r+") as f:  # a kill between writing a frame (and its time) and its checksum
        g = f["cameras/c"]
        for key in ("frames", "time_ns"):
            g[key].resize(6, axis=0)
        g["frames"][5] = np.frombuffer(b"\xff\xd8 half a frame", np.uint8)
        g["time_ns"][5] = T0 + 500_000_000
    report = recover_partial(partial)
    assert report.streams["cameras/c"] == 5
    assert validate_episode(report.episode) == []
    assert len(EpisodeReader(report.episode).camera()) == 5


def test_raw_camera_frames_are_checksummed_too(tmp_path):
    p = tmp_path / "raw.h5"
    write_episode(p, encoding="raw", size=(12, 16), seconds=0.5)
    assert validate_episode(p) == []
    with h5py.File(p, "r+") as f:
        f["cameras/front/frames"][4, 3, 5, 1] ^= 1  # one bit of one pixel; raw chunks carry no Fletcher-32
    assert _fields(validate_episode(p)) == ["cameras/front/frames[4]"]
    with EpisodeReader(p) as r, pytest.raises(EpisodeFormatError, match=r"frames\[4\]"):
        r.camera().frame(4)
    _downgrade_to_1_1(p)
    assert migrate_file(p) == ["1.1 -> 1.2"]  # the damaged pixel is now the content (validate could not see it)
    assert validate_episode(p) == [] and EpisodeReader(p).camera().frame(4).shape == (12, 16, 3)


_HANG_PROBE = """
import sys
from miccheck_data import EpisodeReader, MicCheckError
from miccheck_data.migrations import migrate_file
from miccheck_data.validate import validate_episode
p = sys.argv[1]
print([pr.field + ": " + pr.problem for pr in validate_episode(p)])
for call in (lambda: EpisodeReader(p), lambda: migrate_file(p)):
    try:
        call()
        print("no error")
    except MicCheckError as exc:
        print("error:", exc)
"""


def test_zeroed_heap_collection_is_refused_not_hung(ep):
    # HDF5 2.0 loops forever over a global heap collection whose first object has index 0 and size 0.
    data = bytearray(ep.read_bytes())
    with EpisodeReader(ep) as r:
        at = data.find(r.camera().frame_bytes(3))
    gcol = data.rfind(b"GCOL", 0, at)  # the collection holding frame 3
    data[gcol + 16: gcol + 48] = bytes(32)
    ep.write_bytes(bytes(data))
    proc = subprocess.run([sys.executable, "-c", _HANG_PROBE, str(ep)], capture_output=True, text=True, timeout=60)
    lines = proc.stdout.splitlines()
    assert proc.returncode == 0 and len(lines) == 3, proc.stderr[-2000:]
    assert f"damaged global heap collection at byte {gcol}" in lines[0]
    assert all(line.startswith("error:") and "global heap" in line for line in lines[1:])


def test_a_refused_file_is_not_left_open(ep):
    with h5py.File(ep, "r+") as f:
        f.move("audio/pin_mic", "audio/bad name")
    with pytest.raises(EpisodeFormatError) as err:
        EpisodeReader(ep)
    # err keeps the refused reader alive; had it kept its handle, HDF5 would refuse this open
    # ("already open for read-only") or hand the stale handle to the next reader of this path.
    with h5py.File(ep, "r+") as f:
        f.move("audio/bad name", "audio/pin_mic")
    assert "bad name" in str(err.value) and EpisodeReader(ep).audio_names == ["pin_mic"]


def test_renamed_top_level_group_is_refused(ep):
    # One flipped byte in a link name: the robot stream must not silently disappear.
    with h5py.File(ep, "r+") as f:
        f.move("robot", "rpbot")
    assert _fields(validate_episode(ep)) == ["rpbot"]
    with pytest.raises(EpisodeFormatError, match="unknown group"):
        EpisodeReader(ep)
    with h5py.File(ep, "r+") as f:
        f.move("rpbot", "robot")
        f.move("cameras", "cbmeras")
    assert {"cameras", "cbmeras"} <= set(_fields(validate_episode(ep)))


def test_group_name_that_is_not_utf8(ep):
    with h5py.File(ep, "r+") as f:
        f.move("cameras", b"c\xc7meras")  # the byte a fuzzed copy had; h5py lists it as bytes
        f.move("audio/pin_mic", b"audio/pin_m\xffc")
    fields = _fields(validate_episode(ep))
    assert "b'c\\xc7meras'" in fields and "cameras" in fields and "audio/b'pin_m\\xffc'" in fields
    with pytest.raises(EpisodeFormatError, match="unknown group"):
        EpisodeReader(ep)


def test_migrating_a_dataset_records_its_entries_afresh(small_dataset):
    from miccheck_data.validate import validate_path

    root = small_dataset.root
    files = [small_dataset.episode_path(e) for e in small_dataset.entries]
    for p in files:
        _downgrade_to_1_1(p)
    # the files changed under the manifest (as an old dataset's files differ from what 1.2 writes)
    small_dataset.refresh_entries()
    assert errors(validate_path(root)) == []
    proc = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "migrate", str(root)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("1.1 -> 1.2") == len(files)
    assert validate_path(root) == []  # no "size/sha256 differs": the entries were recorded afresh
    one = files[0]
    _downgrade_to_1_1(one)
    small_dataset.refresh_entries([one.stem])
    proc = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "migrate", str(one)],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and "1.1 -> 1.2" in proc.stdout, proc.stderr
    assert validate_path(root) == []
