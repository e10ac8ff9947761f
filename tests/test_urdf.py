"""URDF export: the exported tree reproduces the compiled model's forward
kinematics link by link (loaded back with yourdfpy), loops are cut and
recorded, and the mapping handles reversed chains, prismatic joints and
off-axis child frames."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import designer.core as core
from designer.core import (
    Design,
    _se3,
    builtin_catalog,
    model_of,
    parse_module_type,
)
from designer.formats import UrdfExport, export_urdf
from designer.formats._urdf import (
    UrdfExportError,
    mesh_filename_handler,
    rpy_from_matrix,
)

from .strategies import tree_designs

yourdfpy = pytest.importorskip("yourdfpy")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))
ATOL = 1e-9


# ---------------------------------------------------------------- helpers
def _load_urdf(export: UrdfExport, tmp_dir: Path, name: str = "design.urdf", **kw):
    path = Path(tmp_dir) / name
    export.write(path)
    kw.setdefault("load_meshes", False)
    return yourdfpy.URDF.load(str(path), build_scene_graph=True, **kw)


def _random_q(model, rng) -> np.ndarray:
    lim = model.limits
    return rng.uniform(lim[:, 0], lim[:, 1]) if model.n_axes else np.zeros(0)


def check_against_model(design: Design, tmp_dir: Path, qs) -> UrdfExport:
    """Every L* link's URDF pose equals model.fk for each q in ``qs``."""
    model = model_of(design)
    export = export_urdf(design)
    urdf = _load_urdf(export, tmp_dir)
    assert set(urdf.actuated_joint_names) == set(model.axis_names)
    assert set(model.labels) <= set(urdf.link_map)
    for q in qs:
        q = np.asarray(q, dtype=float)
        urdf.update_cfg({name: float(q[i]) for i, name in enumerate(model.axis_names)})
        poses = model.fk(q)
        for i, label in enumerate(model.labels):
            T = urdf.get_transform(frame_to=label, frame_from="world")
            err = np.abs(T - poses[i]).max()
            assert err <= ATOL, f"{label}: URDF pose differs from model.fk by {err:.3g}"
    return export


# ----------------------------------------------------------------- examples
@pytest.mark.parametrize(
    "path",
    EXAMPLES or [pytest.param(None, marks=pytest.mark.skip(reason="examples/ has no design files yet"))],
    ids=[p.name for p in EXAMPLES] or ["no-examples"],
)
def test_example_designs_match_the_model(path, tmp_path):
    design = core.load(path)
    model = model_of(design)
    rng = np.random.default_rng(7)
    qs = [design.q_vector(), np.zeros(model.n_axes)] + [_random_q(model, rng) for _ in range(3)]
    export = check_against_model(design, tmp_path, qs)
    assert len(export.cut_connections) == len(model.chords)


# ------------------------------------------------------- the paper's ring
@pytest.mark.parametrize("module_type", ["robmat", "robmat_seed"])
def test_paper_fig3b_ring_is_cut_and_recorded(module_type, tmp_path):
    design = core.design_from_aim_data(core.paper_fig3b_aim(), "paper", module_type=module_type)
    model = model_of(design)
    assert model.chords, "the Fig. 3(b) molecule should close a loop"
    rng = np.random.default_rng(3)
    export = check_against_model(design, tmp_path, [design.q_vector()] + [_random_q(model, rng) for _ in range(4)])

    assert len(export.cut_connections) == len(model.chords) == 1
    cut = export.cut_connections[0]
    ch = model.chords[0]
    conn = design.connections[ch.connection]
    assert (cut.a, cut.b, cut.twist, cut.connection) == (conn.a, conn.b, conn.twist, ch.connection)
    assert cut.label.startswith("J") and cut.rigid
    assert {cut.link_a, cut.link_b} <= set(model.labels)
    # The cut connector is not a URDF joint; it is in a comment and a <loop_closure>.
    root = ET.fromstring(export.xml)
    assert cut.label not in {j.get("name") for j in root.findall("joint")}
    lc = root.findall("loop_closure")
    assert len(lc) == 1 and lc[0].get("name") == cut.label
    assert lc[0].get("link_a") == cut.link_a and lc[0].get("link_b") == cut.link_b
    assert f"LOOP CUT: connector {cut.label}" in export.xml
    # At the design's values the ring closes: the recorded pose holds in the URDF.
    urdf = _load_urdf(export, tmp_path, "again.urdf")
    urdf.update_cfg({n: float(v) for n, v in zip(model.axis_names, design.q_vector())})
    Ta = urdf.get_transform(frame_to=cut.link_a, frame_from="world")
    Tb = urdf.get_transform(frame_to=cut.link_b, frame_from="world")
    np.testing.assert_allclose(Ta @ np.array(cut.T_A_B), Tb, atol=1e-9)
    # The rest of the URDF: every other connector is a fixed joint named by its label.
    fixed = {j.get("name") for j in root.findall("joint") if j.get("type") == "fixed"}
    labels = design.layout.joint_labels
    for ci in range(len(design.connections)):
        jl = labels[core.JointRef("connector", None, ci)]
        assert (jl in fixed) == (ci != ch.connection)


