"""Episodes and page reading shared by the viewer's tests (``test_viewer.py``, ``test_viewer_browser.py``)."""
from __future__ import annotations

import json
import re

import numpy as np

from miccheck_data import AudioSpec, CameraSpec, EpisodeWriter, RobotSpec

T0 = 7_000_000_000
HOSTILE_LABEL = "<script>alert(1)</script>"
HOSTILE_OBJECT = '"><img src=x onerror=alert(2)>'
HOSTILE_TASK = "</script><script>alert(3)</script>"
HOSTILE_KIND = "<img src=x onerror=alert(4)>"
HOSTILE_DATA = "</script><script>alert(5)</script>\u2028"


def write_hostile_episode(path, *, gap_s: float = 0.0) -> None:
    """A 1 s episode (tone bursts, 10 fps camera, 50 Hz joints) whose labels, task, event kind and event
    data are markup; with ``gap_s`` the audio has a capture gap of that length after 0.5 s."""
    sr, block = 16_000, 800
    with EpisodeWriter(path, labels={"object": HOSTILE_OBJECT, "interaction": HOSTILE_LABEL, "condition": ""},
                       task=HOSTILE_TASK, control_rate_hz=50.0, audio={"pin_mic": AudioSpec(sr, 1, {})},
                       cameras={"front": CameraSpec(32, 24, 10.0)}, robot=RobotSpec(joint_names=["a", "b"])) as w:
        t_audio = T0
        for b in range(20):
            if b == 10 and gap_s:
                t_audio += int(gap_s * 1e9)
            n = np.arange(block)
            pcm = (8000 * np.sin(2 * np.pi * 440 * n / sr) * (b % 4 == 0)).astype(np.int16)
            w.append_audio("pin_mic", pcm, t_audio)
            t_audio += block * 1_000_000_000 // sr
        for i in range(10 + int(gap_s * 10)):
            w.append_frame("front", np.full((24, 32, 3), (20 * i) % 256, dtype=np.uint8), T0 + i * 100_000_000)
        for i in range(50):
            w.append_robot(T0 + i * 20_000_000, np.array([i, -i], dtype=np.float32), np.array([i, -i], np.float32))
        w.add_event(T0 + 300_000_000, HOSTILE_KIND, text=HOSTILE_DATA)
        w.add_event(T0 + 600_000_000, "contact_on")


def page_data(html: str) -> dict:
    """The JSON a page embeds in ``<script type="application/json" id="episode-data">``."""
    m = re.search(r'<script type="application/json" id="episode-data">(.*?)</script>', html, re.S)
    assert m, "no embedded episode data"
    return json.loads(m.group(1))


def expected_frame(cam: dict, t: float) -> dict:
    """The embedded frame the page must show at time ``t``: the latest at or before it (else the first)."""
    times = [f["t"] for f in cam["frames"]]
    k = max(0, int(np.searchsorted(times, t, side="right")) - 1)
    return cam["frames"][k]
