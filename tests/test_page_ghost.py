"""The attach preview and which ports can take a module, through the harness
(issue 17, items 4 and 3): the ghost is posed as Attach poses the module,
green where it fits and red where Attach would refuse (naming the pair),
follows the Build controls and goes on Attach, deselect and another tab;
a free port where nothing fits is drawn grey and says why."""

from __future__ import annotations

import numpy as np

from designer.app._ghost import GHOST_ROOT, STEP_OPTIONS
from designer.app._scene import BLOCKED_PORT_COLOR, FREE_PORT_COLOR
from designer.model import LinkRef, PortRef, model_of
from designer.physics import CollisionError, attach_checked

from .waiting import wait_until

GREEN, RED = (40, 200, 90), (230, 30, 30)


def _ghost(page) -> dict[str, np.ndarray]:
    return {n.rsplit("/", 1)[-1]: page.client.world_transform(n)
            for n in page.client.scene_names(GHOST_ROOT) if n != GHOST_ROOT}


def _color(page, name) -> tuple:
    return tuple(int(c) for c in page.client.scene_node(f"{GHOST_ROOT}/{name}").props["color"])


def _preview_text(page) -> str | None:
    """The preview line of the Build tab, if shown."""
    from designer.app._markup import shown_text

    for el in page.client.gui_elements("markdown"):
        md = el.props.get("_markdown") or ""
        if md.startswith("**Preview") and el.visible:
            return shown_text(md)
    return None


def _new_link_poses(harness, module) -> dict[str, np.ndarray]:
    d, poses = harness.session.design, harness.session.poses()
    model = model_of(d)
    return {f"new_{k}": poses[model.index[LinkRef(module, k)]] for k in range(len(d.type_of(module).links))}


def _step(page, forward=True) -> None:
    el = page.client.gui_by_label("Try")
    value = STEP_OPTIONS[1] if forward else STEP_OPTIONS[0]
    page._do(lambda: page.client.send_message({"type": "GuiUpdateMessage", "uuid": el.uuid,
                                               "updates": {"value": value}}), f"pressing {value}")
    page.harness.settle(page)


def test_the_ghost_is_where_attach_puts_the_module_and_follows_the_controls(harness):
    page, other = harness.page(), harness.page()
    page.open_example("fig4_six_chain")
    page.move_slider("J1_q1", 30.0)  # not the rest pose: the ghost is at the live pose
    page.click_port("m2", 3)
    harness.settle(page)
    ghost = _ghost(page)
    assert set(ghost) == {"new_0", "new_1"}, ghost  # a robmat's two prisms
    assert all(_color(page, n) == GREEN for n in ghost)
    assert 0 < page.client.scene_node(f"{GHOST_ROOT}/new_0").props["opacity"] < 1
    assert "fits" in _preview_text(page)
    assert _ghost(other) == {}  # another page's selection shows nothing here
    # Next: another port or twist of the new module; the ghost follows.
    _step(page)
    choice = (page.client.gui_by_label("Its port").value, page.client.gui_by_label("Twist (quarter turns)").value)
    assert choice != ("1", "0")
    moved = _ghost(page)
    assert not all(np.allclose(moved[n], ghost[n]) for n in ghost)
    _step(page, forward=False)
    _step(page)
    np.testing.assert_allclose(_ghost(page)["new_1"], moved["new_1"], atol=1e-9)
    # Attach poses the module exactly where the ghost was, and the ghost goes.
    page.press("Attach")
    new = harness.session.design.modules[-1].id
    for n, T in _new_link_poses(harness, new).items():
        np.testing.assert_allclose(moved[n], T, atol=1e-6)
    harness.settle(page)
    assert _ghost(page) == {} and _preview_text(page) is None


