"""The 3-D view's behaviour through the harness (issue 17, items 1-4): the
camera the server sets, the selection marker's pose, the highlight, clicks,
the attach preview. What shows in a real browser is tests/test_browser_view.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from designer.app._camera import PANEL_PX, fit_camera, project

ROOT = Path(__file__).resolve().parent.parent


def _inside_free(page, points, width=640, height=480):
    px = page.in_free_view(points, width, height)
    free = width - PANEL_PX if width >= 576 else width
    return bool(np.all((px[:, 0] >= 0) & (px[:, 0] <= free) & (px[:, 1] >= 0) & (px[:, 1] <= height))), px


def _camera_messages(page) -> int:
    return sum(1 for m in page.client.messages if m.get("type", "").startswith("SetCamera"))


def test_fit_camera_puts_points_in_the_free_part():
    rng = np.random.default_rng(0)
    for _ in range(20):
        pts = rng.normal(size=(30, 3)) * rng.uniform(0.05, 1.0, 3) + rng.normal(size=3)
        for direction in ((1, -1.2, 0.9), (0, -1, 0), (1, 0, 0), (0, -0.02, 1)):
            for w, h in ((1600, 1000), (800, 700)):
                pose = fit_camera(pts, direction, np.radians(75), w, h)
                px = project(pts, pose, np.radians(75), w, h)
                assert px[:, 0].min() >= 0 and px[:, 0].max() <= w - PANEL_PX, (w, px[:, 0].min(), px[:, 0].max())
                assert px[:, 1].min() >= 0 and px[:, 1].max() <= h
                # It fills the free part: the robot is not a speck.
                assert np.ptp(px[:, 0]) > 0.25 * (w - PANEL_PX - 60) or np.ptp(px[:, 1]) > 0.25 * (h - 60)


def test_opening_frames_edits_keep_the_camera_fit_and_views(harness):
    page = harness.page()
    for example in ("fig4_six_chain", "improv_arm", "fig3b_ring"):
        page.open_example(example)
        ok, px = _inside_free(page, np.array(list(page.link_positions().values())))
        assert ok, (example, px)
    # Edits keep the user's camera: no camera message after an attach, a slider move, undo of an edit.
    page.client.set_camera(position=(2.0, 2.0, 2.0), look_at=(0.0, 0.0, 0.0))
    n = _camera_messages(page)
    page.click_port("m1", 2)
    page.attach("robmat", port=1)
    page.move_slider("J1_q1", 20.0)
    page.press("Undo")
    assert _camera_messages(page) == n
    # Undoing an open frames again (the design before it).
    page.open_example("fig4_six_chain")
    page.client.set_camera(position=(3.0, 0.0, 3.0), look_at=(0.0, 0.0, 0.0))
    n = _camera_messages(page)
    page.press("Undo")
    assert _camera_messages(page) > n
    ok, px = _inside_free(page, np.array(list(page.link_positions().values())))
    assert ok, px
    # Fit: from where the user looks now; the standard views look from their side.
    page.client.set_camera(position=(5.0, 1.0, 0.5), look_at=(0.0, 0.0, 0.0))
    page.set_view("Fit")
    cam = page.camera()
    d = cam["position"] - cam["look_at"]
    assert np.dot(d / np.linalg.norm(d), np.array([5.0, 1.0, 0.5]) / np.linalg.norm([5.0, 1.0, 0.5])) > 0.99
    assert _inside_free(page, np.array(list(page.link_positions().values())))[0]
    for view, axis in (("Front", (0, -1, 0)), ("Side", (1, 0, 0)), ("Top", (0, 0, 1)), ("Iso", (1, -1.2, 0.9))):
        page.set_view(view)
        cam = page.camera()
        d = cam["position"] - cam["look_at"]
        assert np.dot(d / np.linalg.norm(d), np.asarray(axis) / np.linalg.norm(axis)) > 0.99, view
        assert _inside_free(page, np.array(list(page.link_positions().values())))[0], view


def test_opening_an_uploaded_file_frames_it(harness):
    """An uploaded design is an open like an example's: framed in the part of the view the panel leaves."""
    page = harness.page()
    page.client.set_camera(position=(0.3, 0.2, 0.2), look_at=(0.0, 0.0, 0.0))  # far too near for the arm
    n = _camera_messages(page)
    page.upload("my_arm.json", (ROOT / "examples" / "improv_arm.json").read_bytes())
    assert len(harness.session.design.modules) == 8
    assert _camera_messages(page) > n
    ok, px = _inside_free(page, np.array(list(page.link_positions().values())))
    assert ok, px


def _port_world(harness, module, port):
    from designer.model import LinkRef, model_of

    d, poses = harness.session.design, harness.session.poses()
    t = d.type_of(module)
    link = [l.name for l in t.links].index(t.port(port).link)
    return poses[model_of(d).index[LinkRef(module, link)]] @ t.port(port).matrix


