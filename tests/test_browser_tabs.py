"""Issue 17, part C, in a real browser (Debian's chromium via playwright): what the page shows.

- the load chart fills the Physics panel's width and no label of it is clipped;
- at first open the scene has no Explore targets showing (ticking "Show
  targets" shows them) and a grid at the floor the checks use.
Skipped when /usr/bin/chromium or playwright is missing (never ``playwright install``).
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

from designer.examples import fig4_chain, on_floor  # noqa: E402
from designer.testing import DesignerHarness  # noqa: E402

SLOW = 90_000  # ms: on 2 shared cores the page compiles shaders for several seconds


@pytest.fixture
def open_page():
    made = []

    def start(design, width=1600, height=1000):
        h = DesignerHarness(design, timeout=30.0)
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
        return h, page

    yield start
    for h, pw, ctx, user_data in made:
        ctx.close()
        pw.stop()
        h.close()
        shutil.rmtree(user_data, ignore_errors=True)


JS_CHART = """() => {
    const svg = document.querySelector('svg.load-chart');
    if (!svg || svg.getBoundingClientRect().width === 0) return null;
    const box = svg.getBoundingClientRect();
    const panel = svg.parentElement.getBoundingClientRect();
    const texts = Array.from(svg.querySelectorAll('text')).map(t => {
        const r = t.getBoundingClientRect();
        return {text: t.textContent, left: r.left, right: r.right};
    });
    return {left: box.left, right: box.right, width: box.width, panel: panel.width, texts};
}"""


def test_the_load_chart_fills_the_panel_and_clips_no_label(open_page):
    h, page = open_page(on_floor(fig4_chain(3)))
    page.get_by_role("tab", name="Analysis").click()  # Physics is one of its tabs
    page.get_by_role("tab", name="Physics").click()
    got = page.wait_for_function(JS_CHART, timeout=SLOW).json_value()
    assert got["width"] >= 0.95 * got["panel"], got  # the bars use the panel's width
    assert len(got["texts"]) > 10
    for t in got["texts"]:
        assert got["left"] - 0.5 <= t["left"] and t["right"] <= got["right"] + 0.5, (t, got["left"], got["right"])


JS_NODE = """(name) => {
    const o = window.__viserMutable.nodeRefFromName[name];
    if (!o) return null;
    let v = true;
    for (let p = o; p; p = p.parent) v = v && p.visible;
    return {visible: v};
}"""


def test_the_first_open_shows_no_targets_and_the_grid_at_the_floor(open_page):
    h, page = open_page(None)  # the default design, with the default task loaded in Explore
    ref = h.page()  # a websocket page, to read the server's scene
    targets = [n for n in ref.client.scene_names("/explore_targets/") if n.count("/") == 2]
    assert targets
    page.wait_for_function("(n) => window.__viserMutable.nodeRefFromName[n]", arg=targets[0], timeout=SLOW)
    for n in targets:
        assert page.evaluate(JS_NODE, n)["visible"] is False, n
    assert page.evaluate(JS_NODE, "/grid")["visible"] is True and ref.floor_grid_z() is not None  # it stands on one
    # Ticking "Show targets in the 3-D view" in the Explore tab shows them, labelled.
    page.get_by_role("tab", name="Explore").click()
    page.get_by_label("Show targets in the 3-D view").check()
    page.wait_for_function("(n) => { const o = window.__viserMutable.nodeRefFromName[n]; return o && o.visible; }",
                           arg=targets[0], timeout=SLOW)
    # (Its label, "target <name>", is a text sprite: tests/test_page_tabs.py checks it on the wire.)
