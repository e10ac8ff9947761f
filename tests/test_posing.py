"""The Pose tab: drag the tool (IK on the page) and see the workspace."""

from __future__ import annotations

import re

import numpy as np
import pytest
import viser.transforms as vtf

from designer.app._posing_tab import end_effectors, tool_label
from designer.core import Design, _se3, metrics, model_of
from designer.examples import fig3b_ring, fig4_chain, fig5_platforms
from designer.model import Environment, Floor, Obstacle
from designer.motion import sample_workspace
from designer.motion._workspace import convex_hull_volume
from designer.physics import collision_model_of
from designer.testing import DesignerHarness

from .strategies import loop_design

Q_KNOWN = np.array([0.3, -0.4, 0.5, 0.2, 0.6, -0.3])


def tool_pose(design: Design, label: str, q=None) -> np.ndarray:
    m = model_of(design)
    return m.fk(design.q_vector() if q is None else q)[m.labels.index(label)]


def path_to(T0: np.ndarray, T1: np.ndarray, steps: int = 8) -> list[np.ndarray]:
    """A drag from T0 to T1: poses along the screw motion between them."""
    a, b = vtf.SE3.from_matrix(T0), vtf.SE3.from_matrix(T1)
    d = (a.inverse() @ b).log()
    return [(a @ vtf.SE3.exp(d * t)).as_matrix() for t in np.linspace(1.0 / steps, 1.0, steps)]


def design_pose(h, label: str) -> np.ndarray:
    return tool_pose(h.session.design, label)


def test_end_effectors_are_the_metrics_ones():
    for d in (fig3b_ring(), fig4_chain(1), fig4_chain(3), fig5_platforms(), loop_design()):
        labels = [d.layout.link_labels[r] for r in end_effectors(d)]
        assert labels == metrics(d, pattern_budget=0)["end_effectors"]
    assert tool_label(fig3b_ring(), end_effectors(fig3b_ring())[-1]) == "L8 (m4 end)"


def test_degrees_of_freedom_and_position_only_by_default():
    from designer.app._posing_tab import tool_dof

    for d, want in ((fig4_chain(1), [5]), (fig4_chain(3), [6]), (fig5_platforms(), [3] * 6), (fig3b_ring(), [5] * 3)):
        m = model_of(d)
        assert [tool_dof(m, m.index[r], d.q_vector()) for r in end_effectors(d)] == want
    with DesignerHarness(fig4_chain(3)) as h:
        page = h.page()
        assert page.tool_options() == ("L11 (m6 base)",) and not page.position_only()
        assert "6 degrees of freedom from 18 axes." in page.tool_status()["text"]


def test_drag_to_a_reachable_target_sliders_follow_and_one_undo_step():
    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()
        # 6 axes, but two of them line up: 5 degrees of freedom, so the tab asks for the position only.
        assert page.tool_options() == ("L3 (m2 base)",) and page.position_only()
        assert "5 degrees of freedom from 6 axes" in page.tool_status()["text"]
        start = design_pose(h, "L3")
        target = tool_pose(h.session.design, "L3", Q_KNOWN)
        h.session.drag_gap = 0.0  # a pause while holding the handle must not split the drag
        undo_before = len(h.session._undo)
        # A pose the joints can give (from their forward kinematics): the full pose is reached.
        r = page.drag_tool("L3", path_to(start, target), position_only=False)
        assert r["reached"] and r["distance_mm"] == 0.0 and r["angle_deg"] == 0.0, r
        reached = design_pose(h, "L3")
        d, a = _se3.pose_error(reached, target)
        assert d < 1e-5 and a < 1e-4
        np.testing.assert_allclose(page.link_pose("m2", "base"), reached, atol=1e-6)
        # The sliders follow; the handle ends on the link.
        q = h.session.design.q_vector()
        for name, v in zip(h.session.design.layout.axis_names, q):
            assert page.slider_degrees(name) == pytest.approx(np.degrees(v), abs=1e-6)
        np.testing.assert_allclose(page.tool_handle_pose(), reached, atol=1e-5)
        # One drag, one undo step, back to where it started.
        assert len(h.session._undo) == undo_before + 1
        page.press("Undo")
        np.testing.assert_allclose(design_pose(h, "L3"), start, atol=1e-12)
        np.testing.assert_allclose(page.link_pose("m2", "base"), start, atol=1e-6)
        np.testing.assert_allclose(page.tool_handle_pose(), start, atol=1e-5)  # it follows the link
        assert not np.any(h.session.design.q_vector())
        # A second drag is a step of its own, even right after a slider move.
        h.session.drag_gap = 1.0
        page.move_slider(h.session.design.layout.axis_names[0], 10.0)
        n = len(h.session._undo)
        page.drag_tool("L3", path_to(design_pose(h, "L3"), target, 3))
        assert len(h.session._undo) == n + 1
        page.press("Undo")
        assert page.slider_degrees(h.session.design.layout.axis_names[0]) == pytest.approx(10.0)


