"""The viewer's pages in a real browser: headless Chromium (Debian's ``chromium``) driven over the DevTools
protocol (``tests/_browser.py``, standard library only) clicks the timeline, moves the scrubber, plays
the audio, and checks the frame shown and the cursor from the state the page keeps in the DOM.

Marked ``browser``: without Chromium these tests skip, and under CI such a skip fails (``_ci_standins``).
"""
from __future__ import annotations

import json
import time

import pytest

from miccheck_data.viewer import write_view

from _browser import Browser, chromium_path
from _viewer_pages import HOSTILE_KIND, HOSTILE_LABEL, HOSTILE_OBJECT, expected_frame, page_data, write_hostile_episode
from conftest import write_episode

pytestmark = pytest.mark.browser

STATE = """JSON.stringify({time: +viewer.dataset.time, playing: viewer.dataset.playing, x: +cursor.dataset.x,
  cursorLeft: cursor.getBoundingClientRect().left + 1,
  frame: +document.querySelector("img[data-camera]").dataset.frameIndex,
  src: document.querySelector("img[data-camera]").src,
  decoded: document.querySelector("img[data-camera]").complete && document.querySelector("img[data-camera]").naturalWidth > 0,
  audio: document.getElementById("audio").currentTime, paused: document.getElementById("audio").paused})"""


@pytest.fixture(scope="module")
def browser():
    if chromium_path() is None:
        pytest.skip("headless Chromium is not installed (Debian: apt-get install chromium)")
    with Browser() as b:
        yield b


def _state(b: Browser) -> dict:
    return json.loads(b.evaluate(STATE))


def _rect(b: Browser, selector: str) -> dict:
    return json.loads(b.evaluate(f"JSON.stringify(document.querySelector({json.dumps(selector)}).getBoundingClientRect())"))


def _open(b: Browser, page) -> None:
    b.open(page.resolve().as_uri())
    b.wait_for("document.getElementById('viewer') && document.getElementById('viewer').dataset.ready === '1'")


def _check_shows(state: dict, data: dict, t: float) -> None:
    """At time ``t`` the page shows the latest embedded frame at or before it, decoded, and the cursor there."""
    want = expected_frame(data["cameras"][0], t)
    assert state["frame"] == want["index"] and state["src"] == want["src"] and state["decoded"]
    assert state["x"] == pytest.approx(t / data["duration_s"], abs=1e-4)


def test_timeline_and_scrubber_move_frame_and_cursor(browser, tmp_path):
    ep = tmp_path / "ep.h5"
    write_episode(ep, seconds=2.0)
    page = write_view(ep, tmp_path / "ep.html")[0]
    data = page_data(page.read_text())
    dur = data["duration_s"]
    _open(browser, page)
    s = _state(browser)
    assert s["time"] == 0 and s["frame"] == 0 and s["x"] == 0
    tl = _rect(browser, "#timeline")
    for frac in (0.3, 0.8, 0.05):  # real clicks on the timeline
        x = tl["left"] + frac * tl["width"]
        browser.click(x, tl["top"] + 30)
        s = _state(browser)
        assert s["time"] == pytest.approx(frac * dur, abs=dur / tl["width"] + 1e-4)
        _check_shows(s, data, s["time"])
        assert s["cursorLeft"] == pytest.approx(x, abs=1.5)  # the red line is where the click was
        assert s["audio"] == pytest.approx(s["time"], abs=0.02)  # playback would start there
    previous = s["frame"]
    browser.evaluate("scrub.value = '1.5'; scrub.dispatchEvent(new Event('input'))")  # the scrubber
    s = _state(browser)
    assert s["time"] == 1.5 and s["frame"] != previous
    _check_shows(s, data, 1.5)
    assert s["cursorLeft"] == pytest.approx(tl["left"] + 1.5 / dur * tl["width"], abs=1.5)
    browser.evaluate("location.hash = '#t=0.75'")  # a link to a moment
    browser.wait_for("viewer.dataset.time === '0.75'")
    _check_shows(_state(browser), data, 0.75)


def test_cursor_follows_audio_playback(browser, tmp_path):
    ep = tmp_path / "ep.h5"
    write_episode(ep, seconds=2.0)
    page = write_view(ep, tmp_path / "ep.html")[0]
    data = page_data(page.read_text())
    _open(browser, page)
    button = _rect(browser, "#play")
    browser.click(button["left"] + 4, button["top"] + 4)
    browser.wait_for("+viewer.dataset.time > 0.3", timeout_s=10)
    s = _state(browser)  # only playback moves the cursor here; it trails the audio by an animation frame
    assert s["playing"] == "1" and not s["paused"]
    assert 0 <= s["audio"] - s["time"] < 0.5
    _check_shows(s, data, s["time"])
    browser.click(button["left"] + 4, button["top"] + 4)  # pause: the cursor rests where the sound stopped
    paused = _state(browser)
    assert paused["playing"] == "0" and paused["paused"] and paused["time"] >= s["time"]
    assert paused["time"] == pytest.approx(paused["audio"], abs=1e-6)  # audio starts at the episode start
    _check_shows(paused, data, paused["time"])
    time.sleep(0.3)
    assert _state(browser)["time"] == paused["time"]


def test_markup_from_the_file_runs_nothing(browser, tmp_path):
    ep = tmp_path / "hostile.h5"
    write_hostile_episode(ep)
    page = write_view(ep, tmp_path / "hostile.html")[0]
    _open(browser, page)  # ready: the page's own script ran under its hash-only policy
    assert browser.evaluate("document.querySelectorAll('script').length") == 2
    assert browser.evaluate("document.querySelectorAll('img[src=\"x\"], img[src$=\"/x\"]').length") == 0
    assert browser.evaluate("document.querySelector('.labels').textContent") == (
        f"condition: interaction: {HOSTILE_LABEL}object: {HOSTILE_OBJECT}")
    assert browser.evaluate("document.querySelector('#events-body tr td:nth-child(2)').textContent") == HOSTILE_KIND
    time.sleep(0.3)
    assert not [e for e in browser.events if e.get("method") == "Page.javascriptDialogOpening"]


def test_dataset_page_links_to_episode_pages(browser, small_dataset, tmp_path):
    index = write_view(small_dataset.root, tmp_path / "view" / "index.html")[0]
    browser.open(index.resolve().as_uri())
    browser.wait_for("location.href.endsWith('/view/index.html') && document.readyState === 'complete'")
    assert browser.evaluate("[...document.querySelectorAll('table.eps img')].every(i => i.naturalWidth > 0)")
    link = _rect(browser, "a[href='ep_000001.html']")
    browser.click(link["left"] + 3, link["top"] + 3)
    browser.wait_for("location.href.endsWith('/view/ep_000001.html') && viewer.dataset.ready === '1'")
    assert browser.evaluate("document.querySelector('h1').textContent") == "ep_000001"
