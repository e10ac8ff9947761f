"""Timor/CoBRA module sets (designer.core._timor, ``designer catalog
import-timor``): each mapping rule on a small set written for the tests
(tests/data/timor/small), a Timor assembly rebuilt with twist 0 and compared
body by body with Timor's own placement rule (written here from its source:
connector frames docked by Rx(pi), joints as poseParent @ J(q) @ poseChild),
connector types, sizes and genders that refuse an attach, the collision
rule, both sample sets of timor-python 1.1.1 (vendored), the built-in IMPROV
set and the IMPROV example (page, validate, URDF in yourdfpy)."""

from __future__ import annotations

import copy
import json
import math
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from designer.cli import main
from designer.core import (
    CatalogError,
    Design,
    EditError,
    builtin_catalog,
    dumps,
    load,
    load_catalog_file,
    model_of,
    parse_module_type,
)
from designer.formats import convert_timor, import_timor
from designer.formats._timor import (
    IMPROV_ARM,
    IMPROV_CATALOG,
    IMPROV_DIR,
    improv_arm,
    improv_arm_document,
    read_timor,
    read_wrl,
    timor_root_pose,
)
from designer.model import default_mesh_library, new_design_environment
from designer.physics import CollisionModel, collisions

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "timor"
SMALL = DATA / "small" / "modules.json"
IMPROV = DATA / "IMPROV" / "modules.json"
GEOMETRIC = DATA / "geometric_primitive_modules" / "modules.json"
RX_PI = np.diag([1.0, -1.0, -1.0, 1.0])
ATOL = 1e-9


# ------------------------------------------------------------------ helpers
def inv(T):
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def joint_motion(jtype: str, q: float) -> np.ndarray:
    """Timor's J(q) (pinocchio's JointModelRZ / JointModelPZ)."""
    T = np.eye(4)
    if jtype == "prismatic":
        T[2, 3] = q
    else:
        T[:2, :2] = [[math.cos(q), -math.sin(q)], [math.sin(q), math.cos(q)]]
    return T


def source(path=SMALL) -> dict:
    return json.loads(Path(path).read_text())


def modules_by_id(data) -> dict:
    return {m["header"]["ID"]: m for m in data["modules"]}


def timor_assembly_poses(data, instances, connections, base, q, base_placement=np.eye(4)):
    """Timor's placement of every body and connector of an assembly, written
    from timor-python 1.1.1's ModuleAssembly.to_pin_robot: a walk over bodies,
    joints and connectors from the base connector, which sits at
    ``base_placement @ Rx(pi)``; body -> connector by its pose, connector ->
    connector of another module by Rx(pi), parent body -> joint by
    poseParent and joint -> child body by poseChild (the inverses when walked
    the other way), the joint's motion J(q) applied where the walk passes
    through the joint, in the direction of the walk.

    instances: [(instance name, module ID)]; connections: [(instance,
    connector ID, instance, connector ID)]; base: (instance, connector ID);
    q: {(instance, joint ID): value}. Returns {(instance, 'body'|'con', ID): T_world}."""
    mods = modules_by_id(data)
    edges: dict[tuple, list] = {}

    def add(a, b, T, joint=None):
        edges.setdefault(a, []).append((b, np.asarray(T, dtype=float), joint))

    for inst, mid in instances:
        m = mods[mid]
        for b in m["bodies"]:
            for c in b.get("connectors", []):
                add((inst, "body", b["ID"]), (inst, "con", c["ID"]), c["pose"])
                add((inst, "con", c["ID"]), (inst, "body", b["ID"]), inv(np.array(c["pose"])))
        for j in m.get("joints", []):
            P, C = np.array(j["poseParent"]), np.array(j["poseChild"])
            node = (inst, "joint", j["ID"])
            add((inst, "body", j["parent"]), node, P)
            add(node, (inst, "body", j["child"]), C, j)
            add((inst, "body", j["child"]), node, inv(C))
            add(node, (inst, "body", j["parent"]), inv(P), j)
    for ia, ca, ib, cb in connections:
        add((ia, "con", ca), (ib, "con", cb), RX_PI)
        add((ib, "con", cb), (ia, "con", ca), RX_PI)
    start = (base[0], "con", base[1])
    poses = {start: base_placement @ RX_PI}
    queue = deque([start])
    while queue:
        node = queue.popleft()
        for nxt, T, joint in edges.get(node, []):
            if nxt in poses:
                continue
            if joint is not None and joint["type"] != "fixed":  # leaving a joint node: its motion, then the edge
                T = joint_motion(joint["type"], q[(node[0], joint["ID"])]) @ T
            poses[nxt] = poses[node] @ T
            queue.append(nxt)
    return poses


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("small") / "catalog.json"
    res = import_timor(SMALL, out)
    return res, load_catalog_file(out), out.parent


def by_name(res, name) -> dict:
    return next(t for t in res.document["types"] if t["name"] == name)


SMALL_CHAIN = (("r", "one-joint", "R1", "r_in"), ("w", "two-joint", "W2", "w_in"), ("l", "link", "L", "l_in"),
               ("f", "fixed-link", "F", "f_in"), ("t", "tool", "T", "t_in"))
SMALL_OUT = {"b": "base_out", "r": "r_out", "w": "w_out", "l": "l_out", "f": "f_out"}


