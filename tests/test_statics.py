"""Statics (designer.core._statics): gravity torques against the potential
energy's derivative, a hand computation and pinocchio; the least-norm
torques of closed chains; load ratios, the worst case over sampled poses,
the JSON summary; the URDF's inertial data."""

from __future__ import annotations

import json
import math
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import designer.core as core
from designer.core import Design, builtin_catalog, model_of, parse_module_type
from designer.formats import export_urdf
from designer.physics import (
    gravity_torques,
    load_ratios,
    statics_summary,
    total_mass,
    worst_load,
)
from designer.physics._statics import (
    STANDARD_GRAVITY,
    _mass_model,
    constraint_jacobian,
    gravity_torques_batch,
    link_inertial,
)

from .strategies import loop_design, tree_designs

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))
TOL = 1e-9  # N m
L, W = 0.12, 0.05


def _random_q(model, rng):
    return rng.uniform(model.limits[:, 0], model.limits[:, 1])


def potential(design, q, g=STANDARD_GRAVITY):
    """V(q) = g sum m z over the link masses and payloads, from FK alone."""
    model = model_of(design)
    P = model.fk(q)
    V = 0.0
    for i, ref in enumerate(model.links):
        spec = design.type_of(ref.module).links[ref.index]
        for m, c in ([(spec.mass, spec.com)] if spec.mass else []) + (
                [(spec.payload.mass, spec.payload.com)] if spec.payload else []):
            V += g * m * (P[i] @ np.r_[c, 1.0])[2]
    return V


def numerical_gravity(design, q, h=1e-6):
    return np.array([(potential(design, q + h * e) - potential(design, q - h * e)) / (2 * h)
                     for e in np.eye(len(q))])


def arm(n: int, tool: bool = True) -> Design:
    d = Design().place("robmat")
    for k in range(1, n):
        d = d.attach("robmat", 1, (f"m{k}", 4), twist=k % 4)
    return d.attach("tool", 1, (f"m{n}", 4)) if tool else d


def chain_loop() -> Design:
    """Three wrists closed into a triangle (tests/test_edits.py)."""
    d = Design().place("robmat").attach("robmat", 1, ("m1", 1)).attach("robmat", 1, ("m1", 4))
    return d.connect(("m2", 4), ("m3", 4)).set_joint_values({"J1_q1": 0.2})


# ------------------------------------------------------------- masses
def test_builtin_masses_and_efforts():
    cat = builtin_catalog()
    assert [l.mass for l in cat["robmat"].links] == [0.30, 0.20]
    assert cat["platform"].links[0].mass == 0.25 and cat["tool"].links[0].mass == 0.12
    for name in ("robmat", "robmat_seed"):
        assert np.all(cat[name].axis_efforts == 4.1)
        assert all(a.velocity == 4.8 for j in cat[name].joints for a in j.axes)
    assert math.isclose(total_mass(arm(3)), 3 * 0.5 + 0.12)
    assert math.isclose(total_mass(core.load(ROOT / "examples/fig5_platforms.json")), 3 * 0.25 + 6 * 0.5)
    assert total_mass(Design()) == 0.0


def test_one_module_by_hand():
    """One upright module at q = 0: its end prism's centre sits L/2 beside
    the wrist centre, so only S2 (w = -y through the wrist) carries it."""
    d = Design().place("robmat")
    tau = gravity_torques(d)
    np.testing.assert_allclose(tau, [0.0, STANDARD_GRAVITY * 0.20 * L / 2, 0.0], atol=1e-15)
    # Tilted by q2: the lever shrinks with cos(q2); a tool on port 4 adds its weight at its com.
    d = Design().place("robmat").attach("tool", 1, ("m1", 4)).set_joint_values({"J1_q2": 0.4})
    lever_end = L / 2 * math.cos(0.4)
    lever_tool = (L / 2 + W / 2 + 0.4 * W) * math.cos(0.4)  # tool com 0.4 w beyond port 4 (w/2 past the end frame)
    assert math.isclose(gravity_torques(d)[1], STANDARD_GRAVITY * (0.2 * lever_end + 0.12 * lever_tool), rel_tol=1e-12)
    # g scales it; the vertical axis J1_q1 never carries gravity.
    assert math.isclose(gravity_torques(d, g=1.62)[1], gravity_torques(d)[1] * 1.62 / STANDARD_GRAVITY)
    assert gravity_torques(d)[0] == 0.0


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_examples_match_the_potential_energy(path):
    d = core.load(path)
    model = model_of(d)
    rng = np.random.default_rng(3)
    for q in [d.q_vector(), _random_q(model, rng), _random_q(model, rng)]:
        np.testing.assert_allclose(gravity_torques(d, q, loops=False), numerical_gravity(d, q), atol=1e-8)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(design=tree_designs(max_modules=8, max_molecules=2, root_poses=True), seed=st.integers(0, 2**32 - 1))
