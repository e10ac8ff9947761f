"""Issue 17, part C: what the page shows in the Physics, Surroundings, Pose and Explore parts (the harness)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from designer.core import design_document, dumps, load
from designer.examples import fig4_chain
from designer.physics import collisions, floor_height
from designer.testing import DesignerHarness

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