def small_design(cat):
    d = Design(catalog=cat).place("base", module_id="b", T_world_root=timor_root_pose(cat["base"], 1))
    prev = "b"
    for mid, t, _, _ in SMALL_CHAIN:
        d = d.attach(t, 1, (prev, 2), module_id=mid)  # port 1: the proximal connector, 2 the distal one
        prev = mid
    return d


# -------------------------------------------------------- mapping rules
def test_small_set_types_ports_and_what_is_skipped(small):
    res, cat, _ = small
    assert [t["name"] for t in res.document["types"]] == [
        "base", "one-joint", "two-joint", "link", "fixed-link", "tool", "hermaphrodite", "other-connectors"]
    # The passive joint cannot be represented: named, the module skipped.
    assert len(res.skipped) == 1 and "'passive' (ID P)" in res.skipped[0] and "passive joints" in res.skipped[0]
    # Ports: over the links in order, on each base, female, hermaphroditic, male, then eef connectors.
    assert res.ports["base"] == {1: "world", 2: "base_out"}
    assert res.ports["link"] == {1: "l_in", 2: "l_out"}  # the file lists l_out first
    assert res.ports["tool"] == {1: "t_in", 2: "tcp"}
    assert res.ports["two-joint"] == {1: "w_in", 2: "w_out"}
    assert res.ports["other-connectors"] == {1: "o_other", 2: "o_63", 3: "o_pair"}
    # ... and the mapping is kept in each type's description.
    assert "Ports: 1 = l_in (female flange [50]); 2 = l_out (male flange [50])" in cat["link"].description
    for t in res.types:
        assert t.twists == (0,), "Timor mates connectors in one orientation: the half turn, our twist 0"


def test_bodies_become_links_with_mass_com_inertia(small):
    res, cat, _ = small
    data = modules_by_id(source())
    b = data["B"]["bodies"][0]
    link = cat["base"].links[0]
    assert link.name == "base_body" and link.mass == b["mass"] and link.com == tuple(b["r_com"])
    assert np.allclose(link.inertia_matrix, b["inertia"])
    r_dist = next(x for x in data["R1"]["bodies"] if x["ID"] == "r_dist")
    assert np.allclose(cat["one-joint"].links[1].inertia_matrix, r_dist["inertia"])  # off-diagonal kept
    assert [l.name for l in cat["two-joint"].links] == ["w1", "w2", "w3"]
    assert cat["base"].links[0].type == "B" and cat["tool"].links[0].type == "T"


def test_unphysical_inertia_is_replaced_by_the_nearest_and_named(small):
    res, cat, _ = small
    # Principal moments 2, 2, 5 g m^2 break the triangle inequality by 1: a third of it each way.
    ev = np.linalg.eigvalsh(cat["link"].links[0].inertia_matrix)
    assert ev == pytest.approx([0.002 + 0.001 / 3, 0.002 + 0.001 / 3, 0.005 - 0.001 / 3])
    assert any("'link' (ID L), body 'lnk': the inertia is not physical" in n for n in res.notes)


def test_revolute_joint_has_the_same_kinematics(small):
    """T_parent_child(q) = poseParent @ Rz(q) @ poseChild: axis = z of the
    joint frame, home = poseParent @ poseChild; limits, peak torque, speed."""
    _, cat, _ = small
    j = modules_by_id(source())["R1"]["joints"][0]
    P, C = np.array(j["poseParent"]), np.array(j["poseChild"])
    js = cat["one-joint"].joints[0]
    assert (js.type, js.parent, js.child) == ("r", "r_prox", "r_dist")
    from designer.geometry._se3 import exp_twist

    for q in (-1.9, -0.3, 0.0, 0.7, 2.0):
        assert np.allclose(exp_twist(js.twists[0], q) @ js.home_matrix, P @ joint_motion("revolute", q) @ C, atol=ATOL)
    ax = js.axes[0]
    assert ax.limits == (-2.0, 2.0) and ax.effort == 10.0 and ax.velocity == 3.0


def test_prismatic_joint_written_from_its_child_is_walked_as_timor_walks_it(small):
    """wj2 is written w3 -> w2; from the module's first body Timor's model
    reaches it from w2 and places w3 at inv(poseChild) @ J(q) @ inv(poseParent)."""
    res, cat, _ = small
    j = next(x for x in modules_by_id(source())["W2"]["joints"] if x["ID"] == "wj2")
    P, C = np.array(j["poseParent"]), np.array(j["poseChild"])
    js = cat["two-joint"].joints[1]
    assert (js.type, js.parent, js.child) == ("p", "w2", "w3")
    from designer.geometry._se3 import exp_twist

    for q in (0.0, 0.01, 0.05):
        assert np.allclose(exp_twist(js.twists[0], q) @ js.home_matrix,
                           inv(C) @ joint_motion("prismatic", q) @ inv(P), atol=ATOL)
    assert js.axes[0].limits == (0.0, 0.05) and js.axes[0].effort == 200.0
    assert any("joint 'wj2': walked from its child 'w2'" in n for n in res.notes)


