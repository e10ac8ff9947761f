"""Inverse dynamics (designer.motion._dynamics): the RNEA kernel against
pinocchio's ``rnea`` on the exported URDF and MuJoCo's ``mj_inverse`` on the
exported MJCF; gravity alone equals statics; closed chains' least-norm
torques against a constraint Jacobian pinocchio computes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import designer.core as core
from designer.core import model_of
from designer.formats import export_mjcf, export_urdf
from designer.motion import inverse_dynamics, inverse_dynamics_batch
from designer.physics import gravity_torques

from .strategies import loop_design, tree_designs

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))
TOL = 1e-9  # N m


def _state(model, rng, scale=1.0):
    n = model.n_axes
    q = rng.uniform(model.limits[:, 0], model.limits[:, 1])
    return q, scale * rng.normal(size=n), scale * rng.normal(size=n)


def _pin(design):
    pin = pytest.importorskip("pinocchio", reason="pinocchio is not installed (pip install pin)")
    pm = pin.buildModelFromXML(export_urdf(design).xml)
    names = model_of(design).axis_names
    iq = [pm.joints[pm.getJointId(a)].idx_q for a in names]
    iv = [pm.joints[pm.getJointId(a)].idx_v for a in names]
    return pin, pm, pm.createData(), iq, iv


def _pin_rnea(design, q, qd, qdd):
    pin, pm, data, iq, iv = _pin(design)
    qp, vp, ap = pin.neutral(pm), np.zeros(pm.nv), np.zeros(pm.nv)
    qp[iq], vp[iv], ap[iv] = q, qd, qdd
    return pin.rnea(pm, data, qp, vp, ap)[iv]


# --------------------------------------------------------- pinocchio
@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_rnea_equals_pinocchio_on_the_examples(path):
    d = core.load(path)
    model = model_of(d)
    rng = np.random.default_rng(3)
    for scale in (0.0, 1.0, 3.0):
        q, qd, qdd = _state(model, rng, scale)
        ref = _pin_rnea(d, q, qd, qdd)
        ours = inverse_dynamics(d, q, qd, qdd, loops=False)
        err = np.abs(ref - ours).max() if model.n_axes else 0.0
        assert err < TOL, f"{path.name}: pinocchio's rnea differs by {err:.3g} N m"
    if model.n_axes:
        assert np.abs(ref).max() > 1e-3  # a real check, not zeros against zeros


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(design=tree_designs(max_modules=8, max_molecules=2, root_poses=True), seed=st.integers(0, 2**32 - 1))
def test_rnea_equals_pinocchio_on_random_trees(design, seed):
    model = model_of(design)
    if not model.n_axes:
        return
    q, qd, qdd = _state(model, np.random.default_rng(seed), 2.0)
    err = np.abs(_pin_rnea(design, q, qd, qdd) - inverse_dynamics(design, q, qd, qdd)).max()
    assert err < TOL


# ------------------------------------------------------------ MuJoCo
def _mujoco_inverse(design, Q, Qd, Qdd):
    mujoco = pytest.importorskip("mujoco")
    from designer.model import default_mesh_library

    lib = default_mesh_library()
    m = mujoco.MjModel.from_xml_string(export_mjcf(design, mesh_filename=lambda n: str(lib.path(n))).xml)
    off = mujoco.mjtDisableBit
    m.opt.disableflags |= off.mjDSBL_CONTACT | off.mjDSBL_LIMIT | off.mjDSBL_EQUALITY
    data = mujoco.MjData(m)
    names = model_of(design).axis_names
    qa = [m.jnt_qposadr[m.joint(a).id] for a in names]
    va = [m.jnt_dofadr[m.joint(a).id] for a in names]
    out = []
    for q, qd, qdd in zip(Q, Qd, Qdd):
        data.qpos[qa], data.qvel[va], data.qacc[va] = q, qd, qdd
        mujoco.mj_inverse(m, data)
        out.append(data.qfrc_inverse[va].copy())
    return np.array(out)


@pytest.mark.parametrize("path", [p for p in EXAMPLES if not model_of(core.load(p)).chords],
                         ids=lambda p: p.name)
def test_rnea_equals_mujoco_inverse(path):
    d = core.load(path)
    model = model_of(d)
    rng = np.random.default_rng(5)
    Q, Qd, Qdd = (np.array(x) for x in zip(*[_state(model, rng, 2.0) for _ in range(4)]))
    ours = inverse_dynamics_batch(d, Q, Qd, Qdd)
    err = np.abs(_mujoco_inverse(d, Q, Qd, Qdd) - ours).max()
    assert err < TOL, f"{path.name}: MuJoCo's mj_inverse differs by {err:.3g} N m"


# ------------------------------------------------------------ statics
@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_gravity_only_equals_statics(path):
    d = core.load(path)
    model = model_of(d)
    rng = np.random.default_rng(1)
    Q = np.array([d.q_vector()] + [_state(model, rng)[0] for _ in range(3)])
    zero = np.zeros_like(Q)
    for loops in (False, True):
        np.testing.assert_allclose(inverse_dynamics_batch(d, Q[:1] if loops else Q, zero[:1] if loops else zero,
                                                          zero[:1] if loops else zero, loops=loops),
                                   gravity_torques(d, Q[:1] if loops else Q, loops=loops), atol=1e-12)


def test_batch_shapes_and_broadcast():
    d = core.load(ROOT / "examples/improv_arm.json")
    model = model_of(d)
    rng = np.random.default_rng(2)
    Q, Qd, Qdd = (np.array(x) for x in zip(*[_state(model, rng) for _ in range(6)]))
    many = inverse_dynamics_batch(d, Q.reshape(2, 3, -1), Qd.reshape(2, 3, -1), Qdd.reshape(2, 3, -1))
    assert many.shape == (2, 3, model.n_axes)
    for k in range(6):
        np.testing.assert_allclose(many.reshape(6, -1)[k], inverse_dynamics(d, Q[k], Qd[k], Qdd[k]), atol=1e-13)
    at_rest = inverse_dynamics_batch(d, Q, 0.0 * Qd[0], 0.0 * Qdd[0])  # one velocity for every pose
    np.testing.assert_allclose(at_rest, gravity_torques(d, Q), atol=1e-12)


def test_gravity_scales_and_zero_gravity_is_pure_inertia():
    d = core.load(ROOT / "examples/improv_arm.json")
    model = model_of(d)
    q, qd, qdd = _state(model, np.random.default_rng(4))
    t0 = inverse_dynamics(d, q, qd, qdd, g=0.0)
    np.testing.assert_allclose(inverse_dynamics(d, q, qd, qdd) - t0, gravity_torques(d, q), atol=1e-12)
    # quadratic in velocity, linear in acceleration
    np.testing.assert_allclose(inverse_dynamics(d, q, 2 * qd, 0 * qdd, g=0.0),
                               4 * inverse_dynamics(d, q, qd, 0 * qdd, g=0.0), atol=1e-11)
    np.testing.assert_allclose(inverse_dynamics(d, q, 0 * qd, 3 * qdd, g=0.0),
                               3 * inverse_dynamics(d, q, 0 * qd, qdd, g=0.0), atol=1e-11)


# ------------------------------------------------------- closed chains
def test_closed_chain_least_norm_against_pinocchios_jacobians():
    """The loop's torques: pinocchio's tree rnea projected off the row space
    of a constraint Jacobian pinocchio computes (world Jacobians of the two
    links a chord joins, (v, w) reordered to the project's (w, v))."""
    d = loop_design()
    model = model_of(d)
    assert any(not c.rigid for c in model.chords)
    pin, pm, data, iq, iv = _pin(d)
    rng = np.random.default_rng(7)
    q = d.q_vector()
    qd, qdd = rng.normal(size=model.n_axes), rng.normal(size=model.n_axes)
    qp = pin.neutral(pm)
    qp[iq] = q
    pin.computeJointJacobians(pm, data, qp)
    pin.updateFramePlacements(pm, data)
    labels = d.layout.link_labels
    rows = []
    for c in model.chords:
        J = [pin.getFrameJacobian(pm, data, pm.getFrameId(labels[model.links[k]]), pin.ReferenceFrame.WORLD)[:, iv]
             for k in (c.link_a, c.link_b)]
        rows.append(np.vstack([J[0][3:] - J[1][3:], J[0][:3] - J[1][:3]]))
    A = np.vstack(rows)
    tree = _pin_rnea(d, q, qd, qdd)
    want = tree - np.linalg.pinv(A) @ (A @ tree)
    ours = inverse_dynamics(d, q, qd, qdd)
    assert np.abs(tree - want).max() > 1e-3  # the loop shares the load
    np.testing.assert_allclose(ours, want, atol=1e-9)
    np.testing.assert_allclose(A @ ours, 0.0, atol=1e-9)


def test_rigid_loops_do_not_change_torques():
    d = core.load(ROOT / "examples/fig3b_ring.json")
    model = model_of(d)
    q, qd, qdd = _state(model, np.random.default_rng(9))
    np.testing.assert_array_equal(inverse_dynamics(d, q, qd, qdd), inverse_dynamics(d, q, qd, qdd, loops=False))

