"""The page's Physics view: mass, load ratios as bars, worst axis, worst case."""

import re

from designer.examples import fig4_chain
from designer.testing import DesignerHarness


def physics(page) -> str:
    return next(m for m in page.client.markdown_contents() if m.startswith("**Mass**") or m.startswith("**Physics**"))


def chart(page) -> str:
    return next(e.content for e in page.client.gui_elements() if e.kind == "html" and "load-chart" in (e.content or ""))


def test_the_physics_view_follows_edits_and_slider_moves():
    with DesignerHarness(fig4_chain(2)) as h:
        page = h.page()
        h.settle()
        text = physics(page)
        assert "**Mass**: 2.000 kg" in text and "**Worst axis**: J1_q2" in text and "it holds this pose" in text
        bars = re.findall(r'<rect [^>]*fill="(#[0-9a-f]{6})"', chart(page))
        assert len(bars) == 12  # one bar per axis
        before = chart(page)
        page.move_slider("J1_q2", 45.0)
        h.settle()
        assert chart(page) != before  # the bars follow the pose
        page.open_example("fig4_six_chain")
        h.settle()  # the Physics view follows each change a moment later (off the edit path)
        text = physics(page)
        assert "**Mass**: 3.000 kg" in text and "it cannot hold this pose" in text
        assert "#d62728" in chart(page)  # an axis over its limit is red


def test_the_worst_case_is_sampled_in_the_background():
    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()
        page.press("Worst case over the workspace")
        md = page.client.wait_for(lambda: next((m for m in page.client.markdown_contents()
                                                if m.startswith("**Worst case")), None), timeout=30)
        assert "% of its limit" in md and "over" in md and "Show this pose" in md  # a button, not a cut-off dump (issue 17)
        page.move_slider("J1_q1", 10.0)  # the page stayed usable
