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
JS_NAMES = """(pattern) => {
    const re = new RegExp(pattern);
    return Object.keys(window.__viserMutable.nodeRefFromName).filter((n) => n.startsWith("/design/") && re.test(n));
}"""
JS_PLACE = """(items) => {
    const m = window.__viserMutable, cam = m.camera;
    if (!cam || !m.canvas) return null;
    m.requestRender();
    const r = m.canvas.getBoundingClientRect();
    cam.updateMatrixWorld();
    return items.map(([name, parent, local]) => {
        const obj = m.nodeRefFromName[parent];
        if (!obj) return [0, 0, -1];
        obj.updateWorldMatrix(true, false);
        const w = new obj.position.constructor(...local).applyMatrix4(obj.matrixWorld);
        const depth = -w.clone().applyMatrix4(cam.matrixWorldInverse).z;
        const v = w.project(cam);
        return [r.left + (v.x + 1) / 2 * r.width, r.top + (1 - v.y) / 2 * r.height, depth];
    });
}"""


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
    # Labels: the ones the browser holds, placed by their parent node in the browser (a label has no
    # node of its own there) and projected by the browser's own camera; port numbers on m2 only.

    def settled():
        names = page.evaluate(JS_NAMES, LABELS) or []
        specs = {sp.name: sp for sp in panel.labels.shown}
        items = [[n, n.rsplit("/", 1)[0], [float(v) for v in specs[n].local]] for n in names if n in specs]
        px = page.evaluate(JS_PLACE, items) or [] if items else []
        labels = [{"name": n, "x": x, "y": y} for (n, _p, _l), (x, y, depth) in zip(items, px) if depth > 0]
        texts.update({n: specs[n].text for n, _p, _l in items})
        last[:] = [len(names), len(specs), len(items), _overlapping(labels, texts)]
        return labels if labels and not last[3] else None

    texts: dict = {}
    last: list = []
    labels = wait_until(settled, 60, lambda: f"labels in the browser (held, sent, both, overlapping): {last}")
    ports = [lb["name"] for lb in labels if re.search(r"/port\d+/label$", lb["name"])]
    assert ports and all(re.search(r"/m2:[^/]+/port\d+/label$", n) for n in ports), ports
    # Attach in the browser: the ghost goes.
    page.get_by_role("button", name="Attach").click()
    wait_until(lambda: not [g for g in _nodes(page, "/attach_ghost/", r"/new_\d+$") if g["shown"]], 120,
               "the ghost gone after Attach")
    assert len(harness.session.design.modules) == 7
