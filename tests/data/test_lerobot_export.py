"""`miccheck export lerobot`: the LeRobotDataset v3.0 layout, checked file by file and field by field."""
from __future__ import annotations

import io
import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import soundfile as sf

from miccheck_data import AudioSpec, Dataset, DatasetError
from miccheck_data.hub.lerobot import export_lerobot

from conftest import write_episode

FPS = 50


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    ds = Dataset.create(tmp_path_factory.mktemp("lr") / "ds", name="taps")
    write_episode(ds.new_episode, seed=0, labels={"object": "glass_cup", "interaction": "tap", "condition": ""})
    write_episode(ds.new_episode, seed=1, seconds=0.6, labels={"object": "plush_toy", "interaction": "tap", "condition": ""})
    with ds.new_episode(labels={"object": "blank"}, robot_type="none", audio={"mic": AudioSpec(8000, 1)}) as w:
        w.append_audio("mic", np.ones((800, 1), np.int16), 0)
    return Dataset.open(ds.root)


@pytest.fixture(scope="module")
def exported(source, tmp_path_factory):
    out = tmp_path_factory.mktemp("lr-out") / "lerobot"
    return out, export_lerobot(source, out, progress=False)


def _decode(path):
    import av

    with av.open(str(path)) as c:
        s = c.streams.video[0]
        frames = [(float(f.pts * f.time_base), f.to_ndarray(format="rgb24")) for f in c.decode(s)]
    return frames


def test_layout_and_info(exported, source):
    out, r = exported
    robot_eps = [e for e in source if e.has_robot]
    assert r["skipped"] == [e.episode_id for e in source if not e.has_robot]
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    for f in ("meta/info.json", "meta/stats.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet",
              "data/chunk-000/file-000.parquet", "videos/observation.images.front/chunk-000/file-000.mp4",
              "audio/info.json", "audio/pin_mic/chunk-000/episode_000000.flac",
              "audio/pin_mic/chunk-000/episode_000001.json", "README.md"):
        assert f in files, f
    info = json.loads((out / "meta/info.json").read_text())
    total = sum(len(e.robot) for e in robot_eps)
    assert info["codebase_version"] == "v3.0" and info["fps"] == FPS and isinstance(info["fps"], int)
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (2, total, 1)
    assert info["splits"] == {"train": "0:2"} and info["chunks_size"] == 1000
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    assert {"data_files_size_in_mb", "video_files_size_in_mb", "robot_type"} <= set(info)
    f = info["features"]
    assert list(f) == ["observation.state", "action", "observation.images.front", "timestamp", "frame_index",
                       "episode_index", "index", "task_index"]
    assert f["observation.state"] == {"dtype": "float32", "shape": [6], "names": list(robot_eps[0].robot.joint_names)}
    assert f["timestamp"] == {"dtype": "float32", "shape": [1], "names": None}
    for k in ("frame_index", "episode_index", "index", "task_index"):
        assert f[k] == {"dtype": "int64", "shape": [1], "names": None}
    img = f["observation.images.front"]
    assert img["dtype"] == "video" and img["shape"] == [48, 64, 3] and img["names"] == ["height", "width", "channels"]
    vi = img["info"]
    assert vi["video.fps"] == FPS and (vi["video.height"], vi["video.width"], vi["video.channels"]) == (48, 64, 3)
    assert vi["video.pix_fmt"] == "yuv420p" and vi["video.codec"] in ("av1", "vp9", "mpeg4") and vi["has_audio"] is False
    tasks = pd.read_parquet(out / "meta/tasks.parquet")
    assert tasks.index.name == "task" and list(tasks.index) == ["test"] and tasks["task_index"].tolist() == [0]


def test_data_episodes_stats(exported, source):
    out, _ = exported
    robot_eps = [e for e in source if e.has_robot]
    data = pq.read_table(out / "data/chunk-000/file-000.parquet")
    assert data.column_names == ["observation.state", "action", "timestamp", "frame_index", "episode_index", "index",
                                 "task_index"]
    n = [len(e.robot) for e in robot_eps]
    assert data.num_rows == sum(n)
    fi = data.column("frame_index").to_numpy()
    assert np.array_equal(fi, np.concatenate([np.arange(k) for k in n]))
    assert np.array_equal(data.column("index").to_numpy(), np.arange(sum(n)))
    ts = data.column("timestamp").to_numpy()
    assert ts.dtype == np.float32 and np.array_equal(ts, (fi / FPS).astype(np.float32))
    state = np.stack(data.column("observation.state").to_numpy(zero_copy_only=False))
    assert np.array_equal(state, np.concatenate([e.robot.state() for e in robot_eps]))
    eps = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["length"] for e in eps] == n and [e["tasks"] for e in eps] == [["test"], ["test"]]
    assert [(e["dataset_from_index"], e["dataset_to_index"]) for e in eps] == [(0, n[0]), (n[0], n[0] + n[1])]
    key = "videos/observation.images.front"
    assert eps[0][f"{key}/from_timestamp"] == 0.0 and eps[1][f"{key}/from_timestamp"] == pytest.approx(n[0] / FPS)
    assert eps[1][f"{key}/to_timestamp"] == pytest.approx((n[0] + n[1]) / FPS)
    assert eps[0]["miccheck/episode_id"] == robot_eps[0].episode_id
    assert eps[0]["stats/observation.state/count"] == [n[0]]
    assert np.array(eps[0]["stats/observation.images.front/mean"]).shape == (3, 1, 1)
    stats = json.loads((out / "meta/stats.json").read_text())
    assert set(stats) == {"observation.state", "action", "observation.images.front", "timestamp", "frame_index",
                          "episode_index", "index", "task_index"}
    allstate = np.concatenate([e.robot.state() for e in robot_eps]).astype(np.float64)
    assert np.allclose(stats["observation.state"]["mean"], allstate.mean(0))
    assert np.allclose(stats["observation.state"]["std"], allstate.std(0))
    assert stats["observation.state"]["count"] == [sum(n)] and stats["timestamp"]["max"] == [pytest.approx((max(n) - 1) / FPS)]
    assert np.array(stats["observation.images.front"]["std"]).shape == (3, 1, 1)


