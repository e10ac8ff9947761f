"""Issue 17, part C: what the page shows in the Physics, Surroundings, Pose and Explore parts (the harness)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from designer.core import load
from designer.examples import fig4_chain
from designer.physics import collisions, floor_height
from designer.testing import DesignerHarness, PageRefused

EX = Path(__file__).resolve().parents[1] / "examples"
DESIGNS = sorted(p for p in EX.glob("*.json") if json.loads(p.read_text()).get("format") == "modular-designer/design")


# ------------------------------------------------------------ item 7: floor
@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.stem)
def test_every_shipped_example_stands_on_a_floor_it_does_not_reach_into(path):
    d = load(path)
    assert d.env.floor is not None, f"{path.name} has no floor"
    assert collisions(d) == [], [c.describe(d) for c in collisions(d)]
    z = floor_height(d) if d.env.floor.z == "auto" else d.env.floor.z
    # It stands on it: the design's lowest point touches the floor (within 0.1 mm).
    lifted = d.with_environment(d.env.model_copy(update={"floor": d.env.floor.model_copy(update={"z": z + 2e-4})}))
    assert any(getattr(r, "is_floor", False) for c in collisions(lifted) for r in (c.a, c.b))


def test_the_ring_opened_from_files_has_the_floor_of_the_first_open():
    with DesignerHarness() as h:
        page = h.page()
        first = h.session.design.env
        z0 = page.floor_grid_z()
        page.open_example("fig3b_ring")
        assert h.session.design.env == first and first.floor is not None
        assert page.floor_grid_z() == pytest.approx(z0)
        assert "no floor" not in page.status()


def test_the_grid_is_drawn_at_the_floor_the_checks_use_and_not_without_one():
    with DesignerHarness() as h:
        page = h.page()
        page.open_example("fig4_six_chain")
        assert page.floor_grid_z() == pytest.approx(h.session.design.env.floor.z) == pytest.approx(-0.135)
        page.set_floor("at a height", -0.3)
        assert page.floor_grid_z() == pytest.approx(-0.3)
        page.set_floor("none")
        assert h.session.design.env.floor is None and page.floor_grid_z() is None  # no grid suggests a floor
        page.set_floor("under the root module")
        assert page.floor_grid_z() == pytest.approx(floor_height(h.session.design))
    with DesignerHarness(fig4_chain(1)) as h:  # a design without surroundings: no grid
        assert h.page().floor_grid_z() is None


# ------------------------------------------------------------- item 14: Pose
def test_volumes_read_in_litres_or_cubic_metres_to_three_significant_figures():
    from designer.app._posing_tab import parse_workspace_summary, volume_text

    assert volume_text(0.0910031) == "91.0 L"
    assert volume_text(0.000123456) == "0.123 L"
    assert volume_text(2.5) == "2.50 m^3"
    for v in (0.0910031, 0.000123456, 2.5):
        got = parse_workspace_summary(f"hull volume {volume_text(v)}.")["volume_cm3"]
        assert got == pytest.approx(v * 1e6, rel=5e-3)


def test_the_workspace_cloud_has_a_colour_bar_and_its_hull_as_a_toggle():
    from designer.model import Environment, Floor

    with DesignerHarness(fig4_chain(1).with_environment(Environment(floor=Floor(z="auto")))) as h:
        page = h.page()
        w = page.workspace()
        assert w["colorbar"] is None and not w["hull"]
        w = page.sample_workspace(800)
        assert "cm^3" not in w["text"] and " L." in w["text"], w["text"]
        assert w["volume_cm3"] > 0
        low, high = w["colorbar"]
        assert low == 0 and high > 0 and f"{high:.3g}" in w["text"]  # the bar's top is the highest value named
        assert not w["hull"]
        page.show_workspace_hull(True)
        w = page.workspace()
        assert w["hull"]
        node = page.client.scene_node("/posing/workspace_hull")
        v = np.asarray(node.props["vertices"], dtype=float).reshape(-1, 3)
        assert v.shape[0] >= 4 and np.all(np.isin(np.round(v, 5), np.round(w["cloud_points"], 5)).all(axis=1))
        page.show_workspace_hull(False)
        assert not page.workspace()["hull"]
        page.show_workspace_hull(True)
        page.press("Clear the workspace")
        w = page.workspace()
        assert w["colorbar"] is None and not w["hull"] and w["cloud_points"] is None


# --------------------------------------------- item 6: nothing unexplained
def _visible_targets(page) -> set[str]:
    c = page.client
    return {n.rsplit("/", 1)[1] for n in c.scene_names("/explore_targets/")
            if n.count("/") == 2 and not n.endswith("_frame") and c.is_visible(n)}


SMALL_TASK = {"format": "modular-designer/task", "version": 1, "title": "two points", "floor": {"z": "auto"},
              "targets": [{"name": "near", "position": [0.15, 0.0, 0.2], "tolerance": 0.005},
                          {"name": "far", "position": [0.1, 0.1, 0.2], "tolerance": 0.005}],
              "modules": {"robmat": 2}, "twists": 0}


def test_targets_show_only_once_a_task_is_chosen_each_labelled_with_its_name():
    with DesignerHarness() as h:
        page = h.page()
        assert _visible_targets(page) == set()  # a first open: no orange blobs over the design
        assert page.client.gui_value("Show targets in the 3-D view") is False
        page.upload_task("two.json", json.dumps(SMALL_TASK).encode())
        assert _visible_targets(page) == {"near", "far"}
        for name in ("near", "far"):
            label = page.client.scene_node(f"/explore_targets/{name}/label")
            assert label.props["text"] == f"target {name}" and page.client.is_visible(label.name)
        other = h.page()  # a page opened later sees them too (the shared view)
        assert _visible_targets(other) == {"near", "far"}
        page.show_task_targets(False)
        assert _visible_targets(page) == set()


def test_the_tool_handle_hides_when_another_tab_is_used():
    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()
        page.show_tool_handle(True)
        assert page.tool_handle_pose() is not None
        page.choose("Workspace samples", 500)  # the Pose tab's own controls keep it
        assert page.tool_handle_pose() is not None
        page.press("Reset pose")  # the Joints tab
        assert page.tool_handle_pose() is None
        assert page.client.gui_value("Show the tool handle") is False
        assert "handle hidden" in page.tool_status()["text"]
        page.show_tool_handle(True)
        assert page.tool_handle_pose() is not None
        page.move_slider(h.session.design.layout.axis_names[0], 20.0)  # a slider: the Joints tab too
        assert page.tool_handle_pose() is None


def test_end_effector_marks_are_not_red_like_a_collision():
    from designer.model import Design

    with DesignerHarness(Design().place("robmat", module_id="m1")) as h:
        page = h.page()
        ee = [n for n in page.client.scene_names("/design") if n.endswith("/ee_axes")]
        assert ee
        for n in ee:
            r, g, b = page.client.scene_node(n).props["origin_color"]
            assert b > r + 80, (n, (r, g, b))


def _on_screen(camera: dict, p) -> tuple[float, float, float]:
    """(u, v, depth) of world point p: u, v in 0..1 across the image (0, 0 top left)."""
    pos, look = np.asarray(camera["position"]), np.asarray(camera["look_at"])
    up = np.asarray(camera["up_direction"], dtype=float)
    f = (look - pos) / np.linalg.norm(look - pos)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u_ = np.cross(r, f)
    d = np.asarray(p) - pos
    z = d @ f
    t = np.tan(camera["fov"] / 2)
    aspect = camera["image_width"] / camera["image_height"]
    return 0.5 + (d @ r) / z / (t * aspect) / 2, 0.5 - (d @ u_) / z / t / 2, z


@pytest.mark.parametrize("example", ["fig3b_ring", "fig4_six_chain", "improv_arm"])
def test_a_new_obstacle_and_its_handle_appear_in_the_part_of_the_view_the_panel_leaves(example):
    with DesignerHarness() as h:
        page = h.page()
        page.open_example(example)  # (opening frames the design; then the user turns the view)
        page.client.set_camera(position=(0.32, -0.26, 0.24), look_at=(0.12, 0.045, 0.03), up=(0, 0, 1),
                               image_size=(1600, 1000), fov=np.radians(50))
        h.settle(page)
        name = page.add_obstacle("box")
        for node in (f"/environment/obstacle/{name}", f"/environment_handles/{name}"):
            u, v, z = _on_screen(page.client.camera, page.client.world_position(node))
            assert z > 0 and 0.02 < u < 0.65 and 0.02 < v < 0.98, (node, u, v)  # the panel covers u > 0.7


# ------------------------------------------------- item 5: physics in the view


def test_joints_near_or_over_their_torque_limit_are_marked_in_3d_by_band():
    from designer.app._scene import LOAD_BANDS
    from designer.physics import statics_summary

    with DesignerHarness(fig4_chain(3)) as h:
        page = h.page()
        ratios = statics_summary(h.session.design)["load_ratio"]
        marks = page.load_marks()
        joints: dict[str, float] = {}
        for a, r in ratios.items():
            if r is not None:
                j = a.rsplit("_q", 1)[0]
                joints[j] = max(joints.get(j, 0.0), r)
        want = {j: next(c for t, c, _b in LOAD_BANDS if r >= t) for j, r in joints.items() if r >= 0.5}
        assert want and any(r >= 1.0 for r in joints.values()), joints  # the chain overloads its first joint
        assert marks == want
        over = [j for j, r in joints.items() if r >= 1.0]
        for j in over:  # an overloaded joint says so in the view
            names = [n for n in page.client.scene_names("/design") if n.endswith(f"/load_{j}/label")]
            assert names and "over its torque limit" in page.client.scene_node(names[0]).props["text"]
        # A pose with less load: the marks follow (only the bands that changed are sent).
        page.open_example("fig4_two_chain")
        ratios = statics_summary(h.session.design)["load_ratio"]
        low = {a.rsplit("_q", 1)[0] for a, r in ratios.items() if r is not None and r >= 0.5}
        assert set(page.load_marks()) == low


def test_the_worst_case_has_show_this_pose_and_no_cut_off_dump():
    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()
        assert not page.client.gui_is_shown("Show this pose")
        text = page.worst_case()
        assert "..." not in text and "Pose:" not in text and "Show this pose" in text
        assert page.client.gui_is_shown("Show this pose")
        before = h.session.design.q_vector()
        page.press("Show this pose")
        after = h.session.design
        assert not np.allclose(after.q_vector(), before)
        worst = page._text_starting("**Worst case")
        axis, pct = worst.split("**: ", 1)[1].split(" at ", 1)[0], int(worst.split(" at ", 1)[1].split(" %")[0])
        from designer.physics import statics_summary

        assert statics_summary(after)["load_ratio"][axis] * 100 == pytest.approx(pct, abs=0.6)
        page.press("Undo")  # one undo step back
        assert np.allclose(h.session.design.q_vector(), before)


def test_the_load_chart_uses_the_panel_width_and_clips_no_label():
    import re

    from designer.app._views import load_chart_svg
    from designer.physics import statics_summary

    d = fig4_chain(3)
    svg = str(load_chart_svg(statics_summary(d)))
    assert 'width="100%"' in svg
    W = float(re.search(r'viewBox="0 0 ([\d.]+) ', svg).group(1))
    for m in re.finditer(r'<text x="([\d.]+)"[^>]*?(?:text-anchor="(\w+)")?[^>]*font-size="(\d+)">([^<]*)</text>', svg):
        x, anchor, size, t = float(m.group(1)), m.group(2), float(m.group(3)), m.group(4)
        w = len(t) * size * 0.62
        lo, hi = {"end": (x - w, x), "middle": (x - w / 2, x + w / 2)}.get(anchor, (x, x + w))
        assert lo >= -0.5 and hi <= W + 0.5, (t, lo, hi, W)


# ------------------------------------------------------------ item 13: Explore
def _record(hash_, k):
    return {"hash": hash_, "modules": 2, "types": {"robmat": 2},
            "score": {"feasible": True, "reached": 2, "min_manipulability": 1.0 / k, "torque_margin": 0.5},
            "design": {}, "targets": [{"target": "near", "reached": True}]}


def _show_results(h, records):
    from designer.app._events import PageEvent

    with h.app.explorer._lock:
        h.app.explorer._state["results"] = tuple(records)
    h.app.events.submit(PageEvent("task", -1, run=h.app._show_explore, acknowledge=False))
    h.settle()


def test_the_result_field_follows_rank_one_until_the_user_chooses_and_previews_the_choice():
    from designer.app._explore_tab import NO_CHOICE

    with DesignerHarness() as h:
        page = h.page()
        records = [_record(f"{k:02d}" + "a" * 62, k) for k in range(1, 4)]
        _show_results(h, records)
        value = page.client.gui_value("Result")
        assert value.startswith("1:") and "01aaaaaa" in value
        better = _record("00" + "b" * 62, 0.5)
        _show_results(h, [better] + records)  # nothing was chosen: rank 1 is still rank 1, without a word
        assert page.client.gui_value("Result").startswith("1:") and "00bbbbbb" in page.client.gui_value("Result")
        assert page.client.gui_value("Result") != NO_CHOICE
        preview = page._text_starting("**Preview**")
        assert preview.startswith("**Preview** of rank 1 (00bbbbbb)") and "reaches 2 of" in preview
        label = next(o for o in page.client.gui_by_label("Result").props["options"] if o.startswith("3:"))
        page.choose("Result", label)  # a choice of the user's: previewed before Open
        assert page._text_starting("**Preview**").startswith("**Preview** of rank 3 (02aaaaaa)")
        _show_results(h, [better, records[0]])  # it fell out: now the page says so
        assert page.client.gui_value("Result") == NO_CHOICE


def test_the_progress_line_gives_a_time_estimate():
    from types import SimpleNamespace

    from designer.app._explore_tab import eta_text, progress_markdown

    assert eta_text(SimpleNamespace(todo=1000, evaluated=400, rate=10.0)) == ", about 60 s left"
    assert eta_text(SimpleNamespace(todo=100000, evaluated=400, rate=10.0)) == ", about 2.8 h left"
    assert eta_text(SimpleNamespace(todo=1000, evaluated=0, rate=0.0)) == ""
    st = SimpleNamespace(task=None, source="x.json", running=True, phase="evaluating", size=3, evaluated=400,
                         todo=1000, rate=20.0, reaching=3, message="", error=False, results=())
    assert "about 30 s left" in progress_markdown(st)


def test_the_results_table_is_narrow_enough_for_the_panel():
    from designer.app._markup import shown_text

    with DesignerHarness() as h:
        page = h.page()
        _show_results(h, [_record(f"{k:02d}" + "c" * 62, k) for k in range(1, 11)])
        md = next(m for m in page.client.markdown_contents() if m.startswith("| # |"))
        rows = [ln for ln in md.splitlines() if ln.startswith("|")]
        assert len(rows) == 12
        # About 60 characters of 12-14 px text fit the large control panel without scrolling sideways.
        assert max(len(shown_text(r)) for r in rows) <= 60, max(rows, key=len)
        ranks = [r["rank"] for r in page.search_results()]
        assert ranks == [str(k) for k in range(1, 11)] and len({r["hash"] for r in page.search_results()}) == 10


def test_an_attach_elsewhere_leaves_the_torque_marks_as_they_are():
    """The marks are not re-made on every structural edit (that cost a few hundred
    messages per attach on a 128-module tree): only a mark whose joint changed is."""
    with DesignerHarness(fig4_chain(3)) as h:
        page = h.page()
        before = page.load_marks()
        assert before  # the chain overloads its first joint
        mark = page.client.mark()
        n = len(h.session.design.modules)
        for m, p in reversed(page.free_port_markers()):  # the first free port a tool fits at
            page.click_port(m, p)
            try:
                page.attach("tool", port=1)
                break
            except PageRefused:
                continue
        assert len(h.session.design.modules) == n + 1
        page.load_marks()  # settled: the Physics view that follows has run
        removed = [m for m in page.client.messages_since(mark)
                   if m.get("type") == "RemoveSceneNodeMessage" and "/load_" in m.get("name", "")]
        assert not removed, removed
