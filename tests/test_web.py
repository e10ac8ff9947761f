"""The web designer, driven through designer.testing as a browser would."""

import json
import os
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from designer.core import Design, LinkRef, load, model_of
from designer.testing import DesignerHarness, PageRefused, ViserTestClient

from .test_aim import aim_graph, paper_graph, same_up_to_renumbering
from .waiting import wait_until

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def harness():
    with DesignerHarness() as h:
        yield h


def page_aim_is_paper(page) -> bool:
    a = page.aim()
    return same_up_to_renumbering(aim_graph(a.matrix, a.link_types, a.joint_types), paper_graph())


def test_opens_on_default_design_with_paper_aim(harness):
    page = harness.page()
    assert page_aim_is_paper(page)
    assert page.aim().joint_types == ("s", "c", "s", "c", "s", "c", "c", "s")
    assert len(page.link_nodes()) == 8
    m = page.metrics()
    assert m["modules"] == 4 and m["loops"] == 1 and m["complexity"] == 16
    svg = page.graph_svg()
    # One circle per link; per joint one drawn line (s) or two (c), each named by its joint
    # (the joint's group also holds a transparent line to point at, app/_linking.py).
    assert len(re.findall(r"<circle[^>]*data-link=", svg)) == 8
    assert len(re.findall(r"<line[^>]*data-joint=", svg)) == 4 + 2 * 4
    # Scene poses are the design's forward kinematics.
    d = harness.session.design
    model = model_of(d)
    P = model.fk(d.q_vector())
    for i, l in enumerate(model.links):
        assert np.allclose(page.link_pose(l.module, d.type_of(l.module).links[l.index].name), P[i], atol=1e-5)


def test_build_fig3b_port_by_port_in_the_page():
    with DesignerHarness(Design()) as h:
        page = h.page()
        assert "empty" in page.selection_text()
        page.choose("Module type", "robmat")
        page.press("Place as new molecule")
        page.click_port("m1", 4); page.attach("robmat", 4)
        page.click_port("m1", 6); page.attach("robmat", 5)
        page.click_port("m3", 4); page.attach("robmat", 1, twist=2)
        assert page.errors() == []
        # A closing connection with the wrong twist is refused, with why, and nothing changes.
        page.click_port("m2", 5); page.click_port("m4", 2)
        before = h.session.design
        why = page.connect_selected(twist=0, expect_refusal=True)
        assert "twist 2 would close it" in why
        assert h.session.design == before
        page.connect_selected(twist=2)
        assert page_aim_is_paper(page)
        assert page.metrics()["loops"] == 1
        assert ("m2", 5) not in page.free_port_markers() and ("m4", 2) not in page.free_port_markers()


def test_refusals_show_in_page_and_change_nothing(harness):
    page = harness.page()
    before = harness.session.design
    assert "select a free port first" in page.press("Attach", expect_refusal=True)  # nothing selected
    assert "select two free ports" in page.press("Connect selected ports", expect_refusal=True)
    assert "broken.json: not valid JSON" in page.upload("broken.json", b"{not json", expect_refusal=True)
    why = page.upload("bad.json", json.dumps({"format": "modular-designer/design", "version": 1,
                                              "modules": [{"id": "a", "type": "nope"}]}).encode(), expect_refusal=True)
    assert "unknown module type 'nope'" in why
    with pytest.raises(PageRefused, match="select a free port first"):  # unexpected refusals raise
        page.press("Attach")
    with pytest.raises(AssertionError, match="expected the page to refuse"):
        page.press("Reset pose", expect_refusal=True)
    assert harness.session.design == before
    assert page_aim_is_paper(page)


def test_slider_moves_the_robot_live(harness):
    page = harness.page()
    page.open_example("fig4_two_chain")
    T0 = page.link_pose("m1", "end")
    page.move_slider("J1_q1", 30.0)
    T1 = page.link_pose("m1", "end")
    d = harness.session.design
    assert np.isclose(d.q_vector()[0], np.radians(30.0))
    model = model_of(d)
    assert np.allclose(T1, model.fk(d.q_vector())[model.index[LinkRef("m1", 1)]], atol=1e-5)
    assert not np.allclose(T0, T1)
    page.press("Reset pose")
    assert np.allclose(page.link_pose("m1", "end"), T0, atol=1e-5)
    assert page.slider_degrees("J1_q1") == 0.0


def test_two_browsers_share_the_design_but_not_the_selection(harness):
    a, b = harness.page(), harness.page()
    a.open_example("fig4_two_chain")
    harness.settle()
    b.client.wait_for(lambda: b.aim().matrix.shape == (4, 3))
    a.click_port("m2", 5)  # (the example stands on a floor: m2:1 points into it)
    assert "m2:5" in a.selection_text() and "m2:5" not in b.selection_text()
    a.attach("robmat", 1)
    b.client.wait_for(lambda: b.aim().matrix.shape == (6, 5))
    assert len(b.link_nodes()) == 6
    b.move_slider("J1_q2", -20.0)
    a.client.wait_for(lambda: abs(a.slider_degrees("J1_q2") + 20.0) < 1e-6)


