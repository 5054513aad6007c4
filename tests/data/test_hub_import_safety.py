"""`import hf` of crafted exports: nothing outside OUT is created or changed, and every bad row is a clear error.

Each case takes a real ``export_hf`` output of a small dataset, rewrites rows of its episodes Parquet with
pyarrow (ids and file names that climb out of OUT, absolute paths, bad attrs/labels/blocks/sizes), and
imports it. The whole scratch tree is snapshotted before and after: it must be byte-for-byte unchanged.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from miccheck_data import Dataset, MicCheckError
from miccheck_data.hub.export import export_hf
from miccheck_data.hub.importer import import_hf

from _hub_standin import HubStandin, isolate_hf
from conftest import write_episode


@pytest.fixture(autouse=True)
def _isolated(monkeypatch, tmp_path_factory):
    isolate_hf(monkeypatch, tmp_path_factory.mktemp("hf"))  # caches in a folder of their own, outside the snapshot


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    base = tmp_path_factory.mktemp("imp-src")
    ds = Dataset.create(base / "ds", name="small")
    for i, obj in enumerate(["glass_cup", "plush_toy"]):
        write_episode(ds.new_episode, seed=i, seconds=0.3, size=(16, 24),
                      labels={"object": obj, "interaction": "tap", "condition": ""})
    ds.set_split("train", [e["episode_id"] for e in ds.entries])
    out = base / "export"
    export_hf(ds, out, progress=False)
    return out


def craft(export: Path, dest: Path, mutate, *, fix_sha: bool = True) -> Path:
    """A copy of ``export`` whose episodes rows went through ``mutate(rows)`` (list of dicts, in place);
    with ``fix_sha`` the marker's size and SHA-256 of the rewritten file are updated (a careful attacker)."""
    shutil.copytree(export, dest)
    marker = json.loads((dest / "miccheck_export.json").read_text())
    entry = marker["configs"]["episodes"]["files"][0]
    path = dest / entry["path"]
    table = pq.read_table(path)
    rows = table.to_pylist()
    mutate(rows)
    pq.write_table(table.from_pylist(rows, schema=table.schema), path)
    if fix_sha:
        entry["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
        entry["bytes"] = path.stat().st_size
        (dest / "miccheck_export.json").write_text(json.dumps(marker))
    return dest


def snapshot(root: Path) -> dict:
    """Every path under ``root`` (the folder holding the export and OUT) with its type, mode and content hash."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            digest = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() and not p.is_symlink() else None
            out[str(p.relative_to(root))] = (st.st_mode, st.st_size, digest)
    return out


def _set(**values):
    def mutate(rows):
        for k, v in values.items():
            rows[0][k] = v(rows[0]) if callable(v) else v
    return mutate


def _attrs_id(new_id):
    def mutate(rows):
        attrs = json.loads(rows[0]["attrs"])
        attrs["episode_id"]["value"] = new_id
        rows[0]["attrs"] = json.dumps(attrs)
    return mutate


def _stream(key, field, value, index=0):
    def mutate(rows):
        rows[0][key][index][field] = value
    return mutate


def _overlap(rows):
    b = rows[0]["audio_streams"][0]["blocks"]
    b["first_sample"][2] -= 100  # block 2 overlaps block 1 by 100 samples


@pytest.fixture
def scratch(tmp_path):
    """tmp/a/b/c/out is OUT; tmp holds the export copy, a victim file and the place ids try to reach."""
    (tmp_path / "a" / "b" / "c").mkdir(parents=True)
    (tmp_path / "victim.h5.partial").write_bytes(b"precious data")
    (tmp_path / "existing.h5").write_bytes(b"existing data")
    return tmp_path


def _cases(root: Path) -> dict:
    """case -> (mutation of the episodes rows, what the error must say)."""
    esc = os.path.relpath(root, root / "a" / "b" / "c" / "out" / "episodes")  # "../../../../.."
    bad_id, bad_file = "not a valid episode id", "is not a relative path episodes/<name>.h5"
    return {
        "dotdot id and file": (_set(episode_id="../../escA", file="episodes/../../escA.h5"), bad_id),
        "deep climb to a chosen place": (_set(episode_id=f"{esc}/escB", file=None), bad_id),
        "absolute id": (_set(episode_id=str(root / "escC"), file=None), bad_id),
        "safe id, dotdot file": (_set(file="../../escD.h5"), bad_file),
        "dotdot id, safe file": (_set(episode_id="../../escE"), bad_id),
        "newline id": (_set(episode_id="x\nmiccheck: valid", file=None), bad_id),
        "new directories": (_set(episode_id=f"{esc}/newdir/sub/escG", file=None), bad_id),
        "victim partial": (_set(episode_id=f"{esc}/victim", file=None), bad_id),
        "existing file": (_set(episode_id=f"{esc}/existing", file=None), bad_id),
        "absolute file": (_set(file=str(root / "escF.h5")), bad_file),
        "NUL in id": (_set(episode_id="ep\x00x", file=None), bad_id),
        "dot id": (_set(episode_id="..", file=None), bad_id),
        "id restored from attrs climbs out": (_attrs_id("../../escH"), "attrs/episode_id.*differs"),
        "duplicate id": (lambda rows: rows[1].update(episode_id=rows[0]["episode_id"], file=rows[0]["file"]),
                         "is also row 0"),
        "attrs int value 'abc'": (_set(attrs=lambda r: json.dumps({**json.loads(r["attrs"]),
                                                                   "x": {"type": "int", "value": "abc"}})),
                                  "attrs/x: value 'abc' is not of type int"),
        "attrs a list": (_set(attrs="[1, 2]"), "attrs: expected a JSON object"),
        "labels not JSON": (_set(labels="{not json"), "labels: not valid JSON"),
        "labels a list": (_set(labels="[1]"), "labels: expected a JSON object of text labels"),
        "labels not text": (_set(labels='{"object": 3}'), "labels: expected a JSON object of text labels"),
        "overlapping first_sample": (_overlap, "blocks overlap or skip samples"),
        "camera width 0": (_stream("cameras", "width", 0), "width: must be a positive number"),
        "sample rate -5": (_stream("audio_streams", "sample_rate", -5), "sample_rate: must be a positive number"),
        "control rate -5": (_set(control_rate_hz=-5.0), "control_rate_hz: must be a positive number"),
        "stream name with a slash": (_stream("audio_streams", "name", "../mic"), "not a valid stream name"),
    }


CASES = list(_cases(Path("/x")))


@pytest.mark.parametrize("case", CASES)
def test_crafted_row_is_refused_and_nothing_outside_out_changes(export, scratch, case):
    mutate, expected = _cases(scratch)[case]
    src = craft(export, scratch / "crafted", mutate)
    out = scratch / "a" / "b" / "c" / "out"
    before = snapshot(scratch)
    with pytest.raises(MicCheckError, match=expected) as err:
        import_hf(src, out, progress=False)
    assert "\n" not in str(err.value)  # one line, even for an id that holds a newline
    assert snapshot(scratch) == before  # no file or folder created, changed or removed anywhere
    assert not out.exists()


def test_data_file_changed_after_export_is_refused_by_name(export, scratch):
    src = craft(export, scratch / "stale", _set(notes="edited after the export"), fix_sha=False)
    before = snapshot(scratch)
    with pytest.raises(MicCheckError, match=r"train-00000-of-00001\.parquet.*sha256") as err:
        import_hf(src, scratch / "out", progress=False)
    assert "changed or damaged after the export" in str(err.value)
    assert snapshot(scratch) == before
    # a flipped byte in a camera shard, too
    tampered = scratch / "tampered"
    shutil.copytree(export, tampered)
    shard = next((tampered / "data" / "front_frames").glob("*.parquet"))
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(MicCheckError, match="front_frames.*sha256"):
        import_hf(tampered, scratch / "out", progress=False)
    assert not (scratch / "out").exists()


def test_marker_data_path_outside_the_export_is_refused(export, scratch):
    src = scratch / "evil"
    shutil.copytree(export, src)
    marker = json.loads((src / "miccheck_export.json").read_text())
    marker["configs"]["episodes"]["files"][0]["path"] = "../victim.h5.partial"
    (src / "miccheck_export.json").write_text(json.dumps(marker))
    with pytest.raises(MicCheckError, match="not a relative path under data/"):
        import_hf(src, scratch / "out", progress=False)


def test_cli_exit_2_and_one_clear_line(export, scratch):
    src = craft(export, scratch / "crafted", _cases(scratch)["deep climb to a chosen place"][0])
    out = scratch / "a" / "b" / "c" / "out"
    before = snapshot(scratch)
    r = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "import", "hf", str(src), str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.startswith("miccheck: error:")]
    assert len(lines) == 1 and "episode_id" in lines[0] and "not a valid episode id" in lines[0]
    assert "Traceback" not in r.stderr
    assert snapshot(scratch) == before and not (scratch / "escB.h5").exists()


def test_out_given_as_a_symlink_is_refused_before_any_work(export, scratch):
    target = scratch / "target"
    target.mkdir()
    link = scratch / "link"
    link.symlink_to(target)
    with pytest.raises(MicCheckError, match="is a symlink"):
        import_hf(export, link, progress=False)
    with pytest.raises(MicCheckError, match="is a symlink"):
        export_hf(Dataset.open(export.parent / "ds"), link, progress=False)
    assert list(target.iterdir()) == [] and link.is_symlink()


def test_clean_export_still_imports_and_validates(export, scratch):
    from miccheck_data.validate import validate_path

    ds = import_hf(export, scratch / "out", progress=False)
    assert len(ds) == 2 and validate_path(ds.root) == []
    assert all({"size", "sha256"} <= set(e) for e in ds.entries)


def test_crafted_repo_on_the_hub_writes_nothing_outside_out(export, scratch):
    from huggingface_hub import HfApi

    mutate, _ = _cases(scratch)["deep climb to a chosen place"]
    src = craft(export, scratch / "crafted", mutate)
    with HubStandin(scratch / "hub") as hub:
        api = HfApi(endpoint=hub.url, token="hf_test_token")
        api.create_repo("evil/ds", repo_type="dataset")
        api.upload_folder(folder_path=str(src), repo_id="evil/ds", repo_type="dataset")
        out = scratch / "a" / "b" / "c" / "out"
        before = {k: v for k, v in snapshot(scratch).items() if not k.startswith("hub")}
        with pytest.raises(MicCheckError, match="not a valid episode id") as err:
            import_hf("evil/ds", out, endpoint=hub.url, token="hf_test_token", progress=False)
        assert str(err.value).startswith("evil/ds")  # names the repo, not a temporary download folder
        after = {k: v for k, v in snapshot(scratch).items() if not k.startswith("hub")}
    assert after == before and not (scratch / "escB.h5").exists() and not out.exists()
