"""The attach ghost and the labels as a user sees them, in a real browser
(issue 17, items 4 and 3): Debian's chromium driven by playwright, as
tests/test_browser_view.py does (skipped without it). What is checked is
what the browser holds and where its own camera puts it: the ghost at the
selected port, translucent and green, gone after Attach; the labels it
draws, none over another on its canvas, port numbers on the selected
module only."""

from __future__ import annotations

import re

import pytest

from designer.app._camera import PANEL_PX

from .test_browser_view import SLOW, _open_page, browser  # noqa: F401 - the fixture
from .waiting import wait_until

pytestmark = pytest.mark.slow

JS_NODES = """([prefix, pattern]) => {
    const m = window.__viserMutable, cam = m.camera;
    if (!cam || !m.canvas) return null;
    m.requestRender();
    const r = m.canvas.getBoundingClientRect();
    cam.updateMatrixWorld();
    const re = new RegExp(pattern);
    const out = [];
    for (const [name, obj] of Object.entries(m.nodeRefFromName)) {
        if (!name.startsWith(prefix) || !re.test(name) || !obj) continue;
        let shown = true;
        for (let o = obj; o; o = o.parent) if (o.visible === false) shown = false;
        obj.updateWorldMatrix(true, false);
        const w = obj.getWorldPosition(new obj.position.constructor());
        const depth = -w.clone().applyMatrix4(cam.matrixWorldInverse).z;
        const v = w.project(cam);
        let mat = null;
        obj.traverse((o) => { if (!mat && o.material) mat = o.material; });
        out.push({name, shown, depth, x: r.left + (v.x + 1) / 2 * r.width, y: r.top + (1 - v.y) / 2 * r.height,
                  opacity: mat ? mat.opacity : null, color: mat && mat.color ? [mat.color.r, mat.color.g, mat.color.b] : null});
    }
    return out;
}"""
LABELS = r"(/name|/port\d+/label)$"


def _nodes(page, prefix, pattern=".*"):
    return page.evaluate(JS_NODES, [prefix, pattern]) or []


def _browser_panel(harness, ref):
    mine = ref.client_id()
    return next(p for cid, p in harness.app._panels.items() if cid != mine)


def _overlapping(labels, texts):
    boxes = []
    for lb in labels:
        text = texts.get(lb["name"], "")
        scale = 1.2 if lb["name"].endswith("/name") else 1.1
        hw, hh = 0.5 * (7.5 * len(text) * scale + 6.0), 0.5 * 17.0 * scale
        boxes.append((lb["name"], lb["x"] - hw, lb["x"] + hw, lb["y"] - hh, lb["y"] + hh))
    return [(a[0], b[0]) for i, a in enumerate(boxes) for b in boxes[i + 1:]
            if a[1] < b[2] and b[1] < a[2] and a[3] < b[4] and b[3] < a[4]]


@pytest.mark.parametrize("width,height", [(1600, 1000), (800, 700)])
def test_the_ghost_shows_at_the_port_and_labels_do_not_overlap(harness, browser, width, height):  # noqa: F811
    from designer.app._events import PageEvent

    page, ref = _open_page(harness, browser, width, height)
    ref.open_example("fig4_six_chain")
    page.wait_for_function("(names) => names.every(n => window.__viserMutable.nodeRefFromName[n])",
                           arg=ref.link_nodes(), timeout=SLOW)
    panel = _browser_panel(harness, ref)
    harness.app.events.submit(PageEvent("action", panel.client.client_id, extra={"port_click": ("m2", 3)}))
    harness.settle()
    # The ghost: the browser has it, shown, translucent, green, in the free part of its view.
    ghost = wait_until(lambda: [g for g in _nodes(page, "/attach_ghost/", r"/new_\d+$") if g["shown"]], 120,
                       "the ghost in the browser")
    assert len(ghost) == 2, ghost
    right = width - PANEL_PX if width >= 576 else width
    for g in ghost:
        assert 0 < g["opacity"] < 1, g
        r, gr, b = g["color"]
        assert gr > r and gr > b, g  # green: it fits
        assert 0 <= g["x"] <= right and 0 <= g["y"] <= height and g["depth"] > 0, (g, right)
    # Labels: port numbers on m2 (the selected port's module) only; none over another on this canvas.
    texts = {}
    for n in harness.app.scene._links.values():
        texts[f"{n.name}/name"] = n.name.rsplit("/", 1)[-1].split(":")[0]
    for m in harness.session.design.modules:
        for p in harness.session.design.free_ports(m.id):
            marker = ref.port_marker(m.id, p)
            if marker:
                texts[f"{marker}/label"] = str(p)

    def settled():
        labels = [lb for lb in _nodes(page, "/design", LABELS) if lb["shown"] and lb["depth"] > 0]
        return labels if labels and not _overlapping(labels, texts) else None

    labels = wait_until(settled, 60, lambda: f"overlapping labels: {_overlapping(_nodes(page, '/design', LABELS), texts)}")
    ports = [lb["name"] for lb in labels if re.search(r"/port\d+/label$", lb["name"])]
    assert ports and all(re.search(r"/m2:[^/]+/port\d+/label$", n) for n in ports), ports
    # Attach in the browser: the ghost goes.
    page.get_by_role("button", name="Attach").click()
    wait_until(lambda: not [g for g in _nodes(page, "/attach_ghost/", r"/new_\d+$") if g["shown"]], 120,
               "the ghost gone after Attach")
    assert len(harness.session.design.modules) == 7
