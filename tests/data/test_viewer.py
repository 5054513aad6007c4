"""``miccheck view``: the pages' content, self-containment, size bounds and escaping (no browser here;
``test_viewer_browser.py`` drives the pages in headless Chromium)."""
from __future__ import annotations

import base64
import io
import re
import subprocess
import sys
import wave
from pathlib import Path

import numpy as np
import pytest

from miccheck_data import Dataset, EpisodeReader
from miccheck_data.text import script_json
from miccheck_data.errors import MicCheckError
from miccheck_data.viewer import Budget, episode_page, write_view
from miccheck_data.viewer.encode import wav_rate_for

from _viewer_pages import (HOSTILE_DATA, HOSTILE_KIND, HOSTILE_LABEL, HOSTILE_OBJECT, HOSTILE_TASK, page_data,
                           write_hostile_episode)
from conftest import write_episode

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "miccheck_data.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=120, cwd=cwd)


def _payload(uri: str, mime: str) -> bytes:
    prefix = f"data:{mime};base64,"
    assert uri.startswith(prefix)
    return base64.b64decode(uri[len(prefix):])


def _external_refs(html: str) -> list[str]:
    """Every src/href/url() in the page that is not a data: URI or a relative page of ours."""
    refs = re.findall(r'(?:src|href)\s*=\s*"([^"]*)"', html) + re.findall(r"url\(([^)]*)\)", html)
    return [r for r in refs if not (r.startswith("data:") or re.fullmatch(r"[A-Za-z0-9_.-]+\.html", r))]


def test_episode_page_holds_the_episode(tmp_path):
    ep_path = tmp_path / "ep.h5"
    written = write_episode(ep_path, seconds=2.0)
    out = tmp_path / "page" / "ep.html"
    r = _cli("view", ep_path, "--out", out)
    assert r.returncode == 0, r.stderr
    assert str(out) in r.stdout
    html = out.read_text()
    assert _external_refs(html) == []
    assert not re.search(r"https?://|//cdn|<link|@import", html), "the page must not reach outside itself"
    d = page_data(html)
    with EpisodeReader(ep_path) as ep:
        start = ep.time_range_ns()[0]
        cam = ep.camera()
        # frames: evenly sampled, each the stored JPEG with its time
        frames = d["cameras"][0]["frames"]
        assert d["cameras"][0]["total"] == len(cam) and len(frames) == len(cam)  # 60 frames: under the budget
        for f in frames[::17]:
            assert _payload(f["src"], "image/jpeg") == cam.frame_bytes(f["index"])
            assert f["t"] == pytest.approx((cam.time_ns[f["index"]] - start) / 1e9, abs=1e-6)
        # audio: a WAV of the whole recording at 24 kHz
        with wave.open(io.BytesIO(_payload(d["audio"]["src"], "audio/wav"))) as w:
            assert (w.getnchannels(), w.getframerate()) == (1, 24_000)
            assert w.getnframes() == pytest.approx(len(written["pcm"]) / 2, abs=2)
        assert len(d["audio"]["envelope"]) == d["columns"]
        peak = np.abs(written["pcm"]).max() / 32768
        assert max(max(-lo, hi) for lo, hi in d["audio"]["envelope"]) == pytest.approx(peak, abs=1e-3)
        assert _payload(d["spectrogram"], "image/jpeg")[:2] == b"\xff\xd8"
        # joints and events on the same clock
        assert d["robot"]["state"][2] == pytest.approx(ep.robot.state()[:, 2].tolist(), abs=1e-3)
        assert d["robot"]["t"][0] == pytest.approx((ep.robot.time_ns[0] - start) / 1e9, abs=1e-5)
        assert [(e["kind"], e["t"]) for e in d["events"]] == [
            (e.kind, pytest.approx((e.time_ns - start) / 1e9, abs=1e-6)) for e in ep.events()]
        assert d["duration_s"] == pytest.approx(ep.duration_s, abs=1e-6)