def test_fixed_joint_bodies_are_merged_by_the_parallel_axis_rule(small):
    res, cat, _ = small
    m = modules_by_id(source())["F"]
    fa, fb = m["bodies"]
    j = m["joints"][0]
    T = np.array(j["poseParent"]) @ np.array(j["poseChild"])  # fb in fa
    t = cat["fixed-link"]
    assert [l.name for l in t.links] == ["fa"] and not t.joints
    link = t.links[0]
    m1, m2 = fa["mass"], fb["mass"]
    c1, c2 = np.array(fa["r_com"]), T[:3, :3] @ fb["r_com"] + T[:3, 3]
    c = (m1 * c1 + m2 * c2) / (m1 + m2)
    assert link.mass == pytest.approx(m1 + m2) and np.allclose(link.com, c, atol=1e-12)

    def steiner(I, mass, d):
        return I + mass * (d @ d * np.eye(3) - np.outer(d, d))

    R = T[:3, :3]
    I = steiner(np.array(fa["inertia"]), m1, c1 - c) + steiner(R @ np.array(fb["inertia"]) @ R.T, m2, c2 - c)
    assert np.allclose(link.inertia_matrix, I, atol=1e-12)
    # fb's connector and collision box moved into fa's frame.
    assert np.allclose(t.port(2).matrix, T @ np.array(fb["connectors"][0]["pose"]), atol=1e-12)
    assert np.allclose(link.collision[1].matrix, T @ np.array(fb["collision"][0]["pose"]), atol=1e-12)
    assert res.links["fixed-link"] == {"fa": "fa", "fb": "fa"}
    assert any("body 'fb' is merged into 'fa' (fixed joint 'fj')" in n for n in res.notes)


def test_connectors_become_ports_with_gender_type_and_size(small):
    _, cat, _ = small
    data = modules_by_id(source())
    base = cat["base"]
    assert (base.port(1).gender, base.port(1).connector, base.port(1).size) == ("female", "base", None)
    assert (base.port(2).gender, base.port(2).connector, base.port(2).size) == ("male", "flange", 50.0)
    assert np.allclose(base.port(2).matrix, data["B"]["bodies"][0]["connectors"][1]["pose"])  # unchanged
    assert cat["hermaphrodite"].port(1).gender == "genderless"
    other = cat["other-connectors"]
    assert (other.port(1).connector, other.port(1).size) == ("other", 50.0)
    assert (other.port(2).connector, other.port(2).size) == ("flange", 63.0)
    assert (other.port(3).connector, other.port(3).size) == ("flange[50, 2]", None)  # two numbers: kept in the type


def test_base_and_eef_connectors(small):
    _, cat, _ = small
    tool = cat["tool"]
    assert tool.role == "tool" and tool.links[0].end_effector and tool.port(2).connector == "eef"
    assert cat["base"].role == "accessory" and not cat["base"].links[0].end_effector
    # Timor's world frame: the base connector at Rx(pi) (identity base placement): the base body at the origin.
    assert np.allclose(timor_root_pose(cat["base"], 1), np.eye(4))
    B = np.eye(4)
    B[:3, 3] = (0.3, -0.2, 0.1)
    assert np.allclose(timor_root_pose(cat["base"], 1, B), B)


def test_collision_geometry_carries_over(small):
    res, cat, folder = small
    data = modules_by_id(source())
    box = cat["base"].links[0].collision[0]
    src = data["B"]["bodies"][0]["collision"]
    assert box.type == "box" and box.size == (0.1, 0.1, 0.05) and np.allclose(box.matrix, src["pose"])
    cyl = cat["one-joint"].links[0].collision[0]
    assert (cyl.type, cyl.radius, cyl.length) == ("cylinder", 0.04, 0.05)
    sph = cat["two-joint"].links[1].collision[0]
    assert (sph.type, sph.radius) == ("sphere", 0.05)
    # A .wrl convex decomposition: one mesh shape per part, each an STL of that part.
    parts = cat["link"].links[0].collision
    assert [p.type for p in parts] == ["mesh", "mesh"]
    lib = default_mesh_library([folder])
    pieces = read_wrl(DATA / "small" / "meshes" / "link.wrl")
    for p, (v, _) in zip(parts, pieces):
        assert np.allclose(np.sort(lib.load(p.file).vertices, axis=0), np.sort(v, axis=0), atol=1e-6)
    assert cat["other-connectors"].links[0].collision is None  # no collision given: not checked, as in Timor


def test_meshes_are_written_beside_the_catalog(small):
    res, cat, folder = small
    import trimesh

    lib = default_mesh_library([folder])
    # The tool's visual: meshes/tool.stl scaled (1, 1, 2) at z + 0.01, moved into the link frame.
    src = trimesh.load(DATA / "small" / "meshes" / "tool.stl", force="mesh")
    got = lib.load(cat["tool"].links[0].mesh)
    assert np.allclose(got.vertices.min(0), src.vertices.min(0) * [1, 1, 2] + [0, 0, 0.01], atol=1e-6)
    assert np.allclose(got.vertices.max(0), src.vertices.max(0) * [1, 1, 2] + [0, 0, 0.01], atol=1e-6)
    # Bodies without a visual show their collision geometry, as Timor draws them.
    assert cat["base"].links[0].mesh == "generated/B/base_body.stl"
    assert np.allclose(lib.load(cat["base"].links[0].mesh).vertices.max(0), [0.05, 0.05, 0.05], atol=1e-6)
    for m in res.meshes:
        assert (folder / m.name).is_file()


def test_not_represented_is_named(small):
    res, cat, _ = small
    d = cat["one-joint"].description
    for text in ("acceleration limit 5 rad/s^2", "gear ratio 100", "motor inertia 1e-05", "Coulomb friction 0.1",
                 "viscous friction 0.2"):
        assert text in d
        assert any(text in n for n in res.notes)
    data = source()
    data["extra"] = 1
    data["modules"][0]["bodies"][0]["color"] = "red"
    data["modules"][1]["joints"][0]["mystery"] = 2
    data["modules"][1]["joints"][0]["limits"]["jerk"] = 3
    data["modules"][0]["bodies"][0]["connectors"][0]["latch"] = True
    notes = convert_timor(data, "x.json", mesh_dir=SMALL.parent).notes
    for where in ("x.json: not represented: extra", "body 'base_body': not represented: color",
                  "joint 'r_j': not represented: limits.jerk, mystery", "(world): not represented: latch"):
        assert any(where in n for n in notes), where