# ----------------------------------------------------------- structure
def test_structure_of_a_reversed_chain():
    # m2 is entered through its end link (port 4): its chain runs J3_q3, J3_q2, J3_q1.
    d = Design().place("robmat").attach("robmat", 4, ("m1", 4)).attach("tool", 1, ("m2", 1))
    root = ET.fromstring(export_urdf(d).xml)
    joints = {j.get("name"): j for j in root.findall("joint")}
    parent = {n: j.find("parent").get("link") for n, j in joints.items()}
    child = {n: j.find("child").get("link") for n, j in joints.items()}
    L = d.link_label
    assert parent["world_to_L1"] == "world" and child["world_to_L1"] == "L1"
    assert [j for j in joints if joints[j].get("type") == "revolute"] == [
        "J1_q1", "J1_q2", "J1_q3", "J3_q3", "J3_q2", "J3_q1"
    ]
    assert parent["J1_q1"] == L("m1", "base") and child["J1_q3"] == L("m1", "end")
    assert parent["J2"] == L("m1", "end") and child["J2"] == L("m2", "end")  # connector m1:4 - m2:4
    assert parent["J3_q3"] == L("m2", "end") and child["J3_q1"] == L("m2", "base")
    assert child["J3_q3"] == parent["J3_q2"] and child["J3_q2"] == parent["J3_q1"]
    assert parent["J4"] == L("m2", "base") and child["J4"] == "L5"
    # Limits come from the catalog.
    lim = builtin_catalog()["robmat"].axis_limits
    lj = joints["J3_q2"].find("limit")
    assert float(lj.get("lower")) == lim[1, 0] and float(lj.get("upper")) == lim[1, 1]
    # Meshes are named relative to static_meshes/.
    meshes = {m.get("filename") for m in root.iter("mesh")}
    assert meshes == {"static_meshes/robmat_base.stl", "static_meshes/robmat_end.stl", "static_meshes/tool.stl"}


def test_colony_hangs_each_molecule_from_world(tmp_path):
    T2 = _se3.translation([0.5, -0.2, 0.1]) @ _se3.rot_z(0.7) @ _se3.rot_x(0.3)
    d = Design().place("robmat").attach("robmat", 1, ("m1", 4), twist=1)
    d = d.place("platform", T_world_root=T2).attach("robmat", 1, ("m3", 6))
    export = check_against_model(d, tmp_path, [np.linspace(-1, 1, d.n_axes)])
    root = ET.fromstring(export.xml)
    from_world = [j.get("name") for j in root.findall("joint") if j.find("parent").get("link") == "world"]
    assert from_world == ["world_to_L1", "world_to_L5"]  # m1, m2 hold L1-L4; the platform m3 is L5


def test_mesh_prefix_and_loading_meshes(tmp_path):
    d = Design().place("platform").attach("robmat", 1, ("m1", 6)).attach("tool", 1, ("m2", 4))
    ex = export_urdf(d, mesh_uri_prefix="package://modular_designer/static_meshes/")
    assert 'filename="package://modular_designer/static_meshes/platform.stl"' in ex.xml
    # With a filename handler yourdfpy loads the meshes whatever the prefix.
    urdf = _load_urdf(ex, tmp_path, load_meshes=True, filename_handler=mesh_filename_handler(ROOT / "static_meshes"))
    assert len(urdf.scene.geometry) == 4
    # An absolute mesh_dir loads without a handler.
    ex2 = export_urdf(d, mesh_dir=ROOT / "static_meshes")
    urdf2 = _load_urdf(ex2, tmp_path, "abs.urdf", load_meshes=True)
    assert len(urdf2.scene.geometry) == 4


