"""The Surroundings tab: floor, obstacles added, dragged, resized, removed; all undoable and saved."""

import json

import numpy as np
import pytest

from designer.core import design_document, dumps
from designer.examples import fig4_chain
from designer.testing import DesignerHarness


def text(page, start):
    return next(m for m in page.client.markdown_contents() if m.startswith(start))


def test_add_drag_resize_and_remove_an_obstacle_in_the_page():
    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()
        assert text(page, "**No floor").startswith("**No floor.** Choose one")  # an old design: the page offers one
        page.set_floor("under the root module")
        assert h.session.design.env.floor.z == "auto" and text(page, "**Floor").startswith("**Floor** at z = -0.025 m")
        assert page.client.has_scene_node("/environment/floor")
        name = page.add_obstacle("box")
        assert name == "box1" and text(page, "**Collisions**") == "**Collisions**: none"
        start = np.array(h.session.design.env.obstacle(name).T_world)
        # Drag it into the arm in three steps: one drag, one undo step.
        path = []
        for x in (0.25, 0.18, 0.12):
            T = np.eye(4)
            T[:3, 3] = (x, 0.0, 0.06)
            path.append(T)
        page.drag_obstacle(name, path)
        assert np.allclose(h.session.design.env.obstacle(name).T_world, path[-1])
        assert np.allclose(page.obstacle_pose(name), path[-1], atol=1e-6)
        listed = text(page, "**Collisions**")
        assert "obstacle 'box1'" in listed and "m2.end (L4)" in listed
        red = page.link_color("m2", "end")
        assert red == (230, 30, 30)
        h.session.flush()  # autosaved like any other edit (moves are written at most twice a second)
        saved = json.loads(h.autosave.read_text())
        assert saved["environment"]["obstacles"][0]["T_world"][0][3] == pytest.approx(0.12)
        page.press("Undo")  # the whole drag
        assert np.allclose(h.session.design.env.obstacle(name).T_world, start)
        assert text(page, "**Collisions**") == "**Collisions**: none"
        assert page.link_color("m2", "end") != (230, 30, 30)
        # Resize it: a box of 5 cm.
        el = page.client.gui_by_label("Box size (m)")
        page._do(lambda: page.client.set_gui_value(el, (0.05, 0.05, 0.05)), "resizing")
        assert h.session.design.env.obstacle(name).shape.size == (0.05, 0.05, 0.05)
        page.press("Remove obstacle")
        assert h.session.design.env.obstacles == () and not page.client.has_scene_node(f"/environment/obstacle/{name}")
        page.set_floor("none")
        assert h.session.design.environment is None and not page.client.has_scene_node("/environment/floor")


def test_a_second_page_sees_the_obstacles_but_keeps_its_own_handle():
    with DesignerHarness(fig4_chain(1)) as h:
        a, b = h.page(), h.page()
        name = a.add_obstacle("sphere")
        h.settle()
        assert b.client.has_scene_node(f"/environment/obstacle/{name}")
        assert a.client.has_scene_node(f"/environment_handles/{name}")
        assert not b.client.has_scene_node(f"/environment_handles/{name}")


def test_a_mesh_obstacle_from_the_trusted_folders_is_added_drawn_and_checked():
    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()
        assert not page.client.gui_is_shown("Mesh file")
        page.choose("New obstacle's shape", "mesh")
        offered = page.client.gui_by_label("Mesh file").props["options"]
        assert page.client.gui_is_shown("Mesh file") and "platform.stl" in offered and "robmat_base.stl" in offered
        assert not any(o.startswith(("/", "..")) for o in offered)
        name = page.add_obstacle("mesh", "platform.stl")
        ob = h.session.design.env.obstacle(name)
        assert name == "mesh1" and ob.shape.file == "platform.stl"
        node = page.client.scene_node(f"/environment/obstacle/{name}")
        assert np.asarray(node.props["vertices"]).reshape(-1, 3).shape == (8, 3)  # drawn as its hull (a box)
        assert text(page, "**Collisions**") == "**Collisions**: none"  # set down beside the robot
        T = np.eye(4)
        T[:3, 3] = (0.12, 0.0, 0.06)
        page.drag_obstacle(name, [T])
        assert f"obstacle '{name}'" in text(page, "**Collisions**")
        page.press("Undo")
        assert text(page, "**Collisions**") == "**Collisions**: none"


def test_opening_a_design_without_a_floor_says_so_and_where_to_add_one():
    with DesignerHarness() as h:  # the default design stands on a floor
        page = h.page()
        # A file from before surroundings: loaded as it is (the shipped examples all have a floor).
        page.upload("old.json", dumps(design_document(fig4_chain(1))).encode())
        assert h.session.design.environment is None or h.session.design.environment.floor is None
        assert "opened old.json; it stands on no floor: the Surroundings tab adds one" in page.status()
        page.set_floor("under the root module")
        doc = h.session.design
        page.upload("with_floor.json", dumps(design_document(doc)).encode())
        assert page.status().endswith("opened with_floor.json")