def test_concurrent_slider_moves_keep_the_session_consistent(harness):
    pages = [harness.page() for _ in range(3)]
    pages[0].open_example("fig4_four_chain")
    harness.settle()
    axes = ["J1_q1", "J3_q3", "J5_q1"]

    def drag(p, axis):
        for v in np.linspace(-40, 40, 15):
            p.client.set_gui_value(p.client.gui_by_label(axis, type="slider"), float(v))

    ts = [threading.Thread(target=drag, args=(p, ax)) for p, ax in zip(pages, axes)]
    [t.start() for t in ts]
    [t.join() for t in ts]

    def final_pose_reached():
        d = harness.session.design
        q = dict(zip(d.layout.axis_names, np.degrees(d.q_vector())))
        return all(np.isclose(q[ax], 40.0) for ax in axes)

    # Events are handled on a thread pool, possibly out of order; the last
    # value each browser sent must win.
    try:
        wait_until(final_pose_reached, 120, "the last value each browser sent did not win")
    except AssertionError:
        pass  # said below, with the values
    d = harness.session.design
    q = dict(zip(d.layout.axis_names, np.degrees(d.q_vector())))
    assert final_pose_reached(), {ax: q[ax] for ax in axes}
    for p in pages:  # every page shows the final pose
        p.client.wait_for(lambda c: all(abs(float(c.gui_by_label(ax, type="slider").value) - 40.0) < 1e-6
                                        for ax in axes))


def test_undo_redo_every_edit(harness):
    page = harness.page()
    page.open_example("fig4_two_chain")
    page.click_port("m2", 5)  # (the example stands on a floor: m2:1 points into it)
    page.attach("tool", 1)
    assert page.metrics()["modules"] == 3
    page.press("Undo")
    assert page.metrics()["modules"] == 2
    page.press("Redo")
    assert page.metrics()["modules"] == 3
    page.press("Undo"); page.press("Undo")
    assert page_aim_is_paper(page)  # back to the default design


def test_remove_says_what_floats_away(harness):
    page = harness.page()
    page.open_example("fig4_four_chain")
    page.click_module("m2")
    text = page.remove_selected(confirm=False)
    assert text == "Remove **m2** and what would float away with it: **m3, m4**?"
    assert page.metrics()["modules"] == 4  # cancelled
    page.click_module("m2")
    page.remove_selected(confirm=True)
    assert page.metrics()["modules"] == 1


def test_files_download_and_upload_round_trip(harness):
    page = harness.page()
    page.open_example("fig5_platforms")
    aim = page.download("Download AIM JSON")
    assert load(aim, "dl") == harness.session.design
    urdf = page.download("Download URDF")
    assert urdf.startswith(b"<?xml") or b"<robot" in urdf[:400]
    page.open_example("fig4_two_chain")
    page.upload("mine.aim.json", aim)
    assert page.metrics()["modules"] == 9


def test_closed_chain_sliders_follow_the_closure():
    d = Design().place("robmat").attach("robmat", 1, ("m1", 1)).attach("robmat", 1, ("m1", 4))
    d = d.connect(("m2", 4), ("m3", 4))
    with DesignerHarness(d) as h:
        page = h.page()
        page.move_slider("J1_q1", 10.0)
        design = h.session.design
        m = model_of(design)
        assert np.linalg.norm(m.closure_residual(m.fk(design.q_vector()))) < 1e-6
        assert np.isclose(np.degrees(design.q_vector()[0]), 10.0)
        # Other loop axes moved, and the page shows them.
        others = [n for n in design.layout.axis_names if n != "J1_q1"]
        moved = [n for n in others if abs(page.slider_degrees(n)) > 1e-3]
        assert moved


def test_autosave_survives_a_killed_server(tmp_path):
    autosave = tmp_path / "autosave.json"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "designer.cli", "serve", "--port", "0", "--autosave", str(autosave)]

    def start():
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        port = None
        lines = []
        for line in p.stdout:
            lines.append(line)
            if "running at" in line:  # http://127.0.0.1:PORT/?token=... (required on loopback too)
                port = line.split("running at ", 1)[1].split()[0]
                break
        assert port, "".join(lines)
        return p, port, lines

    p, port, lines = start()
    try:
        assert any(str(autosave) in l for l in lines) or str(autosave) in p.stdout.readline()
        with ViserTestClient.connect(port) as c:
            c.wait_for(lambda: c.gui_by_label("Open example"))
            c.set_gui_value("Example", "fig4_six_chain")
            c.click_button("Open example")
            c.wait_for(lambda: json.loads(autosave.read_text())["modules"].__len__() == 6, timeout=60)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    p, port, lines = start()
    try:
        with ViserTestClient.connect(port) as c:
            c.wait_for(lambda: any(m.startswith("**AIM** (12 links") for m in c.markdown_contents()), timeout=60)
        assert any("restored" in l for l in lines)
    finally:
        p.terminate()
        p.wait()


def test_each_link_mesh_is_drawn_once_per_geometry_at_its_links_pose(harness):
    page = harness.page()
    page.open_example("fig5_platforms")
    page.move_slider("J2_q1", 25.0)
    harness.settle()
    inst = page.mesh_instances()
    d = harness.session.design
    assert len(inst) == sum(len(d.type_of(m.id).links) for m in d.modules)
    groups = {g for g, _k, _c in inst.values()}
    assert len(groups) == 3  # platform plate, robmat base, robmat end: three geometries, sent once each
    for (m, link), _ in inst.items():  # every instance sits where its link's frame is
        assert np.allclose(page.mesh_pose(m, link), page.link_pose(m, link), atol=1e-5)
    mesh_msgs = [x for x in page.client.messages if x.get("type") in ("MeshMessage", "BatchedMeshesMessage")
                 and x["name"].startswith("/design")  # (the floor and obstacles are drawn apart)
                 and not x["name"].endswith("/linked_highlight")]  # the moved slider's joint, lit (app/_linking.py)
    # Opening the example sent the platform's geometry; the robmat ones were sent once, at connect.
    assert sorted(x["name"] for x in mesh_msgs) == sorted(groups)
