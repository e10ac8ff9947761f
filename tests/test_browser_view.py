"""The 3-D view as a user sees it, in a real browser (issue 17, items 1-4).

Debian's chromium driven by playwright (never a downloaded browser; skipped
without ``/usr/bin/chromium``), as tests/test_browser.py does. What is
checked is what shows: where the browser's own three.js camera puts every
link, how large the port numbers are drawn, where the selection marker is.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import numpy as np
import pytest

from designer.testing._browser import CHROMIUM, CHROMIUM_ARGS, light_page_url

if not os.path.exists(CHROMIUM):
    pytest.skip(f"no chromium at {CHROMIUM} (apt-get install chromium) for the real-browser test",
                allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright pip package is not installed")

from .waiting import wait_until  # noqa: E402

SLOW = 60_000  # ms: on 2 cores the page spends several seconds compiling shaders after load

# World points (the server's frame) to canvas pixels through the browser's own
# camera: the root node's display rotation (viser's +Z-up root "") applied first.
JS_PROJECT = """(points) => {
    const m = window.__viserMutable, cam = m.camera, root = m.nodeRefFromName[""];
    if (!cam || !root || !m.canvas) return null;
    m.requestRender();  // the view is drawn on demand: draw what the camera now holds (read at the next poll)
    const r = m.canvas.getBoundingClientRect();
    root.updateWorldMatrix(true, false);
    cam.updateMatrixWorld();
    const V = root.position.constructor;
    return points.map(([x, y, z]) => {
        const w = new V(x, y, z).applyMatrix4(root.matrixWorld);
        const depth = -w.clone().applyMatrix4(cam.matrixWorldInverse).z;  // > 0: in front of the camera
        const v = w.project(cam);
        return [r.left + (v.x + 1) / 2 * r.width, r.top + (1 - v.y) / 2 * r.height, depth];
    });
}"""



@pytest.fixture
def browser():
    user_data = tempfile.mkdtemp(prefix="designer-chromium-")
    with sync_api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            user_data, executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True,
            viewport={"width": 1600, "height": 1000})
        try:
            ctx.set_default_timeout(SLOW)
            yield ctx
        finally:
            ctx.close()
            shutil.rmtree(user_data, ignore_errors=True)


def _open_page(harness, ctx, width: int, height: int):
    page = ctx.pages[0] if ctx.pages else ctx.new_page()
    page.set_viewport_size({"width": width, "height": height})
    ref = harness.page()
    page.goto(light_page_url(harness.url))
    page.wait_for_function(
        "(names) => window.__viserMutable && names.every(n => window.__viserMutable.nodeRefFromName[n])",
        arg=ref.link_nodes(), timeout=SLOW)
    page.get_by_role("button", name="Attach").wait_for(state="visible", timeout=SLOW)
    return page, ref


def _free_right(page) -> float:
    """The canvas x where the control panel begins (its buttons' left edge, less their padding)."""
    box = page.get_by_role("button", name="Attach").bounding_box()
    return box["x"] - 8.0


def _framed(page, points, height):
    """None if every point projects inside the free part of the canvas, else what is out."""
    px = page.evaluate(JS_PROJECT, [[float(v) for v in p] for p in points])
    if px is None:
        return "no camera yet"
    px = np.asarray(px)
    right = _free_right(page)
    out = (px[:, 0] < 0) | (px[:, 0] > right) | (px[:, 1] < 0) | (px[:, 1] > height) | (px[:, 2] <= 0)
    if out.any():
        return f"{int(out.sum())} of {len(px)} points outside x in [0, {right:.0f}], y in [0, {height}]: " \
               f"x {px[:, 0].min():.0f}..{px[:, 0].max():.0f}, y {px[:, 1].min():.0f}..{px[:, 1].max():.0f}"
    return None


@pytest.mark.parametrize("width,height", [(1600, 1000), (800, 700)])
def test_opening_a_design_frames_every_link_in_the_free_view(harness, browser, width, height):
    page, ref = _open_page(harness, browser, width, height)
    for example in ("fig4_six_chain", "improv_arm", "fig3b_ring"):
        ref.open_example(example)
        d, poses = harness.session.design, harness.session.poses()
        # Every link's origin and the corners of its mesh's box.
        points = np.concatenate([poses[:, :3, 3], harness.app.scene.frame_points(d, poses)])
        last = []

        def framed():
            last[:] = [_framed(page, points, height)]
            return last[0] is None

        wait_until(framed, 180, lambda: f"{example} at {width}x{height}: {last[0]} ")
