"""Linked views and doc links in a real browser (issue 17, items 10 and 9).

Debian's chromium driven by playwright (skipped without /usr/bin/chromium or
the playwright package; never ``playwright install``). The pointer moves over
the panel's own elements, as a user's does: a graph node, a graph edge, an AIM
row and column, a slider's label, a chart bar, a collision line; the page's
script (app/_linking.py) tells the server, and what is checked is what the
browser then holds: the cyan highlight under the right link's frame in its
scene tree, gone when the pointer leaves; the other way, a module
selected in the 3-D view marks its AIM rows, graph nodes and sliders' labels
in the panel (computed styles); doc references are links that open the doc.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest

from designer.testing._browser import CHROMIUM, CHROMIUM_ARGS, light_page_url

if not os.path.exists(CHROMIUM):
    pytest.skip(f"no chromium at {CHROMIUM}", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright pip package is not installed")

from designer.testing import DesignerHarness  # noqa: E402

SLOW = 90_000  # ms: on 2 shared cores the page compiles shaders for several seconds

# The scene tree's own store (nodeRefFromName keeps refs of removed nodes).
JS_LINKED = """() => Object.entries(window.__viserSceneTree.getState())
    .filter(([n, v]) => v && n.includes('/linked_') && !n.endsWith('_label')).map(([n, v]) => n).sort()"""


@pytest.fixture
def opened():
    made = []

    def start(width=1600, height=1000):
        h = DesignerHarness(timeout=30.0)
        user_data = tempfile.mkdtemp(prefix="designer-chromium-")
        pw = sync_api.sync_playwright().start()
        ctx = pw.chromium.launch_persistent_context(user_data, executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                                    headless=True, viewport={"width": width, "height": height})
        ctx.set_default_timeout(SLOW)
        made.append((h, pw, ctx, user_data))
        page = ctx.new_page()
        page.goto(light_page_url(h.url))
        page.wait_for_function("() => window.__viserMutable && window.__viserMutable.nodeRefFromName['/design']",
                               timeout=SLOW)
        page.get_by_role("button", name="Attach").wait_for(state="visible", timeout=SLOW)
        return h, page

    yield start
    for h, pw, ctx, user_data in made:
        ctx.close()
        pw.stop()
        h.close()
        shutil.rmtree(user_data, ignore_errors=True)


def _frame_of(h, label: str) -> str:
    d = h.session.design
    ref = next(r for r, lab in d.layout.link_labels.items() if lab == label)
    return h.app.scene.link_frame(ref.module, d.type_of(ref.module).links[ref.index].name)


def _wait_linked(page, expect, what: str):
    """Wait until the browser's scene holds exactly the linked-view nodes ``expect(names)`` accepts."""
    try:
        page.wait_for_function(f"() => {{ const n = ({JS_LINKED})(); return ({expect})(n); }}", timeout=SLOW)
    except Exception as e:  # noqa: BLE001 - say what the page held
        raise AssertionError(f"{what}: the browser's scene holds {page.evaluate(JS_LINKED)}") from e


def _away(page) -> None:
    page.mouse.move(200, 500)  # over the 3-D view: no panel element


def test_pointing_at_the_graph_aim_sliders_and_chart_highlights_in_3d(opened):
    h, page = opened()
    page.get_by_role("tab", name="Analysis").click()
    page.get_by_role("tab", name="Graph").click()
    l3 = _frame_of(h, "L3")
    page.locator('svg.kinematic-graph g[data-link="L3"]').hover()
    _wait_linked(page, f"n => n.length === 1 && n[0] === {l3!r} + '/linked_highlight'", "hovering graph node L3")
    _away(page)
    _wait_linked(page, "n => n.length === 0", "leaving the graph")
    # An edge (a joint): marks at its axes.
    page.locator('svg.kinematic-graph g[data-joint="J1"] .joint-hit').first.hover(force=True)
    _wait_linked(page, "n => n.some(x => x.includes('/linked_joint')) && n.some(x => x.endsWith('/linked_axes'))",
                 "hovering graph edge J1")
    _away(page)
    _wait_linked(page, "n => n.length === 0", "leaving the edge")
    # The AIM: a row (its link), a column head (its joint); a click keeps it.
    page.get_by_role("tab", name="AIM").click()
    row = page.locator('td span[data-link="L5"]')
    row.hover()
    l5 = _frame_of(h, "L5")
    _wait_linked(page, f"n => n.length === 1 && n[0] === {l5!r} + '/linked_highlight'", "hovering AIM row L5")
    page.locator('th span[data-joint="J2"]').hover()
    _wait_linked(page, "n => n.some(x => x.includes('/linked_joint'))", "hovering AIM column J2")
    row.click()
    _away(page)
    _wait_linked(page, f"n => n.length === 1 && n[0] === {l5!r} + '/linked_highlight'", "the pinned row L5")
    # Marked in the panel too (cyan), until clicked again.
    bg = page.evaluate("() => getComputedStyle(document.querySelector('td span[data-link=\"L5\"]').closest('td'))"
                       ".backgroundColor")
    assert bg.replace(" ", "").startswith("rgba(0,185,235"), bg
    row.click()
    _away(page)
    _wait_linked(page, "n => n.length === 0", "unpinning L5")
    # A slider's label: its joint.
    page.get_by_role("tab", name="Joints").click()
    page.get_by_text("J3_q1", exact=True).first.hover()
    _wait_linked(page, "n => n.some(x => x.includes('/linked_joint'))", "hovering slider J3_q1")
    _away(page)
    _wait_linked(page, "n => n.length === 0", "leaving the slider")
    # A chart bar: its axis's joint.
    page.get_by_role("tab", name="Analysis").click()
    page.get_by_role("tab", name="Physics").click()
    bar = page.locator("svg.load-chart g[data-axis] rect.bar-hit").first
    bar.hover(force=True)
    _wait_linked(page, "n => n.some(x => x.includes('/linked_joint'))", "hovering a chart bar")
    _away(page)
    _wait_linked(page, "n => n.length === 0", "leaving the chart")


