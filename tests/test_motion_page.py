"""The Motion section of the Pose tab, through the harness: store a goal,
plan off the edit path, the torque chart, scrub and play the per-page figure,
exceeding joints in red, and any edit clears the plan."""

from __future__ import annotations

import numpy as np

import designer.core as core
from designer.core import Design, model_of
from designer.testing import DesignerHarness

from .test_motion import FOUR_GOAL, Q0, Q1, ROOT, ball_design

FIGURE, JOINTS, FIRST = "/motion/figure", "/motion/joints", "/motion/first_over"


def _status(page) -> str:
    return page._text_starting("**Plan**") or ""


def _wait_plan(page, timeout=240.0) -> str:
    page.client.wait_for(lambda: _status(page).startswith(("**Plan**: feasible", "**Plan**: **not feasible**",
                                                          "**Plan**: failed")),
                         timeout=timeout, message="the plan")
    page.harness.settle(page)
    return _status(page)


def _figure_points(page) -> np.ndarray:
    node = page.client.scene_node(FIGURE)
    return np.asarray(node.props["points"], dtype=float).reshape(-1, 2, 3)


def _expected_figure(design, q) -> np.ndarray:
    model = model_of(design)
    P = model.fk(q)
    return np.array([(P[p, :3, 3], P[i, :3, 3]) for i, p in enumerate(model.parent) if p >= 0])


def test_plan_a_stored_goal_scrub_play_and_an_edit_clears_it():
    d = ball_design()
    names = model_of(d).axis_names
    with DesignerHarness(d.with_q_vector(Q1)) as h:
        page = h.page()
        assert _status(page) == "**Plan**: none."
        page.press("Store this pose as a goal")
        assert page.client.gui_by_label("Goal").value == "pose 1"
        h.session.set_joint_values(dict(zip(names, Q0)))  # the start: the current pose
        h.settle(page)
        page.press("Plan")
        text = _wait_plan(page)
        assert text.startswith("**Plan**: feasible"), text
        assert "OMPL RRTConnect" in text and "J1_q1" in text  # the planner went round the ball; per-joint table
        motion = h.app._panels[page.client_id()].motion_tab.motion
        assert motion is not None
        np.testing.assert_allclose(motion.q[0], Q0, atol=1e-9)
        np.testing.assert_allclose(motion.q[-1], Q1, atol=1e-9)
        # The chart: time, one series per joint with an effort, the limit line.
        charts = page.client.gui_elements("uplot")
        assert len(charts) == 1
        series = charts[0].props["series"]
        assert [s["label"] for s in series] == ["t (s)", *names, "limit"]
        # The slider spans the move; scrubbing moves the figure, not the design.
        sl = page.client.gui_by_label("Time (s)")
        assert sl.props["max"] >= motion.duration - 1e-9 and not sl.props["disabled"]
        np.testing.assert_allclose(_figure_points(page), _expected_figure(d, Q0), atol=1e-5)
        t = round(motion.duration / 2, 1)
        page.choose("Time (s)", t)
        k = int(np.searchsorted(motion.t, t))
        np.testing.assert_allclose(_figure_points(page), _expected_figure(d, motion.q[k]), atol=1e-5)
        np.testing.assert_allclose(h.session.design.q_vector(), Q0)  # the design did not move
        pts = np.asarray(page.client.scene_node(JOINTS).props["points"], dtype=float).reshape(-1, 3)
        assert pts.shape == (len(names), 3)  # a point on each axis
        assert not page.client.has_scene_node(FIRST)  # nothing exceeds
        # Play runs to the end in real time and stops (no Loop).
        page.choose("Time (s)", 0.0)
        page._set_checkbox("Play", True)
        page.client.wait_for(lambda: page.client.gui_by_label("Play").value is False,
                             timeout=motion.duration + 30.0, message="the end of playing")
        page.client.wait_for(lambda: abs(page.client.gui_by_label("Time (s)").value - round(motion.duration, 1))
                             < 0.051, timeout=10.0, message="the slider at the end")
        np.testing.assert_allclose(_figure_points(page), _expected_figure(d, motion.q[-1]), atol=1e-5)
        # Any edit clears the plan, its chart and figure.
        page.move_slider(names[0], 10.0)
        h.settle(page)
        assert _status(page).startswith("**Plan**: cleared: the design changed")
        assert not page.client.gui_elements("uplot")
        assert not page.client.has_scene_node(FIGURE) and not page.client.has_scene_node(JOINTS)
        assert page.client.gui_by_label("Goal").value == "pose 1"  # the stored goal stays


def test_a_move_that_needs_too_much_torque_shows_the_joint_in_red():
    d = core.load(ROOT / "examples/fig4_four_chain.json")
    names = d.layout.axis_names
    with DesignerHarness(d.set_joint_values(FOUR_GOAL)) as h:
        page = h.page()
        page.press("Store this pose as a goal")
        h.session.set_joint_values(dict(zip(names, d.q_vector())))
        h.settle(page)
        page.choose("Speed", 2.0)
        page.press("Plan")
        text = _wait_plan(page)
        assert text.startswith("**Plan**: **not feasible**: infeasible: J1_q2 needs"), text
        motion = h.app._panels[page.client_id()].motion_tab.motion
        first = min(v["first_t"] for v in motion.violations() if v["kind"] == "torque")
        k = int(np.searchsorted(motion.t, first))
        # the red figure at the first moment a joint exceeds
        np.testing.assert_allclose(np.asarray(page.client.scene_node(FIRST).props["points"], dtype=float)
                                   .reshape(-1, 2, 3), _expected_figure(d, motion.q[k]), atol=1e-5)
        t = round(float(motion.t[k]), 1)
        k = int(np.searchsorted(motion.t, t))  # the sample the slider's step lands on
        if t != page.client.gui_by_label("Time (s)").value:  # (the figure shows t = 0 after planning)
            page.choose("Time (s)", t)
        colors = np.asarray(page.client.scene_node(JOINTS).props["colors"]).reshape(-1, 3)
        red = [names[i] for i in np.flatnonzero((colors == (230, 30, 30)).all(axis=1))]
        over = [n for i, n in enumerate(names) if abs(motion.tau[k, i]) > motion.limits[n]["effort"]]
        assert red == over  # red exactly where the torque exceeds the effort at that moment
        assert "J1_q2" in red or first != 0.0


def test_the_goal_can_be_a_task_target_for_the_end_effector():
    from designer.app._motion_tab import TASK_PREFIX

    d = (Design().place("robmat").attach("robmat", 1, ("m1", 4)).attach("robmat", 1, ("m2", 4))
         .attach("tool", 1, ("m3", 4)).set_floor("auto"))
    with DesignerHarness(d) as h:
        page = h.page()
        task = h.app.explorer.state().task
        assert task is not None
        name = task.target_names()[0]
        want = task.targets[0].point
        options = page.client.gui_by_label("Goal").props["options"]
        assert f"{TASK_PREFIX}{name}" in options, options
        page.choose("Goal", f"{TASK_PREFIX}{name}")
        page.press("Plan")
        text = _wait_plan(page)
        assert text.startswith("**Plan**"), text
        motion = h.app._panels[page.client_id()].motion_tab.motion
        assert motion is not None, text
        model = model_of(d)
        tool = model.labels[-1]
        np.testing.assert_allclose(model.fk(motion.q[-1])[model.labels.index(tool), :3, 3], want, atol=1e-4)