def test_random_trees_match_the_potential_energy(design, seed):
    model = model_of(design)
    q = _random_q(model, np.random.default_rng(seed))
    np.testing.assert_allclose(gravity_torques(design, q), numerical_gravity(design, q), atol=1e-8)


def test_batch_equals_one_at_a_time():
    d = loop_design()
    model = model_of(d)
    rng = np.random.default_rng(0)
    Q = np.stack([_random_q(model, rng) for _ in range(5)]).reshape(5, 1, -1)
    T = gravity_torques_batch(d, Q)
    assert T.shape == (5, 1, model.n_axes)
    for k in range(5):
        np.testing.assert_allclose(T[k, 0], gravity_torques(d, Q[k, 0]), atol=1e-15)


# ------------------------------------------------------------ payload
TOOL_WITH_PAYLOAD = {
    "name": "gripper", "role": "tool", "parameters": {"w": 0.05},
    "links": [{"name": "tool", "type": "T", "end_effector": True, "mass": 0.1, "com": [0, 0, 0.02],
               "inertia": [1e-5, 1e-5, 2e-5, 0, 0, 0], "payload": {"mass": 0.3, "com": [0, 0, 0.08]}}],
    "ports": [{"number": 1, "link": "tool", "T_link_port": [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]}],
}
NO_EFFORT = {
    "name": "hinge", "parameters": {"w": 0.05},
    "links": [{"name": "a", "type": "P"}, {"name": "b", "type": "P", "mass": 0.1}],
    "joints": [{"name": "h", "type": "r", "parent": "a", "child": "b", "axes": [{"w": [0, 1, 0], "q": [0, 0, 0]}],
                "home": [[1, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}],
    "ports": [{"number": 1, "link": "a", "T_link_port": [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]},
              {"number": 2, "link": "b", "T_link_port": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.01], [0, 0, 0, 1]]}],
}


def _catalog(*types):
    return builtin_catalog().with_types([parse_module_type(t) for t in types])


def test_payload_counts_in_mass_torques_and_urdf():
    cat = _catalog(TOOL_WITH_PAYLOAD)
    d = Design(catalog=cat).place("robmat").attach("gripper", 1, ("m1", 4)).set_joint_values({"J1_q2": -0.7})
    assert math.isclose(total_mass(d), 0.5 + 0.4)
    q = d.q_vector()
    np.testing.assert_allclose(gravity_torques(d), numerical_gravity(d, q), atol=1e-9)
    m, com, I = link_inertial(cat["gripper"].links[0])
    assert math.isclose(m, 0.4) and np.allclose(com, [0, 0, (0.1 * 0.02 + 0.3 * 0.08) / 0.4])
    # Parallel axis: the two masses 0.06 m apart add m1 m2 / (m1 + m2) d^2 about x and y.
    assert np.allclose(np.diag(I), [1e-5 + 0.1 * 0.3 / 0.4 * 0.06**2] * 2 + [2e-5])
    link = {e.get("name"): e for e in ET.fromstring(export_urdf(d).xml).findall("link")}["L3"]
    assert float(link.find("inertial/mass").get("value")) == pytest.approx(0.4)
    assert [float(x) for x in link.find("inertial/origin").get("xyz").split()] == pytest.approx(com.tolist())


def test_no_effort_no_mass():
    d = Design(catalog=_catalog(NO_EFFORT)).place("hinge").attach("hinge", 1, ("m1", 2))
    r = load_ratios(d, [0.3, -0.2])
    assert np.isnan(r).all()
    s = statics_summary(d, [0.3, -0.2])
    assert s["worst_axis"] is None and s["max_load_ratio"] is None
    assert set(s["load_ratio"].values()) == {None}
    json.dumps(s, allow_nan=False)
    w = worst_load(d, 50, rng=0)
    assert w["max_load_ratio"] is None and w["pose"] is None and w["n_evaluated"] == 50
    # Link "a" has no mass: only the two "b" links weigh.
    assert math.isclose(total_mass(d), 0.2)
    np.testing.assert_allclose(gravity_torques(d, [0.3, -0.2]), numerical_gravity(d, np.array([0.3, -0.2])), atol=1e-9)
    # URDF: an inertial only where the type gives a mass.
    links = {e.get("name"): e for e in ET.fromstring(export_urdf(d).xml).findall("link")}
    assert links["L1"].find("inertial") is None and links["L2"].find("inertial") is not None
    empty = Design()
    assert gravity_torques(empty).shape == (0,) and statics_summary(empty)["mass_kg"] == 0.0


