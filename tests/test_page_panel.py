"""The panel as a product (issue 17, part B): words, feedback, files, the graph, getting started.

Checked through the harness (what the server sends a page); what a browser
shows (tab rows, overlapping labels) is in tests/test_browser_panel.py.
"""

from __future__ import annotations

import html
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from designer._resources import EXAMPLES_DIR
from designer.app._graph_svg import PANEL_WIDTH, graph_svg
from designer.app._markup import shown_text
from designer.app._views import METRICS, METRICS_HEAD
from designer.examples import fig4_chain, fig5_platforms
from designer.formats import load
from designer.model import Design
from designer.testing import DesignerHarness


def _build(n: int, shape: str) -> Design:
    """A binary tree (children by port 1 on ports 4 and 5) or a chain of n robmat modules."""
    d = Design().place("robmat")
    free = [(d.modules[0].id, 4)] + ([(d.modules[0].id, 5)] if shape == "tree" else [])
    while len(d.modules) < n:
        to = free.pop(0)
        d = d.attach("robmat", 1, to)
        m = d.modules[-1].id
        free += [(m, 4), (m, 5)] if shape == "tree" else [(m, 4)]
    return d


# ------------------------------------------------------------------ item 9: words
def test_metrics_have_readable_names_and_a_legend_and_the_harness_reads_the_same_keys():
    with DesignerHarness() as h:
        page = h.page()
        m = page.metrics()
        assert m["mobility_gruebler"] == 6 and m["rigid_loops"] == 1 and m["modules"] == 4
        md = page._md_starting(METRICS_HEAD)
        table = [l for l in md.splitlines() if l.startswith("|")]
        for raw in ("mobility_gruebler", "rigid_loops", "mobility_effective", "longest_chain", "joints_by_type"):
            assert not any(raw in l for l in table), f"the table shows the raw key {raw}"
        assert "Mobility, Gruebler (dof)" in md and "Longest chain (links)" in md
        legend = md.split("**What they mean**", 1)[1]
        for name, meaning in METRICS.values():
            if name in ("Robot hash", "Same robot as") or name in md.split("**What they mean**")[0]:
                assert meaning.split(" ")[0] in legend
        # Each name explains itself on hover: the row's name carries its meaning as a title.
        titled = dict(re.findall(r'\| <span title="([^"]*)">([^<]*)</span> \|', md))
        shown = {shown_text(name): html.unescape(t) for t, name in titled.items()}
        for key in ("mobility_gruebler", "rigid_loops", "dof", "links"):
            name, meaning = METRICS[key]
            assert shown.get(name) == meaning, (name, sorted(shown))


def test_the_aim_has_a_legend_and_its_non_zero_entries_stand_out():
    with DesignerHarness() as h:
        page = h.page()
        md = page._aim_md()
        assert "**How to read it**" in md and "port number" in md and "**-1**" in md and "spherical" in md
        # (row labels carry <span data-link> for the linked views: read as text)
        rows = [l for l in (re.sub(r"<[^>]*>", "", x) for x in md.splitlines()) if l.startswith("| **L")]
        cells = [c.strip() for r in rows for c in r.strip("|").split("|")[1:-1]]
        assert all(c == "0" or re.fullmatch(r"\*\*-?\d+\*\*", c) for c in cells), cells
        assert any(c != "0" for c in cells)
        aim = page.aim()  # the harness still reads the numbers
        assert aim.matrix.shape == (8, 8) and set(np.unique(aim.matrix)) >= {-1, 0, 1, 4}


def test_the_load_chart_says_what_it_shows_in_words():
    with DesignerHarness() as h:
        page = h.page()
        chart = next(el.content for el in page.client.gui_elements("html") if "load-chart" in (el.content or ""))
        assert "tau_max" not in chart and "Load ratio" not in chart
        assert "% of the servo&#x27;s limit" in chart or "% of the servo's limit" in chart


def test_slider_limits_and_values_are_rounded_to_the_step():
    with DesignerHarness(load(EXAMPLES_DIR / "improv_arm.json")) as h:
        page = h.page()
        sliders = [el for el in page.client.gui_elements("slider")]
        assert sliders
        for el in sliders:
            p = el.props
            assert p["precision"] <= 1, (p["label"], p["precision"], p["min"], p["max"])
            for v in (p["min"], p["max"]):
                assert abs(v * 2 - round(v * 2)) < 1e-9, (p["label"], v)
        lim = np.degrees(h.session.design.catalog[h.session.design.modules[1].type].axis_limits)
        assert any(abs(x - round(x * 2) / 2) > 1e-6 for x in lim.ravel())  # the design's limits are not round


