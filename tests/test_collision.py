"""Collisions: which pairs, docked faces, refused edits, and a cross-check of
FCL's answers against mesh booleans computed without it (manifold3d)."""

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from designer.core import Design, LinkRef, load, model_of
from designer.examples import EXAMPLES, fig4_chain
from designer.geometry import tol
from designer.model._shapes import BoxShape, CapsuleShape, CylinderShape, SphereShape
from designer.physics import (
    CollisionError,
    attach_checked,
    collision_model_of,
    collisions,
    connect_checked,
)
from designer.session import Session

ROOT = Path(__file__).resolve().parent.parent
IDENTITY_AT_1M = [[1, 0, 0, 1.0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]


def folded_chain(modules: int) -> Design:
    """The Fig. 4 chain with twist 0 on every connector (it folds back on itself)."""
    d = Design().place("robmat", module_id="m1")
    while len(d.modules) < modules:
        n = len(d.modules)
        last = d.modules[-1].id
        d = d.attach("robmat", 4 if n % 2 else 1, (last, 4 if n % 2 else 1), module_id=f"m{n + 1}")
    return d


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_every_example_at_its_stored_pose_is_collision_free(name):
    d = load(ROOT / "examples" / f"{name}.json")
    cm = collision_model_of(d)
    assert cm.unchecked_types == ()
    assert collisions(d) == []  # docked neighbours touch face to face: not a collision
    clearance, pair = cm.min_clearance(model_of(d).fk(d.q_vector()))
    assert clearance is not None and clearance >= 0.0


def test_docked_faces_touch_and_a_joint_driving_one_into_the_other_collides():
    d = fig4_chain(1)  # m1 end docked to m2 end, face to face
    names = d.layout.axis_names
    cm = collision_model_of(d)
    P = model_of(d).fk(d.q_vector())
    docked = (model_of(d).index[LinkRef("m1", 1)], model_of(d).index[LinkRef("m2", 1)])
    assert tuple(sorted(docked)) in cm.docked
    assert cm.contacts(P) == []
    # The second wrist axis of m1 at -75 deg swings m2 down into m1's base: exactly that pair.
    q = d.q_vector()
    q[names.index("J1_q2")] = np.radians(-75)
    found = collisions(d, q)
    assert [(c.a, c.b) for c in found] == [(LinkRef("m1", 0), LinkRef("m2", 1))]
    assert found[0].depth_m > 3e-3
    q[names.index("J1_q2")] = np.radians(-30)
    assert collisions(d, q) == []


def test_an_attach_that_interpenetrates_is_refused_naming_the_pair_and_the_twists_that_fit():
    from designer.examples import fig5_platforms

    s = Session(fig5_platforms())
    before = s.design
    with pytest.raises(CollisionError) as e:
        s.attach("robmat", 2, ("m1", 2), twist=0)  # its end prism would lie inside the platform
    msg = str(e.value)
    assert msg.startswith("attach robmat port 2 to m1:2 (twist 0) would make p1.plate (L1) and the new module's base "
                          "interpenetrate by 42.5 mm")
    assert msg.endswith("; twists 1, 2, 3 would not collide") and e.value.free_twists == [1, 2, 3]
    assert s.design == before and not s.can_undo()
    for k in e.value.free_twists:  # each twist it names really fits
        assert collisions(attach_checked(before, "robmat", 2, ("m1", 2), twist=k)) == []


def test_an_attach_that_no_twist_can_fix_says_so():
    s = Session(folded_chain(4))
    with pytest.raises(CollisionError, match=r"m1\.base \(L1\) and the new module's base interpenetrate by 50\.0 mm .*"
                                             r"no other twist of this connector avoids it"):
        s.attach("robmat", 1, ("m4", 1), twist=0)  # the folded chain's third pair would sit inside the first


def test_a_connect_that_interpenetrates_is_refused():
    d = fig4_chain(2).place("robmat", module_id="x", T_world_root=IDENTITY_AT_1M)
    d = d.attach("robmat", 4, ("x", 4), module_id="y")
    with pytest.raises(CollisionError, match=r"connect m1:1 to y:1 \(twist 0\) would make .* interpenetrate by 50\.0 mm; "
                                             r"twists 1, 2, 3 would not collide"):
        connect_checked(d, ("m1", 1), ("y", 1), twist=0)
    assert collisions(connect_checked(d, ("m1", 1), ("y", 1), twist=1)) == []


def test_a_file_whose_stored_pose_collides_still_opens_and_reports_its_collisions(tmp_path):
    d = folded_chain(6)  # built without the physical checks, as a file could hold it
    s = Session()
    doc = json.loads(Session(d).design_json())
    s.load_bytes(json.dumps(doc).encode(), "folded.json")
    found = collisions(s.design)
    assert {frozenset((c.a.module, c.b.module)) for c in found} == {frozenset(("m1", "m5")), frozenset(("m2", "m6"))}


def test_a_type_without_shapes_is_not_checked_and_says_so():
    from designer.examples import fig3b_ring

    d = fig3b_ring("robmat_seed")
    cm = collision_model_of(d)
    assert cm.unchecked_types == ("robmat_seed",) and not cm.checked.any()
    assert collisions(d) == []  # its meshes overlap by design: nothing is claimed


# ------------------------------------------------ independent cross-check
def shape_mesh(shape) -> trimesh.Trimesh:
    if isinstance(shape, BoxShape):
        m = trimesh.creation.box(extents=shape.size)
    elif isinstance(shape, SphereShape):
        m = trimesh.creation.icosphere(subdivisions=3, radius=shape.radius)
    elif isinstance(shape, CylinderShape):
        m = trimesh.creation.cylinder(radius=shape.radius, height=shape.length, sections=48)
    elif isinstance(shape, CapsuleShape):
        m = trimesh.creation.capsule(radius=shape.radius, height=shape.length, count=[24, 24])
    m.apply_transform(shape.matrix)
    return m


def link_mesh(d: Design, ref: LinkRef, T: np.ndarray) -> trimesh.Trimesh:
    spec = d.type_of(ref.module).links[ref.index]
    parts = [shape_mesh(s) for s in spec.collision]
    m = trimesh.boolean.union(parts, engine="manifold") if len(parts) > 1 else parts[0]
    m.apply_transform(T)
    return m


def test_fcl_pairs_agree_with_mesh_booleans_at_random_poses():
    d = fig4_chain(1).attach("tool", 1, ("m2", 1))
    model = model_of(d)
    cm = collision_model_of(d)
    rng = np.random.default_rng(7)
    lim = d.axis_limits()
    checked = 0
    for _ in range(25):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        P = model.fk(q)
        found = {(c.a, c.b): c.depth_m for c in cm.contacts(P)}
        meshes = {ref: link_mesh(d, ref, P[i]) for i, ref in enumerate(model.links)}
        refs = list(model.links)
        for i in range(len(refs)):
            for j in range(i + 1, len(refs)):
                pair = (min(i, j), max(i, j))
                if pair in cm.excluded:
                    continue
                a, b = refs[i], refs[j]
                depth = found.get((a, b), found.get((b, a)))
                vol = trimesh.boolean.intersection([meshes[a], meshes[b]], engine="manifold").volume
                if depth is not None and depth > 2e-3:
                    assert vol > 1e-9, (a, b, depth, vol)  # FCL says 2 mm deep: the solids overlap
                    checked += 1
                if vol > 5e-8:  # the solids overlap by 50 mm^3 or more: FCL must report the pair
                    assert depth is not None and depth > tol.contact, (a, b, vol)
    assert checked >= 3  # the random poses did produce collisions to compare


def test_collision_free_workspace_drops_and_counts_colliding_samples():
    from designer.core import sample_workspace

    d = load(ROOT / "examples" / "fig4_six_chain.json")
    model = model_of(d)
    leaf = model.labels.index("L12")
    every = sample_workspace(model, leaf, 600, rng=3, keep_q=True)
    free = sample_workspace(model, leaf, 600, rng=3, keep_q=True, collision_model=collision_model_of(d))
    assert every.n_colliding is None and free.n_colliding > 0
    assert free.n_points + free.n_colliding == 600
    cm = collision_model_of(d)
    assert not any(cm.any_contact(model.fk(q)) for q in free.q_samples)
    assert sum(cm.any_contact(model.fk(q)) for q in every.q_samples) == free.n_colliding  # same seed, same draws


def test_collision_free_ik_never_returns_a_colliding_pose():
    from designer.core import solve_ik

    d = fig4_chain(1)
    model = model_of(d)
    q = d.q_vector()
    q[d.layout.axis_names.index("J1_q2")] = np.radians(-75)  # m2 inside m1's base
    link = model.labels.index("L4")
    target = model.fk(q)[link]
    plain = solve_ik(model, d.q_vector(), link, target)
    assert plain.success and collisions(d, plain.q)  # reachable, but only through a collision
    safe = solve_ik(d, d.q_vector(), link, target, collision_free=True, rng=0)
    assert not safe.success and "interpenetrate" in safe.message and not collisions(d, safe.q)
    # A reachable, collision-free target is still found.
    q[d.layout.axis_names.index("J1_q2")] = np.radians(-30)
    ok = solve_ik(d, d.q_vector(), link, model.fk(q)[link], collision_free=True, rng=0)
    assert ok.success and not collisions(d, ok.q)
    with pytest.raises(ValueError, match="collision_free=True needs the design"):
        solve_ik(model, d.q_vector(), link, target, collision_free=True)


def test_the_page_turns_colliding_links_red_and_names_the_pair_while_a_slider_moves():
    from designer.testing import DesignerHarness

    with DesignerHarness(fig4_chain(1)) as h:
        page = h.page()

        def color(module, link):
            return page.link_color(module, link)

        def listed():
            return next(m for m in page.client.markdown_contents() if m.startswith("**Collisions**"))

        own = {(m, l): color(m, l) for m in ("m1", "m2") for l in ("base", "end")}
        assert listed() == "**Collisions**: none"
        page.move_slider("J1_q2", -75.0)
        h.settle()
        red = {k for k in own if color(*k) == (230, 30, 30)}
        assert red == {("m1", "base"), ("m2", "end")}
        assert "m1.base (L1) and m2.end (L4), 3.6 mm deep" in listed()
        page.move_slider("J1_q2", -30.0)
        h.settle()
        assert {k: color(*k) for k in own} == own and listed() == "**Collisions**: none"


def test_a_refused_attach_on_the_page_says_which_twists_would_fit():
    from designer.examples import fig5_platforms
    from designer.testing import DesignerHarness

    with DesignerHarness(fig5_platforms()) as h:
        page = h.page()
        before = h.session.design
        page.click_port("m1", 2)
        why = page.attach("robmat", 2, twist=0, expect_refusal=True)
        assert "interpenetrate by 42.5 mm" in why and why.endswith("twists 1, 2, 3 would not collide")
        assert h.session.design == before
        page.attach("robmat", 2, twist=1)
        assert page.metrics()["modules"] == len(before.modules) + 1


def test_the_attach_check_of_the_new_module_alone_agrees_with_full_queries():
    """An attach is checked with the new module's shapes against the old
    design only; at random poses and attaches it finds exactly the pairs two
    full queries (before, after) differ by."""
    from designer.examples import fig5_platforms
    from designer.model import EditError
    from designer.physics._collision import new_contacts, new_module_contacts

    rng = np.random.default_rng(11)
    checked = found = 0
    for base in (fig4_chain(2), fig5_platforms(), fig4_chain(3).set_floor("auto")):
        lim = base.axis_limits()
        for _ in range(20):
            d = base.with_q_vector(rng.uniform(lim[:, 0], lim[:, 1]))
            m = base.modules[int(rng.integers(len(base.modules)))].id
            free = d.free_ports(m)
            typ = ("robmat", "tool", "platform")[int(rng.integers(3))]
            if not free:
                continue
            try:
                after = d.attach(typ, int(rng.choice(base.catalog[typ].port_numbers)), (m, int(rng.choice(free))),
                                 twist=int(rng.integers(4)))
            except EditError:
                continue
            fast = {(c.a, c.b) for c in new_module_contacts(d, after, after.modules[-1].id)}
            full = {(c.a, c.b) for c in new_contacts(collisions(d), collisions(after))}
            assert fast == full
            checked += 1
            found += bool(full)
    assert checked >= 40 and found >= 5


# ------------------------------------------------ exact depths (issue 18)
def probe_depth(shape_a, shape_b, q, floor_z=None) -> float:
    """The collision model's depth of the probe's two shapes (tests/oracles.py)
    with the second at q (x, y, z, then ZYX angles) in the first's frame, or
    of the second below a floor at floor_z; 0 when it reports none."""
    from designer.model import ObstacleRef

    from .oracles import probe_design

    d = probe_design(shape_a, shape_b, floor_z=floor_z)
    model = model_of(d)
    first, last = model.links[0], model.links[-1]
    want = {last, ObstacleRef("floor")} if floor_z is not None else {first, last}
    return max([c.depth_m for c in collisions(d, np.asarray(q, dtype=float)) if {c.a, c.b} == want], default=0.0)


def box(*size):
    return {"type": "box", "size": list(size)}


def cyl(r, length):
    return {"type": "cylinder", "radius": r, "length": length}


def ball(r):
    return {"type": "sphere", "radius": r}


def capsule(r, length):
    return {"type": "capsule", "radius": r, "length": length}


# Issue 18's repro: a rod of radius 15 mm through the base prism of the root module (a 50 mm cube
# at the origin) is 25 + 15 = 40.0 mm deep; python-fcl's default EPA said 73.5 mm.
ROD_THROUGH_L1 = {"name": "rod", "shape": {"type": "cylinder", "radius": 0.015, "length": 0.1},
                  "T_world": [[0, 0, 1, 0], [0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 1]]}
HULL_BOX = {"type": "mesh", "file": "platform.stl"}  # its convex hull: a box 0.15 x 0.15 x 0.05
Q90 = np.pi / 2

# (first shape, second shape, the second's pose q, the exact depth (m), why)
CLOSED_FORM = [
    (box(0.05, 0.03, 0.04), box(0.05, 0.03, 0.04), [0.04, 0.005, 0, 0, 0, 0], 0.010,
     "aligned boxes: the smallest overlap along an axis, x: 0.05 - 0.04"),
    (box(0.05, 0.05, 0.05), cyl(0.015, 0.3), [0, 0, 0, 0, Q90, 0], 0.040,
     "a rod of radius 15 mm through a 50 mm cube's centre: 25 + 15 mm (issue 18's rod through L1)"),
    (cyl(0.03, 0.1), cyl(0.01, 0.3), [0, 0, 0, 0, Q90, 0], 0.040,
     "a rod across a cylinder's axis: min(R + r, h + r) = 30 + 10 mm"),
    (cyl(0.03, 0.1), box(0.3, 0.012, 0.012), [0, 0, 0, 0, 0, 0], 0.036,
     "a bar across a cylinder: min(R + e, h + e) = 30 + 6 mm"),
    (cyl(0.02, 0.1), ball(0.01), [0, 0, 0.035, 0, 0, 0], 0.025,
     "a ball on a cylinder's axis: r + min(R, h - z) = 10 + min(20, 15) mm"),
    (ball(0.02), ball(0.015), [0.02, 0.01, 0, 0, 0, 0], 0.035 - np.hypot(0.02, 0.01),
     "two balls: r1 + r2 - distance"),
    (box(0.05, 0.05, 0.05), ball(0.01), [0.02, 0, 0, 0, 0, 0], 0.015,
     "a ball whose centre is 5 mm inside a face: r + 5 mm"),
    (capsule(0.01, 0.05), capsule(0.012, 0.05), [0.015, 0, 0.01, 0, 0, 0], 0.007,
     "parallel capsules 15 mm apart: r1 + r2 - 15 mm"),
    (capsule(0.01, 0.04), box(0.04, 0.04, 0.02), [0, 0, 0.03, 0, 0, 0], 0.010,
     "a capsule's end cap 10 mm into a box's bottom face: h + r - (30 - 10) mm"),
    (HULL_BOX, box(0.05, 0.05, 0.05), [0.09, 0.02, 0, 0, 0, 0], 0.010,
     "a mesh hull (a 150 mm plate) and a cube 10 mm into its side"),
    (HULL_BOX, cyl(0.01, 0.5), [0, 0, 0, 0, Q90, 0], 0.035,
     "a rod through the plate's centre, along x: h + r = 25 + 10 mm"),
    (HULL_BOX, HULL_BOX, [0, 0, 0.04, 0, 0, 0], 0.010, "two plates stacked 40 mm apart: 50 - 40 mm"),
    (cyl(0.02, 0.1), cyl(0.02, 0.1), [0, 0, 0, 0, 0, 0], 0.040,
     "two equal cylinders, one inside the other: 2R (the worst case found: EPA gives 39.8 mm)"),
    (cyl(0.02, 0.1), ball(0.01), [0, 0, 0, 0, 0, 0], 0.030,
     "a ball at a cylinder's centre: R + r (EPA: 29.9 mm)"),
]


@pytest.mark.parametrize("shape_a, shape_b, q, depth, why", CLOSED_FORM, ids=[c[4].split(":")[0] for c in CLOSED_FORM])
def test_depths_are_exact_in_closed_form_cases(shape_a, shape_b, q, depth, why):
    """Each pair at a pose whose penetration depth (the shortest translation
    that separates the two) has a closed form; python-fcl's default EPA gave
    73.5 mm for the rod through the cube (40.0 mm)."""
    assert probe_depth(shape_a, shape_b, q) == pytest.approx(depth, abs=0.5e-3)


FLOOR_CASES = [
    (box(0.05, 0.03, 0.04), [0, 0, 0.01, 0, 0, np.pi / 4], (0.015 + 0.02) / np.sqrt(2) - 0.01,
     "a box turned 45 deg about x: its lowest edge"),
    (cyl(0.02, 0.1), [0, 0, 0.02, 0, np.pi / 3, 0], 0.05 * 0.5 + 0.02 * np.sin(np.pi / 3) - 0.02,
     "a cylinder tilted 60 deg: |n_z| h + r sqrt(1 - n_z^2) below its centre"),
    (ball(0.02), [0.1, 0, 0.005, 0, 0, 0], 0.015, "a ball 15 mm into the floor"),
    (capsule(0.01, 0.04), [0, 0, 0.02, 0, 0, 0], 0.01, "an upright capsule: h + r below its centre"),
    (HULL_BOX, [0, 0, 0.01, 0, 0, 0], 0.015, "the plate's hull, flat, 15 mm into the floor"),
]


@pytest.mark.parametrize("shape, q, depth, why", FLOOR_CASES, ids=[c[3].split(":")[0] for c in FLOOR_CASES])
def test_depths_below_the_floor_are_exact(shape, q, depth, why):
    # The floor at z = 0; the probe's first shape (a small ball at the origin) is not compared.
    assert probe_depth(ball(0.001), shape, q, floor_z=0.0) == pytest.approx(depth, abs=0.5e-3)


KINDS = ("box", "cylinder", "sphere", "capsule", "mesh")
KIND_PAIRS = [(a, b) for i, a in enumerate(KINDS) for b in KINDS[i:]] + [(k, "floor") for k in KINDS]


@pytest.mark.parametrize("kind_a, kind_b", KIND_PAIRS, ids=[f"{a}-{b}" for a, b in KIND_PAIRS])
def test_depths_agree_with_mujoco_geom_distance_at_random_poses(kind_a, kind_b):
    """Every pair of shape kinds (and each kind against the floor) at 80
    random relative poses, some deep (the centre of one inside the other),
    some shallow, some apart: the collision model's depth is within 0.5 mm
    of MuJoCo's signed distance (mj_geomDistance, on the probe's MJCF
    export), and it reports nothing where MuJoCo has the two apart.
    python-fcl's default EPA was off by up to 72 mm here (a cylinder against
    a mesh hull); coal's own sphere-cylinder solver by 11 mm."""
    mujoco = pytest.importorskip("mujoco")
    from .oracles import (
        geom_distance,
        mujoco_model,
        probe_design,
        random_probe_q,
        set_qpos,
    )

    floor = kind_b == "floor"
    d = probe_design("sphere", kind_a, floor_z=0.0) if floor else probe_design(kind_a, kind_b)
    m, data = mujoco_model(d)
    model = model_of(d)
    first, last = model.links[0], model.links[-1]
    from designer.model import ObstacleRef

    want = {last, ObstacleRef("floor")} if floor else {first, last}
    rng = np.random.default_rng(KIND_PAIRS.index((kind_a, kind_b)))
    deep = 0
    for k in range(80):
        q = random_probe_q(rng, (0.01, 0.03, 0.05)[k % 3])
        set_qpos(m, data, d, q)
        mujoco.mj_kinematics(m, data)
        dist = geom_distance(m, data, "floor" if floor else "L1_collision1", "L7_collision1")
        ours = [c.depth_m for c in collisions(d, q) if {c.a, c.b} == want]
        if dist > 1e-4:
            assert ours == [], (q, dist, ours)
        elif -dist > tol.contact + 0.5e-3:
            assert ours and abs(ours[0] + dist) <= 0.5e-3, (q, -dist, ours)
            deep += 1
        if ours:
            assert abs(ours[0] + dist) <= 0.5e-3, (q, -dist, ours)
    assert deep >= 20