# ---------------------------------------------------- loads and summary
def test_load_ratios_and_summary():
    d = arm(4).set_joint_values({"J3_q2": 1.2, "J5_q2": -0.4})
    tau = gravity_torques(d)
    np.testing.assert_allclose(load_ratios(d), np.abs(tau) / 4.1)
    s = statics_summary(d)
    json.dumps(s, allow_nan=False)
    names = d.layout.axis_names
    assert list(s["gravity_torques"]) == list(names) and list(s["load_ratio"]) == list(names)
    k = int(np.argmax(np.abs(tau)))
    assert s["worst_axis"] == names[k] and math.isclose(s["max_load_ratio"], abs(tau[k]) / 4.1)
    assert math.isclose(s["mass_kg"], 4 * 0.5 + 0.12)


def test_urdf_limits_come_from_the_catalog():
    root = ET.fromstring(export_urdf(arm(2)).xml)
    lims = [j.find("limit") for j in root.findall("joint") if j.get("type") == "revolute"]
    assert len(lims) == 6
    assert {(float(x.get("effort")), float(x.get("velocity"))) for x in lims} == {(4.1, 4.8)}
    d = Design(catalog=_catalog(NO_EFFORT)).place("hinge")
    lim = ET.fromstring(export_urdf(d, limit_effort=7.0).xml).find("joint[@type='revolute']/limit")
    assert float(lim.get("effort")) == 7.0 and float(lim.get("velocity")) == 3.0


# ------------------------------------------------------- closed chains
def test_rigid_loops_change_nothing():
    d = core.load(ROOT / "examples/fig3b_ring.json")
    model = model_of(d)
    assert model.chords and all(c.rigid and c.axes == () for c in model.chords)
    q = _random_q(model, np.random.default_rng(1))
    assert not np.any(constraint_jacobian(d, q))
    np.testing.assert_array_equal(gravity_torques(d, q), gravity_torques(d, q, loops=False))


@pytest.mark.parametrize("make", [loop_design, chain_loop], ids=["ring_with_arm", "triangle"])
def test_closed_chain_torques_are_least_norm(make):
    d = make()
    model = model_of(d)
    q = d.q_vector()
    assert any(not c.rigid for c in model.chords)
    G = gravity_torques(d, q, loops=False)
    tau = gravity_torques(d, q)
    A = constraint_jacobian(d, q)
    loop_axes = sorted({a for c in model.chords for a in c.axes})
    assert np.flatnonzero(np.any(A, axis=0)).tolist() == loop_axes  # only the axes around the loop
    # tau holds the pose: G - tau is a wrench the connector carries, A^T lambda ...
    lam = np.linalg.lstsq(A.T, G - tau, rcond=None)[0]
    np.testing.assert_allclose(A.T @ lam, G - tau, atol=1e-12)
    # ... and tau is the smallest such: orthogonal to every A^T lambda.
    np.testing.assert_allclose(A @ tau, 0.0, atol=1e-12)
    assert np.linalg.norm(tau) <= np.linalg.norm(G)
    # Axes off the loop carry what they carry in the tree.
    off = np.setdiff1d(np.arange(model.n_axes), loop_axes)
    np.testing.assert_allclose(tau[off], G[off], atol=1e-12)


def test_triangle_of_wrists_carries_itself():
    """Three spherical wrists in a triangle make a truss: the connectors
    carry the weight, the least-norm torques vanish."""
    d = chain_loop()
    assert np.abs(gravity_torques(d, loops=False)).max() > 0.1
    assert np.abs(gravity_torques(d)).max() < 1e-9  # the loop closes to tol.closure


