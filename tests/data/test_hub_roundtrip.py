"""Hub export/import: episode files -> Hub folder -> datasets.load_dataset -> episode files, every stream equal.

Also the views over a ``datasets`` copy (AudioWindows, PolicyFrames, streaming windows) and bad input.
``make_mixed_dataset`` and ``assert_same_dataset`` are shared with the publish tests.
"""
from __future__ import annotations

import io
import json
import shutil

import h5py
import numpy as np
import pytest
import soundfile as sf
import torch

from miccheck_data import AudioSpec, Dataset, DatasetError, SchemaVersionError
from miccheck_data.hub._common import attrs_to_json
from miccheck_data.hub.episodes import HubEpisodes
from miccheck_data.hub.export import export_hf
from miccheck_data.hub.importer import import_hf, load_config
from miccheck_data.schema import BLOCK_GAP, SCHEMA_VERSION
from miccheck_data.views import AudioWindows, PolicyFrames, StreamingAudioWindows, stream_audio_windows
from miccheck_data.windowing import WindowSpec

from conftest import write_episode


# --------------------------------------------------------------------------------------- shared helpers
def make_mixed_dataset(root):
    """Three episodes that cover the schema: JPEG camera + robot + mic; raw camera + a second, empty,
    stereo mic; an audio-only episode (like an FSDD import) with a flagged gap, success and events.
    Manifest splits train/test."""
    ds = Dataset.create(root, name="mixed")
    write_episode(ds.new_episode, seed=0, labels={"object": "glass_cup", "interaction": "tap", "condition": ""})
    write_episode(ds.new_episode, seed=1, encoding="raw", size=(24, 32), fps=15.0,
                  labels={"object": "plush_toy", "interaction": "drag", "condition": "soft"},
                  writer_kwargs={"audio": {"pin_mic": AudioSpec(48_000, 1, {"name": "test"}),
                                           "spare": AudioSpec(16_000, 2, {"name": "spare"})}})
    rng = np.random.default_rng(7)
    with ds.new_episode(labels={"object": "blank", "interaction": "", "condition": "", "speaker": "x"},
                        task="import", robot_type="none", control_rate_hz=50.0,
                        audio={"mic": AudioSpec(8000, 1, {"source_file": "x.wav"})}) as w:
        t = 0
        for b in range(10):
            flags = BLOCK_GAP if b == 6 else 0
            if flags:
                t += 30_000_000  # 30 ms of lost samples before this block
            w.append_audio("mic", rng.integers(-9000, 9000, (800, 1)).astype(np.int16), t, flags)
            t += 100_000_000
        w.add_event(50_000_000, "contact_on", force_n=2.0)
        w.add_event(400_000_000, "contact_off")
        w.add_event(10, "note", text="ünïcode ✓")
        w.success = True
    ids = [e["episode_id"] for e in ds.entries]
    ds.set_split("train", [ids[0], ids[2]])
    ds.set_split("test", [ids[1]])
    return Dataset.open(root)


def _h5_attrs(path, group):
    with h5py.File(path, "r", locking=False) as f:
        return attrs_to_json(f[group].attrs if group else f.attrs)


def _raw_events(path):
    with h5py.File(path, "r", locking=False) as f:
        g = f["events"]
        return [g["time_ns"][()].tolist(), [x.decode() if isinstance(x, bytes) else x for x in g["kind"][()]],
                [x.decode() if isinstance(x, bytes) else x for x in g["data"][()]]]