def test_page_is_bounded_by_the_budget(tmp_path):
    ep_path = tmp_path / "ep.h5"
    write_episode(ep_path, seconds=3.0, size=(240, 640))
    budget = Budget(audio_bytes=40_000, frames=20, frame_width=100, robot_points=50)
    with EpisodeReader(ep_path) as ep:
        d = page_data(episode_page(ep, budget=budget))
    wav = _payload(d["audio"]["src"], "audio/wav")
    assert len(wav) <= 40_000 + 44
    with wave.open(io.BytesIO(wav)) as w:
        assert w.getframerate() == 40_000 // (2 * 3)
    frames = d["cameras"][0]["frames"]
    assert 10 < len(frames) <= 20
    import cv2

    img = cv2.imdecode(np.frombuffer(_payload(frames[0]["src"], "image/jpeg"), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape[:2] == (38, 100)  # 640x240 scaled to 100 wide
    assert len(d["robot"]["t"]) <= 50


def test_wav_rate_for():
    assert wav_rate_for(48_000 * 10, 48_000, max_rate=24_000, budget_bytes=3_000_000) == 24_000
    assert wav_rate_for(16_000 * 10, 16_000, max_rate=24_000, budget_bytes=3_000_000) == 16_000  # never up
    assert wav_rate_for(48_000 * 600, 48_000, max_rate=24_000, budget_bytes=3_000_000) == 2_500  # 10 min
    assert wav_rate_for(48_000 * 36_000, 48_000, max_rate=24_000, budget_bytes=3_000_000) == 1_000  # floor


def test_capture_gap_lines_up(tmp_path):
    ep_path = tmp_path / "gap.h5"
    write_hostile_episode(ep_path, gap_s=0.5)
    with EpisodeReader(ep_path) as ep:
        d = page_data(episode_page(ep))
    knots = d["audio"]["map"]
    assert knots == [[0.0, 0.0], [0.5, pytest.approx(1.0)]]  # WAV second 0.5 plays at episode second 1.0
    env = np.array(d["audio"]["envelope"])
    cols = np.arange(d["columns"]) * d["duration_s"] / d["columns"]
    in_gap = (cols > 0.52) & (cols < 0.98)
    assert in_gap.any() and not env[in_gap].any()  # nothing was recorded there: nothing drawn
    assert env[cols < 0.05].any()


def test_markup_in_the_file_stays_text(tmp_path):
    ep_path = tmp_path / "hostile.h5"
    write_hostile_episode(ep_path)
    html = write_view(ep_path, tmp_path / "hostile.html")[0].read_text()
    for raw in (HOSTILE_LABEL, HOSTILE_OBJECT, HOSTILE_TASK, HOSTILE_KIND, "</script><script>alert(5)"):
        assert raw not in html
    assert html.count("<script") == 2  # the data element and the page's own script
    assert html.count("<img") == 0  # images are made by the script, never by markup
    # a policy that runs only the page's own script (by hash) and loads nothing from outside
    csp = re.search(r'http-equiv="Content-Security-Policy" content="([^"]*)"', html).group(1)
    assert "default-src 'none'" in csp and "script-src 'sha256-" in csp and "unsafe-inline'" not in csp.split(
        "script-src")[1]
    d = page_data(html)  # the strings come back intact
    assert d["labels"]["interaction"] == HOSTILE_LABEL and d["labels"]["object"] == HOSTILE_OBJECT
    assert d["task"] == HOSTILE_TASK and d["events"][0]["kind"] == HOSTILE_KIND
    assert "\\u2028" in d["events"][0]["data"]  # a line separator is shown as its escape (text.printable)
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html  # the static header, escaped


def test_script_json_is_inert():
    text = script_json({"a": "</script><!--<script>&\u2028\u2029"})
    assert "<" not in text and ">" not in text and "&" not in text and "\u2028" not in text
    import json

    assert json.loads(text) == {"a": "</script><!--<script>&\u2028\u2029"}


def test_dataset_page_lists_episodes_with_validity(small_dataset, tmp_path):
    ds = small_dataset
    damaged = ds.episode_path(ds.entries[1])
    raw = bytearray(damaged.read_bytes())
    raw[-200] ^= 0xFF  # one byte of the file's tail: its manifest SHA-256 no longer matches
    damaged.write_bytes(bytes(raw))
    out = tmp_path / "view" / "index.html"
    r = _cli("view", ds.root, "--out", out)
    assert r.returncode == 0, r.stderr
    html = out.read_text()
    assert _external_refs(html) == []
    ids = [e["episode_id"] for e in ds.entries]
    for i, eid in enumerate(ids):
        assert eid in html
        assert (out.parent / f"{eid}.html").exists() == (i != 1)  # no page for the damaged file
        assert (f'href="{eid}.html"' in html) == (i != 1)
    assert html.count('class="valid"') == 2 and html.count('class="invalid"') == 1
    assert "sha256" in html.lower()
    assert html.count('<img alt="') == 2 and "glass_cup" in html and "plush_toy" in html
    assert 'href="index.html"' in (out.parent / f"{ids[0]}.html").read_text()  # back to the list
    assert sorted(p.name for p in out.parent.iterdir()) == sorted(["index.html", f"{ids[0]}.html", f"{ids[2]}.html"])


def test_dataset_page_escapes_labels(tmp_path):
    ds = Dataset.create(tmp_path / "ds", name="<b>ds</b>")
    write_hostile_episode(ds.root / "episodes" / "ep_000000.h5")
    ds.add_episode(ds.root / "episodes" / "ep_000000.h5")
    html = write_view(ds.root, tmp_path / "v" / "index.html")[0].read_text()
    assert HOSTILE_LABEL not in html and HOSTILE_OBJECT not in html and "<b>ds</b>" not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html


def test_view_refuses_what_it_cannot_show(tmp_path):
    r = _cli("view", tmp_path / "missing.h5")  # the CLI's one-line error, exit 2
    assert r.returncode == 2 and "no such file or folder" in r.stderr
    (tmp_path / "plain").mkdir()
    with pytest.raises(MicCheckError, match="not a MicCheck dataset"):
        write_view(tmp_path / "plain")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    with pytest.raises(MicCheckError):
        write_view(tmp_path / "junk.h5", tmp_path / "junk.html")
    assert not (tmp_path / "junk.html").exists()


def test_default_output_is_in_the_working_directory(episode_path, small_dataset, tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert write_view(episode_path) == [Path("ep.html")]
    pages = write_view(small_dataset.root)
    assert pages[0] == Path("ds-view/index.html") and len(pages) == 4
    assert sorted(p.name for p in work.iterdir()) == ["ds-view", "ep.html"]
