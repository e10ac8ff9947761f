"""MJCF export (designer.core._mjcf), loaded back with the ``mujoco`` package:
every body pose after mj_kinematics equals model.fk, the loop welds hold at a
closed pose, qfrc_bias at zero velocity equals our gravity torques (and the
projection onto MuJoCo's own weld Jacobian our least-norm torques); names,
limits, geoms, exclusions; the CLI command."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import designer.core as core
from designer.cli import main
from designer.core import Design, _se3, builtin_catalog, model_of, parse_module_type
from designer.formats import MjcfExportError, export_mjcf
from designer.formats._mjcf import quat_from_matrix
from designer.physics import gravity_torques

from .strategies import loop_design, tree_designs

mujoco = pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))
ATOL = 1e-9


@pytest.fixture(scope="module")
def mesh_dir(tmp_path_factory) -> Path:
    """The meshes, written to a folder of their own (as a user's export would)."""
    folder = tmp_path_factory.mktemp("meshes")
    for f in (ROOT / "static_meshes").glob("*.stl"):
        shutil.copyfile(f, folder / f.name)
    return folder


def load_mjcf(design: Design, mesh_dir: Path, **kw):
    from designer.model import default_mesh_library

    library = default_mesh_library()  # the designer's meshes and the built-in module sets' (IMPROV)

    def filename(name: str) -> str:
        local = mesh_dir / name
        return str(local if local.is_file() else library.path(name))

    ex = export_mjcf(design, mesh_filename=filename, **kw)
    m = mujoco.MjModel.from_xml_string(ex.xml)
    return ex, m, mujoco.MjData(m)


def set_q(m, data, names, q) -> None:
    for name, v in zip(names, q):
        data.qpos[m.jnt_qposadr[m.joint(name).id]] = v


def body_pose(m, data, name: str) -> np.ndarray:
    b = m.body(name).id
    T = np.eye(4)
    T[:3, :3] = data.xmat[b].reshape(3, 3)
    T[:3, 3] = data.xpos[b]
    return T


def quat_pose(data, b) -> np.ndarray:
    """xquat as a 4x4 (checks the quaternion, not only xmat)."""
    w, x, y, z = data.xquat[b]
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, data.xpos[b]
    return T


def check_poses(design: Design, mesh_dir: Path, qs) -> float:
    model = model_of(design)
    _, m, data = load_mjcf(design, mesh_dir)
    assert m.njnt == model.n_axes and m.nbody == model.n_links + 1
    worst = 0.0
    for q in qs:
        set_q(m, data, model.axis_names, q)
        mujoco.mj_kinematics(m, data)
        poses = model.fk(q)
        for i, label in enumerate(model.labels):
            b = m.body(label).id
            err = max(np.abs(body_pose(m, data, label) - poses[i]).max(), np.abs(quat_pose(data, b) - poses[i]).max())
            assert err <= ATOL, f"{label}: MuJoCo's pose differs from model.fk by {err:.3g}"
            worst = max(worst, err)
    return worst


def mujoco_gravity(design: Design, mesh_dir: Path, q) -> tuple[np.ndarray, np.ndarray]:
    """(qfrc_bias at zero velocity, the least-norm holding torques from
    MuJoCo's own equality Jacobian) in the design's axis order."""
    model = model_of(design)
    _, m, data = load_mjcf(design, mesh_dir)
    m.opt.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
    set_q(m, data, model.axis_names, q)
    data.qvel[:] = 0.0
    mujoco.mj_forward(m, data)
    dof = [m.jnt_dofadr[m.joint(n).id] for n in model.axis_names]
    G = data.qfrc_bias[dof].copy()
    eq = data.efc_type[:data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    J = data.efc_J[:data.nefc * m.nv].reshape(data.nefc, m.nv)[eq][:, dof]
    tau = G - J.T @ np.linalg.lstsq(J.T, G, rcond=None)[0] if J.size else G
    return G, tau


def weld_relpose(m, name: str) -> np.ndarray:
    """A weld's relpose (body2 in body1's frame) as MuJoCo compiled it."""
    eq = m.eq(name)
    assert eq.type[0] == mujoco.mjtEq.mjEQ_WELD
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, eq.data[6:10])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R.reshape(3, 3), eq.data[3:6]
    return T


def random_q(model, rng):
    return rng.uniform(model.limits[:, 0], model.limits[:, 1])


def closed_exactly(design: Design, q=None, iters: int = 30) -> np.ndarray:
    """q with its loops closed to rounding (Gauss-Newton on the loop axes;
    the editor closes them only to tol.closure)."""
    model = model_of(design)
    chords = [c for c in model.chords if not c.rigid]
    q = design.q_vector() if q is None else np.array(q, dtype=float)
    free = sorted({a for c in chords for a in c.axes})
    for _ in range(iters):
        r = model.closure_residual(model.fk(q), chords)
        if np.linalg.norm(r) < 1e-14:
            break
        J = np.empty((r.size, len(free)))
        for k, a in enumerate(free):
            dq = q.copy()
            dq[a] += 1e-7
            J[:, k] = (model.closure_residual(model.fk(dq), chords) - r) / 1e-7
        q[free] -= np.linalg.lstsq(J, r, rcond=None)[0]
    assert np.linalg.norm(model.closure_residual(model.fk(q), chords)) < 1e-13
    return q


def triangle() -> Design:
    d = Design().place("robmat").attach("robmat", 1, ("m1", 1)).attach("robmat", 1, ("m1", 4))
    return d.connect(("m2", 4), ("m3", 4)).set_joint_values({"J1_q1": 0.2})


# ------------------------------------------------------------ examples
@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_examples_poses_match_the_model(path, mesh_dir):
    d = core.load(path)
    model = model_of(d)
    rng = np.random.default_rng(11)
    check_poses(d, mesh_dir, [d.q_vector(), np.zeros(model.n_axes)] + [random_q(model, rng) for _ in range(4)])


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_examples_gravity_matches_qfrc_bias(path, mesh_dir):
    d = core.load(path)
    model = model_of(d)
    rng = np.random.default_rng(12)
    for q in [d.q_vector(), random_q(model, rng), random_q(model, rng)]:
        G, tau = mujoco_gravity(d, mesh_dir, q)
        assert np.abs(G - gravity_torques(d, q, loops=False)).max() < ATOL
        assert np.abs(tau - gravity_torques(d, q)).max() < ATOL


def test_names_limits_and_actuators(mesh_dir):
    d = core.load(ROOT / "examples/fig4_two_chain.json")
    model = model_of(d)
    ex, m, _ = load_mjcf(d, mesh_dir)
    assert sorted(m.body(i).name for i in range(1, m.nbody)) == sorted(model.labels)
    assert {m.joint(i).name for i in range(m.njnt)} == set(model.axis_names)
    for a, name in enumerate(model.axis_names):
        j = m.joint(name)
        assert j.type[0] == mujoco.mjtJoint.mjJNT_HINGE and j.limited[0]
        np.testing.assert_allclose(j.range, model.limits[a])
        np.testing.assert_allclose(m.jnt_actfrcrange[j.id], [-4.1, 4.1])
        act = m.actuator(name)
        assert act.trnid[0] == j.id
        np.testing.assert_allclose(act.ctrlrange, [-4.1, 4.1])
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -9.81])
    # Masses as the catalog gives them.
    np.testing.assert_allclose(sorted(m.body_mass[1:]), sorted([0.3, 0.2] * 2))
    assert "velocity limits are not represented" in " ".join(ex.notes)
    assert ex.cut_connections == []
    assert export_mjcf(d, actuators=False).xml.count("<motor") == 0


