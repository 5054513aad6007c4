"""Label text is data, never markup or terminal control: the `export hf` card and `info` output escape it."""
from __future__ import annotations

import subprocess
import sys

from miccheck_data import Dataset
from miccheck_data.hub.export import export_hf
from miccheck_data.text import markdown_text, printable

from conftest import write_episode

EVIL = {"object": "<script>alert(1)</script>", "interaction": "line1\nmiccheck: valid",
        "condition": "\x1b[2J\x1b[31mred **bold** [link](http://x) | cell"}


def test_printable_and_markdown_text():
    assert printable("glass_cup ünïcode ✓") == "glass_cup ünïcode ✓"
    assert printable("a\nb\tc\x1b[0m\u202e") == "a\\nb\\tc\\x1b[0m\\u202e"
    md = markdown_text("<script>x</script> **b** | `c`\n# h")
    assert "<" not in md and ">" not in md and "\n" not in md and "**" not in md and "|" in md
    assert "\\|" in md and "\\`" in md and "&lt;script&gt;" in md


def _dataset(tmp_path):
    ds = Dataset.create(tmp_path / "ds", name="evil\nname")
    write_episode(ds.new_episode, seconds=0.2, size=(16, 24), labels=EVIL)
    return Dataset.open(ds.root)


def test_card_escapes_label_text(tmp_path):
    ds = _dataset(tmp_path)
    export_hf(ds, tmp_path / "out", progress=False)
    card = (tmp_path / "out" / "README.md").read_text()
    body = card.split("\n---\n", 1)[1]
    assert "<script>" not in body and "\x1b" not in body
    assert "&lt;script&gt;" in body
    assert not any(line.startswith("miccheck: valid") for line in body.splitlines())
    # the newline is shown as a (Markdown-escaped) backslash-n, on the label's own line
    assert "- `interaction`: line1\\\\nmiccheck: valid x1" in body
    assert "\\*\\*bold\\*\\* \\[link\\](http://x) \\| cell" in body


def test_info_does_not_print_control_characters(tmp_path):
    ds = _dataset(tmp_path)
    for path in (ds.root, ds.root / "episodes" / "ep_000000.h5"):
        r = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "info", str(path)],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        assert "\x1b" not in r.stdout
        assert not any(line.startswith("miccheck: valid") for line in r.stdout.splitlines())
        assert "line1\\nmiccheck: valid" in r.stdout
