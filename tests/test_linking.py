"""Linked views and doc links through the harness (issue 17, items 10 and 9).

What the page's script writes into its hidden field (app/_linking.py) is sent
here as the field's value, as the script sends it; what a real browser does
with the pointer is tests/test_browser_linking.py.
"""

from __future__ import annotations

import os
import urllib.error
import urllib.request

import pytest

from designer.app import _linking
from designer.app._linking import (
    DRAG_HOLD_S,
    LINKED_COLOR,
    Target,
    link_docs,
    parse_line,
    resolve,
)
from designer.app._markup import Html, Md
from designer.examples import default_design
from designer.model import LinkRef

from .waiting import wait_until


def _bus(page, line: str) -> None:
    page.client.set_gui_value(page.client.gui_by_label("linked views"), line, force=True)


def _linked(page, labels: bool = False) -> list[str]:
    """This page's linked-view marks (without the labels that name them, unless ``labels``)."""
    return sorted(n for n in page.client.scene_names("/design") if "/linked_" in n
                  and (labels or not n.endswith("_label")))


def _wait_linked(page, pred, what):
    return wait_until(lambda: pred(_linked(page)), 10, lambda: f"{what}: the page shows {_linked(page)}")


def _style(page) -> str:
    for el in page.client.gui_elements("html"):
        if (el.content or "").startswith("<style>"):
            return el.content
    return ""


# ------------------------------------------------------------------ parsing
def test_only_lines_of_the_scripts_form_are_read():
    assert parse_line("12 over link:L3 joint:J5") == ("over", (("link", "L3"), ("joint", "J5")))
    assert parse_line("13 out") == ("out", ())
    assert parse_line("14 click select:m2") == ("click", (("select", "m2"),))
    for bad in ("over link:L3", "12 hover link:L3", "12 over link:L3 " + "link:L1 " * 9, "12 over link:<b>",
                "12 over link:L3\n", "x" * 500, "12 over file:/etc/passwd", "12 over link:" + "L" * 65, 12):
        assert parse_line(bad) is None, bad


def test_tokens_resolve_to_the_designs_links_and_joints():
    d = default_design()  # the paper's Fig. 3(b) ring: m1..m4, L1..L8
    lay = d.layout
    by_label = {v: k for k, v in lay.link_labels.items()}
    assert resolve(d, [("link", "L3")]) == Target((by_label["L3"],), ())
    # An internal joint: its child link (the 1 of its AIM column); a connector: its two links.
    internal = next(lab for j, lab in lay.joint_labels.items() if j.kind == "internal")
    j = next(j for j, lab in lay.joint_labels.items() if lab == internal)
    assert resolve(d, [("joint", internal)]) == Target((LinkRef(j.module, 1),), (internal,))
    conn = next(lab for j, lab in lay.joint_labels.items() if j.kind == "connector")
    t = resolve(d, [("joint", conn)])
    assert t.joints == (conn,) and len(t.links) == 2
    # An axis (a chart bar) is its joint's; unknown names are left out.
    assert resolve(d, [("axis", f"{internal}_q2")]) == resolve(d, [("joint", internal)])
    assert not resolve(d, [("link", "L99"), ("joint", "J99"), ("axis", "J1_q9"), ("ui", "not-a-uuid")])


def test_doc_references_become_links_to_served_docs_only():
    out = link_docs(Md("see docs/physics.md, docs/nope.md, `docs/limits.md`, xdocs/metrics.md"))
    assert isinstance(out, Md)
    assert out.count("<a ") == 1
    assert '<a href="docs/physics.md" target="_blank" rel="noopener noreferrer"' in out
    assert "docs/nope.md," in out and "`docs/limits.md`" in out and "xdocs/metrics.md" in out
    assert link_docs(out) == out  # idempotent: a link's own text and href are not linked again
    assert link_docs(Html("a docs/timor.md b")).count('href="docs/timor.md"') == 1
    with pytest.raises(TypeError):
        link_docs("docs/physics.md")  # plain text is never markup