def test_an_unreachable_target_leaves_the_closest_pose_and_says_how_far():
    d0 = fig4_chain(1)
    with DesignerHarness(d0) as h:
        page = h.page()
        start = design_pose(h, "L3")
        far = start.copy()
        far[:3, 3] += np.array([0.4, 0.1, 0.05])  # well past the arm's reach (about 0.2 m)
        r = page.drag_tool("L3", path_to(start, far, 6), position_only=False)
        assert not r["reached"]
        reached = design_pose(h, "L3")
        dist, ang = _se3.pose_error(reached, far)
        assert r["distance_mm"] == pytest.approx(dist * 1000, abs=0.006)
        assert r["angle_deg"] == pytest.approx(np.degrees(ang), abs=0.006)
        assert f"out of reach by {dist * 1000:.2f} mm" in r["text"]
        # The page shows the design's pose, and the handle went back to the link.
        np.testing.assert_allclose(page.link_pose("m2", "base"), reached, atol=1e-6)
        np.testing.assert_allclose(page.tool_handle_pose(), reached, atol=1e-5)
        # The full pose trades distance against angle (least squares of both). Asked
        # for the position only, the tool gets nearer than any sampled reachable position.
        r = page.drag_tool("L3", far, position_only=True)
        assert not r["reached"] and r["angle_deg"] is None
        dist_po = np.linalg.norm(design_pose(h, "L3")[:3, 3] - far[:3, 3])
        assert r["distance_mm"] == pytest.approx(dist_po * 1000, abs=0.006) and dist_po < dist
        model = model_of(h.session.design)
        ws = sample_workspace(model, model.labels.index("L3"), 4000, rng=0,
                              collision_model=collision_model_of(h.session.design))
        assert dist_po <= np.linalg.norm(ws.points - far[:3, 3], axis=1).min() + 1e-4


def test_position_only_below_six_degrees_of_freedom():
    d0 = fig5_platforms()
    with DesignerHarness(d0) as h:
        page = h.page()
        page.choose_tool("L8")
        assert page.position_only()  # a leg has 3 axes: position only, set by itself
        q = d0.q_vector()
        s = d0.layout.axis_slices["m3"]
        q[s] = [0.4, -0.5, 0.3]
        target = tool_pose(d0, "L8", q)
        target[:3, :3] = _se3.rot_x(0.7)[:3, :3] @ target[:3, :3]  # an orientation a 3-axis leg cannot also give
        start = design_pose(h, "L8")
        r = page.drag_tool("L8", path_to(start, target, 5))
        assert r["reached"] and r["position_only"] and r["angle_deg"] is None, r
        assert np.linalg.norm(design_pose(h, "L8")[:3, 3] - target[:3, 3]) < 1e-5
        moved = [i for i, (a, b) in enumerate(zip(d0.q_vector(), h.session.design.q_vector())) if a != b]
        assert set(moved) <= set(range(s.start, s.stop))  # the other legs keep their values
        # Untick it: the full pose is asked for and cannot be met (distance traded for angle).
        r = page.drag_tool("L8", target, position_only=False)
        assert not r["reached"] and r["angle_deg"] is not None and r["distance_mm"] + r["angle_deg"] > 0.1, r


def _floored_chain() -> Design:
    return fig4_chain(1).with_environment(Environment(floor=Floor(z="auto")))


def test_a_target_only_reachable_through_a_collision_is_not_entered():
    d0 = _floored_chain()
    model = model_of(d0)
    link = model.labels.index("L3")
    floor_z = collision_model_of(d0).floor_z
    # A pose of the tool the joints can give, with the tool under the floor.
    rng = np.random.default_rng(3)
    for _ in range(2000):
        q = rng.uniform(model.limits[:, 0], model.limits[:, 1])
        T = model.fk(q)[link]
        if T[2, 3] < floor_z - 0.04:
            break
    else:
        raise AssertionError("no pose with the tool under the floor")
    with DesignerHarness(d0) as h:
        page = h.page()
        start = design_pose(h, "L3")
        r = page.drag_tool("L3", path_to(start, T, 6))
        assert not r["reached"] and "stopped before a collision" in r["text"], r
        design = h.session.design
        assert collision_model_of(design).contacts(model_of(design).fk(design.q_vector())) == []
        assert "**Collisions**: none" in "\n".join(page.client.markdown_contents())
        dist, _a = _se3.pose_error(design_pose(h, "L3"), T)
        assert r["distance_mm"] == pytest.approx(dist * 1000, abs=0.006) and dist > 0.02