def test_video_frames_match_rows_and_timestamps(exported, source):
    out, _ = exported
    robot_eps = [e for e in source if e.has_robot]
    frames = _decode(out / "videos/observation.images.front/chunk-000/file-000.mp4")
    n = [len(e.robot) for e in robot_eps]
    assert len(frames) == sum(n)
    for k, (t, _) in enumerate(frames):
        assert abs(t - k / FPS) <= 1e-4  # LeRobot's tolerance_s
    # frame f of episode 1 is its latest capture at or before the control frame (lossy video: close, not equal)
    ep = robot_eps[1]
    cam = ep.camera("front")
    for f in (0, n[1] // 2, n[1] - 1):
        k = max(0, int(np.searchsorted(cam.time_ns, ep.robot.time_ns[f], side="right") - 1))
        video = frames[n[0] + f][1].astype(np.float64)
        assert np.abs(video - cam.frame(k)).mean() < np.abs(video - cam.frame((k + 7) % len(cam))).mean()


def test_audio_side_folder(exported, source):
    out, _ = exported
    ep = [e for e in source if e.has_robot][0]
    meta = json.loads((out / "audio/pin_mic/chunk-000/episode_000000.json").read_text())
    a = ep.audio()
    assert (meta["sample_rate"], meta["channels"], meta["n_samples"]) == (a.sample_rate, a.channels, a.n_samples)
    assert meta["first_sample_offset_ns"] == int(a.time_of(0)) - int(ep.robot.time_ns[0])
    assert meta["frame0_sample"] == int(a.index_at(int(ep.robot.time_ns[0])))
    assert meta["blocks"]["first_sample"] == a.blocks["first_sample"].tolist()
    pcm, rate = sf.read(io.BytesIO((out / "audio/pin_mic/chunk-000" / meta["file"]).read_bytes()), dtype="int16",
                        always_2d=True)
    assert rate == a.sample_rate and np.array_equal(pcm, a.read())
    info = json.loads((out / "audio/info.json").read_text())
    assert info["mics"] == {"pin_mic": {"sample_rate": 48_000, "channels": 1}} and "{episode_index:06d}" in info["path"]


def test_file_rollover_and_bad_input(source, tmp_path):
    out = tmp_path / "small-files"
    r = export_lerobot(source, out, chunks_size=1, data_files_size_in_mb=1e-6, video_files_size_in_mb=1e-6,
                       progress=False)
    eps = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [(e["data/chunk_index"], e["data/file_index"]) for e in eps] == [(0, 0), (1, 0)]
    assert eps[1]["videos/observation.images.front/chunk_index"] == 1
    assert eps[1]["videos/observation.images.front/from_timestamp"] == 0.0
    for e in eps:
        assert pq.read_metadata(out / r["info"]["data_path"].format(chunk_index=e["data/chunk_index"],
                                                                    file_index=e["data/file_index"])).num_rows == e["length"]
        vid = out / r["info"]["video_path"].format(video_key="observation.images.front",
                                                   chunk_index=e["videos/observation.images.front/chunk_index"],
                                                   file_index=e["videos/observation.images.front/file_index"])
        assert len(_decode(vid)) == e["length"]
    with pytest.raises(DatasetError, match="refusing to overwrite"):
        export_lerobot(source, out, progress=False)
    odd = Dataset.create(tmp_path / "odd")
    write_episode(odd.new_episode, seed=0)
    write_episode(odd.new_episode, seed=1, size=(24, 32))
    with pytest.raises(DatasetError, match="cameras/front"):
        export_lerobot(odd, tmp_path / "o", progress=False)
    audio_only = Dataset.create(tmp_path / "audio")
    with audio_only.new_episode(robot_type="none", audio={"mic": AudioSpec(8000, 1)}) as w:
        w.append_audio("mic", np.zeros((80, 1), np.int16), 0)
    with pytest.raises(DatasetError, match="no episode has a robot stream"):
        export_lerobot(audio_only, tmp_path / "a", progress=False)
    assert not (tmp_path / "o").exists() and not (tmp_path / "a").exists()
