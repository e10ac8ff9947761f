"""No markup from files or users reaches a page (issue 22, item 1).

viser renders raw HTML inside markdown, so text from a file (a task's title,
a module type's name, a link's type code), a file's name, or a refusal that
quotes what a file held would run in every connected page. Each test here
opens a file with payloads in its text fields while a second page watches,
then renders every markdown element both pages hold with an independent
CommonMark renderer (markdown-it-py, HTML enabled as in viser's client) and
checks: no element or attribute of the payload's, no link made from it, and
(where the page shows the text) the payload's characters shown literally.
"""

from __future__ import annotations

import ast
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest
from markdown_it import MarkdownIt

from designer.app._markup import Html, Md, cell, esc, html_esc, shown_text
from designer.core import builtin_catalog
from designer.testing import DesignerHarness

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
MARK = "PAYLOAD"
PAYLOAD = (f'{MARK} <iframe srcdoc="<script>parent.alert(1)</script>"></iframe><img src=x onerror=alert(2)>'
           '[click](javascript:alert(3)) ![i](http://e.example/i.png) http://e.example www.e.example a@e.example '
           '**bold** `code` | cell | <b>b</b> &amp; \\ end')

_MD = MarkdownIt("commonmark", {"html": True}).enable(["table", "strikethrough"])
# What our own markdown renders to (viser's Mantine components for these).
_OUR_TAGS = {"p", "strong", "em", "code", "pre", "table", "thead", "tbody", "tr", "th", "td", "ul", "ol", "li",
             "br", "hr", "h1", "h2", "h3", "h4", "blockquote", "del", "s"}
_SVG_TAGS = {"svg", "defs", "marker", "path", "line", "text", "circle", "rect", "div", "p", "i", "b", "span", "g",
             "title", "tspan", "polyline", "polygon"}
# remark-gfm's second autolink pass (mdast-util-gfm-autolink-literal) on the parsed text.
_GFM_LINKS = re.compile(r"(?i)(https?://|www(?=\.))[-.\w]+|(?<![-.\w+])[-.\w+]+@[-\w]+(?:\.[-\w]+)+")


def _ours(tag: str, attrs) -> bool:
    """Markup of the designer's own that carries attributes (app/_linking.py):
    the linked views' labels (``<span data-link="L3">``) and doc links."""
    a = dict(attrs)
    if tag == "span" and set(a) == {"title"}:  # a metric's name, its meaning on hover (our words, not a file's)
        from designer.app._views import METRICS

        return a["title"] in {meaning for _, meaning in METRICS.values()}
    if tag == "span" and a and set(a) <= {"data-link", "data-joint", "data-links"}:
        return all(re.fullmatch(r"(?:[LJ]\d+(?: [LJ]\d+)*)?", v or "") for v in a.values())
    if tag == "a":
        return bool(re.fullmatch(r"docs/[a-z0-9][a-z0-9_-]*\.md", a.get("href") or "")) and \
            a.get("target") == "_blank" and a.get("class") == "doc-link"
    return False


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, list[tuple[str, str | None]]]] = []
        self.text: list[str] = []
        self.linkable: list[str] = []  # text outside code spans (remark-gfm links none inside)
        self._in_code = 0

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, attrs))
        self._in_code += tag == "code"

    def handle_endtag(self, tag):
        self._in_code -= tag == "code"

    def handle_data(self, data):
        self.text.append(data)
        if not self._in_code:
            self.linkable.append(data)


def _parse(html: str) -> _Tags:
    p = _Tags()
    p.feed(html)
    p.close()
    return p


def assert_no_markup(markdown: str, where: str) -> str:
    """Render ``markdown`` as viser's client would; fail on any element,
    attribute or link it did not mean; return the text a reader sees."""
    p = _parse(_MD.render(markdown))
    for tag, attrs in p.tags:
        if _ours(tag, attrs):
            continue
        assert tag in _OUR_TAGS, f"{where}: the page renders a <{tag}> element from {markdown!r}"
        assert not attrs, f"{where}: <{tag} {attrs}> from {markdown!r}"
    text = "".join(p.text)
    m = _GFM_LINKS.search(" ".join(p.linkable))
    assert m is None, f"{where}: remark-gfm would make a link of {m.group(0)!r} in {markdown!r}"
    return text


def assert_no_html_markup(html: str, where: str) -> None:
    p = _parse(html)
    for tag, attrs in p.tags:
        if _ours(tag, attrs) or tag == "style":  # the linked views' marks: CSS of labels and ids (app/_linking.py)
            continue
        assert tag in _SVG_TAGS, f"{where}: the page's HTML holds a <{tag}> element"
        for k, v in attrs:
            assert not k.startswith("on") and MARK not in k, f"{where}: attribute {k}={v!r} on <{tag}>"
            assert "javascript:" not in (v or ""), f"{where}: attribute {k}={v!r} on <{tag}>"