def assert_same_episode(a, b):
    assert _h5_attrs(a.path, None) == _h5_attrs(b.path, None)
    assert a.labels == b.labels and a.episode_id == b.episode_id
    assert a.audio_names == b.audio_names and a.camera_names == b.camera_names and a.has_robot == b.has_robot
    for n in a.audio_names:
        x, y = a.audio(n), b.audio(n)
        assert (x.sample_rate, x.channels, x.n_samples) == (y.sample_rate, y.channels, y.n_samples)
        assert np.array_equal(x.read(), y.read()), n
        assert x.blocks.dtype == y.blocks.dtype and np.array_equal(x.blocks, y.blocks), n
        assert _h5_attrs(a.path, f"audio/{n}") == _h5_attrs(b.path, f"audio/{n}")
    for c in a.camera_names:
        x, y = a.camera(c), b.camera(c)
        assert x.encoding == y.encoding and np.array_equal(x.time_ns, y.time_ns)
        for i in range(len(x)):
            if x.encoding == "jpeg":
                assert x.frame_bytes(i) == y.frame_bytes(i), (c, i)
            else:
                assert np.array_equal(x.frame(i), y.frame(i)), (c, i)
        assert _h5_attrs(a.path, f"cameras/{c}") == _h5_attrs(b.path, f"cameras/{c}")
    if a.has_robot:
        for f in ("time_ns",):
            assert np.array_equal(getattr(a.robot, f), getattr(b.robot, f))
        assert a.robot.state().dtype == b.robot.state().dtype == np.float32
        assert np.array_equal(a.robot.state(), b.robot.state()) and np.array_equal(a.robot.action(), b.robot.action())
        assert _h5_attrs(a.path, "robot") == _h5_attrs(b.path, "robot")
    assert _raw_events(a.path) == _raw_events(b.path)
    assert a.events() == b.events()


def assert_same_dataset(a_root, b_root):
    a, b = Dataset.open(a_root), Dataset.open(b_root)
    assert a.name == b.name and a.manifest["splits"] == b.manifest["splits"]
    assert a.manifest["created_utc"] == b.manifest["created_utc"]
    # the rebuilt files hold the same streams and attributes, but HDF5 lays the bytes out anew:
    # every entry agrees except the recorded size and SHA-256 of its (new) file
    bytes_of = ("size", "sha256")
    assert [{k: v for k, v in e.items() if k not in bytes_of} for e in a.entries] == \
        [{k: v for k, v in e.items() if k not in bytes_of} for e in b.entries]
    assert all(set(bytes_of) <= set(e) for e in b.entries)
    assert a.manifest["stats"] == b.manifest["stats"]
    for ea, eb in zip(a, b):
        assert_same_episode(ea, eb)


# ------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    return make_mixed_dataset(tmp_path_factory.mktemp("mixed") / "ds")


@pytest.fixture(scope="module")
def exported(mixed, tmp_path_factory):
    import miccheck_data.hub.export as ex

    out = tmp_path_factory.mktemp("export") / "hub"
    rows, ex.FRAMES_PER_TABLE = ex.FRAMES_PER_TABLE, 16  # an episode's frames rows in several slices
    try:
        meta = export_hf(mixed, out, shard_mb=0.02, progress=False)  # tiny shards: several files per config
    finally:
        ex.FRAMES_PER_TABLE = rows
    return out, meta


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("hf-cache"))


def _load(out, config, cache, **kw):
    import datasets

    return datasets.load_dataset(str(out), config, split="train", cache_dir=cache, **kw)


