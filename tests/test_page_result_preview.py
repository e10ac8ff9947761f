"""A search result previewed in 3-D before Open, and framed once opened
(issue 17, item 13), through the harness: the results are put in the
explorer as a search would list them (tests/test_explore_page.py does the
same), so no search has to run."""

from __future__ import annotations

import numpy as np

from designer._resources import EXAMPLES_DIR
from designer.app._camera import PANEL_PX
from designer.app._events import PageEvent
from designer.app._ghost import RESULT_ROOT
from designer.explore import canonical_hash
from designer.formats import design_document, load
from designer.model import model_of


def _record(name: str, k: int) -> dict:
    d = load(EXAMPLES_DIR / f"{name}.json")
    return {"hash": canonical_hash(d), "modules": len(d.modules), "types": {"robmat": len(d.modules)},
            "score": {"feasible": True, "reached": 0, "min_manipulability": 1.0 / k, "torque_margin": 0.5},
            "design": design_document(d), "targets": []}, d


def _show_results(h, records):
    ex = h.app.explorer
    with ex._lock:
        ex._state["results"] = tuple(records)
    h.app.events.submit(PageEvent("task", -1, run=h.app._show_explore, acknowledge=False))
    h.settle()


def _preview_nodes(page) -> list[str]:
    return [n for n in page.client.scene_names(RESULT_ROOT) if n != RESULT_ROOT]


def _inside_free(page, points, width=640, height=480) -> bool:
    px = page.in_free_view(points, width, height)
    return bool(np.all((px[:, 0] >= 0) & (px[:, 0] <= width - PANEL_PX) & (px[:, 1] >= 0) & (px[:, 1] <= height)))


def test_a_result_is_previewed_in_3d_before_open_and_framed_once_opened(harness):
    page, other = harness.page(), harness.page()
    (rec1, d1), (rec2, d2) = _record("fig4_six_chain", 1), _record("improv_arm", 2)
    _show_results(harness, [rec1, rec2])
    old = harness.session.design
    page.choose("Result", page.client.gui_by_label("Result", type="dropdown").props["options"][0])
    page.press("Preview in 3-D")
    nodes = [n for n in _preview_nodes(page) if not n.endswith("/label")]
    links = model_of(d1).links
    assert len(nodes) == len([lk for lk in links if d1.type_of(lk.module).links[lk.index].mesh])
    # At the result's own link poses, translucent; the design itself is unchanged, the other page sees nothing.
    P = model_of(d1).fk(d1.q_vector())
    for i, lk in enumerate(links):
        if not d1.type_of(lk.module).links[lk.index].mesh:
            continue
        n = f"{RESULT_ROOT}/{lk.module}_{lk.index}"
        np.testing.assert_allclose(page.client.world_transform(n), P[i], atol=1e-6)
        assert 0 < page.client.scene_node(n).props["opacity"] < 1
    assert harness.session.design is old and _preview_nodes(other) == []
    # The view holds the preview.
    assert _inside_free(page, harness.app.scene.frame_points(d1, P))
    # Choosing another result: the preview follows.
    page.choose("Result", page.client.gui_by_label("Result", type="dropdown").props["options"][1])
    meshed = [lk for lk in model_of(d2).links if d2.type_of(lk.module).links[lk.index].mesh]
    assert len([n for n in _preview_nodes(page) if not n.endswith("/label")]) == len(meshed)
    # Open: the preview goes, the result is the design and the view frames every link of it.
    page.client.set_camera(position=(3.0, 3.0, 0.2), look_at=(1.0, 1.0, 0.0))
    page.press("Open result")
    assert _preview_nodes(page) == []
    assert canonical_hash(harness.session.design) == rec2["hash"]
    points = harness.app.scene.frame_points(harness.session.design, harness.session.poses())
    assert _inside_free(page, points) and _inside_free(other, points)
    # Hide: pressed twice; another tab's control also hides it.
    page.press("Preview in 3-D")
    assert _preview_nodes(page)
    page.press("Hide the 3-D preview")
    assert _preview_nodes(page) == []
    page.press("Preview in 3-D")
    page.press("Reset pose")  # the Joints tab
    assert _preview_nodes(page) == []


def test_previewing_with_no_result_says_what_to_do(harness):
    page = harness.page()
    assert "start a search" in page.press("Preview in 3-D", expect_refusal=True)
    assert _preview_nodes(page) == []