def check_pages(pages, *, shown: bool = True) -> None:
    """Every markdown and HTML element of every page is free of the payload's
    markup; with ``shown``, some page shows the payload's mark as text."""
    seen = False
    for k, page in enumerate(pages):
        for el in page.client.gui_elements():
            if el.kind == "markdown":
                text = assert_no_markup(el.content or "", f"page {k} markdown {el.content[:40]!r}")
                seen = seen or MARK in text
            elif el.kind == "html":
                assert_no_html_markup(el.content or "", f"page {k} html")
                seen = seen or MARK in "".join(_parse(el.content or "").text)
    if shown:
        assert seen, "no page shows the payload's text at all (was it dropped instead of escaped?)"


# -------------------------------------------------------------- the escaping
@pytest.mark.parametrize("value", [PAYLOAD, "- a list?", "1. ordered", "# heading", "a\n\n# two lines", "x|y",
                                   "fig3b_ring", "  indented code?", "=", "<", "&lt;", "\\*", "WWW.E.EXAMPLE"])
def test_escaped_text_renders_as_exactly_its_characters(value):
    one_line = " ".join(value.splitlines()).strip()
    for where, md in (("paragraph", esc(value)), ("after ours", Md("**x**: ") + value)):
        text = assert_no_markup(md, where)
        assert text.strip().replace("\u200b", "").removeprefix("x: ") == one_line
        assert shown_text(md).removeprefix("**x**: ") == one_line
    table = Md(f"| a | b |\n|---|---|\n| {cell(value)} | 2 |")
    p = _parse(_MD.render(table))
    assert [t for t, _ in p.tags].count("td") == 2, f"{value!r} broke the table"
    assert html_esc(value) == value.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace(
        '"', "&quot;").replace("'", "&#x27;")


def test_markup_joins_escape_plain_text_and_keep_ours():
    assert Md("**a**") + "<b>" == "**a**&lt;b&gt;"
    assert "<b>" + Md("**a**") == "&lt;b&gt;**a**"
    assert Md(", ").join(["*x*", Md("**y**")]) == "\\*x\\*, **y**"
    assert Html("<svg>") + "<script>" == "<svg>&lt;script&gt;"
    assert isinstance(Md("a") + "b", Md) and isinstance(Html("a") + "b", Html)


def test_no_view_writes_markdown_or_html_except_through_the_markup_module():
    """The one place: any ``.content =`` or ``add_markdown`` / ``add_html`` call
    in the package outside designer/app/_markup.py is a way around it."""
    offenders = []
    for path in sorted((ROOT / "designer").rglob("*.py")):
        if path.name == "_markup.py" or "testing" in path.parts:
            continue
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(
                node, (ast.AugAssign, ast.AnnAssign)) else []
            for t in targets:
                if isinstance(t, ast.Attribute) and t.attr == "content":
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno} writes .content")
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in (
                    "add_markdown", "add_html") and not (isinstance(node.func.value, ast.Name)
                                                         and node.func.value.id == "_markup"):
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno} calls .{node.func.attr}")
    assert not offenders, "\n".join(offenders)


def test_every_view_function_escapes_what_it_quotes():
    from types import SimpleNamespace

    from designer.app._explore_tab import progress_markdown, results_markdown
    from designer.app._views import (
        collisions_markdown,
        load_chart_svg,
        metrics_markdown,
        physics_markdown,
        worst_case_markdown,
    )
    from designer.examples import default_design

    d = default_design()
    contact = SimpleNamespace(describe=lambda design: PAYLOAD)
    summary = {"load_ratio": {PAYLOAD: 0.5}, "worst_axis": PAYLOAD, "max_load_ratio": 0.5,
               "gravity_torques": {PAYLOAD: 0.1}, "mass_kg": 1.0}
    views = {
        "metrics": metrics_markdown({"same_robot_as": PAYLOAD, "types": {PAYLOAD: 2}, "ids": [PAYLOAD]}),
        "physics": physics_markdown(d, summary, 0),
        "physics error": physics_markdown(d, None, 0, PAYLOAD),
        "collisions": collisions_markdown(d, [contact], (PAYLOAD,)),
        "worst case": worst_case_markdown(d, {"max_load_ratio": 0.5, "axis": PAYLOAD, "torque_nm": 1.0,
                                              "n_evaluated": 3, "pose": {PAYLOAD: 0.1}}, None, d),
        "worst case error": worst_case_markdown(d, None, PAYLOAD, d),
    }
    task = SimpleNamespace(title=PAYLOAD, notes=PAYLOAD, targets=())
    st = SimpleNamespace(task=task, source=PAYLOAD, running=False, phase="", message=PAYLOAD, error=True,
                         results=[{"modules": 2, "types": {PAYLOAD: 2}, "hash": PAYLOAD,
                                   "score": {"reached": 0, "min_manipulability": None, "torque_margin": None}}],
                         output=PAYLOAD)
    explorer = SimpleNamespace(result_metrics=lambda rec: {"dof": PAYLOAD})
    views["explore progress"] = progress_markdown(st)
    views["explore results"] = results_markdown(explorer, st)
    for where, md in views.items():
        assert isinstance(md, Md), where
        assert MARK in assert_no_markup(md, where), f"{where} dropped the text"
    chart = load_chart_svg(summary)
    assert isinstance(chart, Html)
    assert_no_html_markup(chart, "load chart")
    assert MARK in "".join(_parse(chart).text)