# ---------------------------------------------------------------------------------------------- tests
def test_export_folder_card_and_marker(exported, mixed):
    out, meta = exported
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "data", "miccheck_export.json",
                                                     "spectrogram_preview.png"]
    assert not list(out.parent.glob(".*partial*"))
    assert set(meta["configs"]) == {"episodes", "frames", "front_frames"}
    assert len(meta["configs"]["frames"]["files"]) >= 2 and len(meta["configs"]["front_frames"]["files"]) >= 2
    for cfg in meta["configs"].values():
        for f in cfg["files"]:
            assert (out / f["path"]).is_file() and f["path"].endswith(f"-of-{len(cfg['files']):05d}.parquet")
    card = (out / "README.md").read_text()
    import yaml

    header = yaml.safe_load(card.split("---")[1])
    assert {c["config_name"] for c in header["configs"]} == set(meta["configs"])
    assert header["license"] == "cc-by-4.0" and {"miccheck", "audio", "robotics", f"schema-v{SCHEMA_VERSION}"} <= set(header["tags"])
    assert header["miccheck"]["schema_version"] == SCHEMA_VERSION and "robotics" in header["task_categories"]
    assert {d["config_name"] for d in header["dataset_info"]} == set(meta["configs"])
    assert "3 episodes" in card and "## Clocks and samples" in card
    # the card shows a spectrogram preview, an image file of the export (a PNG, the same bytes each time)
    assert "](spectrogram_preview.png)" in card
    png = (out / "spectrogram_preview.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 10_000
    from miccheck_data.viewer.card_preview import preview_png

    readers = mixed.checked_readers()
    try:
        assert preview_png(readers) == png
    finally:
        for ep in readers:
            ep.close()
    assert meta["dataset"]["splits"] == mixed.manifest["splits"] and meta["episodes"] == 3


def test_configs_load_with_datasets(exported, mixed, cache):
    from datasets import Audio, Image

    out, _ = exported
    eps = _load(out, "episodes", cache)
    frames = _load(out, "frames", cache)
    front = _load(out, "front_frames", cache)
    assert isinstance(eps.features["audio"], Audio) and eps.features["audio"].decode is False
    assert isinstance(frames.features["observation.images.front"], Image)
    readers = list(mixed)
    assert eps.num_rows == 3 and eps["episode_id"] == [r.episode_id for r in readers]
    assert frames.num_rows == sum(len(r.robot) for r in readers if r.has_robot)
    assert front.num_rows == sum(len(r.camera("front")) for r in readers if r.camera_names)
    # the audio-only episode: a row of its own, with its audio, gap flag, success and events
    row = eps[2]
    assert row["robot"] is None and row["cameras"] == [] and row["success"] is True and row["splits"] == ["train"]
    pcm, rate = sf.read(io.BytesIO(row["audio"]["bytes"]), dtype="int16", always_2d=True)
    assert rate == 8000 and np.array_equal(pcm, readers[2].audio().read())
    assert row["audio_streams"][0]["blocks"]["flags"][6] == BLOCK_GAP
    assert [e["kind"] for e in row["events"]] == ["contact_on", "contact_off", "note"]
    # an empty second mic has no bytes but is described
    aux = eps[1]["audio_streams"][1]
    assert aux["name"] == "spare" and aux["n_samples"] == 0 and aux["format"] == "none"
    # frames: state/action float32, the latest capture's JPEG bytes unchanged, the audio partitioned by frame
    ep = readers[0]
    f0 = frames.with_format("numpy", dtype=None)
    n = len(ep.robot)
    assert f0[0]["observation.state"].dtype == np.float32
    cam = ep.camera("front")
    arrow = frames.with_format("arrow")[:n]
    for i in (0, 7, n - 1):
        k = int(np.searchsorted(cam.time_ns, ep.robot.time_ns[i], side="right") - 1)
        assert arrow.column("observation.images.front")[i].as_py()["bytes"] == cam.frame_bytes(k)
        assert arrow.column("camera.front.frame_index")[i].as_py() == k
    audio = np.concatenate([np.asarray(x[0], np.int16) for x in arrow.column("observation.audio").to_pylist()])
    assert np.array_equal(audio, ep.audio().read()[:, 0])
    ts = np.asarray(arrow.column("timestamp").to_pylist())
    assert np.allclose(ts, (ep.robot.time_ns - ep.time_range_ns()[0]) / 1e9)
    # every camera frame, bytes unchanged
    assert front.with_format("arrow")[3:4].column("image")[0].as_py()["bytes"] == cam.frame_bytes(3)


def test_round_trip_rebuilds_every_stream(exported, mixed, cache, tmp_path):
    out, _ = exported
    back = import_hf(out, tmp_path / "copy", cache_dir=cache, progress=False)
    assert len(back) == 3
    assert_same_dataset(mixed.root, back.root)
    assert not list(tmp_path.glob(".*partial*"))


def _same_items(a, b, picks):
    assert len(a) == len(b)
    for i in picks:
        x, y = a[int(i)], b[int(i)]
        if isinstance(x, dict):
            assert x.keys() == y.keys()
            for k in x:
                assert torch.equal(x[k], y[k]) if isinstance(x[k], torch.Tensor) else x[k] == y[k], (i, k)
        else:
            assert torch.equal(x[0], y[0]) and x[1] == y[1], i


def test_views_read_a_datasets_copy(exported, mixed, cache):
    out, _ = exported
    eps = _load(out, "episodes", cache)
    frames = _load(out, "frames", cache)
    spec = WindowSpec(0.25)
    a = AudioWindows(mixed, window=spec, sample_rate=48_000)
    b = AudioWindows(eps, window=spec, sample_rate=48_000)
    assert a.classes == b.classes
    _same_items(a, b, range(len(a)))
    assert np.array_equal(a.labels, b.labels)
    assert len(AudioWindows(eps, window=spec, split="test", sample_rate=48_000)) == len(
        AudioWindows(mixed, window=spec, split="test", sample_rate=48_000))
    robot = {"object": ["glass_cup", "plush_toy"]}
    ref = PolicyFrames(mixed, chunk_size=8, where=robot)
    for source in (frames, [eps, frames, _load(out, "front_frames", cache)], HubEpisodes.open(out, cache_dir=cache)):
        got = PolicyFrames(source, chunk_size=8, where=robot)
        _same_items(ref, got, np.linspace(0, len(ref) - 1, 12).astype(int))
    sa, sb = ref.stats(audio_frames=20), PolicyFrames(frames, chunk_size=8, where=robot).stats(audio_frames=20)
    for k in sa:
        for s in sa[k]:
            assert np.array_equal(sa[k][s], sb[k][s]), (k, s)
    with pytest.raises(DatasetError, match="robot"):
        PolicyFrames(eps, chunk_size=8)  # the episodes config alone has no joints
    # DataLoader workers: the views pickle (any start method) and load in worker processes
    import pickle

    hub_view = PolicyFrames(frames, chunk_size=8, where=robot)
    _same_items(ref, pickle.loads(pickle.dumps(hub_view)), [0, len(ref) - 1])
    _same_items(a, pickle.loads(pickle.dumps(b)), [0, len(a) - 1])
    batch = next(iter(torch.utils.data.DataLoader(hub_view, batch_size=4, num_workers=2)))
    assert torch.equal(batch["observation.state"][1], ref[1]["observation.state"])


def test_reader_and_hub_episode_satisfy_the_views_protocol(exported, mixed, cache):
    """EpisodeReader and HubEpisode both provide the declared episode interface, and a view reads a list
    that mixes them exactly as it reads each kind alone."""
    from miccheck_data.reader import EpisodeReader
    from miccheck_data.views import AudioSource, CameraSource, EpisodeSource, RobotSource

    out, _ = exported
    robot = {"object": ["glass_cup", "plush_toy"]}
    files = [e for e in mixed.filter(**robot)]
    hub = [e for e in HubEpisodes.open(out, cache_dir=cache) if e.has_robot]
    assert len(files) == len(hub) == 2
    for ep in files + hub:
        assert isinstance(ep, EpisodeSource), type(ep)
        assert isinstance(ep.audio(), AudioSource) and isinstance(ep.camera(), CameraSource)
        assert isinstance(ep.robot, RobotSource)
    assert isinstance(files[0], EpisodeReader) and not isinstance(object(), EpisodeSource)
    assert not isinstance(files[0].audio(), CameraSource)  # the check can fail
    assert [e.episode_id for e in hub] == [e.episode_id for e in files]
    both, ref = PolicyFrames([files[0], hub[1]], chunk_size=8), PolicyFrames(files, chunk_size=8)
    _same_items(ref, both, np.linspace(0, len(ref) - 1, 12).astype(int))
    spec = WindowSpec(0.25)
    a = AudioWindows([hub[0], files[1]], window=spec, sample_rate=48_000)
    b = AudioWindows(files, window=spec, sample_rate=48_000)
    _same_items(b, a, range(len(b)))


def test_streaming_windows_match_audio_windows(exported, mixed, cache):
    out, _ = exported
    spec = WindowSpec(0.25)
    ref = AudioWindows(mixed, window=spec, sample_rate=48_000)
    stream = _load(out, "episodes", cache, streaming=True)
    got = list(stream_audio_windows(stream, window=spec, sample_rate=48_000, classes=ref.classes))
    assert len(got) == len(ref)
    for i, (x, y) in enumerate(got):
        assert torch.equal(x, ref[i][0]) and y == ref[i][1]
    named = list(stream_audio_windows(stream, window=spec, sample_rate=48_000, where={"object": "blank"}))
    assert {y for _, y in named} == {"blank"}
    loader = torch.utils.data.DataLoader(StreamingAudioWindows(stream, window=spec, sample_rate=48_000,
                                                               classes=ref.classes), batch_size=4)
    assert sum(len(y) for _, y in loader) == len(ref)
    with pytest.raises(DatasetError, match="streaming"):
        AudioWindows(stream, window=spec)


def test_bad_input_is_refused_clearly(exported, mixed, cache, tmp_path):
    out, meta = exported
    # not a dataset / output exists
    with pytest.raises(DatasetError, match="manifest"):
        export_hf(tmp_path, tmp_path / "x", progress=False)
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "keep.txt").write_text("mine")
    with pytest.raises(DatasetError, match="refusing to overwrite"):
        export_hf(mixed, taken, progress=False)
    assert [p.name for p in taken.iterdir()] == ["keep.txt"]
    # an export that fails halfway leaves nothing behind
    import miccheck_data.hub.export as ex

    real = ex._camera_table
    calls = {"n": 0}

    def boom(*a, **k):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("disk full")
        return real(*a, **k)

    ex._camera_table = boom
    try:
        with pytest.raises(RuntimeError, match="disk full"):
            export_hf(mixed, tmp_path / "half", progress=False)
    finally:
        ex._camera_table = real
    assert not (tmp_path / "half").exists() and not list(tmp_path.glob(".half*"))
    # not an export / interrupted (no marker) / newer schema / missing config
    with pytest.raises(DatasetError, match="not a complete MicCheck Hub export"):
        import_hf(mixed.root, tmp_path / "a", progress=False)
    broken = tmp_path / "broken"
    shutil.copytree(out, broken)
    (broken / "miccheck_export.json").rename(broken / "marker.bak")
    with pytest.raises(DatasetError, match="interrupted"):
        import_hf(broken, tmp_path / "b", progress=False)
    m = json.loads((broken / "marker.bak").read_text())
    (broken / "miccheck_export.json").write_text(json.dumps({**m, "schema_version": "2.0"}))
    with pytest.raises(SchemaVersionError, match="2.0"):
        import_hf(broken, tmp_path / "c", progress=False)
    (broken / "miccheck_export.json").write_text(json.dumps(m))
    shutil.rmtree(broken / "data" / "frames")
    with pytest.raises(DatasetError, match="configs/frames"):
        import_hf(broken, tmp_path / "d", cache_dir=cache, progress=False)
    with pytest.raises(DatasetError, match="no such config"):
        load_config(out, "cameraX_frames", meta)
    with pytest.raises(DatasetError, match="not a Hub repo id"):
        import_hf("no/such/thing", tmp_path / "e", progress=False)
    assert not any((tmp_path / n).exists() for n in "abcde")