# ------------------------------------------- a Timor assembly, both ways
def test_small_assembly_matches_timors_placement_rule(small):
    """A chain built by attach at twist 0 puts every body and connector where
    Timor's rule puts them, at random joint values."""
    res, cat, _ = small
    d = small_design(cat)
    model = model_of(d)
    data = source()
    instances = [("b", "B")] + [(mid, tid) for mid, _, tid, _ in SMALL_CHAIN]
    connections = []
    prev = "b"
    for mid, _, _, port1 in SMALL_CHAIN:
        connections.append((prev, SMALL_OUT[prev], mid, port1))
        prev = mid
    axes = {("r", "r_j"): "r", ("w", "wj1"): "w", ("w", "wj2"): "w"}
    names = {}
    for mid in ("r", "w"):
        t = d.type_of(mid)
        s = d.layout.axis_slices[mid]
        for k, js in enumerate(t.joints):
            names[(mid, js.name)] = d.layout.axis_names[s.start + k]
    assert set(names) == set(axes)
    rng = np.random.default_rng(7)
    lim = model.limits
    for trial in range(12):
        q = rng.uniform(lim[:, 0], lim[:, 1]) if trial else np.zeros(model.n_axes)
        qd = dict(zip(model.axis_names, q))
        timor = timor_assembly_poses(data, instances, connections, ("b", "world"),
                                     {k: qd[names[k]] for k in names})
        ours = model.fk(q)
        for i, ref in enumerate(model.links):
            t = d.type_of(ref.module)
            link = t.links[ref.index].name
            assert np.abs(ours[i] - timor[(ref.module, "body", link)]).max() < ATOL, (ref, trial)
            for p in t.ports:  # every connector, also those of the merged body fb
                if p.link == link:
                    cid = res.ports[t.name][p.number]
                    assert np.abs(ours[i] @ p.matrix - timor[(ref.module, "con", cid)]).max() < ATOL, (cid, trial)


def test_geometric_six_axis_assembly_matches_timors_placement_rule(tmp_path):
    """timor's get_six_axis_assembly (prebuilt_robots.py) on the
    geometric_primitive_modules set, rebuilt at twist 0."""
    res = import_timor(GEOMETRIC, tmp_path / "c.json")
    cat = builtin_catalog().with_types(res.types)
    chain = ["base", "J2", "J2", "l_45", "J2", "l_30", "J2", "J2", "J2", "eef"]
    name = {m["header"]["ID"]: m["header"]["name"] for m in source(GEOMETRIC)["modules"]}
    first = {"base": "base", "J2": "J2_proximal", "l_45": "8-0", "l_30": "8-0", "eef": "robot2eef"}
    last = {"base": "base2robot", "J2": "J2_distal", "l_45": "8-1", "l_30": "8-1"}
    d = Design(catalog=cat).place("Base", module_id="m0", T_world_root=timor_root_pose(cat["Base"], 1))
    for k, mid in enumerate(chain[1:], start=1):
        assert res.ports[name[mid]][1] == first[mid]
        d = d.attach(name[mid], 1, (f"m{k - 1}", 2), module_id=f"m{k}")
    connections = [(f"m{k - 1}", last[chain[k - 1]], f"m{k}", first[chain[k]]) for k in range(1, len(chain))]
    model = model_of(d)
    rng = np.random.default_rng(3)
    for trial in range(6):
        q = rng.uniform(-3, 3, model.n_axes)
        qd = dict(zip(model.axis_names, q))
        jq = {(m, "Revolute"): qd[d.layout.axis_names[d.layout.axis_slices[m].start]]
              for m in d.layout.axis_slices if d.layout.axis_slices[m].stop > d.layout.axis_slices[m].start}
        timor = timor_assembly_poses(source(GEOMETRIC), [(f"m{k}", c) for k, c in enumerate(chain)], connections,
                                     ("m0", "base"), jq)
        ours = model.fk(q)
        for i, ref in enumerate(model.links):
            link = d.type_of(ref.module).links[ref.index].name
            assert np.abs(ours[i] - timor[(ref.module, "body", link)]).max() < ATOL


# --------------------------------------------------------------- mating
def test_ports_mate_only_with_the_same_connector_size_and_fitting_gender(small):
    _, cat, _ = small
    d = Design(catalog=cat).place("base", module_id="b")
    with pytest.raises(EditError, match="connectors do not fit: port 2 of base is flange of size 50, port 1 of "
                                        "other-connectors is other of size 50"):
        d.attach("other-connectors", 1, ("b", 2))
    with pytest.raises(EditError, match="connectors do not fit: .* port 2 of other-connectors is flange of size 63"):
        d.attach("other-connectors", 2, ("b", 2))
    with pytest.raises(EditError, match="connectors do not mate: port 2 of base is male, port 2 of one-joint is male"):
        d.attach("one-joint", 2, ("b", 2))  # m with m
    with pytest.raises(EditError, match="connectors do not mate: port 2 of base is male, port 1 of hermaphrodite "
                                        "is genderless"):
        d.attach("hermaphrodite", 1, ("b", 2))  # h only with h
    with pytest.raises(EditError, match="twist 1 is not allowed"):
        d.attach("one-joint", 1, ("b", 2), twist=1)
    d = d.place("hermaphrodite", module_id="h1").attach("hermaphrodite", 1, ("h1", 2))  # h with h
    assert d.attach("one-joint", 1, ("b", 2))  # m with f, same type and size


