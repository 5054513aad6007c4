"""One episode as one self-contained HTML page: no server, no external URL, everything inline (images and
audio as ``data:`` URIs, the script and style sheet in the page), so it opens from disk and from a copy
on the Hub alike.

The static header is HTML-escaped text (``text.html_text``); everything else is built by the script from
the embedded JSON (``text.script_json``, inert inside ``<script>``).
"""
from __future__ import annotations

import base64
import hashlib

from ..reader import EpisodeReader
from ..text import html_text, script_json
from .episode_data import Budget, episode_data
from .episode_script import SCRIPT, STYLE

__all__ = ["episode_page", "script_hash"]


def script_hash(script: str) -> str:
    """The CSP source (``sha256-...``) that lets exactly this inline script run: the page's policy allows no
    other script, so markup smuggled into the page could not run one."""
    return "sha256-" + base64.b64encode(hashlib.sha256(script.encode()).digest()).decode()

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; img-src data:; media-src data:; style-src 'unsafe-inline'; script-src '{script_hash}'">
<title>{title}</title>
<style>{style}</style>
</head>
<body>
<main id="viewer">
<header>
{back}<h1>{episode_id}</h1>
<div class="labels">{labels}</div>
<div class="meta">task <b>{task}</b> &middot; {duration} s &middot; success <b>{success}</b>{streams}</div>
</header>
<div id="cameras"></div>
<div id="controls"><button id="play" type="button">play</button>
<input id="scrub" type="range" min="0" max="1" step="0.001" value="0" aria-label="time">
<span id="clock"></span></div>
<div id="timeline"></div>
<div class="legend" id="event-legend"></div>
<div class="legend" id="joint-legend"></div>
<audio id="audio" preload="auto"></audio>
<section><h2>Events</h2></section>
<table><thead><tr><th>time (s)</th><th>kind</th><th>data</th></tr></thead><tbody id="events-body"></tbody></table>
</main>
<script type="application/json" id="episode-data">{data}</script>
<script>{script}</script>
</body>
</html>
"""


def episode_page(ep: EpisodeReader, *, back_href: str | None = None, budget: Budget = Budget()) -> str:
    """The page of an open episode as HTML text. ``back_href``: a relative link to a dataset page (a name
    this package wrote, e.g. ``index.html``), shown above the title."""
    d = episode_data(ep, budget)
    streams = []
    if d["audio"]:
        a = d["audio"]
        streams.append(f"{html_text(a['name'])} {a['sample_rate']} Hz (played at {a['wav_rate']} Hz)")
    streams += [f"{html_text(c['name'])} {c['total']} frames ({len(c['frames'])} shown)" for c in d["cameras"]]
    if d["robot"]:
        streams.append(f"{len(d['robot']['joints'])} joints")
    labels = "".join(f"<span>{html_text(k)}: {html_text(v)}</span>" for k, v in d["labels"].items())
    back = f'<a href="{html_text(back_href)}">&larr; dataset</a>\n' if back_href else ""
    return _PAGE.format(
        title=html_text(f"{d['episode_id']} - MicCheck episode"), style=STYLE, back=back,
        episode_id=html_text(d["episode_id"]), labels=labels, task=html_text(d["task"]),
        duration=f"{d['duration_s']:.3f}", success=html_text(d["success"]),
        streams="".join(f" &middot; {s}" for s in streams), data=script_json(d), script=SCRIPT,
        script_hash=script_hash(SCRIPT))