def test_audio_only_import_round_trips_through_the_cli(tmp_path, capsys, monkeypatch):
    """An FSDD-like folder of WAVs (no robot, no camera, manifest splits) through `miccheck export hf` and
    `miccheck import hf`; the CLI reports bad input as one line and exit code 2."""
    from miccheck_data.cli import main
    from miccheck_data.importers import import_audio_files

    wavs = tmp_path / "wavs"
    wavs.mkdir()
    rng = np.random.default_rng(3)
    for name in ("0_ana_0.wav", "1_ana_0.wav", "0_bo_5.wav"):
        sf.write(wavs / name, rng.integers(-8000, 8000, 3000).astype(np.int16), 8000, subtype="PCM_16")
    src = import_audio_files(wavs, tmp_path / "fsdd", label_regex=r"^(?P<object>\d)_(?P<speaker>[a-z]+)_\d\.wav$",
                             test_regex=r"_[0-4]\.wav$", progress=False)
    from _hub_standin import isolate_hf

    isolate_hf(monkeypatch, tmp_path / "hf")
    assert main(["export", "hf", str(src.root), str(tmp_path / "hub")]) == 0
    assert "3 episodes" in capsys.readouterr().out
    meta = json.loads((tmp_path / "hub" / "miccheck_export.json").read_text())
    assert set(meta["configs"]) == {"episodes"} and meta["has_robot"] is False
    assert main(["import", "hf", str(tmp_path / "hub"), str(tmp_path / "back")]) == 0
    assert_same_dataset(src.root, tmp_path / "back")
    assert main(["import", "hf", str(src.root), str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert "miccheck: error:" in err and "miccheck_export.json" in err and not (tmp_path / "nope").exists()