# ------------------------------------------------------------------ the page
def test_hover_highlights_in_this_pages_view_and_out_clears(harness):
    page, other = harness.page(), harness.page()
    d = harness.session.design
    frame_l3 = page.link_node(*next((r.module, d.type_of(r.module).links[r.index].name)
                                    for r, lab in d.layout.link_labels.items() if lab == "L3"))
    _bus(page, "1 over link:L3")
    _wait_linked(page, lambda n: n == [f"{frame_l3}/linked_highlight"], "hovering L3")
    node = page.client.scene_node(f"{frame_l3}/linked_highlight")
    assert tuple(node.props.get("color")) == LINKED_COLOR
    # Named by a label drawn over everything (the link may be hidden behind others).
    label = page.client.scene_node(f"{frame_l3}/linked_label")
    assert label.props.get("text", "").startswith("L3 (") and label.props.get("depth_test") is False
    harness.settle(other)
    assert _linked(other) == []  # the other page has its own view
    # A joint: a mark at its axis point(s) and along its axes, its child link tinted.
    _bus(page, "2 over joint:J1")
    _wait_linked(page, lambda n: any("/linked_joint" in x for x in n) and any(x.endswith("/linked_axes") for x in n)
                 and sum(x.endswith("/linked_highlight") for x in n) == 1, "hovering J1")
    _bus(page, "3 out")
    _wait_linked(page, lambda n: n == [], "the pointer leaving")
    assert _linked(page, labels=True) == []
    # Unknown names or a malformed line change nothing.
    _bus(page, "4 over link:L99")
    _bus(page, "<script>")
    _bus(page, "5 over link:L2")
    _wait_linked(page, lambda n: len(n) == 1, "hovering L2")


def test_a_click_pins_until_clicked_again_an_empty_click_or_an_edit(harness):
    page = harness.page()
    page._do(lambda: _bus(page, "1 click link:L5"), "clicking L5")
    assert len(_linked(page)) == 1
    assert "rgba(0,185,235" in _style(page)  # marked in the panel too
    _bus(page, "2 over joint:J2")
    _wait_linked(page, lambda n: any("/linked_joint" in x for x in n), "hovering J2")
    _bus(page, "3 out")  # back to the pinned link
    _wait_linked(page, lambda n: len(n) == 1 and n[0].endswith("/linked_highlight"), "back to the pin")
    page._do(lambda: _bus(page, "4 click link:L5"), "clicking L5 again")
    assert _linked(page) == []
    page._do(lambda: _bus(page, "5 click link:L5"), "clicking L5")
    page.click_view((5.0, 5.0, 5.0), (1.0, 1.0, 1.0))  # looking away from the design: empty space
    assert _linked(page) == []
    page._do(lambda: _bus(page, "6 click link:L5"), "clicking L5")
    page.click_port("m1", 2)
    page.attach("robmat", port=1)  # a structural edit: labels may name other links now
    assert _linked(page) == []


def test_a_graph_node_click_selects_its_module(harness):
    page = harness.page()
    page._do(lambda: _bus(page, "1 click select:m3 link:L5"), "clicking a graph node")
    assert "Selected module: **m3**" in page.selection_text()
    assert page.selection_nodes()  # the selection's own highlight, not a second one
    assert _linked(page) == []


