"""Train / validation / test splits (miccheck_data.splits): disjoint, grouped, deterministic, labelled."""
from __future__ import annotations

import numpy as np
import pytest

from miccheck_data.errors import DatasetError
from miccheck_data.splits import assign_groups, split_windows

INTERACTIONS = ["tap", "knock", "drag", "press"]


def _episodes(n_per_class=10, classes="abc", windows=4):
    labels = [{"object": c, "interaction": INTERACTIONS[k % 4], "take": str(k), "speaker": f"s{k % 5}"}
              for c in classes for k in range(n_per_class)]
    ids = [f"ep_{i:06d}" for i in range(len(labels))]
    we = np.repeat(np.arange(len(labels)), windows)
    wl = np.repeat([classes.index(lab["object"]) for lab in labels], windows)
    return dict(window_episode=we, window_labels=wl, episode_labels=labels, episode_ids=ids, label_key="object")


def _sides(s):
    return {"train": s.train, "val": s.val, "test": s.test}


def _episodes_of(s, we):
    return {k: set(we[v].tolist()) for k, v in _sides(s).items()}


def test_episode_split_is_three_disjoint_grouped_stratified_sides_and_deterministic():
    kw = _episodes()
    s = split_windows("episode", seed=3, **kw)
    eps = _episodes_of(s, kw["window_episode"])
    assert eps["train"] and eps["val"] and eps["test"]
    assert not eps["train"] & eps["val"] and not eps["train"] & eps["test"] and not eps["val"] & eps["test"]
    assert sorted(s.train + s.val + s.test) == list(range(len(kw["window_episode"])))
    for side in ("val", "test"):  # 20% of the 10 episodes of each class
        classes = [kw["episode_labels"][e]["object"] for e in eps[side]]
        assert sorted(classes) == sorted("aabbcc")
    again = split_windows("episode", seed=3, **kw)
    assert _sides(again) == _sides(s)
    assert any(_sides(split_windows("episode", seed=k, **kw)) != _sides(s) for k in range(4, 10))
    assert "grouped by episode" in s.describe() and "60%:20%:20%" in s.describe()


@pytest.mark.parametrize("key", ["speaker", "take", "interaction"])
def test_group_by_keeps_each_label_value_on_one_side(key):
    kw = _episodes()
    s = split_windows("episode", group_by=key, seed=1, **kw)
    values = {side: {kw["episode_labels"][e][key] for e in eps} for side, eps in _episodes_of(s, kw["window_episode"]).items()}
    assert values["train"] and values["val"] and values["test"]
    assert not values["train"] & values["test"] and not values["val"] & values["test"] and not values["train"] & values["val"]
    assert f"grouped by '{key}'" in s.describe()


def test_held_out_interaction_is_the_test_side():
    kw = _episodes()
    s = split_windows("held-out", hold_out="interaction=drag", seed=0, **kw)
    eps = _episodes_of(s, kw["window_episode"])
    assert {kw["episode_labels"][e]["interaction"] for e in eps["test"]} == {"drag"}
    assert "drag" not in {kw["episode_labels"][e]["interaction"] for e in eps["train"] | eps["val"]}
    assert len(eps["test"]) == sum(1 for lab in kw["episode_labels"] if lab["interaction"] == "drag")
    assert eps["val"] and "held out interaction=drag" in s.describe()
    with pytest.raises(DatasetError, match="no episode has"):
        split_windows("held-out", hold_out="interaction=lick", **kw)
    with pytest.raises(DatasetError, match="KEY=VALUE"):
        split_windows("held-out", hold_out="drag", **kw)


def test_manifest_split_keeps_its_test_side_untouched_and_validates_on_train_takes():
    kw = _episodes()
    ids = kw["episode_ids"]
    test_ids = ids[::5]  # like FSDD's take indices 0-4: a fixed, named test side
    manifest = {"train": [i for i in ids if i not in test_ids], "test": test_ids}
    for seed in (0, 1, 2):
        s = split_windows("manifest", manifest_splits=manifest, seed=seed, **kw)
        eps = _episodes_of(s, kw["window_episode"])
        assert {ids[e] for e in eps["test"]} == set(test_ids)  # whatever the seed
        assert eps["val"] and {ids[e] for e in eps["val"]} <= set(manifest["train"])
        assert not eps["val"] & eps["train"]
    assert "'test' split, untouched" in s.describe()


def test_window_split_is_labelled_as_the_papers():
    kw = _episodes()
    s = split_windows("window", seed=0, **kw)
    assert sorted(s.train + s.val + s.test) == list(range(len(kw["window_episode"])))
    eps = _episodes_of(s, kw["window_episode"])
    assert eps["train"] & eps["test"]  # what makes it optimistic
    assert "window-level" in s.describe() and "paper" in s.describe()


def test_assign_groups_leaves_a_training_group_in_every_stratum():
    side = assign_groups({"g1": "a", "g2": "a", "g3": "b"}, {"test": 0.2, "val": 0.2}, seed=0)
    assert side["g3"] == "train"  # a stratum of one group trains
    assert sorted(side[g] for g in ("g1", "g2")) == ["test", "train"]


def test_fractions_that_leave_no_training_data_are_refused():
    with pytest.raises(DatasetError, match="leave some training data"):
        split_windows("episode", val_fraction=0.5, test_fraction=0.5, **_episodes())
