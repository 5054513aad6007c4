"""Corrupted dataset manifests: `validate`, `info` and `export hf` never crash, and validate reports every
inconsistent one.

A small real dataset (3 recorded episodes) is copied once per case and damaged: the review's 34 cases
(truncation, not JSON, not UTF-8, wrong JSON type, deep nesting, wrong field types, missing fields,
duplicates, unknown split ids, paths outside, symlinks, swapped files, a directory instead of a file ...),
entries that disagree with their files, and seeded random truncations and byte replacements. Each runs
in-process through ``validate_path``, the ``info`` command and ``export_hf``: any exception other than a
``MicCheckError`` fails the test. A few cases also go through the CLI as real processes.
"""
from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from miccheck_data import Dataset, MicCheckError
from miccheck_data.cli import main as cli_main
from miccheck_data.hub.export import export_hf
from miccheck_data.validate import validate_path

from conftest import write_episode

SEED = 1234
N_RANDOM = 12  # seeded random truncations and byte replacements, on top of the named cases
N_VALUES = 30  # seeded random values put at random places of the parsed manifest


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    root = tmp_path_factory.mktemp("manifest-fuzz") / "base"
    ds = Dataset.create(root, name="base")
    for i, obj in enumerate(["glass_cup", "plush_toy", "metal_can"]):
        write_episode(ds.new_episode, seed=i, seconds=0.2 + 0.05 * i, size=(16, 24),
                      labels={"object": obj, "interaction": "tap", "condition": ""})
    ds.set_split("train", ["ep_000000", "ep_000001"])
    ds.set_split("test", ["ep_000002"])
    return root


# ----------------------------------------------------------------------------------------- the cases
def _json(edit):
    """A case that edits the parsed manifest in place."""
    def apply(root: Path):
        path = root / "manifest.json"
        m = json.loads(path.read_text())
        edit(m)
        path.write_text(json.dumps(m))
    return apply


def _raw(make):
    """A case that replaces the manifest's bytes with ``make(old_bytes)``."""
    def apply(root: Path):
        path = root / "manifest.json"
        path.write_bytes(make(path.read_bytes()))
    return apply


def _entry(i, **values):
    def edit(m):
        for k, v in values.items():
            if v is _DELETE:
                del m["episodes"][i][k]
            else:
                m["episodes"][i][k] = v
    return _json(edit)


_DELETE = object()


def _outside_copy(root: Path) -> Path:
    """An episode file outside the dataset (a copy of one of its own)."""
    other = root.parent / f"{root.name}-outside"
    other.mkdir()
    shutil.copy(root / "episodes" / "ep_000000.h5", other / "private.h5")
    return other / "private.h5"


def _file_outside(root):
    _outside_copy(root)
    _entry(1, file=f"../../{root.name}-outside/private.h5")(root)


def _symlinked_file(root):
    target = _outside_copy(root)
    (root / "episodes" / "ep_000001.h5").unlink()
    (root / "episodes" / "ep_000001.h5").symlink_to(target)


def _symlinked_folder(root):
    other = root.parent / f"{root.name}-episodes"
    (root / "episodes").rename(other)
    (root / "episodes").symlink_to(other)


def _swapped(root):
    shutil.copy(root / "episodes" / "ep_000002.h5", root / "episodes" / "ep_000001.h5")


def _directory_instead(root):
    (root / "episodes" / "ep_000001.h5").unlink()
    (root / "episodes" / "ep_000001.h5").mkdir()


def _manifest_directory(root):
    (root / "manifest.json").unlink()
    (root / "manifest.json").mkdir()


def _deep_object(m):
    nested = []
    for _ in range(60):
        nested = [nested]
    m["episodes"][0]["labels"] = {"object": "x"}
    m["extra"] = nested


def _strip_checksums(m):
    for e in m["episodes"]:
        e.pop("size")
        e.pop("sha256")