def test_geoms_and_contact_exclusions(mesh_dir):
    d = core.load(ROOT / "examples/fig5_platforms.json").attach("tool", 1, ("m3", 4))
    model = model_of(d)
    ex, m, _ = load_mjcf(d, mesh_dir)
    visual = [g for g in range(m.ngeom) if m.geom(g).name.endswith("_visual")]
    assert len(visual) == model.n_links
    assert all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in visual)
    assert all(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH for g in visual)
    collide = [g for g in range(m.ngeom) if "_collision" in m.geom(g).name]
    n_shapes = sum(len(d.type_of(r.module).links[r.index].collision) for r in model.links)
    assert len(collide) == n_shapes and all(m.geom_contype[g] == 1 for g in collide)
    kinds = {mujoco.mjtGeom(m.geom_type[g]).name for g in collide}
    assert kinds == {"mjGEOM_BOX", "mjGEOM_CYLINDER", "mjGEOM_SPHERE"}
    # The tool has a site at its frame.
    tool = d.link_label("m10", "tool")
    assert m.site(f"{tool}_tool").bodyid[0] == m.body(tool).id
    # One exclusion per internal joint, naming its two links.
    pairs = {frozenset((m.body(int(m.exclude_signature[k] >> 16)).name, m.body(int(m.exclude_signature[k] & 0xFFFF)).name))
             for k in range(m.nexclude)}
    want = set()
    for mod in d.modules:
        t = d.catalog[mod.type]
        for j in t.joints:
            want.add(frozenset((d.link_label(mod.id, j.parent), d.link_label(mod.id, j.child))))
    assert pairs == want


