"""Markdown and HTML for the page: the one place text from files or users is escaped.

viser renders raw HTML inside markdown (and ``add_html`` verbatim), so any
text that came from a file (a task's title, a module type's name, a port
label), from a user's typing, or from a message that quotes either would
run as markup in every connected page. Every view therefore writes its
markdown and HTML through this module:

- ``Md`` is markdown the designer wrote itself: literal text of ours, with
  every other value passed through ``esc`` (or ``cell`` in a table).
- ``Html`` is the same for HTML and SVG, with ``html_esc``.
- ``add_markdown`` / ``add_html`` / ``show`` are the only ways a view puts
  content on the page. A plain ``str`` given to them is treated as text, not
  markup: it is escaped whole. So a value that skipped ``esc`` shows its
  characters literally instead of running.

``tests/test_markup.py`` checks that no module of the page writes
``.content`` or calls ``add_markdown`` / ``add_html`` other than here, and
sends payloads through every text field of every file format.
"""

from __future__ import annotations

import html as _html
import re
from typing import Any

__all__ = ["Html", "Md", "add_html", "add_markdown", "cell", "code", "esc", "html_esc", "show", "shown_text"]


class Md(str):
    """Markdown the designer wrote (trusted). Joining or adding a plain
    ``str`` escapes it; only another ``Md`` goes in as markup."""

    __slots__ = ()

    def __add__(self, other: object) -> "Md":
        return Md(str.__add__(self, _md(other)))

    def __radd__(self, other: object) -> "Md":
        return Md(str.__add__(_md(other), self))

    def join(self, parts) -> "Md":  # type: ignore[override]
        return Md(str.join(self, (_md(p) for p in parts)))


class Html(str):
    """HTML or SVG the designer wrote (trusted); see ``Md``."""

    __slots__ = ()

    def __add__(self, other: object) -> "Html":
        return Html(str.__add__(self, other if isinstance(other, Html) else html_esc(other)))

    def __radd__(self, other: object) -> "Html":
        return Html(str.__add__(other if isinstance(other, Html) else html_esc(other), self))

    def join(self, parts) -> "Html":  # type: ignore[override]
        return Html(str.join(self, (p if isinstance(p, Html) else html_esc(p) for p in parts)))


# Every character that starts markup inline (CommonMark and the GFM extensions
# viser's client enables): emphasis, code, links and images, tables,
# strikethrough, escapes, and the colon and at-sign of autolinked URLs and
# e-mail addresses. '<', '>' and '&' become entities (raw HTML, autolinks,
# entity references).
_BACKSLASHED = frozenset("\\`*_[]|~!#{}:@")
_ENTITIES = {"<": "&lt;", ">": "&gt;", "&": "&amp;", '"': "&quot;"}
_LIST_START = re.compile(r"^([-+=])")
_ORDERED_START = re.compile(r"^(\d+)([.)])")
# remark-gfm also links URLs and e-mail addresses found in the parsed text
# (after escapes are undone): a zero-width space keeps "http://", "www." and
# "a@b.c" from matching, invisibly.
ZWSP = "\u200b"
_AUTOLINK = re.compile(r"(?i)(\\:)(?=//)|(www)(?=\.)|(?=\\@)")


def esc(value: Any) -> Md:
    """``value`` as text inside markdown: shown character for character,
    never as markup, on one line (line breaks become spaces, so a value
    cannot start a heading, list or table of its own; leading spaces are
    dropped, so it cannot start a code block)."""
    if isinstance(value, Md):
        return value
    s = " ".join(str(value).splitlines())
    out = []
    for k, ch in enumerate(s):
        if ch in _ENTITIES:
            out.append(_ENTITIES[ch])
        elif ch == "_" and 0 < k < len(s) - 1 and s[k - 1].isalnum() and s[k + 1].isalnum():
            out.append(ch)  # inside a word ("J1_q2", "fig3b_ring") '_' starts no emphasis in CommonMark
        elif ch in _BACKSLASHED:
            out.append("\\" + ch)
        else:
            out.append(ch)
    s = "".join(out)
    s = _AUTOLINK.sub(lambda m: (m.group(1) or m.group(2) or "") + ZWSP, s).lstrip()
    # What would start a block at the beginning of a line: a list, a setext
    # underline, an ordered list ("1." / "1)").
    s = _LIST_START.sub(r"\\\1", s)
    s = _ORDERED_START.sub(r"\1\\\2", s)
    return Md(s)


def code(value: Any) -> Md:
    """``value`` as inline code (a path, a command): literal inside, in a fence
    of more backticks than any run of them in ``value``."""
    s = " ".join(str(value).splitlines())
    fence = "`" * (max((len(r) for r in re.findall(r"`+", s)), default=0) + 1)
    pad = " " if s.startswith("`") or s.endswith("`") else ""
    return Md(f"{fence}{pad}{s}{pad}{fence}")


def cell(value: Any) -> Md:
    """``value`` inside a markdown table cell (``esc`` already escapes '|')."""
    return esc(value)


def html_esc(value: Any) -> Html:
    """``value`` as text inside HTML or SVG (element text or a quoted attribute)."""
    if isinstance(value, Html):
        return value
    return Html(_html.escape(str(value), quote=True))


def _md(value: object) -> str:
    return value if isinstance(value, Md) else esc(value)


def _content(handle, value: object) -> str:
    """The plain ``str`` to send (msgpack encodes no subclass of ``str``)."""
    if _is_html(handle):
        return str.__str__(value if isinstance(value, Html) else html_esc(value))
    return str.__str__(_md(value))


def _is_html(handle) -> bool:
    # viser's handle classes: GuiHtmlHandle / GuiMarkdownHandle.
    return type(handle).__name__ == "GuiHtmlHandle"


def show(handle, value: object) -> bool:
    """Put ``value`` on the page in ``handle`` (markdown or HTML), escaped
    unless it is trusted markup; nothing is sent when it is already shown.
    Returns whether it changed."""
    content = _content(handle, value)
    if handle.content == content:
        return False
    handle.content = content
    return True


def add_markdown(gui, value: object = Md(""), **kwargs) -> Any:
    """``gui.add_markdown`` with ``value`` escaped unless it is ``Md``."""
    return gui.add_markdown(str.__str__(_md(value)), **kwargs)


def add_html(gui, value: object = Html(""), **kwargs) -> Any:
    """``gui.add_html`` with ``value`` escaped unless it is ``Html``."""
    return gui.add_html(str.__str__(value if isinstance(value, Html) else html_esc(value)), **kwargs)


_UNESCAPE = re.compile(r"\\([!-/:-@\[-`{-~])|&(lt|gt|amp|quot);|" + ZWSP)
_NAMED = {"lt": "<", "gt": ">", "amp": "&", "quot": '"'}


def shown_text(md: str) -> str:
    """The characters a reader sees of markdown written with ``esc``: escapes
    and the zero-width spaces undone (markup of ours, such as ``**``, stays).
    For test harnesses that read what the page says."""
    return _UNESCAPE.sub(lambda m: m.group(1) or _NAMED.get(m.group(2) or "", ""), md)
