"""Train / validation / test splits that never select on what they report.

A model's checkpoint (and any setting) is chosen on **validation**; the figure reported is measured
once on **test**. Both are carved so that nothing of a test recording reaches training:

``episode`` (default)
    Whole groups on one side: a group is an episode (one recording or one imported file, i.e. a
    take), or, with ``group_by=KEY``, every episode sharing the value of label ``KEY`` (``speaker``,
    ``take``, ``interaction`` ...). Groups of one class are split per class (stratified).
``held-out``
    ``hold_out="KEY=VALUE"``: the test side is every episode with that label value (e.g. a held-out
    interaction type); validation is carved, grouped, from the rest.
``manifest``
    The dataset's named test split (e.g. FSDD's official take indices 0-4) stays untouched as the
    test side; validation is carved, grouped, from the named training split.
``window``
    The paper's stratified window-level split: adjacent windows of one recording land on different
    sides, which overstates accuracy. Available for comparison, and labelled as such.

Everything is deterministic from ``seed``. ``Split.describe()`` says which of these it is; print it
beside every figure.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import DatasetError

SPLIT_METHODS = ("episode", "held-out", "manifest", "window")


@dataclass(frozen=True)
class Split:
    """Window indices of the three sides and how they were made (report ``describe()`` beside any number)."""

    train: list
    val: list
    test: list
    method: str
    seed: int
    val_fraction: float
    test_fraction: float
    group_by: str | None = None  # label key kept whole (None: the episode)
    held_out: str | None = None  # "key=value" (held-out) or the manifest's test split name
    n_groups: dict = field(default_factory=dict)  # groups per side

    def describe(self) -> str:
        sizes = f"{len(self.train)} train / {len(self.val)} val / {len(self.test)} test windows"
        unit = f"'{self.group_by}'" if self.group_by else "episode"
        if self.method == "window":
            return (f"window-level stratified (paper; windows of one recording on both sides), "
                    f"{self._fractions()}, seed {self.seed} ({sizes})")
        if self.method == "manifest":
            return (f"manifest split: test = the dataset's '{self.held_out}' split, untouched; validation "
                    f"{self.val_fraction:.0%} of the training episodes, grouped by {unit}, seed {self.seed} ({sizes})")
        if self.method == "held-out":
            return (f"held out {self.held_out} as test; validation {self.val_fraction:.0%} of the rest, "
                    f"grouped by {unit}, seed {self.seed} ({sizes})")
        return f"grouped by {unit}, {self._fractions()}, seed {self.seed} ({sizes})"

    def _fractions(self) -> str:
        tr = 1 - self.val_fraction - self.test_fraction
        return f"train:val:test {tr:.0%}:{self.val_fraction:.0%}:{self.test_fraction:.0%}"

    def to_dict(self) -> dict:
        return {"method": self.method, "seed": self.seed, "val_fraction": self.val_fraction,
                "test_fraction": self.test_fraction, "group_by": self.group_by, "held_out": self.held_out,
                "n_train": len(self.train), "n_val": len(self.val), "n_test": len(self.test),
                "n_groups": dict(self.n_groups), "description": self.describe()}


def assign_groups(strata: dict, fractions: dict[str, float], seed: int) -> dict:
    """Side (``"train"`` or a key of ``fractions``) for each group of ``strata`` (group -> stratum).

    Within each stratum the groups are shuffled (seeded) and each side of ``fractions`` gets
    ``max(1, round(fraction * n))`` of them, in the order given, while at least one group is left for
    training; a stratum of one group goes to training. Use one stratum (e.g. None) to not stratify.
    """
    rng = np.random.default_rng(seed)
    by_stratum: dict = {}
    for g, s in strata.items():
        by_stratum.setdefault(s, []).append(g)
    side = {}
    for s in sorted(by_stratum, key=repr):
        groups = sorted(by_stratum[s], key=repr)
        order = rng.permutation(len(groups))
        groups = [groups[i] for i in order]
        n, pos = len(groups), 0
        for name, frac in fractions.items():
            if frac <= 0:
                continue
            k = min(max(1, int(round(frac * n))), n - pos - 1)
            for g in groups[pos:pos + max(k, 0)]:
                side[g] = name
            pos += max(k, 0)
        for g in groups[pos:]:
            side[g] = "train"
    return side


def _group_strata(groups: list, labels: list) -> dict:
    """group -> its class when every group holds one class, else group -> None (no stratification)."""
    classes: dict = {}
    for g, lab in zip(groups, labels):
        classes.setdefault(g, set()).add(lab)
    if all(len(c) == 1 for c in classes.values()):
        return {g: next(iter(c)) for g, c in classes.items()}
    return {g: None for g in classes}


def split_windows(method: str, *, window_episode: np.ndarray, window_labels: np.ndarray, episode_labels: list[dict],
                  episode_ids: list[str], label_key: str, seed: int = 0, val_fraction: float = 0.2,
                  test_fraction: float = 0.2, group_by: str | None = None, hold_out: str | None = None,
                  manifest_splits: dict | None = None, train_split: str = "train", test_split: str = "test",
                  root=None) -> Split:
    """The split ``method`` of windows (``window_episode[i]``: episode index of window i; ``window_labels[i]``:
    its class index) of episodes with ``episode_labels`` (each a dict of labels) and ``episode_ids``."""
    if method not in SPLIT_METHODS:
        raise ValueError(f"split method must be one of {SPLIT_METHODS}, got {method!r}")
    if not 0 <= val_fraction < 1 or not 0 <= test_fraction < 1 or val_fraction + test_fraction >= 1:
        raise DatasetError(root, "split", f"fractions must leave some training data (val {val_fraction}, test {test_fraction})")
    window_episode = np.asarray(window_episode, dtype=np.int64)
    n_eps = len(episode_labels)
    if method == "window":
        strata = {i: int(lab) for i, lab in enumerate(window_labels)}
        side = assign_groups(strata, {"test": test_fraction, "val": val_fraction}, seed)
        sides = np.array([side[i] for i in range(len(window_labels))], dtype=object)
        return _make(sides, method, seed, val_fraction, test_fraction, None, None, {})

    def group_of(e: int):
        if group_by is None:
            return e
        value = episode_labels[e].get(group_by, "")
        if not value:
            raise DatasetError(root, f"labels/{group_by}", f"episode {episode_ids[e]} has no such label to group by")
        return value

    ep_side = np.array(["train"] * n_eps, dtype=object)
    fractions = {"test": test_fraction, "val": val_fraction}
    held = None
    if method == "held-out":
        key, sep, value = (hold_out or "").partition("=")
        if not sep or not key or not value:
            raise DatasetError(root, "split", f"held-out needs KEY=VALUE (e.g. interaction=drag), got {hold_out!r}")
        test_eps = [e for e in range(n_eps) if episode_labels[e].get(key) == value]
        if not test_eps:
            found = sorted({lab.get(key, "") for lab in episode_labels})
            raise DatasetError(root, f"labels/{key}", f"no episode has {key}={value!r} (values: {found})")
        held, fractions = f"{key}={value}", {"val": val_fraction}
    elif method == "manifest":
        if manifest_splits is None:
            raise DatasetError(root, "split", "a manifest split needs the dataset's manifest")
        for name in (train_split, test_split):
            if name not in manifest_splits:
                raise DatasetError(root, f"splits/{name}", "no such split in the manifest")
        test_ids, train_ids = set(manifest_splits[test_split]), set(manifest_splits[train_split])
        test_eps = [e for e in range(n_eps) if episode_ids[e] in test_ids]
        outside = [e for e in range(n_eps) if episode_ids[e] not in test_ids | train_ids]
        ep_side[outside] = "unused"
        held, fractions = test_split, {"val": val_fraction}
    else:
        test_eps = []
    ep_side[test_eps] = "test"
    pool = [e for e in range(n_eps) if ep_side[e] == "train"]
    groups = [group_of(e) for e in pool]
    strata = _group_strata(groups, [episode_labels[e].get(label_key, "") for e in pool])
    side = assign_groups(strata, fractions, seed)
    for e, g in zip(pool, groups):
        ep_side[e] = side[g]
    n_groups: dict = {}
    for e in range(n_eps):
        n_groups.setdefault(str(ep_side[e]), set()).add(group_of(e) if ep_side[e] != "unused" else e)
    sides = ep_side[window_episode] if len(window_episode) else np.array([], dtype=object)
    return _make(sides, method, seed, val_fraction, 0.0 if method != "episode" else test_fraction, group_by, held,
                 {k: len(v) for k, v in n_groups.items()})


def _make(sides: np.ndarray, method, seed, val_fraction, test_fraction, group_by, held, n_groups) -> Split:
    idx = {s: np.flatnonzero(sides == s).tolist() for s in ("train", "val", "test")}
    return Split(idx["train"], idx["val"], idx["test"], method, seed, val_fraction, test_fraction, group_by, held, n_groups)
