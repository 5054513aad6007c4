"""Bit-exact round trip of every stream, exact audio timing, dataset folders, versions."""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from miccheck_data import (AudioSpec, CameraSpec, Dataset, DatasetError, EpisodeFormatError, EpisodeReader,
                           EpisodeWriter, RobotSpec, RunningStats, SchemaVersionError, WriterError, BLOCK_GAP)
from miccheck_data.migrations import migrate_file
from miccheck_data.schema import SCHEMA_VERSION
from miccheck_data.validate import validate_episode

from conftest import JOINTS, T0, write_episode


def test_every_stream_round_trips_bit_exact(tmp_path):
    p = tmp_path / "raw.h5"
    w = write_episode(p, encoding="raw", seconds=0.5)
    ep = EpisodeReader(p)
    mic = ep.audio("pin_mic")
    assert mic.read().dtype == np.int16
    np.testing.assert_array_equal(mic.read(), w["pcm"])
    cam = ep.camera("front")
    assert len(cam) == len(w["frames"])
    for i in (0, len(cam) // 2, len(cam) - 1):
        np.testing.assert_array_equal(cam.frame(i), w["frames"][i])
    np.testing.assert_array_equal(cam.time_ns, w["frame_times"])
    np.testing.assert_array_equal(ep.robot.state(), np.stack(w["state"]))
    np.testing.assert_array_equal(ep.robot.action(), np.stack(w["action"]))
    np.testing.assert_array_equal(ep.robot.time_ns, w["robot_times"])
    assert ep.robot.joint_names == list(JOINTS)
    evs = ep.events()
    assert [(e.time_ns, e.kind, e.data) for e in evs] == [(T0 + 1000, "contact_on", {"force_n": 1.5}),
                                                          (T0 + 2000, "note", {"text": "hello"})]
    assert ep.labels == {"object": "glass_cup", "interaction": "tap", "condition": ""}
    assert ep.attrs["complete"] and not ep.attrs["recovered"]
    assert not (tmp_path / "raw.h5.partial").exists()


def test_jpeg_bytes_are_stored_unchanged(tmp_path):
    import cv2

    yy, xx = np.mgrid[0:48, 0:64]
    img = np.stack([xx * 4, yy * 5, np.full_like(xx, 30)], axis=-1).astype(np.uint8)  # smooth, distinct channels
    ok, buf = cv2.imencode(".jpg", img)
    jpeg = buf.tobytes()
    with EpisodeWriter(tmp_path / "j.h5", cameras={"c": CameraSpec(64, 48)}) as w:
        w.append_frame("c", None, T0, jpeg=jpeg)
        w.append_frame("c", img, T0 + 1)
    cam = EpisodeReader(tmp_path / "j.h5").camera("c")
    assert cam.frame_bytes(0) == jpeg
    decoded = cam.frame(1)
    assert decoded.shape == (48, 64, 3)
    # Lossy but close: the writer encodes RGB correctly (no channel swap).
    assert np.abs(decoded.astype(int) - img.astype(int)).mean() < 4


def test_audio_times_are_exact_integers_and_gaps_visible(tmp_path):
    sr = 48_000
    with EpisodeWriter(tmp_path / "a.h5", audio={"m": AudioSpec(sr, 2)}) as w:
        w.append_audio("m", np.arange(960, dtype=np.int16).reshape(480, 2), T0)
        w.append_audio("m", np.ones((480, 2), np.int16), T0 + 10_000_000)
        # 50 ms of audio lost: the next block is flagged and its host time tells where it belongs.
        w.append_audio("m", np.full((480, 2), 7, np.int16), T0 + 70_000_000, flags=BLOCK_GAP)
    mic = EpisodeReader(tmp_path / "a.h5").audio()
    assert mic.n_samples == 1440 and mic.channels == 2
    assert int(mic.time_of(0)) == T0
    assert int(mic.time_of(1)) == T0 + 1_000_000_000 // sr  # floor(1e9/48000) = 20833 ns
    assert int(mic.time_of(480)) == T0 + 10_000_000
    assert int(mic.time_of(960)) == T0 + 70_000_000
    assert int(mic.time_of(961)) == T0 + 70_000_000 + 20833
    assert len(mic.gaps) == 1
    # index_at(t) = first sample at or after t
    assert int(mic.index_at(T0)) == 0
    assert int(mic.index_at(T0 + 1)) == 1
    assert int(mic.index_at(T0 + 20833)) == 1
    assert int(mic.index_at(T0 + 20834)) == 2
    assert int(mic.index_at(T0 + 30_000_000)) == 960  # inside the gap -> next block
    np.testing.assert_array_equal(mic.slice_time(T0 + 10_000_000, T0 + 70_000_000), np.ones((480, 2), np.int16))
    # The scalar fast path equals the vectorised lookup everywhere, gap and edges included.
    ts = np.concatenate([np.arange(T0 - 50_000, T0 + 90_000_000, 7_919), [T0 + 9_999_999, T0 + 70_000_000]])
    vec = mic.index_at(ts)
    assert [int(mic.index_at(int(t))) for t in ts] == vec.tolist()
    w = mic.window_ending_at(T0 + 20834, 4)
    np.testing.assert_array_equal(w[:2], 0)  # zero-padded before the start
    np.testing.assert_array_equal(w[2:], np.arange(4, dtype=np.int16).reshape(2, 2))


def test_long_recording_has_no_float_drift(tmp_path):
    # 3 hours at 48 kHz in 1 s blocks whose host times are exact: sample times stay exact to the ns.
    sr = 48_000
    with EpisodeWriter(tmp_path / "long.h5", audio={"m": AudioSpec(sr, 1)}) as w:
        for s in range(0, 3 * 3600, 600):
            w.append_audio("m", np.zeros((sr, 1), np.int16), T0 + s * 1_000_000_000)
    mic = EpisodeReader(tmp_path / "long.h5").audio()
    last = 18 * sr - 1
    assert int(mic.time_of(last)) == T0 + 17 * 600 * 1_000_000_000 + (sr - 1) * 1_000_000_000 // sr


def test_writer_rejects_bad_appends_without_losing_data(tmp_path):
    p = tmp_path / "w.h5"
    w = EpisodeWriter(p, audio={"m": AudioSpec()}, robot=RobotSpec(joint_names=("a", "b")))
    w.append_audio("m", np.zeros(480, np.int16), T0)
    with pytest.raises(WriterError, match="int16"):
        w.append_audio("m", np.zeros(480, np.float32), T0 + 1)
    with pytest.raises(WriterError, match="backwards"):
        w.append_audio("m", np.zeros(480, np.int16), T0 - 1)
    with pytest.raises(WriterError, match="no such audio"):
        w.append_audio("nope", np.zeros(480, np.int16), T0)
    with pytest.raises(WriterError, match="expected"):
        w.append_robot(T0, [1, 2, 3], [1, 2])
    w.close()
    assert EpisodeReader(p).audio().n_samples == 480
    with pytest.raises(WriterError, match="already exists"):
        EpisodeWriter(p)


def test_exception_inside_with_keeps_data(tmp_path):
    p = tmp_path / "exc.h5"
    with pytest.raises(RuntimeError):
        with EpisodeWriter(p, audio={"m": AudioSpec()}) as w:
            w.append_audio("m", np.ones(480, np.int16), T0)
            raise RuntimeError("camera died")
    ep = EpisodeReader(p)
    assert ep.audio().n_samples == 480
    assert "camera died" in ep.attrs["notes"]


def test_discard_removes_partial(tmp_path):
    w = EpisodeWriter(tmp_path / "d.h5", audio={"m": AudioSpec()})
    w.append_audio("m", np.ones(480, np.int16), T0)
    w.discard()
    assert list(tmp_path.iterdir()) == []


def test_dataset_create_append_filter_and_stats(small_dataset):
    ds = small_dataset
    assert len(ds) == 3
    assert [e["episode_id"] for e in ds.entries] == ["ep_000000", "ep_000001", "ep_000002"]
    assert [ep.episode_id for ep in ds.filter(object="glass_cup")] == ["ep_000000", "ep_000002"]
    assert len(ds.select(object=["glass_cup", "plush_toy"])) == 3
    # Incrementally merged stats equal those of all data at once.
    states = np.concatenate([ep.robot.state() for ep in ds]).astype(np.float64)
    s = ds.stats("robot/state")
    np.testing.assert_allclose(s.mean, states.mean(0), rtol=1e-9)
    np.testing.assert_allclose(s.std, states.std(0), rtol=1e-9)
    np.testing.assert_array_equal(s.max, states.max(0))
    audio = np.concatenate([ep.audio().read() for ep in ds]).astype(np.float64)
    np.testing.assert_allclose(ds.stats("audio/pin_mic").std, audio.std(0), rtol=1e-9)
    ds.set_split("train", ["ep_000000", "ep_000001"])
    assert [e["episode_id"] for e in Dataset.open(ds.root).select(split="train")] == ["ep_000000", "ep_000001"]
    with pytest.raises(DatasetError, match="unknown episode"):
        ds.set_split("bad", ["ep_999999"])
    assert not list(ds.root.glob("*.tmp"))
    manifest = json.loads((ds.root / "manifest.json").read_text())
    assert manifest["schema_version"] == SCHEMA_VERSION and len(manifest["episodes"]) == 3


def test_running_stats_merge_matches_direct():
    rng = np.random.default_rng(0)
    a, b = rng.normal(3, 2, (100, 3)), rng.normal(-1, 5, (37, 3))
    m = RunningStats.of(a).merge(RunningStats.of(b))
    both = np.concatenate([a, b])
    np.testing.assert_allclose(m.mean, both.mean(0))
    np.testing.assert_allclose(m.std, both.std(0))
    r = RunningStats.from_json(m.to_json())
    np.testing.assert_allclose(r.std, m.std)


def test_open_non_dataset_is_a_clear_error(tmp_path):
    with pytest.raises(DatasetError, match="manifest.json"):
        Dataset.open(tmp_path)


def _rewrite_version(path, version):
    with h5py.File(path, "r+") as f:
        f.attrs["schema_version"] = version


def test_newer_major_refused_with_both_versions(episode_path):
    _rewrite_version(episode_path, "2.0")
    with pytest.raises(SchemaVersionError) as err:
        EpisodeReader(episode_path)
    msg = str(err.value)
    assert "2.0" in msg and SCHEMA_VERSION in msg and str(episode_path) in msg and "schema_version" in msg


def test_newer_minor_refused(episode_path):
    _rewrite_version(episode_path, "1.7")
    with pytest.raises(SchemaVersionError, match="1.7"):
        EpisodeReader(episode_path)


def test_older_minor_reads_and_migrates(episode_path):
    # A file laid out as schema 1.0 would be: no events stream.
    with h5py.File(episode_path, "r+") as f:
        del f["events"]
        f.attrs["schema_version"] = "1.0"
    ep = EpisodeReader(episode_path)
    assert ep.version == (1, 0) and ep.events() == []
    assert ep.audio().n_samples > 0
    assert migrate_file(episode_path) == ["1.0 -> 1.1", "1.1 -> 1.2"]
    ep = EpisodeReader(episode_path)
    assert ep.version == (1, 2) and ep.events() == []
    assert validate_episode(episode_path) == []
    assert migrate_file(episode_path) == []


def test_reader_on_partial_requires_opt_in(tmp_path):
    w = EpisodeWriter(tmp_path / "p.h5", audio={"m": AudioSpec()})
    w.append_audio("m", np.ones(480, np.int16), T0)
    w.flush()
    with pytest.raises(EpisodeFormatError, match="recover"):
        EpisodeReader(tmp_path / "p.h5.partial")
    assert EpisodeReader(tmp_path / "p.h5.partial", allow_partial=True).audio().n_samples == 480
    w.close()


def test_stream_attributes_are_the_schema_tables(episode_path):
    """Every stream group carries exactly the attributes of its schema table (plus ``attrs_crc32``), each
    with the table's type, and docs/schema.md names each one."""
    from pathlib import Path

    from miccheck_data import schema

    doc = (Path(__file__).resolve().parents[2] / "docs" / "schema.md").read_text(encoding="utf-8")
    with h5py.File(episode_path, "r") as f:
        groups = {top: [f[top]] if top == "robot" else [f[top][n] for n in f[top]] for top in schema.STREAM_ATTRS}
        assert all(groups.values()), {k: len(v) for k, v in groups.items()}
        for top, table in schema.STREAM_ATTRS.items():
            for g in groups[top]:
                attrs = dict(g.attrs)
                assert set(attrs) - {"attrs_crc32"} == set(table), (g.name, sorted(attrs))
                for key, typ in table.items():
                    assert schema.attr_has_type(attrs[key], typ), (g.name, key, type(attrs[key]))
                    assert f"`{key}`" in doc, key
