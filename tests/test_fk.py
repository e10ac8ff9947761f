"""Forward kinematics: the paper's Section 4 expression, batching, invariants."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from designer.core import Design, LinkRef, builtin_catalog, model_of
from designer.examples import fig3b_ring
from designer.geometry._se3 import DOCK, exp_twist, inv, is_rigid

from .strategies import tree_designs


def module_fk(t, q):
    """T_0_e(q) = exp(S1 q1) exp(S2 q2) exp(S3 q3) H_e^0 of a module type."""
    j = t.joints[0]
    T = np.eye(4)
    for S, qi in zip(j.twists, q):
        T = T @ exp_twist(S, qi)
    return T @ j.home_matrix


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-np.pi, np.pi), min_size=6, max_size=6))
def test_paper_L8_expression_robmat_seed(q):
    """H = H_e^0(q) . H_4^e . D . (H_4^e)^-1 . H_5^e . D . (H_2^0)^-1 . H_e^0(q) (paper Section 4)."""
    d = fig3b_ring("robmat_seed")
    t = builtin_catalog()["robmat_seed"]
    # Module m1 holds L1, L2 and m4 holds L7, L8; set their wrists.
    d = d.with_q_vector(np.concatenate([q[:3], np.zeros(6), q[3:]]))
    H4, H5, H2 = t.port(4).matrix, t.port(5).matrix, t.port(2).matrix
    H = module_fk(t, q[:3]) @ H4 @ DOCK @ inv(H4) @ H5 @ DOCK @ inv(H2) @ module_fk(t, q[3:])
    model = model_of(d)
    poses = model.fk(d.q_vector())
    L8 = model.index[LinkRef("m4", 1)]
    assert model.labels[L8] == "L8"
    assert np.allclose(poses[L8], H, atol=1e-12)


def test_module_end_frame_moves_on_a_sphere_about_the_wrist():
    """With v = -w x q, S2 and S3 pass through the wrist centre (0, 0, L/2)."""
    t = builtin_catalog()["robmat"]
    L = t.parameters["L"]
    c = np.array([0, 0, L / 2])
    rng = np.random.default_rng(0)
    r0 = np.linalg.norm(t.joints[0].home_matrix[:3, 3] - c)
    for _ in range(20):
        T = module_fk(t, rng.uniform(-1, 1, 3))
        assert np.isclose(np.linalg.norm(T[:3, 3] - c), r0)


def test_module_entered_through_its_end_link_uses_the_inverse():
    d = Design().place("robmat").attach("robmat", 4, ("m1", 4))
    q = np.array([0.1, 0.2, 0.3, 0.4, -0.5, 0.6])
    d = d.with_q_vector(q)
    t = builtin_catalog()["robmat"]
    model = model_of(d)
    P = model.fk(q)
    T_e2_b2 = inv(module_fk(t, q[3:]))  # walked from m2's end link to its base
    assert np.allclose(P[model.index[LinkRef("m2", 0)]], P[model.index[LinkRef("m2", 1)]] @ T_e2_b2)


@settings(max_examples=30, deadline=None)
@given(tree_designs(max_modules=8), st.integers(0, 2**31 - 1))
def test_batched_equals_one_at_a_time(d, seed):
    model = model_of(d)
    lim = d.axis_limits()
    Q = np.random.default_rng(seed).uniform(lim[:, 0], lim[:, 1], size=(5, d.n_axes))
    batch = model.fk(Q)
    for k in range(5):
        assert np.allclose(batch[k], model.fk(Q[k]), atol=1e-12)
    assert all(is_rigid(T) for T in batch.reshape(-1, 4, 4))


@settings(max_examples=30, deadline=None)
@given(tree_designs(max_modules=8))
def test_docked_ports_meet(d):
    """Every connection's two port frames face each other (D, twist) after FK."""
    from designer.geometry._se3 import rot_z_quarter

    model = model_of(d)
    P = model.fk(d.q_vector())
    for c in d.connections:
        ta, tb = d.type_of(c.a.module), d.type_of(c.b.module)
        A = P[model.index[LinkRef(c.a.module, ta.link_index(ta.port(c.a.port).link))]] @ ta.port(c.a.port).matrix
        B = P[model.index[LinkRef(c.b.module, tb.link_index(tb.port(c.b.port).link))]] @ tb.port(c.b.port).matrix
        assert np.allclose(A @ DOCK @ rot_z_quarter(c.twist), B, atol=1e-9)


def test_any_module_can_be_root():
    """Re-rooting the Fig. 3(b) ring at another module gives the same relative poses."""
    from designer.core import design_to_dict
    from designer.formats._design_file import DesignSection, design_from_section

    d = fig3b_ring().set_joint_values({"J1_q1": 0.3, "J8_q2": -0.4})
    sec = design_to_dict(d)
    sec["roots"] = [{"module": "m3", "T_world_root": np.eye(4).tolist()}]
    d3 = design_from_section(DesignSection.model_validate(sec), "reroot")
    A, B = model_of(d), model_of(d3)
    PA, PB = A.fk(d.q_vector()), B.fk(d3.q_vector())
    ref_a = PA[A.index[LinkRef("m3", 0)]]
    ref_b = PB[B.index[LinkRef("m3", 0)]]
    for l in A.links:
        assert np.allclose(inv(ref_a) @ PA[A.index[l]], inv(ref_b) @ PB[B.index[l]], atol=1e-9)