def test_a_selected_port_shows_at_its_live_pose(harness):
    page = harness.page()
    page.open_example("fig4_six_chain")
    page.move_slider("J1_q1", 35.0)
    for module, port in (("m2", 3), ("m5", 2)):
        page.click_port(module, port)
        marks = [n for n in page.selection_nodes() if n.endswith(f"/port{port}_selected")]
        assert len(marks) == 1, page.selection_nodes()
        assert marks[0].rsplit("/", 2)[-2].startswith(f"{module}:"), marks  # under the port's own link frame
        T = _port_world(harness, module, port)
        np.testing.assert_allclose(page.client.world_transform(marks[0])[:3, 3], T[:3, 3] + T[:3, 2] * 0.007, atol=1e-6)
    # It follows the link when a joint moves.
    page.move_slider("J1_q1", -40.0)
    T = _port_world(harness, "m5", 2)
    mark = [n for n in page.selection_nodes() if n.endswith("/port2_selected")][0]
    np.testing.assert_allclose(page.client.world_transform(mark)[:3, 3], T[:3, 3] + T[:3, 2] * 0.007, atol=1e-6)


def test_a_selected_module_is_highlighted_on_its_page_only(harness):
    page, other = harness.page(), harness.page()
    page.open_example("fig4_six_chain")
    page.click_module("m3")
    marks = page.selection_nodes()
    frames = {n for (m, _l), n in page.link_frames().items() if m == "m3"}
    assert marks and {n.rsplit("/", 1)[0] for n in marks} == frames, (marks, frames)
    for n in marks:
        props = page.client.scene_node(n).props
        assert 0 < props["opacity"] < 1 and tuple(props["color"]) != (0, 0, 0)
    assert other.selection_nodes() == []
    page.click_port("m1", 2)
    assert all(n.endswith("_selected") for n in page.selection_nodes())  # the highlight went with the selection


def test_a_click_through_a_port_selects_the_port_and_on_empty_space_clears(harness):
    page = harness.page()
    page.open_example("fig4_six_chain")
    # A click on m2's mesh whose ray passes m2's free port 3 (as where the marker is half in the face).
    T = _port_world(harness, "m2", 3)
    c, n = T[:3, 3] + T[:3, 2] * 0.007, T[:3, 2]
    page.click_module("m2", ray=(c + 0.5 * n + np.array([0.0, 0.0, 0.003]), -n))
    assert "m2:3" in page.selection_text(), page.selection_text()
    # From behind, port 3's face looks away: it does not take the click (the port facing the ray may).
    page.press("Clear selection")
    page.click_module("m2", ray=(c - 0.5 * n, n))
    assert "m2:3" not in page.selection_text(), page.selection_text()
    # A click in the view on a module keeps the selection; on empty space, clears it.
    page.click_module("m2")
    page.click_view(c + 0.5 * n, -n)
    assert page.selection_text().startswith("Selected module: **m2**")
    page.click_view((0.0, 0.0, 2.0), (0.0, 0.0, 1.0))
    assert page.selection_text().startswith("Nothing selected"), page.selection_text()
    assert page.selection_nodes() == []


def test_port_numbers_are_legible_and_hidden_behind_geometry(harness):
    page = harness.page()
    page.open_example("fig4_six_chain")
    page.click_module("m2")  # port numbers show on the selected module (tests/test_page_labels.py)
    labels = [n for n in page.client.scene_names("/design") if n.endswith("/label") and "/port" in n]
    assert labels
    for n in labels:
        props = page.client.scene_node(n).props
        assert props["font_size_mode"] == "screen" and 12 * props["font_screen_scale"] >= 12.5, props  # CSS px
        assert props["depth_test"], n  # a hidden face's number is not drawn through the module
        # Outside its marker (a depth-tested label inside the sphere would be hidden by it).
        marker = page.client.world_transform(n.rsplit("/", 1)[0])[:3, 3]
        assert np.linalg.norm(page.client.world_transform(n)[:3, 3] - marker) >= 0.009
    names = [n for n in page.client.scene_names("/design") if n.endswith("/name")]
    assert names and all(12 * page.client.scene_node(n).props["font_screen_scale"] >= 13 for n in names)


def test_marks_leave_no_empty_frames_behind(harness):
    """viser gives a page's own nodes anchors for their parents: an attached,
    highlighted module that is undone leaves no frame of it on that page."""
    page = harness.page()
    page.click_port(*page.free_port_markers()[-1])
    page.attach("robmat", port=1)
    new = harness.session.design.modules[-1].id
    assert page.selection_nodes() and any(m == new for m, _l in page.link_frames())
    page.press("Undo")
    assert not any(m == new for m, _l in page.link_frames()), page.link_frames()
    assert page.selection_nodes() == []
