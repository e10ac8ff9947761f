"""Every page ends on the design: failing views, racing sliders, browsers
that close early, many browsers at once."""

import json
import shutil
import threading
import time

import numpy as np
import pytest

from designer._resources import MESH_DIR
from designer.core import builtin_catalog
from designer.examples import fig4_chain
from designer.model import MeshLibrary
from designer.session import Session
from designer.testing import DesignerHarness, ViserTestClient


def _design_naming_mesh(mesh: str) -> bytes:
    t = builtin_catalog()["tool"].model_dump(mode="json")
    t["name"], t["links"][0]["mesh"] = "probe", mesh
    doc = json.loads(Session(fig4_chain(1)).design_json())
    doc["modules"].append({"id": "p1", "type": "probe"})
    doc["connections"].append({"a": {"module": "m2", "port": 1}, "b": {"module": "p1", "port": 1}, "twist": 0})
    doc["catalog"] = [t]
    return json.dumps(doc).encode()


def test_a_design_whose_mesh_cannot_be_read_is_refused_before_it_is_installed(tmp_path):
    (tmp_path / "bad.stl").write_bytes(b"not a mesh at all")
    session = Session(fig4_chain(2), meshes=MeshLibrary([MESH_DIR, tmp_path]), autosave=tmp_path / "a.json")
    with DesignerHarness(session=session) as h:
        page = h.page()
        why = page.upload("bad.json", _design_naming_mesh("bad.stl"), expect_refusal=True)
        assert "cannot be read as a mesh" in why and "probe" in why
        assert len(h.session.design.modules) == 4 and not h.session.can_undo()
        assert page.metrics()["modules"] == 4 and len(page.link_nodes()) == 8
        assert page.client.gui_by_label("Undo").disabled


def test_a_failing_view_does_not_leave_the_pages_stale(monkeypatch):
    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()

        def broken(*a, **k):
            raise RuntimeError("scene broke")

        monkeypatch.setattr(h.app.scene, "sync", broken)
        page.click_port("m2", 1)
        page.attach("robmat", 1)
        # The scene could not follow, but the panels did, and say so.
        assert len(h.session.design.modules) == 3
        assert page.metrics()["modules"] == 3 and page.aim().matrix.shape == (6, 5)
        assert not page.client.gui_by_label("Undo").disabled
        assert any("3-D view failed" in m for m in page.messages()) and not page.errors()


def test_two_browsers_moving_one_slider_end_on_the_designs_value():
    trials, stale = 30, 0
    with DesignerHarness(fig4_chain(1)) as h:
        a, b = h.page(), h.page()
        sa = a.client.gui_by_label("J1_q1", type="slider")
        sb = b.client.gui_by_label("J1_q1", type="slider")
        rng = np.random.default_rng(0)
        for _ in range(trials):
            va, vb = (float(x) for x in np.round(rng.uniform(-170, 170, 2), 1))
            na, nb = a._acks(), b._acks()
            a.client.set_gui_value(sa, va)
            time.sleep(0.02)
            b.client.set_gui_value(sb, vb)
            a.client.wait_for(lambda: a._acks() > na)  # both moves reached the server
            b.client.wait_for(lambda: b._acks() > nb)
            h.settle(quiet=0.05)
            want = round(float(np.degrees(h.session.design.q_vector()[0])), 6)
            shown = {round(a.slider_degrees("J1_q1"), 6), round(b.slider_degrees("J1_q1"), 6)}
            stale += shown != {want}
        assert stale == 0, f"{stale} of {trials} trials left a page showing another value than the design"


def test_browsers_that_close_at_once_leave_no_panel_behind():
    with DesignerHarness(fig4_chain(1)) as h:
        keep = h.page()
        h.settle()
        base = h.app.panel_count
        for _ in range(60):
            c = ViserTestClient.connect(h.port)  # the server has its camera message: a client now
            c.close()  # ... and it is gone before its panel is built (or just after)
        deadline = time.monotonic() + 10
        while h.app.panel_count != base and time.monotonic() < deadline:
            h.settle(quiet=0.05)
        assert h.app.panel_count == base == 1
        # Later edits refresh only the living page.
        keep.click_port("m2", 1)
        keep.attach("tool", 1)
        assert keep.metrics()["modules"] == 3


def test_every_click_is_acknowledged_while_many_browsers_drag():
    with DesignerHarness(fig4_chain(2)) as h:
        pages = [h.page() for _ in range(6)]
        stop = threading.Event()

        def drag(page, axis):
            el = page.client.gui_by_label(axis, type="slider")
            k = 0
            while not stop.is_set():
                page.client.set_gui_value(el, float((k * 7) % 170))
                k += 1
                time.sleep(0.005)

        axes = ["J1_q1", "J1_q2", "J3_q1", "J3_q3"]
        threads = [threading.Thread(target=drag, args=(p, ax), daemon=True) for p, ax in zip(pages[:4], axes)]
        for t in threads:
            t.start()
        try:
            for k in range(5):  # clicks from the two other pages are each answered
                pages[4].press("Random pose")
                pages[5].click_port("m4", 1)
        finally:
            stop.set()
            for t in threads:
                t.join()
        h.settle()
        d = h.session.design
        for p in pages:
            for i, ax in enumerate(d.layout.axis_names):
                assert p.slider_degrees(ax) == pytest.approx(np.degrees(d.q_vector()[i]), abs=1e-6)


def test_a_trusted_catalog_folders_meshes_are_shown(tmp_path):
    shutil.copy(MESH_DIR / "tool.stl", tmp_path / "probe.stl")
    session = Session(fig4_chain(1), meshes=MeshLibrary([MESH_DIR, tmp_path]))
    with DesignerHarness(session=session) as h:
        page = h.page()
        page.upload("probe.json", _design_naming_mesh("probe.stl"))
        page.client.wait_for(lambda: ("p1", "tool") in page.mesh_instances())


def test_a_click_on_a_port_another_page_just_took_is_answered():
    with DesignerHarness(fig4_chain(1)) as h:
        a, b = h.page(), h.page()
        b.click_port("m2", 1)
        b.attach("tool", 1)
        h.settle()
        # Page a's click was on its way as the marker went: the designer still answers it.
        marker = a.link_node("m2", "base") + "/port1"
        why = a._do(lambda: a.client.click_scene_node(marker, force=True), "a late click",
                    expect_refusal=True)
        assert "port m2:1 is no longer free" in why
        assert ("m2", 1) not in a.free_port_markers()


def test_harness_lookups_that_fail_name_a_few_candidates_not_thousands():
    from designer.core import Design

    d = Design().place("robmat")
    while len(d.modules) < 80:  # a long chain: hundreds of sliders and port markers
        d = d.attach("robmat", 1, (d.modules[-1].id, 4))
    with DesignerHarness(d) as h:
        page = h.page()
        for call in (lambda: page.client.gui_by_label("J9999_q1"), lambda: page.click_port("m7", 4),
                     lambda: page.click_module("m999"), lambda: page.open_example("no_such_example"),
                     lambda: h.session.design.module("m999")):
            with pytest.raises((LookupError, Exception)) as e:
                call()
            assert len(str(e.value)) < 400, str(e.value)
        with pytest.raises(KeyError, match="closest labels: .*J9_q1"):
            page.client.gui_by_label("J9_q11")