# ------------------------------------------------------------ collisions
def test_ignore_collisions_becomes_the_types_exclusion_rule(small):
    res, cat, folder = small
    assert all(t.collision_exclusions.joints_apart == 1 for t in res.types)  # 'rigid_via_joint'
    d = small_design(cat)
    cm = CollisionModel(d, default_mesh_library([folder]))
    model = model_of(d)
    L = {(ref.module, d.type_of(ref.module).links[ref.index].name): i for i, ref in enumerate(model.links)}

    def skipped(a, b):
        i, j = L[a], L[b]
        return (min(i, j), max(i, j)) in cm.excluded

    assert skipped(("b", "base_body"), ("r", "r_prox"))  # docked: rigid
    assert skipped(("b", "base_body"), ("r", "r_dist"))  # one joint apart
    assert skipped(("r", "r_dist"), ("w", "w2"))  # r_dist - w1 rigid, then wj1
    assert skipped(("b", "base_body"), ("w", "w1"))  # r_j only
    assert not skipped(("b", "base_body"), ("w", "w2"))  # two joints apart: r_j, wj1
    assert not skipped(("w", "w1"), ("w", "w3"))
    assert skipped(("w", "w3"), ("f", "fa")) and skipped(("w", "w2"), ("f", "fa"))  # through the link: rigid, rigid+1
    for mode, k in (("via_joint", 0), ("rigid", 0)):
        data = source()
        data["ignore_collisions"] = mode
        r = convert_timor(data, "x.json", mesh_dir=SMALL.parent)
        assert all(t.collision_exclusions.joints_apart == k for t in r.types)
    data = source()
    del data["ignore_collisions"]
    r = convert_timor(data, "x.json", mesh_dir=SMALL.parent)
    assert all(t.collision_exclusions.joints_apart == 0 for t in r.types)
    assert any("Timor's default 'via_joint'" in n for n in r.notes)


def test_collision_exclusion_pairs_and_mesh_shapes(tmp_path):
    """A type's own exclusion pairs, and mesh shapes (convex hulls of files
    inside trusted folders)."""
    import trimesh

    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(tmp_path / "cube.stl")
    eye = np.eye(4).tolist()

    def T(z):
        M = np.eye(4)
        M[2, 3] = z
        return M.tolist()

    def link(name, **kw):
        return {"name": name, "type": "L", "collision": [{"type": "mesh", "file": "cube.stl", "T_link_shape": eye}],
                **kw}

    base = {"name": "three", "links": [link("a"), link("b"), link("c")],
            "joints": [{"name": "j1", "type": "r", "parent": "a", "child": "b", "axes": [{"w": [1, 0, 0], "q": [0, 0, 0]}],
                        "home": T(0.03)},
                       {"name": "j2", "type": "r", "parent": "b", "child": "c", "axes": [{"w": [1, 0, 0], "q": [0, 0, 0]}],
                        "home": T(0.03)}],
            "ports": [{"number": 1, "link": "a", "T_link_port": eye}]}
    lib = default_mesh_library([tmp_path])
    t = parse_module_type(base)
    d = Design(catalog=builtin_catalog().with_types([t])).place("three")
    assert [c.pair(d) for c in collisions(d, meshes=lib)] == ["m1.a (L1) and m1.c (L3)"]  # 4 cm deep
    t2 = parse_module_type({**base, "collision_exclusions": {"pairs": [["c", "a"]]}})
    d2 = Design(catalog=builtin_catalog().with_types([t2])).place("three")
    assert collisions(d2, meshes=lib) == []
    with pytest.raises(CatalogError, match="collision_exclusions: unknown link 'z'"):
        parse_module_type({**base, "collision_exclusions": {"pairs": [["a", "z"]]}})
    for bad in ("../cube.stl", "/etc/passwd.stl", "cube.txt"):
        with pytest.raises(CatalogError, match="mesh"):
            parse_module_type({**base, "links": [{"name": "a", "type": "L", "collision": [
                {"type": "mesh", "file": bad}]}, *base["links"][1:]]})
    with pytest.raises(CatalogError, match="not in the designer's trusted mesh folders"):
        CollisionModel(d)  # cube.stl is in no trusted folder


# --------------------------------------------------- the two sample sets
@pytest.mark.parametrize("path, n_types", [(IMPROV, 16), (GEOMETRIC, 10)], ids=["IMPROV", "geometric"])
def test_timor_sample_sets_import_without_error(path, n_types, tmp_path):
    out = tmp_path / "catalog.json"
    res = import_timor(path, out)
    assert res.skipped == [] and len(res.document["types"]) == n_types
    cat = load_catalog_file(out)
    data = source(path)
    lib = default_mesh_library([tmp_path])
    lib.check_types([cat[t["name"]] for t in res.document["types"]])
    for m, t in zip(data["modules"], res.document["types"]):
        # Every body, joint and connector is in the type (merged bodies are in their link).
        bodies = {b["ID"] for b in m["bodies"]}
        assert set(res.links[t["name"]]) == bodies
        conns = {c["ID"] for b in m["bodies"] for c in b.get("connectors", [])}
        assert set(res.ports[t["name"]].values()) == conns
        assert {j["name"] for j in t["joints"]} == {j["ID"] for j in m.get("joints", []) if j["type"] != "fixed"}
        for j in m.get("joints", []):
            js = next(x for x in cat[t["name"]].joints if x.name == j["ID"])
            lim = j["limits"]
            assert js.axes[0].limits == (lim["positionLower"], lim["positionUpper"])
            if math.isfinite(lim["peakTorque"]):
                assert js.axes[0].effort == lim["peakTorque"]
            if math.isfinite(lim["velocity"]):
                assert js.axes[0].velocity == lim["velocity"]
        for link in cat[t["name"]].links:
            for s in link.collision or ():
                if s.type == "mesh":
                    lib.load(s.file)


