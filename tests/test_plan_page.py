"""The Plan tab (issue 21): a target, the steps, applied one undo step each, the instructions downloaded."""

from __future__ import annotations

import re

from designer.examples import fig4_chain
from designer.explore import canonical_hash
from designer.formats import load
from designer.testing import DesignerHarness

from .test_plan import EX


def md(page, start):
    return next(m for m in page.client.markdown_contents() if start in m)


def four_chain_label(h):
    return h.app.example_labels()["fig4_four_chain"]


def test_plan_to_an_example_and_apply_it_step_by_step():
    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()
        start = h.session.design
        page.choose("Target", four_chain_label(h))
        page.press("Plan the steps")
        summary = md(page, "steps**")
        assert "**2 steps** (2 attach)" in summary and "applied 0 of 2" in summary
        assert "attach m3 (robmat) by its port 1 to port 1 of m2" in md(page, "1. **→** ")
        page.press("Apply next step")
        assert len(h.session.design.modules) == 3
        assert page.client.has_scene_node("/plan_step/box")
        page.press("Apply next step")
        assert canonical_hash(h.session.design) == canonical_hash(load(EX / "fig4_four_chain.json"))
        assert "applied 2 of 2" in md(page, "steps**")
        assert page.press("Apply next step", expect_refusal=True).startswith("every step of the plan is applied")
        # each step is one undo step: Step back undoes one, Undo the other
        page.press("Step back")
        assert len(h.session.design.modules) == 3 and "applied 1 of 2" in md(page, "steps**")
        page.press("Undo")
        assert h.session.design is start


def test_a_changed_design_is_not_stepped_on():
    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()
        page.choose("Target", four_chain_label(h))
        page.press("Plan the steps")
        h.session.remove("m2")
        assert "press Plan the steps again" in page.press("Apply next step", expect_refusal=True)
        assert len(h.session.design.modules) == 1


def test_plan_back_to_the_design_some_edits_ago():
    with DesignerHarness(fig4_chain(2)) as h:
        page = h.page()
        before = h.session.design
        h.session.attach("robmat", 1, ("m4", 1), twist=2)
        h.session.attach("robmat", 4, ("m5", 4))
        page.choose("Edits back", 2)
        page.press("Plan the steps")
        assert "**2 steps** (2 detach)" in md(page, "steps**")
        page.press("Apply next step")
        page.press("Apply next step")
        assert canonical_hash(h.session.design) == canonical_hash(before)


def test_download_the_instructions_of_the_target():
    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()
        page.choose("Target", four_chain_label(h))
        page.press("Plan the steps")
        content = page.download("Download instructions").decode()
        assert content.startswith("<!DOCTYPE html>")
        assert len(re.findall(r'src="data:image/png;base64,', content)) == 4
        assert "Bill of materials" in content


def test_plan_to_an_uploaded_file_and_a_bad_file_changes_nothing():
    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()
        start = h.session.design
        content = (EX / "fig3b_ring.json").read_bytes()
        page._do(lambda: page.client.upload_file("Target file (design or AIM JSON)", "ring.json", content),
                 "opening the target")
        assert h.session.design is start  # a target, not an opened design
        page.press("Plan the steps")
        assert "To file ring.json" in md(page, "steps**") and "**3 steps** (2 attach, 1 connect)" in md(page, "steps**")
        why = page._do(lambda: page.client.upload_file("Target file (design or AIM JSON)", "bad.json", b"{"),
                       "opening a bad target", expect_refusal=True)
        assert "bad.json" in why and h.session.design is start


def test_plan_to_an_explore_result():
    """A result of the Explore tab's search (one listed as a search lists it: its design document)."""
    from designer.formats import design_document

    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()
        page.choose("Target", "(an Explore result, by rank)")
        assert "0 results" in page.press("Plan the steps", expect_refusal=True)
        ring = load(EX / "fig3b_ring.json")
        rec = {"hash": canonical_hash(ring), "design": design_document(ring), "targets": []}
        with h.app.explorer._lock:
            h.app.explorer._state["results"] = (rec,)
        page.press("Plan the steps")
        assert "To search result" in md(page, "steps**") and "**3 steps**" in md(page, "steps**")
