"""The panel in a real browser (issue 17, part B): what a user sees of its layout.

Debian's chromium driven by playwright (never a downloaded browser; skipped
without it), at the two sizes the issue was tried at: 1600x1000 and 800x700.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest

from designer.testing._browser import CHROMIUM, CHROMIUM_ARGS, light_page_url

if not os.path.exists(CHROMIUM):
    pytest.skip(f"no chromium at {CHROMIUM} (apt-get install chromium) for the real-browser test",
                allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright pip package is not installed")

from designer.testing import DesignerHarness  # noqa: E402

SLOW = 60_000  # ms: on 2 cores the page compiles shaders for seconds after load


@pytest.fixture
def open_page():
    """open_page(width, height, example=None) -> (harness, playwright page), the panel shown."""
    made = []

    def opener(width: int, height: int, example: str | None = None):
        h = DesignerHarness(timeout=30.0)
        made.append(h)
        if example:
            h.app.open_example(example)
        user_data = tempfile.mkdtemp(prefix="designer-chromium-")
        pw = sync_api.sync_playwright().start()
        ctx = pw.chromium.launch_persistent_context(user_data, executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                                    headless=True, viewport={"width": width, "height": height})
        made.append((pw, ctx, user_data))
        ctx.set_default_timeout(SLOW)
        page = ctx.new_page()
        page.goto(light_page_url(h.url))
        page.get_by_role("tab", name="Files").wait_for(state="visible", timeout=SLOW)
        page.locator(".designer-status").first.wait_for(state="visible", timeout=SLOW)
        return h, page

    yield opener
    for m in reversed(made):
        if isinstance(m, tuple):
            pw, ctx, user_data = m
            ctx.close()
            pw.stop()
            shutil.rmtree(user_data, ignore_errors=True)
        else:
            m.close()


# The top tab group's tabs (the first tab list in the panel), as boxes.
JS_TABS = """() => {
    const list = document.querySelector('[role=tablist]');
    return [...list.querySelectorAll(':scope > [role=tab]')].map(t => {
        const b = t.getBoundingClientRect();
        return {label: t.innerText.trim(), x: b.x, y: b.y, w: b.width, h: b.height, right: b.right};
    });
}"""
JS_PANEL_RIGHT = "() => document.querySelector('[role=tablist]').getBoundingClientRect().right"


@pytest.mark.parametrize("size", [(1600, 1000), (800, 700)])
def test_the_tabs_fit_two_rows_and_the_title_shows_once(open_page, size):
    _h, page = open_page(*size)
    tabs = page.evaluate(JS_TABS)
    labels = [t["label"] for t in tabs]
    assert len(tabs) <= 7, labels
    rows = sorted({round(t["y"]) for t in tabs})
    assert len(rows) <= 2, f"the tabs wrap into {len(rows)} rows: {labels}"
    if len(rows) == 2:  # no tab alone on its row
        assert sum(round(t["y"]) == rows[1] for t in tabs) >= 2
    right = page.evaluate(JS_PANEL_RIGHT)
    assert all(t["right"] <= right + 1 for t in tabs)
    assert all(t["h"] >= 24 and t["w"] >= 40 for t in tabs), "a tab too small to hit"
    # Every view the ten tabs held is still one click or two away.
    page.get_by_role("tab", name="Analysis").click()
    for name in ("AIM", "Graph", "Metrics", "Physics"):
        page.get_by_role("tab", name=name).wait_for(state="visible")
    # The title: viser's, once (the panel does not repeat it).
    assert page.get_by_text("Modular Designer", exact=True).count() == 1


def test_a_metrics_name_explains_itself_on_hover(open_page):
    """The browser keeps the title of a metric's name: its tooltip on hover (issue 17, item 9)."""
    from designer.app._views import METRICS

    _h, page = open_page(1600, 1000)
    page.get_by_role("tab", name="Analysis").click()
    page.get_by_role("tab", name="Metrics").click()
    name, meaning = METRICS["mobility_gruebler"]
    span = page.locator("span[title]", has_text=name).first
    span.wait_for(state="visible")
    assert span.get_attribute("title") == meaning


def test_actions_look_different_and_a_status_message_moves_nothing(open_page):
    _h, page = open_page(1600, 1000)

    def background(name):
        return page.get_by_role("button", name=name, exact=True).evaluate(
            "b => getComputedStyle(b).backgroundColor")

    colors = {n: background(n) for n in ("Attach", "Clear selection", "Remove selected module")}
    assert len(set(colors.values())) == 3, colors
    tabs_before = page.evaluate(JS_TABS)
    attach_before = page.get_by_role("button", name="Attach", exact=True).bounding_box()
    page.get_by_role("button", name="Attach", exact=True).click()  # nothing selected: refused
    page.locator(".designer-status", has_text="select a free port first").wait_for(state="visible")
    assert page.evaluate(JS_TABS) == tabs_before
    after = page.get_by_role("button", name="Attach", exact=True).bounding_box()
    assert abs(after["y"] - attach_before["y"]) < 0.5


JS_GRAPH = """() => {
    const svg = document.querySelector('svg.kinematic-graph');
    if (!svg) return null;
    const boxes = [...svg.querySelectorAll('text')].map(e => {
        const b = e.getBBox(); return [e.textContent, b.x, b.y, b.width, b.height];
    });
    const r = svg.getBoundingClientRect(), p = svg.parentElement.getBoundingClientRect();
    const vb = svg.viewBox.baseVal;
    return {boxes, width: r.width, parent: p.width, vbw: vb.width, vbh: vb.height};
}"""


def _overlaps(boxes):
    out = []
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            a, b = boxes[i], boxes[j]
            if a[1] < b[1] + b[3] - 0.5 and b[1] < a[1] + a[3] - 0.5 and a[2] < b[2] + b[4] - 0.5 \
                    and b[2] < a[2] + a[4] - 0.5:
                out.append((a[0], b[0]))
    return out


def test_the_graphs_labels_do_not_overlap_and_it_uses_the_panels_width(open_page):
    h, page = open_page(1600, 1000)
    page.get_by_role("tab", name="Analysis").click()
    page.get_by_role("tab", name="Graph").click()
    for example in ("fig3b_ring", "fig4_six_chain", "fig5_platforms", "improv_arm"):
        with h.session.lock:
            h.app.open_example(example)
        n = len(h.session.design.layout.links)
        page.wait_for_function("(n) => document.querySelectorAll('svg.kinematic-graph circle[data-link]').length == n"
                               " && document.querySelector('svg.kinematic-graph').checkVisibility()", arg=n)
        g = page.evaluate(JS_GRAPH)
        assert _overlaps(g["boxes"]) == [], example
        for _t, x, y, w, hgt in g["boxes"]:  # inside the picture
            assert x >= 0 and y >= 0 and x + w <= g["vbw"] + 0.5 and y + hgt <= g["vbh"] + 0.5, (example, _t)
        assert g["width"] >= 0.9 * g["parent"], (example, g)
