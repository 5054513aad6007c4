"""`miccheck publish` against a local stand-in for the Hub's HTTP endpoints (127.0.0.1 only).

Publishing runs in a subprocess (``HF_ENDPOINT`` is read when ``huggingface_hub`` is imported); reading
back uses ``snapshot_download`` from the stand-in and ``datasets.load_dataset`` on what it stored.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from miccheck_data import DatasetError
from miccheck_data.hub.importer import import_hf
from miccheck_data.hub.publish import resolve_token
from miccheck_data.errors import MicCheckError
from miccheck_data.schema import SCHEMA_VERSION

from _hub_standin import HubStandin, isolate_hf
from test_hub_roundtrip import assert_same_dataset, make_mixed_dataset

@pytest.fixture(autouse=True)
def _isolated(monkeypatch, tmp_path):
    isolate_hf(monkeypatch, tmp_path / "hf")


# The data commands exactly as `miccheck` registers and runs them (miccheck_data/cli.py), without loading the
# other packages' entry points: the publish subprocesses then start in about a second.
_CLI = """import argparse, sys
from miccheck_data.commands import register
from miccheck_data.errors import MicCheckError
p = argparse.ArgumentParser(prog="miccheck"); s = p.add_subparsers(dest="command"); register(s)
a = p.parse_args(sys.argv[1:])
try:
    sys.exit(a.func(a))
except MicCheckError as exc:
    print(f"miccheck: error: {exc}", file=sys.stderr)
    sys.exit(2)
