"""The Motion section of the Pose tab in a real browser (Debian's chromium via playwright):
store a goal, plan, and the page draws the torque chart (uPlot) and the move's figure in the 3-D view.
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

from designer.core import model_of  # noqa: E402
from designer.testing import DesignerHarness  # noqa: E402

from .test_motion import Q0, Q1, ball_design  # noqa: E402

SLOW = 240_000  # ms: planning on 2 shared cores, and the page compiles shaders for several seconds

JS_CHART = """() => {
    const c = document.querySelector('.uplot canvas');
    if (!c) return null;
    const r = c.getBoundingClientRect();
    return r.width > 50 && r.height > 50 ? {width: r.width, height: r.height} : null;
}"""


@pytest.mark.slow
def test_plan_in_the_browser_draws_the_chart_and_the_figure():
    d = ball_design()
    h = DesignerHarness(d.with_q_vector(Q1), timeout=60.0)
    user_data = tempfile.mkdtemp(prefix="designer-chromium-")
    pw = sync_api.sync_playwright().start()
    try:
        ctx = pw.chromium.launch_persistent_context(user_data, executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                                    headless=True, viewport={"width": 1600, "height": 1000})
        ctx.set_default_timeout(SLOW)
        page = ctx.new_page()
        page.goto(light_page_url(h.url))
        page.wait_for_function("() => window.__viserMutable && window.__viserMutable.nodeRefFromName['/design']",
                               timeout=SLOW)
        page.get_by_role("tab", name="Pose").click()
        page.get_by_role("button", name="Store this pose as a goal").click()
        page.get_by_text("stored the current pose as 'pose 1'").first.wait_for(timeout=SLOW)
        h.session.set_joint_values(dict(zip(model_of(d).axis_names, Q0)))
        page.get_by_role("button", name="Plan", exact=True).click()
        page.get_by_text("Plan: feasible").first.wait_for(timeout=SLOW)
        got = page.wait_for_function(JS_CHART, timeout=SLOW).json_value()
        assert got["width"] > 200, got
        page.wait_for_function("() => window.__viserMutable.nodeRefFromName['/motion/figure']", timeout=SLOW)
        ctx.close()
    finally:
        pw.stop()
        h.close()
        shutil.rmtree(user_data, ignore_errors=True)