# ---------------------------------------- prismatic and off-axis joints
SLIDER = {
    "name": "slider",
    "description": "test type: a prismatic then an off-axis revolute joint",
    "parameters": {"s": 0.1},
    "links": [
        {"name": "a", "type": "P", "mesh": "platform.stl"},
        {"name": "b", "type": "P"},
        {"name": "c", "type": "P", "mesh": "tool.stl"},
    ],
    "joints": [
        {"name": "slide", "type": "p", "parent": "a", "child": "b",
         "axes": [{"w": [0, 0, 0], "v": [0.6, 0.0, 0.8], "limits": [-0.05, 0.2]}],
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


def _catalog_with(*types):
    return builtin_catalog().with_types([parse_module_type(t) for t in types])


def test_prismatic_and_off_axis_revolute_joints(tmp_path):
    cat = _catalog_with(SLIDER)
    d = Design(catalog=cat).place("robmat")
    d = d.attach("slider", 1, ("m1", 4))  # entered at its first link: forward
    d = d.attach("slider", 2, ("m1", 2), twist=3)  # entered at its last link: reversed
    d = d.attach("robmat", 4, ("m2", 2))
    rng = np.random.default_rng(11)
    model = model_of(d)
    ex = check_against_model(d, tmp_path, [np.zeros(model.n_axes)] + [_random_q(model, rng) for _ in range(5)])
    root = ET.fromstring(ex.xml)
    types = {j.get("name"): j.get("type") for j in root.findall("joint")}
    assert sum(t == "prismatic" for t in types.values()) == 2
    # The forward hinge's axis misses its child's origin: a fixed _post joint carries the rest.
    assert any(n.endswith("_post") for n in types)


def test_screw_with_pitch_is_refused():
    pitched = dict(SLIDER, name="pitched", joints=[
        SLIDER["joints"][0],
        {"name": "hinge", "type": "r", "parent": "b", "child": "c",
         "axes": [{"w": [0, 0, 1], "v": [0, 0, 0.01]}], "home": SLIDER["joints"][1]["home"]},
    ])
    d = Design(catalog=_catalog_with(pitched)).place("pitched")
    with pytest.raises(UrdfExportError, match="pitch"):
        export_urdf(d)


def test_empty_design():
    root = ET.fromstring(export_urdf(Design()).xml)
    assert [l.get("name") for l in root.findall("link")] == ["world"]


# ------------------------------------------------------------------ rpy
def _rpy_matrix(r, p, y):
    return _se3.rot_z(y)[:3, :3] @ _se3.rot_y(p)[:3, :3] @ _se3.rot_x(r)[:3, :3]


def _quarter_turn_rotations():
    out = []
    for perm in ([0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]):
        for signs in np.ndindex(2, 2, 2):
            R = np.zeros((3, 3))
            for i, j in enumerate(perm):
                R[i, j] = (-1.0) ** signs[i]
            if np.linalg.det(R) > 0:
                out.append(R)
    return out


def test_rpy_of_every_quarter_turn_rotation_is_exact():
    rots = _quarter_turn_rotations()
    assert len(rots) == 24
    for R in rots:
        assert np.abs(_rpy_matrix(*rpy_from_matrix(R)) - R).max() < 1e-15


@given(st.floats(-math.pi, math.pi), st.floats(-math.pi / 2, math.pi / 2), st.floats(-math.pi, math.pi),
       st.sampled_from([0.0, 1e-14, 1e-11, 1e-9, 1e-7, 1e-4]))
def test_rpy_round_trip_including_near_gimbal_lock(r, p, y, eps):
    p = math.copysign(math.pi / 2 - eps, p) if eps else p
    R = _rpy_matrix(r, p, y)
    assert np.abs(_rpy_matrix(*rpy_from_matrix(R)) - R).max() < 1e-14


# ------------------------------------------------------- random trees
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(design=tree_designs(max_modules=9, max_molecules=2, root_poses=True), seed=st.integers(0, 2**32 - 1))
def test_random_tree_designs_match_the_model(design, seed, tmp_path):
    model = model_of(design)
    assert not model.chords
    rng = np.random.default_rng(seed)
    ex = check_against_model(design, tmp_path, [np.zeros(model.n_axes), _random_q(model, rng)])
    assert ex.cut_connections == []


# --------------------------------------------- pinocchio, where installed
def test_pinocchio_reads_the_same_tree():
    pin = pytest.importorskip("pinocchio")
    d = core.design_from_aim_data(core.paper_fig3b_aim(), "paper")
    d = d.attach("robmat", 1, ("m4", 4), twist=1).attach("tool", 1, ("m5", 4))
    model = model_of(d)
    pm = pin.buildModelFromXML(export_urdf(d).xml)
    data = pm.createData()
    rng = np.random.default_rng(5)
    q = _random_q(model, rng)
    qp = pin.neutral(pm)
    for i, name in enumerate(model.axis_names):
        jid = pm.getJointId(name)
        qp[pm.joints[jid].idx_q] = q[i]
    pin.forwardKinematics(pm, data, qp)
    pin.updateFramePlacements(pm, data)
    poses = model.fk(q)
    for i, label in enumerate(model.labels):
        T = data.oMf[pm.getFrameId(label)].homogeneous
        assert np.abs(T - poses[i]).max() < 1e-9, label
