"""``miccheck view EP|DS [--out page.html]``: write the page of an episode, or a dataset's page with a page
per episode beside it.

A dataset page lists every manifest entry: a thumbnail (the first camera's middle frame), the episode id
linking to ``<episode_id>.html`` in the same folder, labels, duration, success and validity (the problems
``validate.validate_dataset`` finds for that file, or "valid"). Problems of the manifest itself head the
page. Nothing is written outside the output page's folder, and only the pages named here are written.
"""
from __future__ import annotations

import os
from pathlib import Path

from ..dataset import Dataset
from ..errors import MicCheckError
from ..reader import EpisodeReader
from ..schema import PARTIAL_SUFFIX, check_episode_id
from ..text import html_text as h
from .episode_data import Budget, episode_thumbnail
from .episode_page import episode_page
from .episode_script import STYLE

__all__ = ["dataset_page", "write_view"]

_DATASET_STYLE = """
table.eps td{border-bottom:1px solid #ddd;padding:4px 8px}
table.eps img{height:72px;display:block;background:#000}
.valid{color:#171}
.invalid{color:#b11}
.problems{color:#b11;margin:8px 16px}
"""

_DATASET = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; img-src data:; style-src 'unsafe-inline'">
<title>{title}</title>
<style>{style}</style>
</head>
<body>
<header><h1>{name}</h1>
<div class="meta">{n} episodes &middot; {duration:.1f} s &middot; {n_valid} valid, {n_invalid} with problems</div>
</header>
{problems}
<table class="eps"><thead><tr><th></th><th>episode</th><th>labels</th><th>duration (s)</th><th>success</th>
<th>validity</th></tr></thead>
<tbody>
{rows}
</tbody></table>
</body>
</html>
"""


def _problem_list(problems) -> str:
    return "<br>".join(h(f"{p.field}: {p.problem}") for p in problems)


def dataset_page(ds: Dataset, problems_by_file: dict[str, list], thumbnails: dict[str, str | None],
                 linked: set[str]) -> str:
    """The dataset page as HTML text. ``problems_by_file``: resolved file path -> its error-level problems
    (key ``""``: the manifest's own); ``thumbnails``: episode id -> JPEG data URI; ``linked``: ids that have
    a page."""
    rows, n_valid = [], 0
    for e in ds.entries:
        eid = str(e.get("episode_id", ""))
        try:
            probs = problems_by_file.get(str(ds.episode_path(e).resolve()), [])
        except MicCheckError as exc:
            probs = [exc]
        n_valid += not probs
        thumb = thumbnails.get(eid)
        labels = ", ".join(f"{h(k)}={h(v)}" for k, v in sorted(e.get("labels", {}).items()))
        name = f'<a href="{h(eid)}.html">{h(eid)}</a>' if eid in linked else h(eid)
        validity = ('<span class="valid">valid</span>' if not probs else
                    f'<span class="invalid">{len(probs)} problem{"s" * (len(probs) > 1)}:<br>{_problem_list(probs)}</span>')
        img = f'<img alt="{h(eid)}" src="{h(thumb)}">' if thumb else ""
        rows.append(f"<tr><td>{img}</td>"
                    f"<td>{name}</td><td>{labels}</td><td>{float(e.get('duration_s', 0.0)):.3f}</td>"
                    f"<td>{h(e.get('success'))}</td><td>{validity}</td></tr>")
    top = problems_by_file.get("", [])
    return _DATASET.format(
        title=h(f"{ds.name} - MicCheck dataset"), style=STYLE + _DATASET_STYLE, name=h(ds.name), n=len(ds.entries),
        duration=sum(float(e.get("duration_s", 0.0)) for e in ds.entries), n_valid=n_valid,
        n_invalid=len(ds.entries) - n_valid, rows="\n".join(rows),
        problems=f'<div class="problems">dataset problems:<br>{_problem_list(top)}</div>' if top else "")


def _write(path: Path, text: str) -> Path:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path


def _view_dataset(root: Path, out: Path, budget: Budget) -> list[Path]:
    from ..validate import errors, validate_dataset

    ds = Dataset.open(root)
    by_file: dict[str, list] = {}
    for p in errors(validate_dataset(root, degraded=False)):
        key = "" if Path(p.file).name == "manifest.json" else str(Path(p.file).resolve())
        by_file.setdefault(key, []).append(p)
    out.parent.mkdir(parents=True, exist_ok=True)
    written, thumbs, linked = [], {}, set()
    for e in ds.entries:
        try:
            path = ds.episode_path(e)
            eid = check_episode_id(e.get("episode_id"), path=path)
            if by_file.get(str(path.resolve())):
                continue  # a damaged file gets its problems listed, not a page
            with EpisodeReader(path) as ep:
                thumbs[eid] = episode_thumbnail(ep)
                written.append(_write(out.parent / f"{eid}.html", episode_page(ep, back_href=out.name, budget=budget)))
                linked.add(eid)
        except MicCheckError as exc:
            by_file.setdefault(str(exc.path and Path(exc.path).resolve()), []).append(exc)
    written.insert(0, _write(out, dataset_page(ds, by_file, thumbs, linked)))
    return written


def write_view(path: str | Path, out: str | Path | None = None, *, budget: Budget = Budget()) -> list[Path]:
    """Write the page(s) for an episode file or a dataset folder; returns the files written, the main page
    first. ``out`` defaults to ``<file stem>.html`` (episode) or ``<folder name>-view/index.html`` (dataset)
    in the current directory; a dataset's episode pages go beside ``out`` as ``<episode_id>.html``."""
    path = Path(path)
    if not path.exists():
        raise MicCheckError(path, None, "no such file or folder")
    if path.is_dir():
        if not Dataset.is_dataset(path):
            raise MicCheckError(path, "manifest.json", "not a MicCheck dataset (no manifest.json)")
        return _view_dataset(path, Path(out) if out else Path(f"{path.resolve().name}-view") / "index.html", budget)
    out = Path(out) if out else Path(path.name.removesuffix(PARTIAL_SUFFIX)).with_suffix(".html")
    with EpisodeReader(path, allow_partial=path.name.endswith(PARTIAL_SUFFIX)) as ep:
        text = episode_page(ep, budget=budget)
    out.parent.mkdir(parents=True, exist_ok=True)
    return [_write(out, text)]
