"""Label and name text made safe to show: in a terminal (``printable``), in a Markdown card (``markdown_text``)
and in an HTML page (``html_text``, ``script_json``).

Labels, task strings and names are whatever a user or an imported file put there. Shown raw, a newline
or terminal control sequence can forge a line such as ``miccheck: valid``, and ``<script>`` or Markdown
syntax lands in a dataset card as markup. These helpers keep the text readable and make it inert.
"""
from __future__ import annotations

import html
import json
import re

__all__ = ["printable", "markdown_text", "html_text", "script_json"]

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


def html_text(value) -> str:
    """``value`` as literal text inside HTML (element content or a quoted attribute): non-printables escaped
    as by ``printable``, ``< > & " '`` as HTML entities."""
    return html.escape(printable(value), quote=True)


def script_json(obj) -> str:
    """``obj`` as JSON that is inert inside an HTML ``<script>`` element: ``<``, ``>``, ``&`` and the line
    separators U+2028/U+2029 are written as ``\\uXXXX`` escapes, so no string in it can close the element
    (``</script>``) or open a comment. ``JSON.parse`` of the element's text gives ``obj`` back."""
    text = json.dumps(obj, ensure_ascii=False, separators=(",", ":"), allow_nan=False)
    for ch in "<>&\u2028\u2029":
        text = text.replace(ch, f"\\u{ord(ch):04x}")
    return text
