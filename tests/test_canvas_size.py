"""The canvas's size in CSS pixels, as the page's script reports it, sizes framing and labels.

viser's camera message gives the canvas's drawing buffer: CSS pixels times the device pixel ratio (2 on
most laptop screens; viser lowers it while frames are slow). Framed at that size, a robot on a laptop's
screen was framed for a canvas twice as wide as the one shown, and ran behind the panel.
What a real browser reports is tests/test_browser_view.py (it renders at a ratio of 0.25)."""

from __future__ import annotations

import numpy as np

from designer.app._camera import PANEL_PX, page_canvas

from .test_linking import _bus
from .waiting import wait_until


def _behind_the_panel(page, width, height) -> int:
    px = page.in_free_view(np.array(list(page.link_positions().values())), width, height)
    out = (px[:, 0] < 0) | (px[:, 0] > width - PANEL_PX) | (px[:, 1] < 0) | (px[:, 1] > height)
    return int(out.sum())


def _camera_messages(page) -> int:
    return sum(1 for m in page.client.messages if m.get("type", "").startswith("SetCamera"))


def test_a_high_dpi_page_is_framed_for_its_css_size(harness):
    page = harness.page()
    page.client.set_camera(image_size=(3200, 2000))  # a 1600 x 1000 canvas at a device pixel ratio of 2
    page.open_example("fig4_six_chain")
    assert _behind_the_panel(page, 1600, 1000) > 0  # framed for a 3200 px wide canvas: what the user saw
    n = _camera_messages(page)
    _bus(page, "1 canvas 1600x1000")
    wait_until(lambda: _camera_messages(page) > n, 10, "the page was not framed again for its CSS size")
    wait_until(lambda: _behind_the_panel(page, 1600, 1000) == 0, 10,
               lambda: f"{_behind_the_panel(page, 1600, 1000)} links behind the panel after the report")
    panel = next(iter(harness.app._panels.values()))
    assert panel.canvas_css == (1600, 1000) and page_canvas(panel.client, panel.canvas_css) == (1600.0, 1000.0)
    # The View buttons and the next open use the reported size too.
    page.set_view("Front")
    assert _behind_the_panel(page, 1600, 1000) == 0
    page.open_example("improv_arm")
    assert _behind_the_panel(page, 1600, 1000) == 0


def test_a_report_after_the_user_moved_the_camera_keeps_the_users_camera(harness):
    page = harness.page()
    page.open_example("fig4_six_chain")
    page.client.set_camera(position=(2.0, 2.0, 2.0), look_at=(0.0, 0.0, 0.0))
    page.move_slider("J1_q1", 5.0)  # acknowledged: the camera message arrived before it
    n = _camera_messages(page)
    _bus(page, "1 canvas 900x600")
    page.move_slider("J1_q1", 10.0)  # the report was handled before this move
    assert _camera_messages(page) == n
    for bad in ("1 canvas 0x600", "1 canvas 900x", "1 canvas 99999999x600", "canvas 900x600", "1 canvas -9x5"):
        _bus(page, bad)  # ignored: not the script's form
    page.move_slider("J1_q1", 15.0)
    panel = next(iter(harness.app._panels.values()))
    assert panel.canvas_css == (900, 600)