"""
MICCHECK = [sys.executable, "-c", _CLI]
DATA_FILES = ("data/episodes/", "data/frames/", "data/front_frames/")


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    return make_mixed_dataset(tmp_path_factory.mktemp("mixed") / "ds")


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    with HubStandin(tmp_path_factory.mktemp("hub")) as h:
        yield h


@pytest.fixture(scope="module")
def env(hub, tmp_path_factory):
    home = tmp_path_factory.mktemp("hf-home")
    tmp = tmp_path_factory.mktemp("tmp")
    e = {k: v for k, v in os.environ.items() if not k.startswith("HF_")}
    e.update({"HF_ENDPOINT": hub.url, "HF_TOKEN": "hf_test_token", "HF_HOME": str(home), "TMPDIR": str(tmp),
              "HF_HUB_DISABLE_TELEMETRY": "1", "HF_HUB_DISABLE_PROGRESS_BARS": "1", "OMP_NUM_THREADS": "1"})
    return e


def _publish(env, *args, check=True):
    r = subprocess.run([*MICCHECK, "publish", *map(str, args)], env=env, capture_output=True, text=True, timeout=180)
    if check:
        assert r.returncode == 0, r.stderr[-3000:]
    return r


def _import(hub, repo, out, cache):
    return import_hf(repo, out, endpoint=hub.url, token="hf_test_token", cache_dir=cache, progress=False)


def test_publish_tags_and_loads_back(hub, env, mixed, tmp_path):
    r = _publish(env, mixed.root, "lab/mixed", "--private")
    assert "published 3 episodes" in r.stdout and f"tag schema-v{SCHEMA_VERSION}" in r.stdout
    repo = hub.repo("lab/mixed")
    assert repo["private"] is True
    files = hub.files("lab/mixed")
    assert {"README.md", "miccheck_export.json", ".gitattributes", "spectrogram_preview.png"} <= set(files)
    assert all(any(p.startswith(d) for p in files) for d in DATA_FILES)
    assert hub.tags("lab/mixed") == {f"schema-v{SCHEMA_VERSION}": hub.head("lab/mixed")}
    msgs = [c["message"] for c in hub.commits("lab/mixed")]
    assert msgs[0] == "initial commit" and "data files" in msgs[1] and "completion marker" in msgs[2]
    assert all(auth for _, _, auth in hub.requests)  # every request carried the token
    # what the Hub stores loads with `datasets` and rebuilds the episode files unchanged
    import datasets
    from huggingface_hub import snapshot_download

    local = snapshot_download("lab/mixed", repo_type="dataset", endpoint=hub.url, token="hf_test_token",
                              local_dir=tmp_path / "snap")
    cache = str(tmp_path / "cache")
    assert datasets.load_dataset(local, "frames", split="train", cache_dir=cache).num_rows == sum(
        len(e.robot) for e in mixed if e.has_robot)
    back = _import(hub, "lab/mixed", tmp_path / "copy", cache)
    assert_same_dataset(mixed.root, back.root)
    # re-publishing the same dataset is a no-op: no commit, same tag
    n = len(hub.commits("lab/mixed"))
    _publish(env, mixed.root, "lab/mixed")
    assert len(hub.commits("lab/mixed")) == n and hub.tags("lab/mixed") == {f"schema-v{SCHEMA_VERSION}": hub.head("lab/mixed")}


def test_interrupted_upload_then_retry_duplicates_nothing(hub, env, mixed, tmp_path):
    repo = "lab/interrupted"
    hub.hold_next_commit(after=1)  # let the data commit land, hold the card + marker commit
    proc = subprocess.Popen([*MICCHECK, "publish", str(mixed.root), repo], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert hub.commit_arrived.wait(120), "the publish never reached its second commit"
        proc.send_signal(signal.SIGKILL)  # the client dies mid-upload
        proc.wait(30)
    finally:
        hub.release_commit()
        if proc.poll() is None:
            proc.kill()
    files = hub.files(repo)
    assert "miccheck_export.json" not in files and "README.md" not in files
    assert any(p.startswith("data/frames/") for p in files)
    with pytest.raises(DatasetError, match="interrupted"):
        _import(hub, repo, tmp_path / "early", str(tmp_path / "cache"))
    assert not (tmp_path / "early").exists()
    before = hub.commits(repo)
    _publish(env, mixed.root, repo)
    after = hub.commits(repo)
    new = after[len(before):]
    assert len(new) == 1 and new[0]["added"] == ["README.md", "miccheck_export.json"]  # the data was not re-sent
    assert sum(1 for c in after if any(p.startswith("data/") for p in c["added"])) == 1
    assert hub.tags(repo) == {f"schema-v{SCHEMA_VERSION}": hub.head(repo)}
    back = _import(hub, repo, tmp_path / "copy", str(tmp_path / "cache"))
    assert_same_dataset(mixed.root, back.root)


def test_republishing_other_data_replaces_the_old_export(hub, env, mixed, tmp_path):
    from conftest import write_episode
    from miccheck_data import Dataset

    repo = "lab/changing"
    _publish(env, mixed.root, repo)
    small = Dataset.create(tmp_path / "small", name="small")
    write_episode(small.new_episode, seed=5, seconds=0.5)
    main_head = hub.head(repo)
    _publish(env, small.root, repo, "--revision", "dev")  # a new branch, starting from main's old export
    last = hub.commits(repo, revision="dev")[-3:]
    assert "marker removed" in last[0]["message"] and last[0]["deleted"] == ["miccheck_export.json"]
    assert hub.head(repo) == main_head and hub.tags(repo) == {f"schema-v{SCHEMA_VERSION}": hub.head(repo, revision="dev")}
    back = import_hf(repo, tmp_path / "copy", revision="dev", endpoint=hub.url, token="t",
                     cache_dir=str(tmp_path / "cache"), progress=False)
    assert len(back) == 1 and back.name == "small"
    assert_same_dataset(small.root, back.root)  # no stale shards of the old export were loaded
    assert len(_import(hub, repo, tmp_path / "main", str(tmp_path / "cache"))) == 3


def test_publish_needs_a_token_and_a_dataset(env, mixed, tmp_path, monkeypatch):
    import huggingface_hub

    monkeypatch.setattr(huggingface_hub, "get_token", lambda: None)
    with pytest.raises(MicCheckError, match="HF_TOKEN"):
        resolve_token(None)
    r = _publish(env, tmp_path, "lab/nothing", check=False)
    assert r.returncode == 2 and "manifest.json" in r.stderr