def test_moving_a_slider_highlights_its_joint_a_moment(harness, monkeypatch):
    page, other = harness.page(), harness.page()
    monkeypatch.setattr(_linking, "DRAG_HOLD_S", 60.0)  # held through the moves below, however slow the machine
    page.move_slider("J3_q1", 15.0)
    names = _linked(page)
    assert any("/linked_joint" in n for n in names), names
    joint_frame = next(n for n in names if "/linked_joint" in n).rsplit("/", 1)[0]
    d = harness.session.design
    j = next(j for j, lab in d.layout.joint_labels.items() if lab == "J3")
    t = d.type_of(j.module)
    assert joint_frame == page.link_node(j.module, t.joints[j.index].parent)
    assert _linked(other) == []
    # The rest of the drag sends nothing more for it (one look-up and a timer per move).
    sent = sum(1 for m in page.client.messages if "/linked_" in str(m.get("name", "")))
    for v in (16.0, 17.0, 18.0):
        page.move_slider("J3_q1", v)
    assert sum(1 for m in page.client.messages if "/linked_" in str(m.get("name", ""))) == sent
    monkeypatch.setattr(_linking, "DRAG_HOLD_S", DRAG_HOLD_S)
    page.move_slider("J3_q1", 19.0)
    wait_until(lambda: _linked(page) == [], DRAG_HOLD_S + 10, "the drag's highlight to end")


def test_hovering_a_sliders_label_highlights_its_joint(harness):
    page = harness.page()
    slider = page.client.gui_by_label("J3_q2", type="slider")
    _bus(page, f"1 over ui:{slider.uuid}")
    _wait_linked(page, lambda n: any("/linked_joint" in x for x in n), "hovering J3_q2's slider")
    _bus(page, "2 over ui:00000000-0000-4000-8000-000000000000")  # not one of its sliders
    _wait_linked(page, lambda n: n == [], "an unknown element")


def test_the_selected_module_is_marked_in_the_panel(harness):
    page = harness.page()
    assert _style(page) == ""
    page.click_module("m2")
    d = harness.session.design
    css = _style(page)
    mine = [lab for r, lab in d.layout.link_labels.items() if r.module == "m2"]
    for lab in mine:  # its AIM rows, its graph nodes, the collision lines naming its links
        assert f'[data-link="{lab}"]' in css and f'[data-links~="{lab}"]' in css
    others = [lab for r, lab in d.layout.link_labels.items() if r.module != "m2"]
    assert not any(f'"{lab}"' in css for lab in others)
    for axis in d.layout.axis_names[d.layout.axis_slices["m2"]]:  # its sliders' labels and chart bars
        slider = page.client.gui_by_label(axis, type="slider")
        assert f'label[for="{slider.uuid}"]' in css and f'[data-axis="{axis}"]' in css
    page.press("Clear selection")
    assert _style(page) == ""


def test_the_views_carry_what_the_pointer_finds(harness):
    page = harness.page()
    svg = page.graph_svg()
    d = harness.session.design
    for r, lab in d.layout.link_labels.items():
        assert f'<g data-link="{lab}" data-select="{r.module}"' in svg
    for lab in d.layout.joint_labels.values():
        assert f'<g data-joint="{lab}">' in svg
    md = page._aim_md()
    assert '<span data-link="L1">**L1**</span>' in md and '<span data-joint="J1">J1</span>' in md
    aim = page.aim()  # still read as the paper's matrix
    assert aim.link_labels[0] == "L1" and aim.joint_labels[0] == "J1"
    from designer.app._views import collisions_markdown, load_chart_svg
    from designer.physics import Contact, statics_summary

    by_label = {v: k for k, v in d.layout.link_labels.items()}
    line = collisions_markdown(d, [Contact(by_label["L2"], by_label["L7"], 0.003)])
    assert '<span data-links="L2 L7">' in line
    chart = load_chart_svg(statics_summary(d))
    assert all(f'<g data-axis="{a}">' in chart for a in d.layout.axis_names)


# ------------------------------------------------------------------ docs
def _get(url: str, headers: dict | None = None):
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}), timeout=10) as r:
            return r.status, r.headers.get("Content-Type"), r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers.get("Content-Type"), e.read()