def test_a_refused_attach_names_the_new_module_as_new_not_by_its_future_id():
    with DesignerHarness(fig5_platforms()) as h:
        page = h.page()
        page.click_port("m1", 2)
        why = page.attach("robmat", 2, 0, expect_refusal=True)
        assert "the new module's base" in why and "m10" not in why and "L16" not in why
        assert "p1.plate (L1)" in why


# ------------------------------------------------------------------ item 12: feedback
def test_notifications_close_themselves_and_do_not_pile_up():
    with DesignerHarness() as h:
        page = h.page()
        for _ in range(3):
            page.press("Attach", expect_refusal=True)  # nothing selected
        shown = page.client.notifications
        assert len([n for n in shown if n.title == "Refused"]) == 1
        assert all(n.auto_close_seconds for n in page.client.all_notifications)
        page.press("Reset pose")
        page.press("Reset pose")
        shown = page.client.notifications
        assert len(shown) <= 2 and len([n for n in shown if n.title == "Done"]) <= 1


def test_the_status_line_gives_way_when_the_design_changes():
    with DesignerHarness() as h:
        page = h.page()
        # a file from before surroundings (no floor: the shipped examples all have one now)
        old = json.loads((Path(__file__).resolve().parent.parent / "examples" / "fig4_two_chain.json").read_text())
        old.pop("environment", None)
        page.upload("old.json", json.dumps(old).encode())
        assert "stands on no floor" in page.status()
        page.set_floor("under the root module")
        assert "no floor" not in page.status()
        # a refusal stays said until the next change
        page.press("Attach", expect_refusal=True)
        assert "select a free port first" in page.status()
        page.set_floor("none")
        assert "select a free port" not in page.status() and page.status().startswith("Ready")


def test_the_status_line_has_no_title_of_its_own():
    with DesignerHarness() as h:
        page = h.page()
        assert not any("Modular Designer" in (el.content or "") for el in page.client.gui_elements())


# ------------------------------------------------------------------ item 8: actions look different
def test_primary_secondary_and_destructive_actions_have_their_own_colours():
    with DesignerHarness() as h:
        page = h.page()

        def color(label):
            return page.client.gui_by_label(label, type="button").props.get("color")

        assert color("Attach") in (None, "blue")
        assert color("Clear selection") == color("Reset pose") == color("Download URDF") == "gray"
        assert color("Remove selected module") == "red"
        assert color("New empty design") not in (None, "blue", "gray")
        # "New empty design" is not in the Build tab beside Remove
        build = page.client.gui_by_label("Attach", type="button").container_uuid
        assert page.client.gui_by_label("New empty design", type="button").container_uuid != build


# ------------------------------------------------------------------ item 15: files
def test_mjcf_downloads_beside_urdf():
    with DesignerHarness() as h:
        page = h.page()
        xml = page.download("Download MJCF").decode()
        root = ET.fromstring(xml)
        assert root.tag == "mujoco" and len(root.findall(".//joint")) >= 4


def test_examples_are_listed_by_title_and_open_by_name():
    with DesignerHarness() as h:
        page = h.page()
        offered = page.client.gui_by_label("Example").props["options"]
        assert not any(o.replace(" ", "_") in {p.stem for p in EXAMPLES_DIR.glob("*.json")} and "_" in o.replace(" ", "_")
                       and o == o.lower() and len(o.split()) > 1 and o.startswith("fig4") for o in offered)
        assert "IMPROV 6-axis arm (Timor module set)" in offered
        assert any(o.startswith("Paper Fig. 4: six-module chain") for o in offered)
        assert not any(re.fullmatch(r"[a-z0-9_]+", o) for o in offered)  # no file names
        page.open_example("improv_arm")
        assert len(h.session.design.modules) > 0 and "opened example improv_arm" in page.status()
        page.choose("Example", next(o for o in offered if o.startswith("Paper Fig. 4: six")))
        assert any("six-module chain" in m and "fig4_six_chain.json" in m for m in page.client.markdown_contents())


# ------------------------------------------------------------------ item 11: the graph
def _segments(svg: str):
    root = ET.fromstring(svg.split("</svg>", 1)[0] + "</svg>")
    ns = "{http://www.w3.org/2000/svg}"
    segs = []
    for el in root.iter(f"{ns}line"):
        segs.append((el.get("data-joint"), float(el.get("x1")), float(el.get("y1")), float(el.get("x2")),
                     float(el.get("y2"))))
    circles = [(float(c.get("cx")), float(c.get("cy"))) for c in root.iter(f"{ns}circle") if c.get("data-link")]
    return root, segs, circles