MAPPED = {
    "set": {"modules", "ignore_collisions"},
    "header": {"ID", "name", "date", "author", "email", "affiliation", "cost"},
    "body": {"ID", "mass", "r_com", "inertia", "connectors", "collision", "visual"},
    "connector": {"ID", "pose", "gender", "type", "size"},
    "geometry": {"type", "parameters", "pose"},
    "joint": {"ID", "parent", "child", "type", "passive", "poseParent", "poseChild", "limits"},
    "limits": {"positionLower", "positionUpper", "peakTorque", "velocity"},
}
# Fields the designer has no place for: named in the notes and kept in the
# type's description whenever they differ from Timor's defaults.
NAMED = {"joint": {"gearRatio": ("gear ratio", 1.0), "motorInertia": ("motor inertia", 0.0),
                   "frictionCoulomb": ("Coulomb friction", 0.0), "frictionViscous": ("viscous friction", 0.0)},
         "limits": {"acceleration": ("acceleration limit", math.inf)}}


@pytest.mark.parametrize("path", [IMPROV, GEOMETRIC], ids=["IMPROV", "geometric"])
def test_nothing_in_the_sample_sets_is_dropped_silently(path):
    """Every field of both sets is mapped, or named with its value."""
    data = source(path)
    res = import_timor(path)
    assert set(data) <= MAPPED["set"]
    notes = " ".join(res.notes)
    for m, t in zip(data["modules"], res.document["types"]):
        assert set(m) <= {"header", "bodies", "joints"} and set(m["header"]) <= MAPPED["header"]
        for b in m["bodies"]:
            assert set(b) <= MAPPED["body"]
            for c in b.get("connectors", []):
                assert set(c) <= MAPPED["connector"]
            for g in b.get("collision", []) + b.get("visual", []):
                assert set(g) <= MAPPED["geometry"]
        for j in m.get("joints", []):
            assert set(j) <= MAPPED["joint"] | set(NAMED["joint"])
            assert set(j["limits"]) <= MAPPED["limits"] | set(NAMED["limits"])
            values = {**{k: j.get(k) for k in NAMED["joint"]}, **{k: j["limits"].get(k) for k in NAMED["limits"]}}
            for key, v in values.items():
                label, default = {**NAMED["joint"], **NAMED["limits"]}[key]
                if v is not None and v != default:
                    text = f"{label} {v:.6g}"
                    assert text in t["description"] and text in notes, (t["name"], j["ID"], text)


def test_improv_l5_inertia_is_named(tmp_path):
    res = import_timor(IMPROV)
    assert any("'L5' (ID 7), body '7': the inertia is not physical" in n for n in res.notes)


def test_the_builtin_improv_set_is_what_the_importer_makes(tmp_path):
    out = tmp_path / "catalog.json"
    res = import_timor(IMPROV, out, prefix="improv_")
    assert json.loads(out.read_text()) == json.loads(IMPROV_CATALOG.read_text())
    for m in res.meshes:
        assert (tmp_path / m.name).read_bytes() == (IMPROV_DIR / m.name).read_bytes(), m.name
    shipped = {p.relative_to(IMPROV_DIR).as_posix() for p in IMPROV_DIR.rglob("*.stl")}
    assert shipped == {m.name for m in res.meshes}
    notes = (IMPROV_DIR / "IMPORT.txt").read_text().splitlines()
    assert notes == [f"note: {n}" for n in res.notes]
    assert "MIT License" in (IMPROV_DIR / "LICENSE").read_text()


# ---------------------------------------------------------------- the CLI
def test_cli_import_timor(tmp_path, capsys):
    out = tmp_path / "set" / "catalog.json"
    assert main(["catalog", "import-timor", str(SMALL), "-o", str(out), "--prefix", ""]) == 0
    io = capsys.readouterr()
    assert f"wrote {out}: 8 module types" in io.out and "ports 1 = w_in, 2 = w_out" in io.out
    assert "skipped: not imported: module 'passive' (ID P)" in io.err and "note: " in io.err
    cat = load_catalog_file(out)
    assert "two-joint" in cat
    # The imported types work in the other commands, meshes from the catalog's folder.
    d = small_design(cat)
    design = tmp_path / "set" / "d.json"
    from designer.core import design_document

    design.write_text(dumps(design_document(d)))
    assert main(["validate", str(design), "--catalog", str(out)]) == 0
    assert main(["export-urdf", str(design), "--catalog", str(out), "-o", str(tmp_path / "u" / "d.urdf")]) == 0