def test_the_designer_serves_its_docs_and_nothing_else(harness, tmp_path, monkeypatch):
    base = harness.url.rstrip("/")
    status, ctype, body = _get(f"{base}/docs/physics.md")
    assert status == 200 and ctype == "text/plain; charset=utf-8"
    assert body == (_linking.DOCS_DIR / "physics.md").read_bytes()
    for bad in ("/docs/../pyproject.toml", "/docs/%2e%2e/pyproject.toml", "/docs/..%2fpyproject.toml",
                "/docs/screenshot.png", "/docs/screenshots/", "/docs/", "/docs/PHYSICS.md", "/docs//etc/passwd"):
        assert _get(base + bad)[0] == 404, bad
    # Only regular files directly in the docs folder: a link there, a folder or a FIFO is not served.
    (tmp_path / "real.md").write_text("a doc\n")
    secret = tmp_path / "secret.txt"
    secret.write_text("not a doc\n")
    os.symlink(secret, tmp_path / "link.md")
    (tmp_path / "folder.md").mkdir()
    os.mkfifo(tmp_path / "fifo.md")
    monkeypatch.setattr(_linking, "DOCS_DIR", tmp_path)
    assert _get(f"{base}/docs/real.md")[2] == b"a doc\n"
    for name in ("link.md", "folder.md", "fifo.md"):
        assert _get(f"{base}/docs/{name}")[0] == 404, name


def test_the_docs_need_the_pages_access_token(tmp_path):
    from designer.app._guard import AccessPolicy
    from designer.testing import DesignerHarness

    with DesignerHarness(timeout=30.0, access=AccessPolicy(token="a-long-test-token")) as h:
        base = h.url.split("?")[0].rstrip("/")
        assert _get(f"{base}/docs/physics.md")[0] == 403
        assert _get(f"{base}/docs/physics.md", {"Authorization": "Bearer wrong-token-here"})[0] == 403
        assert _get(f"{base}/docs/physics.md", {"Authorization": "Bearer a-long-test-token"})[0] == 200


def test_doc_references_on_the_page_are_links(harness):
    page = harness.page()
    metrics = next(md for md in page.client.markdown_contents() if md.startswith("| Metric"))
    assert '<a href="docs/metrics.md" target="_blank"' in metrics
    assert '<a href="docs/design-model.md"' in page._aim_md()
    page.choose("Example", next(lab for n, lab in harness.app.example_labels().items() if n == "improv_arm"))
    desc = wait_until(lambda: next((md for md in page.client.markdown_contents() if "improv" in md.lower()
                                    and "docs/timor.md" in md), None), 10, "the example's description")
    assert '<a href="docs/timor.md"' in desc
    panel = harness.app.panel(page.client_id())
    with harness.session.lock:
        panel.message("at most 32 wait per page, see docs/limits.md")
    wait_until(lambda: "docs/limits.md" in page.status(), 10, "the status line")
    status = next(el.content for el in page.client.gui_elements("html") if "designer-status" in (el.content or ""))
    assert '<a href="docs/limits.md"' in status


def test_the_bridge_uses_what_viser_1_1_1_offers():
    """The page's script needs viser's client to run a RunJavascriptMessage and
    to expose its sendMessage on window.__viserMutable (pinned viser: an upgrade
    that drops either fails here, and tests/test_browser_linking.py in a browser)."""
    from pathlib import Path

    import viser
    from viser._messages import RunJavascriptMessage

    assert viser.__version__ == "1.1.1"
    assert RunJavascriptMessage(source="x").source == "x"
    src = Path(viser.__file__).parent / "client" / "src"
    if not src.is_dir():
        pytest.skip("viser's client sources are not installed")
    assert "new Function(message.source)()" in (src / "MessageHandler.tsx").read_text()
    assert "w.__viserMutable = mutable.current" in (src / "App.tsx").read_text()
    assert "viewerMutable.sendMessage = (message) =>" in (src / "WebsocketInterface.tsx").read_text()
    assert "<label htmlFor={props.uuid}>" in (src / "components" / "common.tsx").read_text()
    assert "id={uuid}" in (src / "components" / "Slider.tsx").read_text()