# ------------------------------------------------------------ through pages
@pytest.fixture
def two_pages():
    with DesignerHarness(timeout=30.0) as h:
        yield h, h.page(), h.page()


def _doc(name: str) -> dict:
    return json.loads((EXAMPLES / name).read_text())


def test_a_task_file_cannot_put_markup_in_any_page(two_pages):
    h, a, b = two_pages
    task = json.loads((EXAMPLES / "tasks" / "reach_three.json").read_text())
    task.update(title=PAYLOAD, notes=PAYLOAD)
    a.upload_task("task.json", json.dumps(task).encode())
    h.settle(b)
    assert MARK in b.explore_status()  # the other page shows the title, as text
    check_pages([a, b])
    # a refusal that quotes the file: a bad format value, a bad target name
    for bad in (dict(task, format=PAYLOAD), dict(task, targets=[{"name": PAYLOAD, "position": [0, 0, 0.2]}])):
        a.upload_task("bad.json", json.dumps(bad).encode(), expect_refusal=True)
        check_pages([a, b], shown=False)


def test_a_design_file_cannot_put_markup_in_any_page(two_pages):
    """Names from an embedded catalog (type, link, link type, joint, port
    connector, description) reach the AIM, the metrics, the selection, the
    sliders' folders and the graph; the file's name reaches the status."""
    h, a, b = two_pages
    rob = builtin_catalog()["robmat"].model_dump(mode="json")
    rob["name"] = PAYLOAD
    rob["description"] = PAYLOAD
    for link in rob["links"]:
        link["type"] = "P" + PAYLOAD
    doc = _doc("fig4_two_chain.json")
    doc.update(title=PAYLOAD, notes=PAYLOAD, catalog=[rob])
    for m in doc["modules"]:
        m["type"] = PAYLOAD
    a.upload(f"{PAYLOAD}.json", json.dumps(doc).encode())
    h.settle(b)
    a.click_module("m2")
    assert MARK in a.selection_text()
    check_pages([a, b])
    # the AIM's type column shows the file's link type as it was (and the harness reads it back)
    assert set(a.aim().link_types) == {"P" + PAYLOAD}


@pytest.mark.parametrize("field", ["format", "module id", "obstacle name", "aim link type", "file name"])
def test_a_refusal_that_quotes_a_file_cannot_put_markup_in_any_page(two_pages, field):
    h, a, b = two_pages
    name, doc = "bad.json", _doc("fig4_two_chain.json")
    if field == "format":
        doc["format"] = PAYLOAD
    elif field == "module id":
        doc["modules"][0]["id"] = PAYLOAD
    elif field == "obstacle name":
        doc["environment"] = {"floor": None, "obstacles": [{"name": PAYLOAD, "shape": {"type": "sphere", "radius": 0.1},
                                                            "T_world": [[1, 0, 0, 1], [0, 1, 0, 0], [0, 0, 1, 0],
                                                                        [0, 0, 0, 1]]}]}
    elif field == "aim link type":
        doc = _doc("fig3b_bare_aim.json")
        doc["links"][0]["type"] = PAYLOAD
    else:
        name, doc = f"{PAYLOAD}.json", {"format": "modular-designer/design"}
    message = a.upload(name, json.dumps(doc).encode(), expect_refusal=True)
    assert message  # refused, with a reason
    h.settle(b)
    check_pages([a, b], shown=field in ("format", "file name"))


@pytest.mark.parametrize("value", ["/tmp/a b/autosave.json", "C:\\x\\`y`", "``", "<img src=x onerror=1>"])
def test_inline_code_shows_a_path_literally(value):
    from designer.app._markup import code

    p = _parse(_MD.render(code(value)))
    assert [t for t, _ in p.tags] == ["p", "code"] and "".join(p.text).strip() == value.strip()