# name -> (apply(root), inconsistent?)
CASES = {
    "truncated in half": (_raw(lambda b: b[: len(b) // 2]), True),
    "empty": (_raw(lambda b: b""), True),
    "not JSON": (_raw(lambda b: b"{not json"), True),
    "not UTF-8": (_raw(lambda b: b.replace(b"glass_cup", b"glass\xff\xfecup", 1)), True),
    "JSON list": (_raw(lambda b: b"[]"), True),
    "JSON string": (_raw(lambda b: b'"hello"'), True),
    "JSON null": (_raw(lambda b: b"null"), True),
    "200000 brackets": (_raw(lambda b: b"[" * 200_000), True),
    "nested 60 deep": (_json(_deep_object), True),
    "schema_version int": (_json(lambda m: m.update(schema_version=1)), True),
    "schema_version 2.0": (_json(lambda m: m.update(schema_version="2.0")), True),
    "format missing": (_json(lambda m: m.pop("format")), True),
    "manifest missing": (lambda root: (root / "manifest.json").unlink(), True),
    "manifest a directory": (_manifest_directory, True),
    "episodes null": (_json(lambda m: m.update(episodes=None)), True),
    "entry without file": (_entry(1, file=_DELETE), True),
    "file 123": (_entry(1, file=123), True),
    "entry a string": (_json(lambda m: m["episodes"].__setitem__(1, "ep_000001")), True),
    "labels a string": (_entry(0, labels="glass_cup"), True),
    "label value a number": (_entry(0, labels={"object": 3, "interaction": "tap", "condition": ""}), True),
    "duration a string": (_entry(0, duration_s="0.2"), True),
    "duration NaN": (_entry(0, duration_s=float("nan")), True),
    "name missing": (_json(lambda m: m.pop("name")), True),
    "created_utc a number": (_json(lambda m: m.update(created_utc=5)), True),
    "splits a list": (_json(lambda m: m.update(splits=["train"])), True),
    "stats a list": (_json(lambda m: m.update(stats=[1, 2])), True),
    "stats entry without mean": (_json(lambda m: m["stats"]["robot/state"].pop("mean")), True),
    "duplicated entry": (_json(lambda m: m["episodes"].append(dict(m["episodes"][0]))), True),
    "split names unknown ids": (_json(lambda m: m["splits"]["train"].append("ep_999999")), True),
    "entry without episode_id": (_entry(2, episode_id=_DELETE), True),
    "episode id with a slash": (_entry(2, episode_id="../ep_000002"), True),
    "file outside the dataset": (_file_outside, True),
    "file /etc/passwd": (_entry(1, file="/etc/passwd"), True),
    "file with dotdot inside": (_entry(1, file="episodes/../episodes/ep_000001.h5"), True),
    "episode file a symlink out": (_symlinked_file, True),
    "episodes folder a symlink": (_symlinked_folder, True),
    "file swapped with another": (_swapped, True),
    "file replaced by a directory": (_directory_instead, True),
    "listed but missing": (lambda root: (root / "episodes" / "ep_000001.h5").unlink(), True),
    "unlisted episode": (lambda root: shutil.copy(root / "episodes" / "ep_000000.h5", root / "episodes" / "extra.h5"), True),
    "unfinished partial": (lambda root: (root / "episodes" / "ep_000009.h5.partial").write_bytes(b""), True),
    "recorded sha256 wrong": (_entry(0, sha256="0" * 64), True),
    "recorded size wrong": (_entry(0, size=12), True),
    "sha256 not hex": (_entry(0, sha256="xyz"), True),
    "labels differ from the file": (_entry(0, labels={"object": "plush_toy", "interaction": "tap", "condition": ""}), True),
    "id differs from the file": (_json(lambda m: (m["episodes"][2].update(episode_id="ep_000007"),
                                                  m["splits"].update(test=["ep_000007"]))), True),
    "duration differs from the file": (_entry(0, duration_s=9.5), True),
    "task differs from the file": (_entry(1, task="pour"), True),
    "frame count differs from the file": (_entry(1, robot_frames=3), True),
    "audio samples differ from the file": (_entry(2, audio={"pin_mic": {"samples": 5, "sample_rate": 48000}}), True),
    # consistent controls: validate must say valid and export must work
    "unchanged": (lambda root: None, False),
    "old manifest without checksums": (_json(_strip_checksums), False),
    "unknown extra key": (_json(lambda m: m.update(comment="kept for later")), False),
}


def _random_cases():
    """Seeded: truncations at random offsets and random bytes written at random offsets."""
    rng = np.random.default_rng(SEED)
    out = {}
    for k in range(N_RANDOM):
        if k % 2 == 0:
            cut = float(rng.uniform(0.01, 0.99))
            out[f"random truncation {k} at {cut:.2f}"] = _raw(lambda b, c=cut: b[: int(len(b) * c)])
        else:
            where, value = rng.uniform(size=2), rng.integers(32, 127, size=2)  # printable: JSON-level damage

            def flip(b, where=where, value=value):
                b = bytearray(b)
                for w, v in zip(where, value):
                    b[int(w * (len(b) - 1))] = int(v)
                return bytes(b)
            out[f"random bytes {k}"] = _raw(flip)
    for k in range(N_VALUES):
        out[f"random value {k}"] = _json(lambda m, r=np.random.default_rng([SEED, k]): _replace_random(m, r))
    return out


_VALUES = (None, "", "x", -1, 0, 1.5, True, [], {}, "ep_000001", "episodes/ep_000002.h5", {"a": "b"}, ["ep_000000"])


def _paths(obj, prefix=()):
    """Every place in parsed JSON, as a tuple of keys/indices."""
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for k, v in items:
        yield prefix + (k,)
        yield from _paths(v, prefix + (k,))


def _replace_random(m, rng):
    places = sorted(_paths(m), key=repr)
    where = places[int(rng.integers(len(places)))]
    parent = m
    for k in where[:-1]:
        parent = parent[k]
    parent[where[-1]] = _VALUES[int(rng.integers(len(_VALUES)))]


RANDOM_CASES = _random_cases()


# ------------------------------------------------------------------------------------------- running
def _make(base: Path, tmp_path: Path, apply) -> Path:
    root = tmp_path / "ds"
    shutil.copytree(base, root, symlinks=True)
    apply(root)
    return root


def _run_all(root: Path, out: Path, capsys) -> dict:
    """validate, info and export hf on ``root``; any non-MicCheckError exception propagates (= test failure)."""
    result = {"problems": validate_path(root)}
    assert all(isinstance(p.problem, str) for p in result["problems"])
    result["info"] = cli_main(["info", str(root)])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    assert result["info"] in (0, 2)
    try:
        export_hf(root, out, progress=False)
        result["export"] = "ok"
    except MicCheckError as exc:
        result["export"] = str(exc)
        assert not out.exists()
    return result


@pytest.mark.parametrize("case", list(CASES))
def test_corrupted_manifest(base, tmp_path, capsys, case):
    apply, inconsistent = CASES[case]
    root = _make(base, tmp_path, apply)
    result = _run_all(root, tmp_path / "export", capsys)
    if inconsistent:
        assert result["problems"], f"{case}: validate says valid"
    else:
        assert result["problems"] == [] and result["export"] == "ok"


@pytest.mark.parametrize("case", list(RANDOM_CASES))
def test_random_manifest_damage_never_crashes(base, tmp_path, capsys, case):
    root = _make(base, tmp_path, RANDOM_CASES[case])
    result = _run_all(root, tmp_path / "export", capsys)
    try:
        same = json.loads((root / "manifest.json").read_bytes()) == json.loads((base / "manifest.json").read_bytes())
    except ValueError:
        same = False
    if not same and result["problems"] == []:
        # the damage left a sound manifest: it may only have changed what no file contradicts
        # (stats numbers, created_utc, split names); every entry still says what its file says
        m, b = (json.loads((r / "manifest.json").read_bytes()) for r in (root, base))
        assert m["episodes"] == b["episodes"]


@pytest.mark.parametrize("case", ["episode file a symlink out", "episodes folder a symlink", "file swapped with another"])
def test_symlinks_and_swaps_are_refused_by_export_and_reading(base, tmp_path, case):
    from miccheck_data.hub.lerobot import export_lerobot

    root = _make(base, tmp_path, CASES[case][0])
    ds = Dataset.open(root)
    with pytest.raises(MicCheckError, match="symlink|the file is episode"):
        export_hf(ds, tmp_path / "hf", progress=False)
    with pytest.raises(MicCheckError, match="symlink|the file is episode"):
        export_lerobot(ds, tmp_path / "lr", progress=False)
    assert not (tmp_path / "hf").exists() and not (tmp_path / "lr").exists()
    if case != "file swapped with another":
        with pytest.raises(MicCheckError, match="symlink"):
            list(ds)
        with pytest.raises(MicCheckError, match="symlink"):
            ds.reader("ep_000001")


def test_validate_compares_by_resolved_path_not_basename(base, tmp_path):
    root = _make(base, tmp_path, _file_outside)
    problems = validate_path(root)
    assert any("episodes[1].file" in p.field and "not a relative path" in p.problem for p in problems)
    # the real ep_000001.h5 is now unlisted: the outside file of the same basename does not hide it
    assert any(p.file.endswith("ep_000001.h5") and "not listed" in p.problem for p in problems)


def test_every_manifest_problem_is_listed(base, tmp_path):
    def many(m):
        m["name"] = 5
        m["episodes"][0]["labels"] = "x"
        m["episodes"][1]["file"] = "/etc/passwd"
        m["splits"]["train"].append("nope")
    root = _make(base, tmp_path, _json(many))
    fields = {p.field for p in validate_path(root)}
    assert {"name", "episodes[0].labels", "episodes[1].file", "splits.train"} <= fields
    with pytest.raises(MicCheckError, match=r"name: .*and 3 more problems"):
        Dataset.open(root)


def test_file_changed_in_place_shows_until_refreshed(base, tmp_path):
    import h5py

    from miccheck_data import checksums

    root = _make(base, tmp_path, lambda root: None)
    with h5py.File(root / "episodes" / "ep_000001.h5", "r+") as f:  # like a migration: same episode, new bytes
        f.attrs["notes"] = "migrated"
        checksums.seal_attrs(f)  # an intended change keeps the episode's own checksums right
    assert [p.field for p in validate_path(root)] in (["manifest size"], ["manifest sha256"])
    ds = Dataset.open(root)
    (fresh,) = ds.refresh_entries(["ep_000001"])
    assert fresh["size"] == (root / "episodes" / "ep_000001.h5").stat().st_size
    assert validate_path(root) == [] and Dataset.open(root).entries[1] == fresh


def test_manifest_mode_follows_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        ds = Dataset.create(tmp_path / "a", name="a")
        assert stat.S_IMODE((ds.root / "manifest.json").stat().st_mode) == 0o644
        os.umask(0o077)
        ds.set_split("x", [])
        assert stat.S_IMODE((ds.root / "manifest.json").stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_entries_record_size_and_sha256(base):
    from miccheck_data.manifest import sha256_file

    for e in Dataset.open(base).entries:
        path = base / e["file"]
        assert e["size"] == path.stat().st_size and e["sha256"] == sha256_file(path)


@pytest.mark.parametrize("case", ["200000 brackets", "not UTF-8", "JSON list", "file swapped with another"])
def test_cli_gives_clean_errors(base, tmp_path, case):
    root = _make(base, tmp_path, CASES[case][0])
    for cmd, ok in (("validate", 1), ("info", 2)):
        r = subprocess.run([sys.executable, "-m", "miccheck_data.cli", cmd, str(root)],
                           capture_output=True, text=True, timeout=120)
        assert "Traceback" not in r.stderr
        if case == "file swapped with another" and cmd == "info":
            assert r.returncode == 0  # info reads the manifest only, which is sound
        else:
            assert r.returncode == ok, (cmd, r.stdout, r.stderr)


def test_unsafe_ids_and_names_never_become_paths(tmp_path):
    ds = Dataset.create(tmp_path / "ds", name="ds")
    for bad in ("../x", "/abs", "a/b", "..", "x\n", "-x"):
        with pytest.raises(MicCheckError, match="not a valid episode id"):
            ds.new_episode(episode_id=bad)
    odd = tmp_path / "ds" / "episodes" / "my recording.h5"
    write_episode(odd, seconds=0.1, size=(16, 24))
    with pytest.raises(MicCheckError, match="name>: a valid episode id"):
        ds.add_episode(odd)
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["manifest.json", "my recording.h5"]
    assert Dataset.open(ds.root).entries == []
