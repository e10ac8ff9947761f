"""Labels that do not pile up (issue 17, item 3), through the harness: port
numbers only on the selected module, module names where there is room on
the page's own canvas (the first of two labels on one spot wins, the
selected module's first), sorted out again when the camera moves."""

from __future__ import annotations

import re

import numpy as np

from designer.app._camera import CameraPose, project

from .waiting import wait_until

PORT_LABEL = re.compile(r"/port(\d+)/label$")
W, H = 800, 700


def _labels(page) -> list[str]:
    return [n for n in page.client.scene_names("/design")
            if (n.endswith("/name") or PORT_LABEL.search(n)) and page.client.is_visible(n)]


def _overlaps(page, cam) -> list[tuple[str, str]]:
    """Pairs of shown labels whose boxes meet on a W x H canvas seen from ``cam``
    (a label is about 7.5 px a character at scale 1, 17 px high)."""
    names = _labels(page)
    if not names:
        return []
    pts = np.array([page.client.world_transform(n)[:3, 3] for n in names])
    px = project(pts, cam, np.radians(75), W, H)
    boxes = []
    for n, (x, y) in zip(names, px):
        props = page.client.scene_node(n).props
        s = props["font_screen_scale"]
        hw, hh = 0.5 * (7.5 * len(props["text"]) * s + 6.0), 0.5 * 17.0 * s
        boxes.append((n, x - hw, x + hw, y - hh, y + hh))
    return [(a[0], b[0]) for i, a in enumerate(boxes) for b in boxes[i + 1:]
            if a[1] < b[2] and b[1] < a[2] and a[3] < b[4] and b[3] < a[4]]


def _look(page) -> CameraPose:
    """Send the camera the server framed the design with back as this page's own (a browser reports it)."""
    cam = page.camera()
    page.client.set_camera(position=cam["position"], look_at=cam["look_at"], fov=np.radians(75), image_size=(W, H))
    return CameraPose(cam["position"], cam["look_at"], np.array([0.0, 0.0, 1.0]))


def test_port_numbers_show_on_the_selected_module_and_labels_do_not_overlap(harness):
    page = harness.page()
    for example in ("fig4_six_chain", "improv_arm"):
        page.open_example(example)
        if example == "fig4_six_chain":
            page.press("Random pose")
        cam = _look(page)
        wait_until(lambda: not _overlaps(page, cam), 30, lambda: f"{example}: overlapping {_overlaps(page, cam)}")
        shown = _labels(page)
        assert not [n for n in shown if PORT_LABEL.search(n)], shown  # nothing selected: no port numbers
        assert [n for n in shown if n.endswith("/name")]  # names where there is room
    page.open_example("fig4_six_chain")
    cam = _look(page)
    page.click_module("m3")
    wait_until(lambda: not _overlaps(page, cam), 30, lambda: f"overlapping {_overlaps(page, cam)}")
    ports = [n for n in _labels(page) if PORT_LABEL.search(n)]
    assert ports, _labels(page)
    m3 = {n for (m, _l), n in page.link_frames().items() if m == "m3"}
    assert all(n.rsplit("/", 2)[0] in m3 for n in ports), ports  # the selected module's own
    names = [n for n in _labels(page) if n.endswith("/name")]
    assert any(n.rsplit("/", 1)[0] in m3 for n in names)  # the selected module is named, whatever overlaps
    # A selected port's own number shows first, whatever else would cover it.
    page.click_port("m2", 3)
    m2 = {n for (m, _l), n in page.link_frames().items() if m == "m2"}
    wait_until(lambda: any(n.endswith("/port3/label") and n.rsplit("/", 3)[0] in m2 for n in _labels(page))
               and not _overlaps(page, cam), 30, lambda: f"no m2:3 number in {_labels(page)}")
    page.click_module("m3")
    # Only the selected module named when the page asks so.
    page.client.set_gui_value("Name every module", False)
    wait_until(lambda: [n for n in _labels(page) if n.endswith("/name")] and
               all(n.rsplit("/", 1)[0] in m3 for n in _labels(page) if n.endswith("/name")), 30, "names of m3 only")


def test_moving_the_camera_sorts_the_labels_out_again(harness):
    page = harness.page()
    page.open_example("fig4_six_chain")
    cam = _look(page)
    wait_until(lambda: not _overlaps(page, cam), 30, "no overlap")
    before = set(_labels(page))
    # From far away every name falls on one spot: one is left.
    far = CameraPose(cam.look_at + (cam.position - cam.look_at) * 40.0, cam.look_at, cam.up)
    page.client.set_camera(position=far.position, look_at=far.look_at, fov=np.radians(75), image_size=(W, H))
    wait_until(lambda: len(_labels(page)) < len(before) and not _overlaps(page, far), 30,
               lambda: f"still {len(_labels(page))} labels from far away")