def test_a_colliding_choice_shows_red_names_the_pair_and_goes_with_the_selection_or_the_tab(harness):
    page = harness.page()
    page.open_example("fig4_six_chain")
    d = harness.session.design
    # A choice Attach refuses, found with the designer's own check.
    found = None
    for ref in (PortRef(m.id, p) for m in d.modules for p in d.free_ports(m.id)):
        for port in (1, 4):
            for k in range(4):
                try:
                    attach_checked(d, "robmat", port, ref, twist=k, meshes=harness.session.meshes)
                except CollisionError as e:
                    found = (ref, port, k, e)
                    break
            if found:
                break
        if found:
            break
    assert found, "no colliding attach on fig4_six_chain"
    ref, port, k, err = found
    page.click_port(ref.module, ref.port)
    page.choose("Its port", port)
    page.choose("Twist (quarter turns)", k)
    harness.settle(page)
    ghost = _ghost(page)
    new_links = {n for n in ghost if n.startswith("new_")}
    colors = {n: _color(page, n) for n in ghost}
    assert RED in colors.values(), colors
    # The design's side of each pair is red too.
    hit = {n for n in ghost if n.startswith("hit_")}
    design_side = {c.b for c in err.contacts if isinstance(c.b, LinkRef)} | \
                  {c.a for c in err.contacts if isinstance(c.a, LinkRef) and d.has_module(c.a.module)}
    assert hit == {f"hit_{r.module}_{r.index}" for r in design_side if d.has_module(r.module)}
    assert new_links
    text = _preview_text(page)
    refusal = page.press("Attach", expect_refusal=True)
    assert refusal in text, (refusal, text)  # the pair, named as Attach names it
    # Deselect: the ghost goes. A port again: it is back. Another tab's control: it goes.
    page.press("Clear selection")
    harness.settle(page)
    assert _ghost(page) == {} and _preview_text(page) is None
    page.click_port(ref.module, ref.port)
    harness.settle(page)
    assert _ghost(page)
    page.press("Reset pose")  # the Joints tab
    harness.settle(page)
    assert _ghost(page) == {} and _preview_text(page) is None
    page.choose("Twist (quarter turns)", (k + 1) % 4)  # back in Build: it follows again
    harness.settle(page)
    assert _ghost(page)


def _blocking_design():
    """fig4_six_chain with a small box just in front of m2's free port 3."""
    from designer._resources import EXAMPLES_DIR
    from designer.formats import load
    from designer.model._environment import Obstacle
    from designer.model._shapes import BoxShape

    d = load(EXAMPLES_DIR / "fig4_six_chain.json")
    t = d.type_of("m2")
    link = [lk.name for lk in t.links].index(t.port(3).link)
    T = model_of(d).fk(d.q_vector())[model_of(d).index[LinkRef("m2", link)]] @ t.port(3).matrix
    W = np.eye(4)
    W[:3, 3] = T[:3, 3] + T[:3, 2] * 0.03
    return d.add_obstacle(Obstacle(name="block", shape=BoxShape(type="box", size=(0.03, 0.03, 0.03)), T_world=W))


def _marker_color(page, module, port) -> tuple:
    return tuple(int(c) for c in page.client.scene_node(page.port_marker(module, port)).props["color"])


def test_a_port_where_nothing_fits_is_grey_and_says_why():
    from designer.testing import DesignerHarness

    d = _blocking_design()
    with DesignerHarness(d, timeout=60.0) as harness:
        page = harness.page()
        wait_until(lambda: _marker_color(page, "m2", 3) == BLOCKED_PORT_COLOR, 120,
                   lambda: f"m2:3 is {_marker_color(page, 'm2', 3)}")
        design = harness.session.design
        # Grey exactly where Attach refuses every type, port and twist (the designer's own check).
        meshes = harness.session.meshes
        for m in design.modules:
            for p in design.free_ports(m.id):
                grey = _marker_color(page, m.id, p) == BLOCKED_PORT_COLOR
                if grey:
                    for name in design.catalog.names:
                        if all(lk.collision is None for lk in design.catalog[name].links):
                            continue  # no collision shapes (robmat_seed): Attach cannot check it, not counted
                        for q in design.catalog[name].port_numbers:
                            for k in range(4):
                                try:
                                    attach_checked(design, name, q, PortRef(m.id, p), twist=k, meshes=meshes)
                                except Exception:  # noqa: BLE001 - refused: as the grey says
                                    continue
                                raise AssertionError(f"{m.id}:{p} is grey but {name} port {q} twist {k} fits")
                else:
                    assert _marker_color(page, m.id, p) == FREE_PORT_COLOR
        page.click_port("m2", 3)
        assert "Nothing can be attached at m2:3" in page.selection_text()
        assert "block" in page.selection_text()  # why: what it would collide with
        # An edit elsewhere: the answer follows the new design (the box is still there).
        page.click_port("m6", 5)
        page.attach("robmat", port=1)
        wait_until(lambda: harness.app._port_fit.lookup(harness.session.design) is not None, 120, "port fit")
        wait_until(lambda: _marker_color(page, "m2", 3) == BLOCKED_PORT_COLOR, 30, "m2:3 grey again")
        # Undo finds its answer in the cache: no check is run again.
        checks = harness.app._port_fit.checks
        page.press("Undo")
        wait_until(lambda: _marker_color(page, "m2", 3) == BLOCKED_PORT_COLOR, 30, "m2:3 grey after undo")
        assert harness.app._port_fit.checks == checks
