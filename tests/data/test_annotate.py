"""`miccheck annotate contacts` on a small simulated dataset: automatic events only are replaced, the
samples stay byte-identical, the dataset stays valid, and a killed rewrite leaves the original intact."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from miccheck_data.annotate import is_auto_contact
from miccheck_data.dataset import Dataset
from miccheck_data.events_rewrite import TMP_SUFFIX
from miccheck_data.views.audio_windows import AudioWindows
from miccheck_data.windowing import WindowSpec

CLI = [sys.executable, "-m", "miccheck_data.cli"]


def _cli(*args, check=True):
    r = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300)
    if check:
        assert r.returncode == 0, r.stderr
    return r


def _non_event_content(path):
    """Every dataset outside /events as bytes, and the root / stream attributes."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not name.startswith("events"):
                out[name] = np.asarray(obj[()]).tobytes() if obj.dtype.kind != "O" else repr(obj[()].tolist())
        f.visititems(visit)
        out["/attrs"] = repr(sorted((k, repr(f.attrs[k])) for k in f.attrs))
    return out


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    root = tmp_path_factory.mktemp("ann") / "mat"
    _cli("synth", "materials", str(root), "--takes-per-class", "1", "--seconds", "1.5", "--seed", "3")
    return root


def test_annotate_replaces_only_automatic_events_and_keeps_samples(synth):
    ds = Dataset.open(synth)
    paths = [ds.episode_path(e) for e in ds.entries]
    before = {p: _non_event_content(p) for p in paths}
    recorded = {p: [e for e in ds.reader(i).events()] for i, p in enumerate(paths)}
    assert any(recorded.values())   # the simulator's true contact events
    out = _cli("annotate", "contacts", str(synth)).stdout
    assert "contacts (replaced 0 automatic ones)" in out
    ds = Dataset.open(synth)
    first = {}
    for i, p in enumerate(paths):
        evs = ds.reader(i).events()
        assert [e for e in evs if not is_auto_contact(e)] == recorded[p]
        auto = [e for e in evs if is_auto_contact(e)]
        assert len(auto) % 2 == 0 and all(e.data["detector"] == "contacts" and e.data["version"] for e in auto)
        assert all("params" in e.data for e in auto if e.kind == "contact_on")
        first[p] = auto
        assert _non_event_content(p) == before[p]
    assert sum(len(a) for a in first.values()) > 0
    # blank takes (no contact in the air) get no automatic contact here
    blank = [p for i, p in enumerate(paths) if ds.entries[i]["labels"]["object"] == "blank"]
    assert blank and all(not first[p] for p in blank)
    # re-running replaces the automatic events instead of adding to them
    out = _cli("annotate", "contacts", str(synth)).stdout
    ds = Dataset.open(synth)
    for i, p in enumerate(paths):
        evs = ds.reader(i).events()
        assert [e for e in evs if is_auto_contact(e)] == first[p]
        assert [e for e in evs if not is_auto_contact(e)] == recorded[p]
        assert _non_event_content(p) == before[p]
    assert "valid" in _cli("validate", str(synth)).stdout
    assert not list(synth.rglob("*" + TMP_SUFFIX))


def test_audio_windows_pick_contact_source(synth):
    _cli("annotate", "contacts", str(synth))
    w = WindowSpec(0.25)
    best = AudioWindows(synth, window=w)
    rec = AudioWindows(synth, window=w, contact_source="recorded")
    auto = AudioWindows(synth, window=w, contact_source="auto")
    assert (best.labels == rec.labels).all()       # the recorded (true) events win where there are any
    names = lambda v: [v.classes[y] for y in v.labels]   # noqa: E731
    assert "blank" in names(auto) and len(set(names(auto))) > 2
    agree = np.mean([a == b for a, b in zip(names(auto), names(rec))])
    assert agree > 0.7, agree
    with pytest.raises(ValueError):
        AudioWindows(synth, window=w, contact_source="guess")


def test_killed_rewrite_leaves_the_original(synth, tmp_path):
    ds = Dataset.open(synth)
    path = ds.episode_path(ds.entries[0])
    original = path.read_bytes()
    code = textwrap.dedent(f"""
        import os
        from miccheck_data import annotate
        os.replace = lambda *a: os._exit(9)      # killed after the copy is written, before the swap
        annotate.annotate_episode({str(path)!r})
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 9
    assert path.read_bytes() == original
    assert path.with_name(path.name + TMP_SUFFIX).exists()     # the stale copy; the next run overwrites it
    _cli("annotate", "contacts", str(path))
    assert not path.with_name(path.name + TMP_SUFFIX).exists()
    assert _cli("validate", str(synth)).returncode == 0   # one file of a dataset: its manifest entry follows
    assert _cli("annotate", "contacts", str(tmp_path / "nope"), check=False).returncode == 2
