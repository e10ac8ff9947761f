"""The designer in a real browser: Debian's chromium driven by playwright.

The other web tests talk to the server over viser's websocket protocol
(``designer.testing``); this one loads the actual page (viser's bundled
React/three.js client) in headless chromium, which renders WebGL 2 in
software (SwiftShader), and checks that the page connects, shows the
design's scene and panel, and that an edit made by clicking in the page
reaches the server and comes back into the browser's three.js scene.

It never downloads a browser (no ``playwright install``): it uses
``/usr/bin/chromium`` and is skipped when that is missing.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import numpy as np
import pytest

from designer.testing._browser import CHROMIUM, CHROMIUM_ARGS, light_page_url

if not os.path.exists(CHROMIUM):
    pytest.skip(f"no chromium at {CHROMIUM} (apt-get install chromium) for the real-browser test",
                allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright pip package is not installed")


from .waiting import wait_until  # noqa: E402

# On 2 cores the page spends several seconds compiling shaders after load (more on a loaded machine).
SLOW = 180_000  # ms

# Read a node's pose from the browser's three.js scene: the object's world
# matrix with the root's display rotation (viser's +Z-up root node "")
# taken off, so it is in the same frame as the server's scene poses.
JS_POSE = """(name) => {
    const refs = window.__viserMutable.nodeRefFromName;
    const obj = refs[name], root = refs[""];
    if (!obj || !root) return null;
    obj.updateWorldMatrix(true, false);
    return {node: Array.from(obj.matrixWorld.elements), root: Array.from(root.matrixWorld.elements)};
}"""


def browser_pose(page, name: str) -> np.ndarray:
    m = page.evaluate(JS_POSE, name)
    assert m is not None, f"{name} is not in the browser's scene"
    node = np.array(m["node"]).reshape(4, 4).T  # three.js matrices are column-major
    root = np.array(m["root"]).reshape(4, 4).T
    return np.linalg.inv(root) @ node



@pytest.fixture
def browser_page(harness):
    user_data = tempfile.mkdtemp(prefix="designer-chromium-")
    console: list[tuple[str, str]] = []
    with sync_api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            user_data, executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True,
            viewport={"width": 1400, "height": 900})
        try:
            ctx.set_default_timeout(SLOW)
            page = ctx.new_page()
            page.on("console", lambda m: console.append((m.type, m.text)))
            page.on("pageerror", lambda e: console.append(("pageerror", str(e))))
            page.console_log = console  # type: ignore[attr-defined]
            yield page
        finally:
            # Shown by pytest when the test fails.
            print("browser console:", *(f"  {t}: {text}" for t, text in console), sep="\n")
            ctx.close()
            shutil.rmtree(user_data, ignore_errors=True)


def test_page_shows_design_and_drives_an_edit(harness, browser_page):
    page = browser_page
    # A websocket client (as a second tab) to read the server's scene: its names and poses.
    ref = harness.page()
    frames = ref.link_frames()  # (module, link) -> scene name (the scene mirrors the kinematic tree)
    links = sorted(frames.values())
    assert len(links) == 8
    page.goto(light_page_url(harness.url))

    # The client connects and the scene arrives: the design's link frames are
    # three.js objects in the browser's scene, and so are the batched link
    # meshes and a free port's marker.
    page.wait_for_function(
        "(names) => window.__viserMutable && names.every(n => window.__viserMutable.nodeRefFromName[n])",
        arg=links, timeout=SLOW)
    names = page.evaluate("() => Object.keys(window.__viserMutable.nodeRefFromName)")
    meshes = {g for g, _k, _c in ref.mesh_instances().values()}
    for n in (frames[("m1", "base")], frames[("m4", "end")], ref.port_marker("m2", 1), *meshes):
        assert n in names, n

    # The server sees the browser.
    wait_until(lambda: harness.app.server.get_clients(), 60, "the server sees no connected client")
    browser_ids = set(harness.app.server.get_clients())

    # The panel shows the AIM table: the AIM tab holds it, J1..J8 for Fig. 3(b).
    page.get_by_role("tab", name="Analysis").click()  # the AIM, graph, metrics and physics share a tab
    page.get_by_role("tab", name="AIM").click()
    aim = page.get_by_text("AIM (8 links x 8 joints)")
    aim.wait_for(state="visible", timeout=SLOW)
    table = page.locator("table").filter(has_text="J8")
    table.first.wait_for(state="visible", timeout=SLOW)
    assert "L8" in table.first.inner_text()

    before = browser_pose(page, frames[("m1", "end")])
    np.testing.assert_allclose(before, ref.link_pose("m1", "end"), atol=1e-6)
    assert not np.any(harness.session.design.q_vector())

    # One edit end to end: Joints tab, "Random pose".
    page.get_by_role("tab", name="Joints").click()
    page.get_by_role("button", name="Random pose").click(timeout=SLOW)

    # The server's design changed ...
    wait_until(lambda: np.any(harness.session.design.q_vector()), 120,
               "pressing Random pose in the browser did not change the design's joints")
    # ... and the browser's three.js scene follows the server's new poses.
    # (Our websocket client receives the new poses as the browser does.)
    wait_until(lambda: not np.allclose(ref.link_pose("m1", "end"), before, atol=1e-6), 120,
               "the server did not move m1:end after Random pose")
    harness.settle(ref)
    server_after = ref.link_pose("m1", "end")

    def browser_matches():
        return np.allclose(browser_pose(page, frames[("m1", "end")]), server_after, atol=1e-6)

    wait_until(browser_matches, 120, "the browser's m1:end did not move to the server's new pose")
    for (m, l), name in frames.items():
        np.testing.assert_allclose(browser_pose(page, name), ref.link_pose(m, l), atol=1e-6)

    # The browser (not only our websocket client) is still connected, and the
    # page logged no errors.
    assert browser_ids <= set(harness.app.server.get_clients())
    errors = [f"{t}: {text}" for t, text in page.console_log if t in ("error", "pageerror")]
    assert not errors, "browser console errors:\n" + "\n".join(errors)


def _free_motion(design, label: str, rng) -> np.ndarray:
    """Joint values near the design's that move link ``label`` and collide
    nowhere along the way (so a drag there is not stopped by a collision)."""
    from designer.core import model_of
    from designer.motion._ik import moving_axes
    from designer.physics import collision_model_of

    model = model_of(design)
    cm = collision_model_of(design)
    free, _ = moving_axes(model, model.labels.index(label))
    q0 = design.q_vector()
    for _ in range(500):
        q = q0.copy()
        q[free] = np.clip(q0[free] + rng.normal(0.0, 0.15, free.size), model.limits[free, 0], model.limits[free, 1])
        if all(not cm.contacts(model.fk(q0 + t * (q - q0))) for t in np.linspace(0.1, 1.0, 10)):
            return q
    raise AssertionError(f"no collision-free motion of {label} found")


JS_SEND_DRAG = """([owner, poses]) => {
    // What the browser's gizmo sends when the hand drags it (viser's own sender).
    const send = window.__viserMutable.sendMessage, name = '/posing/tool_handle';
    send({type: 'TransformControlsDragStartMessage', name, owner});
    for (const [wxyz, position] of poses) send({type: 'TransformControlsUpdateMessage', name, owner, wxyz, position});
    send({type: 'TransformControlsDragEndMessage', name, owner});
}"""

# A transform handle's pose as viser set it in the browser (its object's own
# position and quaternion, under its parent): the gizmo library keeps its own
# matrices, so the object's world matrix is not the handle's pose.
JS_LOCAL_POSE = """(name) => {
    const refs = window.__viserMutable.nodeRefFromName;
    const obj = refs[name], root = refs[""];
    if (!obj || !root || !obj.parent) return null;
    obj.parent.updateWorldMatrix(true, false);
    return {parent: Array.from(obj.parent.matrixWorld.elements), root: Array.from(root.matrixWorld.elements),
            position: obj.position.toArray(), xyzw: obj.quaternion.toArray()};
}"""


def browser_handle_pose(page, name: str) -> np.ndarray:
    from designer.testing._mirror import _pose_matrix

    m = page.evaluate(JS_LOCAL_POSE, name)
    assert m is not None, f"{name} is not in the browser's scene"
    parent = np.array(m["parent"]).reshape(4, 4).T
    root = np.array(m["root"]).reshape(4, 4).T
    x, y, z, w = m["xyzw"]
    return np.linalg.inv(root) @ parent @ _pose_matrix((w, x, y, z), m["position"])


JS_POINTS = """(name) => {
    const obj = window.__viserMutable.nodeRefFromName[name];
    if (!obj) return null;
    let n = null, colors = null;
    obj.traverse(c => { if (c.isPoints) { n = c.geometry.attributes.position.count;
                                           colors = c.geometry.attributes.color ? c.geometry.attributes.color.count : null; } });
    return {n, colors};
}"""


def test_tool_drag_and_workspace_in_the_browser(harness, browser_page):
    import re

    import viser.transforms as vtf

    from designer.core import _se3, model_of

    page = browser_page
    ref = harness.page()
    frames = ref.link_frames()
    page.goto(light_page_url(harness.url))
    page.wait_for_function(
        "(names) => window.__viserMutable && names.every(n => window.__viserMutable.nodeRefFromName[n])",
        arg=sorted(frames.values()), timeout=SLOW)
    wait_until(lambda: len(harness.app.server.get_clients()) >= 2, 60, "the server does not see the browser")
    browser_id = next(c for c in harness.app.server.get_clients() if c != ref.client_id())

    # The Pose tab: show the tool handle (L8, the ring's last end-effector) in the browser.
    page.get_by_role("tab", name="Pose").click()
    page.get_by_text("Show the tool handle").click(timeout=SLOW)
    handle = "/posing/tool_handle"
    page.wait_for_function("(n) => window.__viserMutable.nodeRefFromName[n]", arg=handle, timeout=SLOW)
    wait_until(lambda: np.allclose(browser_handle_pose(page, handle), ref.link_pose("m4", "end"), atol=1e-6), 120,
               "the browser's tool handle is not at the tool's pose")
    assert not ref.client.has_scene_node(handle)  # the browser's own handle

    # Drag it as the browser's gizmo does (the same websocket messages, sent by the page).
    design = harness.session.design
    model = model_of(design)
    link = model.labels.index("L8")
    T0 = model.fk(design.q_vector())[link]
    target = model.fk(_free_motion(design, "L8", np.random.default_rng(0)))[link]
    a, b = vtf.SE3.from_matrix(T0), vtf.SE3.from_matrix(target)
    step = (a.inverse() @ b).log()
    poses = [(a @ vtf.SE3.exp(step * t)) for t in np.linspace(0.1, 1.0, 10)]
    page.evaluate(JS_SEND_DRAG, [str(browser_id), [[[float(x) for x in p.rotation().wxyz], [float(x) for x in p.translation()]] for p in poses]])
    panel = harness.app.panel(browser_id)
    # Wait for the tool's pose (the status line may still describe an earlier step).
    wait_until(lambda: _se3.pose_error(model.fk(harness.session.design.q_vector())[link], T0)[0] > 0.002, 120,
               "the drag from the browser did not move the tool")
    harness.settle(ref)
    page.get_by_text(re.compile(r"L8 \(m4 end\): (reached|out of reach)")).first.wait_for(state="visible", timeout=SLOW)
    print("browser drag:", panel.posing_tab.tool_md.content)

    def browser_follows():
        return all(np.allclose(browser_pose(page, n), ref.link_pose(m, l), atol=1e-6) for (m, l), n in frames.items()) \
            and np.allclose(browser_handle_pose(page, handle), ref.link_pose("m4", "end"), atol=1e-5)

    wait_until(browser_follows, 120, "the browser's links (or its handle) do not show the server's poses after its drag")

    # A harness-driven drag from another page: the browser's links and its handle follow.
    before = ref.link_pose("m4", "end")
    r = ref.drag_tool("L8", [(a @ vtf.SE3.exp(step * t)).as_matrix() for t in np.linspace(0.9, 0.5, 4)])
    print("harness drag:", r)
    assert r["reached"] or r["distance_mm"] < 50, r
    assert not np.allclose(ref.link_pose("m4", "end"), before, atol=1e-6)
    wait_until(browser_follows, 120, "the browser's links (or its handle) do not follow a drag from another page")

    # The workspace view, pressed in the browser: the point cloud is a three.js object there.
    page.get_by_role("button", name="Sample the workspace").click(timeout=SLOW)
    page.wait_for_function("(n) => window.__viserMutable.nodeRefFromName[n]", arg="/posing/workspace", timeout=SLOW)
    harness.settle(ref)
    text = panel.posing_tab.ws_md.content
    n_points = int(text.split(" points from ")[0].rsplit(" ", 1)[-1])
    got = wait_until(lambda: page.evaluate(JS_POINTS, "/posing/workspace"), 120, "no points drawn")
    assert got["n"] == n_points and got["colors"] == n_points, (got, text)
    page.get_by_text("points from 3000 samples").first.wait_for(state="visible", timeout=SLOW)
    assert not ref.client.has_scene_node("/posing/workspace")  # the browser's own

    errors = [f"{t}: {text}" for t, text in page.console_log if t in ("error", "pageerror")]
    assert not errors, "browser console errors:\n" + "\n".join(errors)