def _crossings(segs) -> list[tuple[str, str]]:
    def ccw(a, b, c):
        return (c[1] - a[1]) * (b[0] - a[0]) - (b[1] - a[1]) * (c[0] - a[0])

    out = []
    for i in range(len(segs)):
        for j in range(i + 1, len(segs)):
            a, b = segs[i], segs[j]
            if a[0] == b[0]:
                continue  # a connector's two strokes
            p1, p2, p3, p4 = a[1:3], a[3:5], b[1:3], b[3:5]
            d1, d2, d3, d4 = ccw(p3, p4, p1), ccw(p3, p4, p2), ccw(p1, p2, p3), ccw(p1, p2, p4)
            if d1 * d2 < -1e-6 and d3 * d4 < -1e-6:
                out.append((a[0], b[0]))
    return out


DESIGNS = {**{p.stem: (lambda p=p: load(p)) for p in sorted(EXAMPLES_DIR.glob("*.json"))},
           "chain16": lambda: _build(16, "chain"), "tree16": lambda: _build(16, "tree"),
           "tree7": lambda: _build(7, "tree"), "pairs8": lambda: fig4_chain(8)}


@pytest.mark.parametrize("name", sorted(DESIGNS))
def test_the_graph_uses_the_panels_width_and_its_edges_do_not_cross(name):
    d = DESIGNS[name]()
    svg = str(graph_svg(d))
    root, segs, circles = _segments(svg)
    assert root.get("width") == "100%"  # scales to the panel
    W, H = (float(x) for x in root.get("viewBox").split()[2:])
    assert W == PANEL_WIDTH
    xs = [c[0] for c in circles]
    if len(circles) > 4:
        assert max(xs) - min(xs) >= 0.6 * W, "the graph sits in a narrow column"
    assert H <= 1.6 * W or len(circles) > 24, f"{name}: {W:.0f} x {H:.0f}"
    import networkx as nx

    from designer.graph import kinematic_graph

    g = nx.Graph(kinematic_graph(d))
    if nx.check_planarity(g)[0]:
        assert _crossings(segs) == [], name
    # nodes keep their distance (no circle on another)
    for i in range(len(circles)):
        for j in range(i + 1, len(circles)):
            assert np.hypot(circles[i][0] - circles[j][0], circles[i][1] - circles[j][1]) >= 30


def test_choosing_a_module_beside_the_graph_selects_it():
    with DesignerHarness() as h:
        page = h.page()
        assert "m3" in page.client.gui_by_label("Select module").props["options"]
        page.choose("Select module", "m3")
        assert "Selected module: **m3**" in page.selection_text()
        assert h.app.panel(page.client_id()).sel.module == "m3"
        page.click_module("m2")
        page.choose("Select module", "m3")  # the same choice again selects again
        assert h.app.panel(page.client_id()).sel.module == "m3"


# ------------------------------------------------------------------ item 16: getting started
def test_the_page_has_a_getting_started_section_and_an_empty_design_says_what_to_do():
    with DesignerHarness() as h:
        page = h.page()
        folder = page.client.gui_by_label("Getting started")
        steps = [m for m in page.client.markdown_contents() if m.startswith("1. ")]
        assert folder and steps and 3 <= len(re.findall(r"^\d\. ", steps[0], re.M)) <= 5
        page.press("New empty design")
        assert "Place as new molecule" in page.status()
        assert "Place as new molecule" in page.selection_text()
        # later messages do not keep it, but the empty design's own line says it again
        page.press("Reset pose")
        page.choose("Module type", "robmat")
        page.press("Place as new molecule")
        assert "placed m1" in page.status()


def test_undo_and_redo_have_keyboard_shortcuts():
    with DesignerHarness() as h:
        page = h.page()
        cmds = {(c.get("label"), c.get("hotkey"), c.get("modifier")) for c in page.client.commands.values()}
        assert ("Undo", "Z", "cmd/ctrl") in cmds and ("Redo", "Z", "cmd/ctrl+shift") in cmds
        page.press("New empty design")
        assert not h.session.design.modules
        undo = next(u for u, c in page.client.commands.items() if c.get("label") == "Undo")
        page._do(lambda: page.client.trigger_command(undo), "the Undo shortcut")
        assert len(h.session.design.modules) == 4


def test_the_surroundings_status_points_at_the_floor_field_where_it_is():
    """(item 12) It said "Choose one above" of a field that sits below it."""
    with DesignerHarness() as h:
        page = h.page()
        page.set_floor("none")
        md = next(m for m in page.client.markdown_contents() if m.startswith("**No floor.**"))
        assert "below" in md and "above" not in md
        labels = [el.label for el in page.client.gui_elements() if el.label]
        status = next(i for i, el in enumerate(page.client.gui_elements()) if (el.content or "").startswith("**No floor"))
        floor = next(i for i, el in enumerate(page.client.gui_elements()) if el.label == "Floor")
        assert floor > status, labels
