"""Correctness of the windowing spec and the two torch views (AudioWindows, PolicyFrames)."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from miccheck_data import AudioSpec, CameraSpec, Dataset, RobotSpec
from miccheck_data.features import FeatureFrontend, LogMelConfig
from miccheck_data.views import AudioWindows, PolicyFrames
from miccheck_data.windowing import WindowSpec

from conftest import T0

SR = 48_000
CLICK_SAMPLE = 30_123  # ~0.6275 s


def _click_dataset(root, *, n_episodes=2, seconds=2.0, fps=10.0, control_hz=50.0, labels=None, contact=None):
    """Episodes with silence + one click at CLICK_SAMPLE, a slow raw camera whose pixels encode the frame index."""
    ds = Dataset.create(root)
    for e in range(n_episodes):
        lab = (labels or [{"object": "glass_cup"}] * n_episodes)[e]
        with ds.new_episode(labels=lab, control_rate_hz=control_hz, audio={"mic": AudioSpec(SR, 1)},
                            cameras={"cam": CameraSpec(8, 4, fps, encoding="raw")},
                            robot=RobotSpec(joint_names=("a", "b"))) as w:
            n = int(seconds * SR)
            pcm = np.zeros((n, 1), np.int16)
            pcm[CLICK_SAMPLE] = 20000
            for s in range(0, n, 480):
                w.append_audio("mic", pcm[s:s + 480], T0 + s * 1_000_000_000 // SR)
            # Camera starts 35 ms late and runs at fps: frames carry their index in the pixels.
            k, tf = 0, T0 + 35_000_000
            while tf < T0 + seconds * 1e9:
                w.append_frame("cam", np.full((4, 8, 3), k % 256, np.uint8), int(tf))
                k += 1
                tf += int(1e9 / fps)
            for f in range(int(seconds * control_hz)):
                t = T0 + f * int(1e9 / control_hz)
                w.append_robot(t, [f, -f], [f + 1000 * e, f])
            for kind, t in (contact or []):
                w.add_event(T0 + t, kind)
    return Dataset.open(root)


def test_window_spec_integer_lengths_and_bounds():
    spec = WindowSpec(0.2)
    assert spec.length(48_000) == 9600 and spec.length(50.0) == 10 and spec.hop(48_000) == 9600
    assert spec.bounds(100, 50.0, 1000)[:2] == (90, 100)
    assert WindowSpec(0.2, align="centered").bounds(100, 50.0, 1000)[:2] == (95, 105)
    chunk = WindowSpec.frames(100, 50.0, align="forward")
    s, e, valid = chunk.bounds(950, 50.0, 1000)
    assert (s, e) == (950, 1050) and valid.sum() == 50 and valid[:50].all() and not valid[50:].any()
    assert WindowSpec(1.0).tile(2.5 * SR, SR) == [(0, SR), (SR, 2 * SR), (2 * SR, 3 * SR)]
    assert WindowSpec(1.0, edge="drop").tile(2.5 * SR, SR) == [(0, SR), (SR, 2 * SR)]
    assert len(WindowSpec(1.0, hop_s=0.5, edge="drop").tile(3 * SR, SR)) == 5
    with pytest.raises(ValueError):
        WindowSpec(1.0, align="sideways")


def test_click_in_causal_window_ending_just_after_and_never_before(tmp_path):
    ds = _click_dataset(tmp_path / "d")
    view = PolicyFrames(ds, audio="raw", chunk_size=5)
    click_t = T0 + CLICK_SAMPLE * 1_000_000_000 // SR
    seen_after, checked_before = 0, 0
    for i in range(len(view)):
        item = view[i]
        t = item["timestamp_ns"]
        raw = item["observation.audio_raw"][0].numpy()
        assert raw.shape == (9600,) and raw.dtype == np.int16
        has_click = bool((raw == 20000).any())
        if t <= click_t:
            assert not has_click, f"window ending at {t} (before the click) contains it"
            checked_before += 1
        elif t - click_t < 200_000_000:
            assert has_click, f"window ending {t - click_t} ns after the click misses it"
            # The click sits exactly where its time says within the window.
            assert int(np.flatnonzero(raw == 20000)[0]) == 9600 - (int(view.episodes[0].audio().index_at(t)) - CLICK_SAMPLE)
            seen_after += 1
        else:
            assert not has_click
    assert seen_after >= 2 * 9 and checked_before > 0


def test_audio_windows_click_lands_in_its_window(tmp_path):
    ds = _click_dataset(tmp_path / "d", n_episodes=1)
    view = AudioWindows(ds, window=WindowSpec(0.5))
    assert len(view) == 4
    hits = [i for i in range(len(view)) if (view[i][0] == 20000).any()]
    assert hits == [CLICK_SAMPLE // 24_000]
    x, y = view[hits[0]]
    assert x.dtype == torch.int16 and x.shape == (1, 24_000) and view.classes[y] == "glass_cup"
    assert int(torch.nonzero(x[0] == 20000)[0]) == CLICK_SAMPLE - hits[0] * 24_000


def test_audio_windows_with_features_match_the_front_end(tmp_path):
    ds = _click_dataset(tmp_path / "d", n_episodes=2)
    cfg = LogMelConfig(sample_rate=48_000, n_fft=1024, hop_length=512, n_mels=32)
    raw = AudioWindows(ds, window=WindowSpec(0.5))
    mels = AudioWindows(ds, window=WindowSpec(0.5), features=cfg)
    front = FeatureFrontend(cfg)
    batch = next(iter(DataLoader(mels, batch_size=4, num_workers=2, multiprocessing_context="fork")))
    ref = front.logmel_of(torch.stack([raw[i][0] for i in range(4)]))
    assert batch[0].shape == (4, 1, 32, 1 + 24_000 // 512) and batch[0].dtype == torch.float32
    torch.testing.assert_close(batch[0], ref, rtol=1e-5, atol=1e-3)
    assert batch[1].tolist() == [raw[i][1] for i in range(4)]
    # The window holding the click is louder at high frequencies than its silent neighbours.
    hit = CLICK_SAMPLE // 24_000
    assert mels[hit][0][0, 16:].mean() > mels[hit + 1][0][0, 16:].mean() + 10
    with pytest.raises(ValueError, match="16000 Hz"):
        AudioWindows(ds, window=WindowSpec(0.5), features=LogMelConfig(sample_rate=16_000))


def test_action_chunks_padded_and_masked_at_episode_end(tmp_path):
    ds = _click_dataset(tmp_path / "d", n_episodes=1, seconds=1.0)
    view = PolicyFrames(ds, audio=None, chunk_size=20)
    last = view[len(view) - 1]
    f = last["frame_index"]
    n = 50
    assert f == n - 1
    assert last["action_is_pad"].tolist() == [False] + [True] * 19
    assert last["action"][0, 0] == f and torch.all(last["action"][1:] == 0)
    mid = view[int(np.flatnonzero(view.frame_index == 35)[0])]
    assert mid["action_is_pad"].sum() == 5
    np.testing.assert_array_equal(mid["action"][:15, 0].numpy(), np.arange(35, 50))


def test_slow_camera_gives_latest_earlier_frame_never_future(tmp_path):
    ds = _click_dataset(tmp_path / "d", n_episodes=1, fps=10.0)
    view = PolicyFrames(ds, audio=None, chunk_size=5)
    cam_t = view.episodes[0].camera("cam").time_ns
    # Frames before the first capture are skipped (no image that is not from the future).
    assert view[0]["timestamp_ns"] >= cam_t[0]
    assert view.frame_index[0] == 2  # control frames at 0, 20 ms precede the first capture at 35 ms
    for i in range(len(view)):
        item = view[i]
        k = int(item["observation.images.cam"][0, 0, 0])
        t = item["timestamp_ns"]
        assert cam_t[k] <= t, "a future frame was used"
        assert k == len(cam_t) - 1 or cam_t[k + 1] > t, "not the latest earlier frame"
        assert item["observation.images.cam"].dtype == torch.uint8 and item["observation.images.cam"].shape == (3, 4, 8)


def test_policy_frames_two_workers_match_zero_workers(tmp_path):
    ds = _click_dataset(tmp_path / "d", n_episodes=2, seconds=1.0)
    for audio in ("raw", "logmel"):
        view = PolicyFrames(ds, chunk_size=10, audio=audio)
        view[0]
        ref = list(DataLoader(view, batch_size=8, num_workers=0))
        got = list(DataLoader(view, batch_size=8, num_workers=2, multiprocessing_context="fork"))
        assert len(ref) == len(got)
        for a, b in zip(ref, got):
            assert a.keys() == b.keys()
            for k in a:
                if k == "observation.audio":
                    # Float features: a worker runs one torch thread, the main process more, and a
                    # matmul's summation order follows the thread count (differences ~1e-6 dB).
                    torch.testing.assert_close(a[k], b[k], rtol=1e-5, atol=1e-3)
                else:
                    assert torch.equal(a[k], b[k]), k


def test_policy_frames_batched_items_match_single_items(tmp_path):
    ds = _click_dataset(tmp_path / "d", n_episodes=2, seconds=1.0)
    view = PolicyFrames(ds, chunk_size=10)
    picks = [3, 40, 7, 41, 12]
    batch = view.__getitems__(picks)
    for i, b in zip(picks, batch):
        single = view[i]
        assert single.keys() == b.keys()
        assert single["observation.images.cam"].shape[0] == 3
        for k in single:
            if k == "observation.audio":
                torch.testing.assert_close(single[k], b[k], rtol=1e-5, atol=1e-3)
            else:
                assert torch.equal(torch.as_tensor(single[k]), torch.as_tensor(b[k])), k


def test_policy_frames_stats_and_logmel(tmp_path):
    ds = _click_dataset(tmp_path / "d", n_episodes=2, seconds=1.0)
    view = PolicyFrames(ds, chunk_size=10)
    item = view[10]
    assert item["observation.audio"].shape == (1, 32, 21) and item["observation.audio"].dtype == torch.float32
    st = view.stats()
    states = np.concatenate([ep.robot.state() for ep in view.episodes])
    np.testing.assert_allclose(st["observation.state"]["mean"], states.mean(0), rtol=1e-6)
    assert st["observation.audio"]["mean"].shape == (32,)


def test_grouped_split_shares_no_episode_and_is_deterministic(tmp_path):
    labels = [{"object": o} for o in ["glass_cup"] * 5 + ["plush_toy"] * 5]
    ds = _click_dataset(tmp_path / "d", n_episodes=10, seconds=1.0, labels=labels)
    view = AudioWindows(ds, window=WindowSpec(0.25))
    s1 = view.split("episode", seed=3)
    tr = set(view.episode_index[s1.train].tolist())
    va = set(view.episode_index[s1.val].tolist())
    assert tr and va and not tr & va
    assert len(va) == 2  # one episode of each class (20% of 5)
    assert {view.episodes[e].labels["object"] for e in va} == {"glass_cup", "plush_toy"}
    s2 = view.split("episode", seed=3)
    assert s1.train == s2.train and s1.val == s2.val
    others = [view.split("episode", seed=s).val for s in range(4, 12)]
    assert any(o != s1.val for o in others)
    te = set(view.episode_index[s1.test].tolist())
    assert len(te) == 2 and not te & (tr | va)  # and one of each class for test
    w = view.split("window", seed=0)
    assert sorted(w.train + w.val + w.test) == list(range(len(view)))
    assert view.class_counts(w.val) == view.class_counts(w.test) == {"glass_cup": 4, "plush_toy": 4}
    assert "grouped by episode" in s1.describe() and "window-level" in w.describe()


def test_blank_windows_from_contact_events_and_blank_episodes(tmp_path):
    labels = [{"object": "glass_cup"}, {"object": "blank"}]
    ds = _click_dataset(tmp_path / "d", n_episodes=2, seconds=2.0, labels=labels,
                        contact=[("contact_on", 1_200_000_000), ("contact_off", 1_700_000_000)])
    view = AudioWindows(ds, window=WindowSpec(0.5))
    assert view.classes == ["glass_cup", "blank"]
    names = [view.classes[y] for y in view.labels]
    # Episode 0: only the windows overlapping 1.2-1.7 s are contact; episode 1 is blank throughout.
    assert names[:4] == ["blank", "blank", "glass_cup", "glass_cup"]
    assert names[4:] == ["blank"] * 4


def test_clip_mode_pads_and_crops(tmp_path):
    ds = Dataset.create(tmp_path / "clips")
    for n, label in ((3000, "short"), (20000, "long")):
        with ds.new_episode(labels={"object": label}, audio={"m": AudioSpec(8000, 1)}) as w:
            x = np.zeros((n, 1), np.int16)
            x[n // 3: n // 3 + 100] = 1000  # the loud part
            w.append_audio("m", x, T0)
    view = AudioWindows(ds, window=WindowSpec(1.0), clip=True, label_key="object")
    assert len(view) == 2
    short, _ = view[0]
    assert short.shape == (1, 8000) and (short != 0).sum() == 100
    assert (short[0, :2500] == 0).all()  # centred: (8000 - 3000) // 2 zeros before the clip
    long_, _ = view[1]
    assert long_.shape == (1, 8000) and (long_ != 0).sum() == 100  # the crop keeps the loud part


def test_resampling_view_keeps_window_length(tmp_path):
    ds = Dataset.create(tmp_path / "rs")
    for rate in (8000, 16000):
        with ds.new_episode(labels={"object": f"r{rate}"}, audio={"m": AudioSpec(rate, 1)}) as w:
            t = np.arange(rate) / rate
            w.append_audio("m", (10000 * np.sin(2 * np.pi * 440 * t)).astype(np.int16)[:, None], T0)
    view = AudioWindows(ds, window=WindowSpec(1.0), sample_rate=16000)
    for i in range(2):
        x, _ = view[i]
        assert x.shape == (1, 16000) and x.dtype == torch.int16
        spec = np.abs(np.fft.rfft(x[0].numpy().astype(float)))
        assert abs(np.argmax(spec) - 440) <= 1  # the tone survives resampling at the right frequency


def test_views_over_filtered_subset(tmp_path):
    labels = [{"object": o} for o in ["glass_cup", "plush_toy", "glass_cup"]]
    ds = _click_dataset(tmp_path / "d", n_episodes=3, seconds=1.0, labels=labels)
    view = PolicyFrames(ds, where={"object": "glass_cup"}, audio=None, chunk_size=5)
    assert len(view.episodes) == 2
    aw = AudioWindows(ds, where={"object": ["plush_toy"]}, window=WindowSpec(0.5))
    assert len(aw) == 2 and aw.classes == ["plush_toy"]


def test_in_memory_frames_hold_the_view_and_shard_one_permutation(tmp_path):
    from miccheck_data.views import InMemoryFrames

    ds = _click_dataset(tmp_path / "d", n_episodes=2, seconds=1.0)
    view = PolicyFrames(ds, chunk_size=10, audio="raw")
    frames = InMemoryFrames(view, batch_size=16, progress=False)
    assert len(frames) == len(view)
    for i in (0, 17, len(view) - 1):
        for k, v in view[i].items():
            assert torch.equal(torch.as_tensor(v), frames[i][k]), k
    assert frames.tensors["observation.images.cam"].dtype == torch.uint8
    assert frames.tensors["observation.audio_raw"].dtype == torch.int16
    # Same generator seed on two "ranks": disjoint strides of one permutation that cover every index.
    seen = []
    for rank in range(2):
        g = torch.Generator().manual_seed(3)
        seen += [b["frame_index"] * 1000 + b["episode_index"]
                 for b in frames.batches(4, generator=g, rank=rank, world_size=2, drop_last=False)]
    keys = torch.cat(seen)
    assert len(keys) == len(view) and len(set(keys.tolist())) == len(view)
    a = [b["frame_index"] for b in frames.batches(4, generator=torch.Generator().manual_seed(3))]
    b = [b["frame_index"] for b in frames.batches(4, generator=torch.Generator().manual_seed(3))]
    assert all(torch.equal(x, y) for x, y in zip(a, b)) and all(len(x) == 4 for x in a)
    # Weighted epochs draw only where the weights are non-zero, in proportion to them.
    w = torch.zeros(len(frames))
    w[:5], w[5] = 1.0, 3.0
    drawn = torch.cat([b["frame_index"] * 1000 + b["episode_index"]
                       for b in frames.batches(4, generator=torch.Generator().manual_seed(1), weights=w)])
    allowed = {int(frames[i]["frame_index"]) * 1000 + int(frames[i]["episode_index"]) for i in range(6)}
    assert set(drawn.tolist()) <= allowed and len(drawn) == len(frames) // 4 * 4
    with pytest.raises(ValueError, match="weights"):
        next(frames.batches(4, weights=torch.ones(3)))


def test_contact_source_recorded_auto_and_best(tmp_path):
    from miccheck_data.events_rewrite import replace_events

    labels = [{"object": "glass_cup"}, {"object": "glass_cup"}]
    ds = _click_dataset(tmp_path / "d", n_episodes=2, seconds=2.0, labels=labels)
    auto = {"source": "auto", "detector": "contacts", "version": "1"}
    # episode 0: recorded contact 1.2-1.7 s and an automatic one 0.1-0.3 s; episode 1: only automatic, 0.6-0.7 s
    p0, p1 = (ds.episode_path(e) for e in ds.entries)
    replace_events(p0, keep=lambda e: True, add=[(T0 + 1_200_000_000, "contact_on", {}),
                                                  (T0 + 1_700_000_000, "contact_off", {}),
                                                  (T0 + 100_000_000, "contact_on", auto),
                                                  (T0 + 300_000_000, "contact_off", auto)])
    replace_events(p1, keep=lambda e: True, add=[(T0 + 600_000_000, "contact_on", auto),
                                                  (T0 + 700_000_000, "contact_off", auto)])
    ds.refresh_entries()

    def names(source):
        v = AudioWindows(ds, window=WindowSpec(0.5), contact_source=source)
        return [v.classes[y] for y in v.labels]

    b, g = "blank", "glass_cup"
    assert names("best") == [b, b, g, g] + [b, g, b, b]       # recorded wins in episode 0; auto in episode 1
    assert names("recorded") == [b, b, g, g] + [g] * 4        # episode 1 has no recorded contact events
    assert names("auto") == [g, b, b, b] + [b, g, b, b]
