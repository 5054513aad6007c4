"""Label and name text made safe to show: in a terminal (``printable``) and in a Markdown card (``markdown_text``).

Labels, task strings and names are whatever a user or an imported file put there. Shown raw, a newline
or terminal control sequence can forge a line such as ``miccheck: valid``, and ``<script>`` or Markdown
syntax lands in a dataset card as markup. These helpers keep the text readable and make it inert.
"""
from __future__ import annotations

import html
import re

__all__ = ["printable", "markdown_text"]

# Markdown punctuation that acts inside a line (emphasis, code, links, tables, strikethrough). Line-start
# syntax (#, -, +, 1.) cannot occur: newlines are escaped, so the text never starts a line of the card.
_MD_SPECIAL = re.compile(r"([\\`*_\[\]|~])")


def printable(value) -> str:
    """``str(value)`` with every non-printable character (newline, tab, ESC, other control and format
    characters) written as its Python escape (``\\n``, ``\\x1b``, ``\\u202e``); printable text, accents
    included, is unchanged."""
    text = str(value)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def markdown_text(value) -> str:
    """``value`` as literal text inside a Markdown (and so HTML) document: non-printables escaped as by
    ``printable``, ``< > & "`` as HTML entities, Markdown punctuation backslash-escaped."""
    return _MD_SPECIAL.sub(r"\\\1", html.escape(printable(value), quote=True))