def test_a_mesh_collision_type_uses_the_mesh_geom(mesh_dir):
    data = builtin_catalog()["tool"].model_dump()
    data.update(name="mesh_tool")
    data["links"][0]["collision"] = "mesh"
    d = Design(catalog=builtin_catalog().with_types([parse_module_type(data)])).place("robmat")
    d = d.attach("mesh_tool", 1, ("m1", 4))
    _, m, _ = load_mjcf(d, mesh_dir)
    g = m.geom("L3_collision")
    assert m.geom_type[g.id] == mujoco.mjtGeom.mjGEOM_MESH and m.geom_contype[g.id] == 1


# --------------------------------------------------------------- loops
def test_fig3b_ring_weld_holds(mesh_dir):
    d = core.load(ROOT / "examples/fig3b_ring.json")
    model = model_of(d)
    ex, m, data = load_mjcf(d, mesh_dir)
    assert m.neq == len(model.chords) == len(ex.cut_connections) == 1
    cut = ex.cut_connections[0]
    assert cut.rigid and m.eq(cut.label).type[0] == mujoco.mjtEq.mjEQ_WELD
    # The weld's relpose is the docking transform ...
    np.testing.assert_allclose(weld_relpose(m, cut.label), np.array(cut.T_A_B), atol=1e-15)
    # ... and holds at every pose (a rigid loop): body2 sits at body1 @ relpose.
    for q in [d.q_vector(), random_q(model, np.random.default_rng(3))]:
        set_q(m, data, model.axis_names, q)
        mujoco.mj_forward(m, data)
        Ta, Tb = body_pose(m, data, cut.link_a), body_pose(m, data, cut.link_b)
        assert np.abs(Ta @ weld_relpose(m, cut.label) - Tb).max() < ATOL
        # Its two bodies are welded together in MuJoCo's tree: the rows it has (MuJoCo drops
        # them when their Jacobian is exactly zero) are zero.
        assert m.body_weldid[m.body(cut.link_a).id] == m.body_weldid[m.body(cut.link_b).id]
        eq = data.efc_type[:data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        assert eq.sum() in (0, 6) and np.abs(data.efc_pos[:data.nefc][eq]).max(initial=0.0) < ATOL


@pytest.mark.parametrize("make", [loop_design, triangle], ids=["ring_with_arm", "triangle"])
def test_weld_of_a_loop_through_joints_holds_when_closed(make, mesh_dir):
    d = make()
    model = model_of(d)
    q = closed_exactly(d)
    ex, m, data = load_mjcf(d, mesh_dir)
    (cut,) = [c for c in ex.cut_connections if not c.rigid]
    set_q(m, data, model.axis_names, q)
    mujoco.mj_forward(m, data)
    eq = data.efc_type[:data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    assert eq.sum() == 6 and np.abs(data.efc_pos[:data.nefc][eq]).max() < ATOL
    Ta, Tb = body_pose(m, data, cut.link_a), body_pose(m, data, cut.link_b)
    assert np.abs(Ta @ weld_relpose(m, cut.label) - Tb).max() < ATOL
    # The welded faces are not a contact pair.
    names = {frozenset((m.body(int(s >> 16)).name, m.body(int(s & 0xFFFF)).name)) for s in m.exclude_signature}
    assert frozenset((cut.link_a, cut.link_b)) in names
    # An open pose leaves a residual the weld would pull closed.
    q_open = q.copy()
    q_open[list(cut_axes(model))[0]] += 0.05
    set_q(m, data, model.axis_names, q_open)
    mujoco.mj_forward(m, data)
    eq = data.efc_type[:data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    assert np.abs(data.efc_pos[:data.nefc][eq]).max() > 1e-3
    # Gravity: the tree's and, through MuJoCo's weld Jacobian, the least-norm torques.
    G, tau = mujoco_gravity(d, mesh_dir, q)
    assert np.abs(G - gravity_torques(d, q, loops=False)).max() < ATOL
    assert np.abs(tau - gravity_torques(d, q)).max() < ATOL


def cut_axes(model):
    return sorted({a for c in model.chords if not c.rigid for a in c.axes})


def test_gravity_torques_hold_a_tree_still(mesh_dir):
    """Applying our torques cancels gravity in MuJoCo's dynamics: qacc = 0."""
    d = core.load(ROOT / "examples/fig4_four_chain.json")
    model = model_of(d)
    q = random_q(model, np.random.default_rng(5))
    _, m, data = load_mjcf(d, mesh_dir)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
    set_q(m, data, model.axis_names, q)
    tau = gravity_torques(d, q)
    for name, t in zip(model.axis_names, tau):
        data.qfrc_applied[m.jnt_dofadr[m.joint(name).id]] = t
    mujoco.mj_forward(m, data)
    assert np.abs(data.qacc).max() < 1e-6
    data.qfrc_applied[:] = 0.0
    mujoco.mj_forward(m, data)
    assert np.abs(data.qacc).max() > 1.0  # without them it falls


# -------------------------------------------------------- random trees
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(design=tree_designs(max_modules=8, max_molecules=2, root_poses=True), seed=st.integers(0, 2**32 - 1))
def test_random_trees_poses_and_gravity(design, seed, mesh_dir):
    model = model_of(design)
    rng = np.random.default_rng(seed)
    q = random_q(model, rng)
    check_poses(design, mesh_dir, [np.zeros(model.n_axes), q])
    G, _ = mujoco_gravity(design, mesh_dir, q)
    assert np.abs(G - gravity_torques(design, q)).max(initial=0.0) < ATOL


# --------------------------------------- other joints, pitch, colonies
SLIDER = {
    "name": "slider",
    "description": "test type: a prismatic then an off-axis revolute joint; the middle link has no mass",
    "parameters": {"s": 0.1},
    "links": [
        {"name": "a", "type": "P", "mesh": "platform.stl", "mass": 0.2},
        {"name": "b", "type": "P"},
        {"name": "c", "type": "P", "mesh": "tool.stl", "mass": 0.1, "com": [0.01, 0.0, 0.02]},
    ],
    "joints": [
        {"name": "slide", "type": "p", "parent": "a", "child": "b",
         "axes": [{"w": [0, 0, 0], "v": [0.6, 0.0, 0.8], "limits": [-0.05, 0.2], "effort": 30}],
         "home": [[0, -1, 0, "s"], [1, 0, 0, 0.02], [0, 0, 1, 0.03], [0, 0, 0, 1]]},
        {"name": "hinge", "type": "r", "parent": "b", "child": "c",
         "axes": [{"w": [0, 1, 0], "q": [0.05, 0, 0.02], "limits": [-2, 2]}],
         "home": [[0, 0, 1, 0.11], [0, 1, 0, 0.04], [-1, 0, 0, -0.07], [0, 0, 0, 1]]},
    ],
    "ports": [
        {"number": 1, "link": "a", "T_link_port": [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]},
        {"number": 2, "link": "c", "T_link_port": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.01], [0, 0, 0, 1]]},
    ],
}


def test_prismatic_off_axis_and_massless_links(mesh_dir):
    cat = builtin_catalog().with_types([parse_module_type(SLIDER)])
    d = Design(catalog=cat).place("robmat")
    d = d.attach("slider", 1, ("m1", 4))  # entered at its first link
    d = d.attach("slider", 2, ("m1", 2), twist=3)  # entered at its last link: reversed
    d = d.attach("robmat", 4, ("m2", 2))
    model = model_of(d)
    rng = np.random.default_rng(13)
    check_poses(d, mesh_dir, [np.zeros(model.n_axes)] + [random_q(model, rng) for _ in range(5)])
    ex, m, _ = load_mjcf(d, mesh_dir)
    slides = [m.joint(i).name for i in range(m.njnt) if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_SLIDE]
    assert len(slides) == 2
    assert m.nu == 6 + 2  # the wrists and the slides give an effort; the hinges do not
    # The massless middle links move: MuJoCo needs a little mass, said in a note.
    assert any("no mass" in n and "L6" in n for n in ex.notes)
    q = random_q(model, rng)
    G, _ = mujoco_gravity(d, mesh_dir, q)
    assert np.abs(G - gravity_torques(d, q)).max() < 1e-9


def test_screw_with_pitch_is_refused():
    pitched = dict(SLIDER, name="pitched", joints=[
        SLIDER["joints"][0],
        {"name": "hinge", "type": "r", "parent": "b", "child": "c",
         "axes": [{"w": [0, 0, 1], "v": [0, 0, 0.01]}], "home": SLIDER["joints"][1]["home"]},
    ])
    d = Design(catalog=builtin_catalog().with_types([parse_module_type(pitched)])).place("pitched")
    with pytest.raises(MjcfExportError, match="pitch"):
        export_mjcf(d)


def test_colony_roots_are_welded_to_the_world(mesh_dir):
    T2 = _se3.translation([0.5, -0.2, 0.1]) @ _se3.rot_z(0.7) @ _se3.rot_x(0.3)
    d = Design().place("robmat").attach("robmat", 1, ("m1", 4), twist=1)
    d = d.place("platform", T_world_root=T2).attach("robmat", 1, ("m3", 6))
    check_poses(d, mesh_dir, [np.linspace(-1, 1, d.n_axes)])
    ex = export_mjcf(d)
    world = ET.fromstring(ex.xml).find("worldbody")
    assert [b.get("name") for b in world.findall("body")] == ["L1", "L5"]
    assert all(b.find("joint") is None for b in world.findall("body"))


def test_empty_design_and_quaternions():
    m = mujoco.MjModel.from_xml_string(export_mjcf(Design()).xml)
    assert m.nbody == 1
    rng = np.random.default_rng(0)
    for _ in range(200):
        R = _se3.rot_z(rng.uniform(-4, 4)) @ _se3.rot_y(rng.uniform(-4, 4)) @ _se3.rot_x(rng.uniform(-4, 4))
        for M in (R[:3, :3], np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])):
            qt = quat_from_matrix(M)
            out = np.zeros(9)
            mujoco.mju_quat2Mat(out, qt)
            assert np.abs(out.reshape(3, 3) - M).max() < 1e-15 * 10