# ----------------------------------------------------------- worst case
def test_worst_load_reports_a_pose_that_gives_it():
    d = arm(4)
    model = model_of(d)
    w = worst_load(d, 500, rng=np.random.default_rng(2))
    json.dumps(w, allow_nan=False)
    q = np.array([w["pose"][n] for n in model.axis_names])
    assert np.all((q >= model.limits[:, 0]) & (q <= model.limits[:, 1]))
    r = load_ratios(d, q)
    a = model.axis_names.index(w["axis"])
    assert math.isclose(r[a], w["max_load_ratio"], rel_tol=1e-12) and math.isclose(np.nanmax(r), w["max_load_ratio"])
    assert math.isclose(abs(w["torque_nm"]) / 4.1, w["max_load_ratio"])
    assert w["max_load_ratio"] == max(v for v in w["per_axis"].values())
    assert w["n_samples"] == w["n_evaluated"] == 500 and w["n_colliding"] is None
    assert w["held_axes"] == [] and w["sampled_axes"] == list(model.axis_names)
    # Reproducible, and never below the load at any one pose it could have drawn.
    assert worst_load(d, 500, rng=np.random.default_rng(2)) == w
    assert w["max_load_ratio"] >= statics_summary(d)["max_load_ratio"] * 0.5
    # A longer arm is worse off; its first wrist carries everything beyond it.
    w8 = worst_load(arm(8), 500, rng=0)
    assert w8["max_load_ratio"] > w["max_load_ratio"] > 0 and w8["axis"].startswith("J1_")


def test_worst_load_holds_the_loop_axes():
    d = loop_design()
    model = model_of(d)
    w = worst_load(d, 300, rng=1)
    held = sorted({model.axis_names[a] for c in model.chords if not c.rigid for a in c.axes})
    assert sorted(w["held_axes"]) == held
    q = np.array([w["pose"][n] for n in model.axis_names])
    for n in held:
        assert w["pose"][n] == d.q_vector()[model.axis_names.index(n)]
    assert np.linalg.norm(model.closure_residual(model.fk(q))) < 1e-6
    assert math.isclose(np.nanmax(load_ratios(d, q)), w["max_load_ratio"], rel_tol=1e-12)
    with pytest.raises(ValueError, match="does not close"):
        worst_load(d, 10, q_base=np.zeros(model.n_axes) + 0.3)


def test_worst_load_collision_free_skips_colliding_poses():
    pytest.importorskip("fcl")
    from designer.physics import collision_model_of

    d = arm(3)
    model = model_of(d)
    w = worst_load(d, 200, rng=4, collision_free=True)
    assert w["n_colliding"] + w["n_evaluated"] == 200 and w["n_evaluated"] > 0
    q = np.array([w["pose"][n] for n in model.axis_names])
    assert not collision_model_of(d).contacts(model.fk(q))
    # The same draws without the check: the colliding ones count too, so the worst can only grow.
    assert worst_load(d, 200, rng=4)["max_load_ratio"] >= w["max_load_ratio"]


def test_worst_load_is_fast():
    d = arm(12)
    model = model_of(d)
    assert model.n_axes == 36
    worst_load(d, 10, rng=0)  # compiles / loads the kernel
    t = time.perf_counter()
    w = worst_load(d, 2000, rng=0)
    dt = time.perf_counter() - t
    assert w["n_evaluated"] == 2000
    assert dt < 1.0, f"2000 samples of a 12-module arm took {dt:.2f} s"


# ------------------------------------------------------------ pinocchio
def _pinocchio_gravity(pin, design, q):
    model = model_of(design)
    pm = pin.buildModelFromXML(export_urdf(design).xml)
    data = pm.createData()
    qp = pin.neutral(pm)
    for i, name in enumerate(model.axis_names):
        qp[pm.joints[pm.getJointId(name)].idx_q] = q[i]
    g = pin.computeGeneralizedGravity(pm, data, qp)
    return np.array([g[pm.joints[pm.getJointId(n)].idx_v] for n in model.axis_names])


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_pinocchio_gravity_on_the_urdf(path):
    pin = pytest.importorskip("pinocchio", reason="pinocchio is not installed (pip install pin)")
    d = core.load(path)
    model = model_of(d)
    rng = np.random.default_rng(8)
    for q in [d.q_vector(), _random_q(model, rng), _random_q(model, rng)]:
        err = np.abs(_pinocchio_gravity(pin, d, q) - gravity_torques(d, q, loops=False)).max()
        assert err < TOL, f"pinocchio's gravity differs by {err:.3g} N m"


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(design=tree_designs(max_modules=8, max_molecules=2, root_poses=True), seed=st.integers(0, 2**32 - 1))
def test_pinocchio_gravity_on_random_trees(design, seed):
    pin = pytest.importorskip("pinocchio", reason="pinocchio is not installed (pip install pin)")
    model = model_of(design)
    q = _random_q(model, np.random.default_rng(seed))
    err = np.abs(_pinocchio_gravity(pin, design, q) - gravity_torques(design, q)).max() if model.n_axes else 0.0
    assert err < TOL


def test_mass_model_is_cached_per_design():
    d = arm(2)
    assert _mass_model(d) is _mass_model(d)