@pytest.mark.parametrize("content, message", [
    ("[1]", "expected a Timor module set"),
    ('{"modules": [], "ignore_collisions": "sometimes"}', "ignore_collisions 'sometimes' is not one of"),
    ('{"modules": [{"header": {"ID": "a", "name": "a"}, "bodies": [{"ID": "b", "mass": -1}]}]}', "mass -1.0 is negative"),
    ('{"modules": [{"header": {"ID": "a", "name": "a"}, "bodies": [{"ID": "b", "collision": {"type": "mesh", '
     '"parameters": {"file": "../x.stl"}}}]}]}', "must be a relative name inside the mesh folder"),
    ('{"modules": [{"header": {"ID": "a", "name": "a"}, "bodies": [{"ID": "b", "collision": {"type": "mesh", '
     '"parameters": {"file": "nothing.stl"}}}]}]}', "is not a file in"),
    ('{"modules": [{"header": {"ID": "a", "name": "a"}, "bodies": [{"ID": "b", "connectors": [{"ID": "c", '
     '"pose": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}]}]}]}', "not a rigid transform"),
    ('{"modules": [{"header": {"ID": "a", "name": "a"}, "bodies": [{"ID": "b"}], "joints": [{"ID": "j", '
     '"parent": "b", "child": "x", "type": "revolute"}]}]}', "its child 'x' is not a body"),
    ('{"modules": [{"header": {"ID": "a", "name": "a"}, "bodies": [{"ID": "b"}]}]}', "no module could be imported"),
    ('{"modules": [{"header": {"ID": "a", "name": "a"}, "bodies": [{"ID": "b", "connectors": [{"ID": "c", '
     '"gender": "x"}]}]}]}', "unknown gender 'x'"),
    ("{nope", "not valid JSON"),
])
def test_cli_refuses_bad_sets_with_the_reason(tmp_path, capsys, content, message):
    src = tmp_path / "modules.json"
    src.write_text(content)
    assert main(["catalog", "import-timor", str(src), "-o", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "c.json").exists()


def test_read_timor_reads_infinity_not_nan(tmp_path):
    p = tmp_path / "m.json"
    p.write_text('{"modules": [], "x": Infinity}')
    assert read_timor(p)["x"] == math.inf
    p.write_text('{"modules": [], "x": NaN}')
    with pytest.raises(CatalogError, match="NaN"):
        read_timor(p)


def test_module_without_connectors_or_with_a_loop_is_skipped_with_the_reason():
    eye = np.eye(4).tolist()
    body = lambda i, conn=True: {"ID": i, "connectors": [{"ID": f"c{i}", "pose": eye}] if conn else []}  # noqa: E731
    j = lambda i, a, b: {"ID": i, "parent": a, "child": b, "type": "revolute",  # noqa: E731
                         "limits": {"positionLower": -1, "positionUpper": 1}}
    data = {"modules": [
        {"header": {"ID": "n", "name": "no ports"}, "bodies": [body("a", False)]},
        {"header": {"ID": "l", "name": "loop"}, "bodies": [body("a"), body("b"), body("c")],
         "joints": [j("1", "a", "b"), j("2", "b", "c"), j("3", "c", "a")]},
        {"header": {"ID": "u", "name": "unlimited"}, "bodies": [body("a"), body("b")],
         "joints": [{"ID": "1", "parent": "a", "child": "b", "type": "continuous"}]},
    ]}
    res = convert_timor(data)
    assert [s.split(": ", 2)[1] for s in res.skipped] == ["module 'no ports' (ID n)", "module 'loop' (ID l)"]
    assert "no connectors" in res.skipped[0] and "closed loop" in res.skipped[1]
    t = res.types[0]
    assert t.joints[0].axes[0].limits == (-math.pi, math.pi)  # continuous: every angle once
    assert any("no position limit" in n for n in res.notes)


# ------------------------------------------------------------ the example
EXAMPLE = ROOT / "examples" / "improv_arm.json"


def test_improv_example_is_built_by_the_designers_edits():
    assert EXAMPLE.read_text() == dumps(improv_arm_document())
    d = load(EXAMPLE)
    assert d == improv_arm().with_environment(new_design_environment())  # it stands on the floor under its base
    assert [m.type for m in d.modules] == ["improv_base"] + [f"improv_{t}" for _, t in IMPROV_ARM]
    assert all(c.twist == 0 and c.a.port == 2 and c.b.port == 1 for c in d.connections)
    model = model_of(d)
    assert model.n_axes == 6
    lim = d.axis_limits()
    assert np.allclose(lim, [[-2.9671, 2.9671]] * 6)  # PB21 and PB23 limits, from the source
    assert np.all((lim[:, 0] <= d.q_vector()) & (d.q_vector() <= lim[:, 1]))
    assert main(["validate", str(EXAMPLE)]) == 0


def test_improv_example_poses_equal_real_timors_rule():
    d = load(EXAMPLE)
    model = model_of(d)
    data = source(IMPROV)
    ids = {m["header"]["name"]: m["header"]["ID"] for m in data["modules"]}
    instances = [("base", "1")] + [(mid, ids[t]) for mid, t in IMPROV_ARM]
    conns = {m["header"]["ID"]: [c["ID"] for b in m["bodies"] for c in b["connectors"]] for m in data["modules"]}
    connections = []
    for (pa, ma), (pb, mb) in zip(instances, instances[1:]):
        out = next(c for c in conns[ma] if "distal" in c or c == "base_out")
        connections.append((pa, out, pb, next(c for c in conns[mb] if "proximal" in c)))
    rng = np.random.default_rng(5)
    for q in [d.q_vector()] + [rng.uniform(-2.9, 2.9, 6) for _ in range(5)]:
        qd = dict(zip(model.axis_names, q))
        jq = {}
        for mid, _ in IMPROV_ARM:
            s = d.layout.axis_slices[mid]
            for k, js in enumerate(d.type_of(mid).joints):
                jq[(mid, js.name)] = qd[d.layout.axis_names[s.start + k]]
        timor = timor_assembly_poses(data, instances, connections, ("base", "base"), jq)
        ours = model.fk(q)
        for i, ref in enumerate(model.links):
            link = d.type_of(ref.module).links[ref.index].name
            assert np.abs(ours[i] - timor[(ref.module, "body", link)]).max() < ATOL


def test_improv_example_collisions_follow_timors_rule():
    """timor-python's own test_assembly_to_robot_collisions: this arm at these
    poses collides under 'via_joint' and not under the set's 'rigid_via_joint'."""
    d = load(EXAMPLE)
    poses = [np.zeros(6), np.array((0, 0, np.pi / 2, 0, 0, -np.pi / 2)),
             np.array((0, -np.pi / 4, np.pi / 8, np.pi / 8, -np.pi / 6, 0))]
    for q in poses:
        assert collisions(d, q) == []
    cat = d.catalog.with_types([
        d.catalog[t].model_copy(update={"collision_exclusions": type(d.catalog[t].collision_exclusions)(joints_apart=0)})
        for t in {m.type for m in d.modules}])
    strict = Design(d.modules, d.connections, d.roots, d.joint_values, catalog=cat)
    for q in poses:
        assert collisions(strict, q)


def drawn_mesh_poses(page) -> list[np.ndarray]:
    """World poses of the link meshes the page draws: one scene node per link
    mesh (``.../mesh``), or instances of batched meshes (``/design_meshes``)."""
    c = page.client
    out = [c.world_transform(n) for n in c.scene_names("/design") if n.endswith("/mesh")]
    for g in c.scene_names("/design_meshes"):
        props = c.scene_node(g).props
        if props.get("batched_positions") is None:
            continue
        base = c.world_transform(g)
        for p, (w, x, y, z) in zip(np.asarray(props["batched_positions"], float).reshape(-1, 3),
                                   np.asarray(props["batched_wxyzs"], float).reshape(-1, 4)):
            T = np.eye(4)
            T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
            T[:3, 3] = p
            out.append(base @ T)
    return out


def test_improv_example_in_the_page_with_meshes_and_sliders():
    from designer.testing import DesignerHarness

    d = load(EXAMPLE)
    lay = d.layout
    with DesignerHarness(d) as h:
        page = h.page()
        model = model_of(d)
        poses = model.fk(d.q_vector())
        want = [poses[i] for i, ref in enumerate(model.links) if d.type_of(ref.module).links[ref.index].mesh]
        assert len(want) == 13  # every link but the base's (which Timor gives no geometry)
        drawn = drawn_mesh_poses(page)
        assert len(drawn) == len(want)
        for T in want:  # each link's mesh is drawn at the link's pose (several IMPROV frames coincide)
            assert any(np.allclose(T, D, atol=1e-5) for D in drawn)
        lim = np.degrees(d.axis_limits())
        for k, axis in enumerate(lay.axis_names):
            el = page.client.gui_by_label(axis, type="slider")
            lo, hi = el.props["min"], el.props["max"]  # the limits, rounded inwards to the slider's 0.5 deg step
            assert lim[k][0] - 1e-9 <= lo < lim[k][0] + 0.5 and lim[k][1] - 0.5 < hi <= lim[k][1] + 1e-9, (lo, hi)
            assert float(el.value) == pytest.approx(np.degrees(d.q_vector()[k]), abs=0.5)
        for i, ref in enumerate(model.links):
            link = d.type_of(ref.module).links[ref.index].name
            assert np.allclose(page.link_pose(ref.module, link), poses[i], atol=1e-6)
        page.move_slider(lay.axis_names[1], 30.0)
        assert page.errors() == []


def test_improv_example_urdf_loads_in_yourdfpy_with_our_poses(tmp_path):
    pytest.importorskip("yourdfpy")
    from .test_urdf import check_against_model

    d = load(EXAMPLE)
    model = model_of(d)
    rng = np.random.default_rng(2)
    lim = model.limits
    check_against_model(d, tmp_path, [d.q_vector(), np.zeros(6)] + [rng.uniform(lim[:, 0], lim[:, 1]) for _ in range(4)])
    out = tmp_path / "cli" / "arm.urdf"
    assert main(["export-urdf", str(EXAMPLE), "-o", str(out)]) == 0
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(out), load_meshes=True, build_scene_graph=True)
    assert len(urdf.scene.geometry) >= 13  # the meshes it copied beside itself load


def test_improv_catalog_loads_with_the_builtins():
    from designer.formats import improv_catalog

    cat = improv_catalog()
    assert "robmat" in cat and "improv_PB21" in cat
    pb = cat["improv_PB21"]
    assert [j.type for j in pb.joints] == ["r", "r"] and pb.axis_efforts.tolist() == [75.504, 75.504]
    default_mesh_library().check_types([cat[n] for n in cat.names if n.startswith("improv_")])


def test_deep_copy_of_source_is_untouched():
    data = source()
    before = copy.deepcopy(data)
    convert_timor(data, mesh_dir=SMALL.parent)
    assert data == before