# ------------------------------------------------------------------ CLI
def test_cli_export_mjcf_copies_meshes(tmp_path, capsys):
    out = tmp_path / "robot" / "robot.xml"
    out.parent.mkdir()
    assert main(["export-mjcf", str(ROOT / "examples/fig3b_ring.json"), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "kept as a weld" in err
    assert sorted(p.name for p in (out.parent / "meshes").iterdir()) == ["robmat_base.stl", "robmat_end.stl"]
    m = mujoco.MjModel.from_xml_path(str(out))  # meshes found beside it
    assert m.nmesh == 2 and m.neq == 1
    # --mesh-dir names a folder and copies nothing.
    out2 = tmp_path / "other.xml"
    assert main(["export-mjcf", str(ROOT / "examples/fig4_two_chain.json"), "-o", str(out2),
                 "--mesh-dir", str(ROOT / "static_meshes")]) == 0
    assert not (tmp_path / "meshes").exists()
    assert mujoco.MjModel.from_xml_path(str(out2)).nmesh == 2


# ------------------------------------------- contacts as the designer's (issue 18)
def geom_owner(m, g: int) -> str:
    from .oracles import body_name

    return body_name(m, g)


def test_a_module_against_the_next_across_a_connector_collides_in_mujoco(mesh_dir):
    """fig4_two_chain at a pose where m1's end prism (L2) is inside m2's base
    (L3), one connector and m2's wrist apart: MuJoCo's default filterparent
    dropped the contact (L3's parent is welded to L2)."""
    from designer.physics import collisions

    d = core.load(ROOT / "examples/fig4_two_chain.json")
    q = np.array([-0.5362, 0.7367, 1.3266, 2.7147, -1.2097, 1.4389])
    (c,) = collisions(d, q)
    assert c.describe(d) == "m1.end (L2) and m2.base (L3), 6.2 mm deep"
    _, m, data = load_mjcf(d, mesh_dir)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
    set_q(m, data, model_of(d).axis_names, q)
    mujoco.mj_forward(m, data)
    found = {frozenset((geom_owner(m, k.geom1), geom_owner(m, k.geom2))): -k.dist for k in data.contact[:data.ncon]}
    assert found.keys() == {frozenset(("L2", "L3"))}
    assert found[frozenset(("L2", "L3"))] == pytest.approx(c.depth_m, abs=0.2e-3)


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_mujoco_is_given_exactly_the_pairs_the_designer_exempts(path, mesh_dir):
    """The <exclude>s are the collision model's excluded pairs (internal
    joints and the types' collision_exclusions: IMPROV's) and the welded
    faces of loops; every collision geom, the floor and the obstacles
    collide with each other (contype = conaffinity = 1); filterparent off."""
    from designer.physics import collision_model_of

    from .oracles import with_surroundings

    d = with_surroundings(core.load(path))
    model = model_of(d)
    ex, m, _ = load_mjcf(d, mesh_dir)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
    got = {frozenset((m.body(int(s >> 16)).name, m.body(int(s & 0xFFFF)).name)) for s in m.exclude_signature}
    want = {frozenset((model.labels[a], model.labels[b])) for a, b in collision_model_of(d).excluded}
    want |= {frozenset((c.link_a, c.link_b)) for c in ex.cut_connections}
    assert got == want and m.nexclude == len(want)
    collide = [g for g in range(m.ngeom) if not m.geom(g).name.endswith("_visual")]
    assert all(m.geom_contype[g] == 1 and m.geom_conaffinity[g] == 1 for g in collide)
    assert {m.geom(g).name for g in collide if m.geom_bodyid[g] == 0} == (
        {"floor"} | {f"obstacle_{o.name}" for o in d.env.obstacles})


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_mujoco_finds_the_contacts_designer_check_reports_at_random_poses(path, mesh_dir):
    """Every example with surroundings (a floor under its root and four
    obstacles, one of each kind, within reach and clear of the links that
    cannot move: tests/oracles.py) at 60 random poses: the link pairs
    MuJoCo's mj_forward finds deeper than 2 mm on the export are the pairs
    designer check reports deeper than 2 mm, and the other way round.

    The two engines' depths of one pair differ by up to about 0.1 mm, so a
    pair that either puts within 0.3 mm of the 2 mm threshold (1.7 to 2.3
    mm) is not compared: it may fall on either side in either engine. The
    depths of the pairs both find agree within 0.3 mm."""
    from designer.cli._physics import check_report  # what designer check prints

    from .oracles import (
        BAND,
        THRESHOLD,
        mujoco_pairs,
        near_threshold,
        random_poses,
        with_surroundings,
    )

    d = with_surroundings(core.load(path))
    model = model_of(d)
    _, m, data = load_mjcf(d, mesh_dir)
    rng = np.random.default_rng(18)
    compared = 0
    for q in random_poses(d, 60, rng):
        report = check_report(d, q)
        ours = {frozenset(x["label"] if "label" in x else x["obstacle"] for x in (c["a"], c["b"])): c["depth_mm"] / 1000
                for c in report["collisions"]}
        set_q(m, data, model.axis_names, q)
        mujoco.mj_forward(m, data)
        theirs = mujoco_pairs(m, data, 0.0)
        for key in set(ours) | set(theirs):
            a, b = ours.get(key, 0.0), theirs.get(key, 0.0)
            if near_threshold(a, b):
                continue
            assert (a > THRESHOLD) == (b > THRESHOLD), (sorted(key), a, b, q.tolist())
            if a > THRESHOLD:
                assert abs(a - b) < BAND, (sorted(key), a, b)
                compared += 1
    assert compared >= 60  # the poses did make contacts to compare


def test_a_fixed_link_inside_an_obstacle_is_named_since_mujoco_never_collides_it(tmp_path, mesh_dir, capsys):
    """A rod through the root's base prism: designer check reports it (40.0
    mm, the exact depth), but L1 is welded to the world like the rod, and
    MuJoCo never collides two bodies of one weld group. The export says so
    in a comment and a note, and export-mjcf prints the note."""
    import json

    from designer.model import Obstacle

    from .oracles import mujoco_pairs
    from .test_collision import ROD_THROUGH_L1

    rod = Obstacle.model_validate(ROD_THROUGH_L1)
    d = core.load(ROOT / "examples/fig4_two_chain.json").set_floor("auto").add_obstacle(rod)
    src = tmp_path / "rod.json"
    src.write_text(core.dumps(core.design_document(d)))
    assert main(["check", str(src)]) == 1
    report = json.loads(capsys.readouterr().out)
    assert [(c["a"]["label"], c["b"], c["depth_mm"]) for c in report["collisions"]] == [("L1", {"obstacle": "rod"}, 40.0)]
    ex, m, data = load_mjcf(d, mesh_dir)
    mujoco.mj_forward(m, data)
    assert mujoco_pairs(m, data, 1e-4) == {}  # MuJoCo: nothing (m2's base rests on the floor, 0 deep)
    want = "m1.base (L1) and obstacle 'rod', 40.0 mm deep: MuJoCo never collides a link fixed to the world"
    assert any(n.startswith(want) and "cannot show that the design is infeasible" in n for n in ex.notes)
    assert "<!-- WARNING: " + want in ex.xml
    assert main(["export-mjcf", str(src), "-o", str(tmp_path / "rod.xml")]) == 0
    assert "note: " + want in capsys.readouterr().err
    # Without the rod nothing is said.
    assert not any("never collides" in n for n in export_mjcf(d.remove_obstacle("rod")).notes)