def test_an_obstacle_in_the_way_stops_the_tool():
    d0 = fig4_chain(1)
    target = tool_pose(d0, "L3", Q_KNOWN)
    box = np.eye(4)
    box[:3, 3] = target[:3, 3]
    ob = Obstacle.model_validate({"name": "box1", "shape": {"type": "box", "size": (0.05, 0.05, 0.05)},
                                  "T_world": box.tolist()})
    with DesignerHarness(d0.with_environment(Environment(obstacles=(ob,)))) as h:
        page = h.page()
        r = page.drag_tool("L3", path_to(design_pose(h, "L3"), target))
        assert not r["reached"] and "obstacle 'box1'" in r["text"], r
        design = h.session.design
        assert collision_model_of(design).contacts(model_of(design).fk(design.q_vector())) == []


def _message_texts(page, mark) -> list[str]:
    out = []
    for m in page.client.messages_since(mark):
        upd = m.get("updates") or m.get("props") or {}
        if isinstance(upd, dict) and isinstance(upd.get("_markdown"), str):
            out.append(upd["_markdown"])
    return out


def test_the_workspace_view_samples_draws_and_clears():
    with DesignerHarness(_floored_chain()) as h:
        page = h.page()
        assert page.workspace()["text"].startswith("**Workspace**: not sampled")
        mark = page.client.mark()
        w = page.sample_workspace(1500)
        # Progress was shown while it sampled.
        progress = [t for t in _message_texts(page, mark) if "sampling" in t]
        assert any(" 0 / 1500" not in t for t in progress), progress
        assert w["samples"] == 1500 and w["colliding"] > 0 and w["points"] + w["colliding"] == 1500, w["text"]
        pts, cols = w["cloud_points"], w["cloud_colors"]
        assert pts.shape == (w["points"], 3) and cols.shape == (w["points"], 3)
        assert len({tuple(c) for c in cols}) > 20  # coloured by manipulability, not one colour
        # The page gives 3 significant figures (issue 17).
        assert w["volume_cm3"] == pytest.approx(convex_hull_volume(pts) * 1e6, rel=5e-3)
        assert "manipulability" in w["text"]
        # Every point is reachable: at least as high as the floor, within the arm's reach of its base.
        base = page.link_pose("m1", "base")[:3, 3]
        assert np.linalg.norm(pts - base, axis=1).max() < 0.3
        # Another page does not see this page's cloud.
        other = h.page()
        assert other.workspace()["cloud_points"] is None
        # A structural edit clears it.
        page.click_port("m2", 2)
        page.attach("robmat", port=1)
        w = page.workspace()
        assert w["cloud_points"] is None and "cleared" in w["text"]
        d = h.session.design
        assert page.tool_options() == tuple(tool_label(d, r) for r in end_effectors(d))



def test_choosing_another_end_effector_clears_the_workspace():
    with DesignerHarness(fig5_platforms()) as h:
        page = h.page()
        page.choose_tool("L3")
        w = page.sample_workspace(300)
        assert w["cloud_points"].shape == (w["points"], 3) and "of L3 (m1 end)" in w["text"]
        page.choose_tool("L5")
        w = page.workspace()
        assert w["cloud_points"] is None and "another end-effector" in w["text"]


def test_a_structural_edit_while_sampling_stops_it_and_drops_the_result():
    with DesignerHarness(fig4_chain(3)) as h:
        page = h.page()
        page.choose("Workspace samples", 20000)
        mark = page.client.mark()
        page.client.click_button("Sample the workspace")
        page.client.wait_for(lambda: re.search(r"sampling [1-9]\d* / 20000", page.workspace()["text"]),
                             timeout=60, message="the sampling to be under way")
        h.session.attach("robmat", 1, ("m6", 2))  # an edit from elsewhere, while it samples
        h.settle()
        w = page.workspace()
        assert w["cloud_points"] is None and "cleared: the design changed" in w["text"], w["text"]
        done = [int(m.group(1)) for t in _message_texts(page, mark) if (m := re.search(r"sampling (\d+) / ", t))]
        assert max(done) < 20000  # it stopped early
        page.press("Sample the workspace")  # and a new one can start
        assert "sampling" in page.workspace()["text"] or " points from " in page.workspace()["text"]