def test_a_collision_line_and_the_selection_the_other_way(opened):
    from designer.app._views import collisions_markdown
    from designer.physics import Contact

    h, page = opened()
    d = h.session.design
    by_label = {v: k for k, v in d.layout.link_labels.items()}
    panel = next(iter(h.app._panels.values()))
    with h.session.lock:  # a collision line as the page shows one (a pose of the ring that interpenetrates)
        panel.show_collisions(collisions_markdown(d, [Contact(by_label["L2"], by_label["L7"], 0.004)]))
        h.app._flush()
    page.get_by_role("tab", name="Joints").click()
    page.locator('span[data-links="L2 L7"]').hover()
    l2, l7 = _frame_of(h, "L2"), _frame_of(h, "L7")
    _wait_linked(page, f"n => n.length === 2 && n.includes({l2!r} + '/linked_highlight') && "
                       f"n.includes({l7!r} + '/linked_highlight')", "hovering the collision line")
    _away(page)
    _wait_linked(page, "n => n.length === 0", "leaving the line")
    # Select m2 in the 3-D view (as a click on it does): its rows, nodes, sliders and lines are marked amber.
    with h.session.lock:
        panel.on_module_click("m2")
        h.app._flush()
    mine = [lab for r, lab in d.layout.link_labels.items() if r.module == "m2"]
    page.get_by_role("tab", name="Analysis").click()
    page.get_by_role("tab", name="AIM").click()
    js = """(lab) => { const s = document.querySelector(`td span[data-link="${lab}"]`);
                       return s && getComputedStyle(s.closest('td')).backgroundColor; }"""
    page.wait_for_function(f"() => ({js})({mine[0]!r}).replace(/ /g, '').startsWith('rgba(255,190,0')", timeout=SLOW)
    other = next(lab for r, lab in d.layout.link_labels.items() if r.module != "m2")
    assert not page.evaluate(js, other).replace(" ", "").startswith("rgba(255,190,0")
    page.get_by_role("tab", name="Graph").click()
    fill = page.evaluate(f"() => getComputedStyle(document.querySelector('svg.kinematic-graph "
                         f"g[data-link=\"{mine[0]}\"] circle')).fill")
    assert fill.replace(" ", "").startswith("rgba(255,190,0"), fill
    page.get_by_role("tab", name="Joints").click()
    axis = d.layout.axis_names[d.layout.axis_slices["m2"]][0]
    label = page.locator("label", has_text=axis).first
    assert label.evaluate("e => getComputedStyle(e).backgroundColor").replace(" ", "").startswith("rgba(255,190,0")
    line = page.locator('span[data-links="L2 L7"]')
    want = any(lab in mine for lab in ("L2", "L7"))
    got = line.evaluate("e => getComputedStyle(e).backgroundColor").replace(" ", "").startswith("rgba(255,190,0")
    assert got == want


def test_doc_references_open_the_doc_in_a_new_tab(opened):
    h, page = opened()
    page.get_by_role("tab", name="Analysis").click()
    page.get_by_role("tab", name="Metrics").click()
    link = page.locator('a.doc-link[href="docs/metrics.md"]')
    link.wait_for(state="visible", timeout=SLOW)
    with page.context.expect_page() as new:
        link.click()
    doc = new.value
    doc.wait_for_load_state()
    assert doc.url.endswith("/docs/metrics.md")
    assert "# Graph-complexity metrics" in doc.locator("body").inner_text()
    assert page.url == light_page_url(h.url.rstrip("/") + "/")  # the designer stays open where it was