def test_two_pages_keep_their_own_handles():
    d0 = fig4_chain(1)
    with DesignerHarness(d0) as h:
        a, b = h.page(), h.page()
        assert a.tool_handle_pose() is None and b.tool_handle_pose() is None
        b.show_tool_handle()
        start = design_pose(h, "L3")
        np.testing.assert_allclose(b.tool_handle_pose(), start, atol=1e-5)
        # b grabs its handle and moves it, and holds it there ...
        t_b = path_to(start, tool_pose(d0, "L3", 0.5 * Q_KNOWN), 1)[0]
        name = "/posing/tool_handle"
        owner = b.client.scene_node(name).owner
        n = b._acks()
        b.client.send_message({"type": "TransformControlsDragStartMessage", "name": name, "owner": owner})
        b.client.send_message({"type": "TransformControlsUpdateMessage", "name": name, "owner": owner,
                               "wxyz": tuple(vtf.SO3.from_matrix(t_b[:3, :3]).wxyz), "position": tuple(t_b[:3, 3])})
        b.client.wait_for(lambda: b._acks() >= n + 2, timeout=60)
        h.settle()
        # ... while a drags the tool elsewhere: a's handle is a's own, b's stays in b's hand.
        t_a = tool_pose(d0, "L3", Q_KNOWN)
        r = a.drag_tool("L3", path_to(design_pose(h, "L3"), t_a), position_only=False)
        assert r["reached"]
        np.testing.assert_allclose(a.tool_handle_pose(), t_a, atol=1e-5)
        # (b's gizmo is where b's hand holds it: the server has sent b no pose for it.)
        np.testing.assert_allclose(b.tool_handle_pose(), start, atol=1e-5)
        held = h.app.panel(b.client_id()).posing_tab._handle
        np.testing.assert_allclose(held.position, t_b[:3, 3], atol=1e-9)
        # b lets go: the tool goes to b's target, both handles to the tool.
        n = b._acks()
        b.client.send_message({"type": "TransformControlsDragEndMessage", "name": name, "owner": owner})
        b.client.wait_for(lambda: b._acks() >= n + 1, timeout=60)
        h.settle()
        now = design_pose(h, "L3")
        assert _se3.pose_error(now, t_b)[0] < 1e-5
        np.testing.assert_allclose(b.tool_handle_pose(), now, atol=1e-5)
        np.testing.assert_allclose(a.tool_handle_pose(), now, atol=1e-5)
        # Hiding one page's handle leaves the other's.
        b.show_tool_handle(False)
        assert b.tool_handle_pose() is None and a.tool_handle_pose() is not None


def test_drag_in_a_closed_chain_keeps_the_loop_closed():
    d0 = loop_design()
    model = model_of(d0)
    label = d0.layout.link_labels[end_effectors(d0)[-1]]
    with DesignerHarness(d0) as h:
        page = h.page()
        start = design_pose(h, label)
        target = start.copy()
        target[:3, 3] += np.array([0.01, -0.01, 0.01])
        r = page.drag_tool(label, path_to(start, target, 4), position_only=True)
        assert r["reached"], r
        d = h.session.design
        chords = [c for c in model.chords if not c.rigid]
        assert np.linalg.norm(model.closure_residual(model.fk(d.q_vector()), chords)) < 1e-6
        assert np.linalg.norm(design_pose(h, label)[:3, 3] - target[:3, 3]) < 1e-5


def test_the_page_does_not_wait_for_a_sampling_under_way():
    """A sampling runs on a thread of its own: edits made meanwhile are shown at once (their views are not
    queued behind it), and a harness action returns without waiting for the sampling."""
    with DesignerHarness(fig4_chain(3)) as h:
        page = h.page()
        page.choose("Workspace samples", 50000)
        page.client.click_button("Sample the workspace")
        page.client.wait_for(lambda: re.search(r"sampling [1-9]\d* / 50000", page.workspace()["text"]),
                             timeout=60, message="the sampling to be under way")
        page.move_slider("J3_q1", 25.0)
        assert page.slider_degrees("J3_q1") == pytest.approx(25.0)
        page.set_floor("at a height", -0.5)  # an edit of the surroundings: views follow at once
        assert "sampling" in page.workspace()["text"]  # ... while the sampling still runs
        page.client.wait_for(lambda: " points from " in page.workspace()["text"], timeout=120,
                             message="the sampling to finish")
