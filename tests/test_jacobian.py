"""Space / body / point Jacobians against finite differences and textbook values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from designer.core import (
    Design,
    LinkRef,
    _se3,
    builtin_catalog,
    model_of,
    parse_module_type,
)
from designer.kinematics import (
    body_jacobian,
    geometric_jacobian,
    link_manipulability,
    manipulability,
    path_axes,
    point_jacobian,
    space_jacobian,
)


def _vee(M: np.ndarray) -> np.ndarray:
    """se(3) matrix -> (w, v)."""
    return np.array([M[2, 1], M[0, 2], M[1, 0], M[0, 3], M[1, 3], M[2, 3]])


def _fd(model, q, link, h, frame):
    """Central differences of T(q): column i is vee(dT T^-1) (space) or vee(T^-1 dT) (body)."""
    T_inv = _se3.inv(model.fk(q)[link])
    J = np.zeros((6, model.n_axes))
    for i in range(model.n_axes):
        qp, qm = q.copy(), q.copy()
        qp[i] += h
        qm[i] -= h
        dT = (model.fk(qp)[link] - model.fk(qm)[link]) / (2 * h)
        J[:, i] = _vee(dT @ T_inv if frame == "space" else T_inv @ dT)
    return J


def fd_space(model, q, link, h=1e-6):
    return _fd(model, q, link, h, "space")


def fd_body(model, q, link, h=1e-6):
    return _fd(model, q, link, h, "body")


def fd_point(model, q, link, point, h=1e-6):
    def p(qq):
        T = model.fk(qq)[link]
        return T[:3, :3] @ point + T[:3, 3]

    J = np.zeros((3, model.n_axes))
    for i in range(model.n_axes):
        qp, qm = q.copy(), q.copy()
        qp[i] += h
        qm[i] -= h
        J[:, i] = (p(qp) - p(qm)) / (2 * h)
    return J


def random_q(model, rng):
    return rng.uniform(model.limits[:, 0], model.limits[:, 1])


ROOT = _se3.translation([0.3, -0.2, 0.1]) @ _se3.rot_z(0.7) @ _se3.rot_x(-0.4)

DESIGNS = {
    "single": lambda: Design().place("robmat"),
    "chain_tool": lambda: Design().place("robmat").attach("robmat", 1, ("m1", 4)).attach("tool", 1, ("m2", 4)),
    # m2 is entered through its end link (port 4): walked end -> base with negated reversed screws.
    "reversed": lambda: Design().place("robmat").attach("robmat", 4, ("m1", 4)),
    "reversed_then_forward": lambda: Design()
    .place("robmat", T_world_root=ROOT)
    .attach("robmat", 5, ("m1", 4), twist=1)
    .attach("robmat", 1, ("m2", 2), twist=3)
    .attach("tool", 1, ("m3", 6)),
    "branched_platform": lambda: Design()
    .place("platform")
    .attach("robmat", 1, ("m1", 2))
    .attach("robmat", 1, ("m1", 4), twist=2)
    .attach("tool", 1, ("m2", 4)),
    "seed": lambda: Design().place("robmat_seed").attach("robmat_seed", 1, ("m1", 4)),
}


@pytest.mark.parametrize("name", sorted(DESIGNS))
def test_space_and_body_jacobian_match_finite_differences(name):
    d = DESIGNS[name]()
    model = model_of(d)
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = random_q(model, rng)
        for link in range(model.n_links):
            Js = space_jacobian(model, q, link)
            assert Js.shape == (6, model.n_axes)
            np.testing.assert_allclose(Js, fd_space(model, q, link), atol=1e-7)
            np.testing.assert_allclose(body_jacobian(model, q, link), fd_body(model, q, link), atol=1e-7)


def test_reversed_module_columns_are_nonzero_and_match():
    """m2 attached by its end port: the m2 base link depends on m2's axes (in reverse)."""
    d = DESIGNS["reversed"]()
    model = model_of(d)
    base2 = model.index[LinkRef("m2", 0)]
    q = random_q(model, np.random.default_rng(3))
    Js = space_jacobian(model, q, base2)
    m2_axes = list(range(d.layout.axis_slices["m2"].start, d.layout.axis_slices["m2"].stop))
    assert np.all(np.linalg.norm(Js[:, m2_axes], axis=0) > 0.5)
    np.testing.assert_allclose(Js, fd_space(model, q, base2), atol=1e-7)


def test_axes_off_the_path_have_zero_columns():
    d = DESIGNS["branched_platform"]()
    model = model_of(d)
    q = random_q(model, np.random.default_rng(1))
    tool = model.index[LinkRef("m4", 0)]
    on = path_axes(model, tool)
    s2 = d.layout.axis_slices["m2"]
    s3 = d.layout.axis_slices["m3"]
    assert list(on) == list(range(s2.start, s2.stop))
    Js = space_jacobian(model, q, tool)
    assert np.all(Js[:, s3.start:s3.stop] == 0.0)
    assert np.all(space_jacobian(model, q, model.index[LinkRef("m1", 0)]) == 0.0)


def test_point_jacobian_is_velocity_of_the_point_not_rows_3_to_6():
    d = DESIGNS["chain_tool"]()
    model = model_of(d)
    q = random_q(model, np.random.default_rng(5))
    tool = model.index[LinkRef("m3", 0)]
    for point in (np.zeros(3), np.array([0.01, -0.02, 0.05])):
        Jp = point_jacobian(model, q, tool, point)
        np.testing.assert_allclose(Jp, fd_point(model, q, tool, point), atol=1e-7)
    # The space Jacobian's v rows are the velocity of the body point at the world origin.
    Js = space_jacobian(model, q, tool)
    assert not np.allclose(Js[3:], point_jacobian(model, q, tool), atol=1e-3)
    np.testing.assert_allclose(Js[3:], fd_point(model, q, tool, _se3.inv(model.fk(q)[tool])[:3, 3]), atol=1e-7)
    G = geometric_jacobian(model, q, tool)
    np.testing.assert_allclose(G[:3], Js[:3])
    np.testing.assert_allclose(G[3:], point_jacobian(model, q, tool))


def test_batched_jacobian_equals_one_at_a_time():
    d = DESIGNS["reversed_then_forward"]()
    model = model_of(d)
    rng = np.random.default_rng(11)
    Q = rng.uniform(model.limits[:, 0], model.limits[:, 1], size=(4, 3, model.n_axes))
    link = model.n_links - 1
    Jbatch = space_jacobian(model, Q, link)
    Bbatch = body_jacobian(model, Q, link)
    Pbatch = point_jacobian(model, Q, link)
    assert Jbatch.shape == (4, 3, 6, model.n_axes)
    for i in range(4):
        for j in range(3):
            np.testing.assert_allclose(Jbatch[i, j], space_jacobian(model, Q[i, j], link), atol=1e-12)
            np.testing.assert_allclose(Bbatch[i, j], body_jacobian(model, Q[i, j], link), atol=1e-12)
            np.testing.assert_allclose(Pbatch[i, j], point_jacobian(model, Q[i, j], link), atol=1e-12)


def test_shapes_are_checked():
    model = model_of(DESIGNS["single"]())
    with pytest.raises(AssertionError):
        space_jacobian(model, np.zeros(4), 1)
    with pytest.raises(AssertionError):
        space_jacobian(model, np.zeros(3), 5)


# ------------------------------------------------------------ textbook goldens
MR_SLIST = [[0, 0, 1, 0, 0.2, 0.2], [1, 0, 0, 2, 0, 3], [0, 1, 0, 0, 2, 1], [1, 0, 0, 0.2, 0.3, 0.4]]
MR_THETA = np.array([0.2, 1.1, 0.1, 1.2])
# Modern Robotics (Lynch & Park) library, JacobianSpace / JacobianBody docstring examples.
MR_JS = np.array(
    [
        [0, 0.98006658, -0.09011564, 0.95749426],
        [0, 0.19866933, 0.4445544, 0.28487557],
        [1, 0, 0.89120736, -0.04528405],
        [0, 1.95218638, -2.21635216, -0.51161537],
        [0.2, 0.43654132, -2.43712573, 2.77535713],
        [0.2, 2.96026613, 3.23573065, 2.22512443],
    ]
)
MR_JB = np.array(
    [
        [-0.04528405, 0.99500417, 0, 1],
        [0.74359313, 0.09304865, 0.36235775, 0],
        [-0.66709716, 0.03617541, -0.93203909, 0],
        [2.32586047, 1.66809, 0.56410831, 0.2],
        [-1.44321167, 2.94561275, 1.43306521, 0.3],
        [-2.06639565, 1.82881722, -1.58868628, 0.4],
    ]
)


def _serial_type(name, screws, home_last=None):
    """A module type: a serial chain of revolute joints, link frames at the
    world frame at home (home = I), so each joint's screw, given in its
    parent frame at home, is its space screw."""
    n = len(screws)
    eye = np.eye(4).tolist()
    joints = []
    for i, S in enumerate(screws):
        home = eye if (i < n - 1 or home_last is None) else np.asarray(home_last).tolist()
        joints.append(
            {"name": f"j{i + 1}", "type": "r", "parent": f"l{i}", "child": f"l{i + 1}",
             "axes": [{"w": S[:3], "v": S[3:], "limits": [-10, 10]}], "home": home}
        )
    return parse_module_type(
        {
            "name": name,
            "links": [{"name": f"l{i}", "type": "R"} for i in range(n + 1)],
            "joints": joints,
            "ports": [{"number": 1, "link": "l0", "T_link_port": eye}],
        }
    )


def _design_of(t):
    return Design(catalog=builtin_catalog().with_types([t])).place(t.name)


def test_modern_robotics_jacobian_golden():
    d = _design_of(_serial_type("mr_rrrr", MR_SLIST))
    model = model_of(d)
    end = model.index[LinkRef("m1", 4)]
    np.testing.assert_allclose(space_jacobian(model, MR_THETA, end), MR_JS, atol=1e-7)
    # With M = I the body screws equal the space screws, so MR's JacobianBody(Slist) applies.
    np.testing.assert_allclose(body_jacobian(model, MR_THETA, end), MR_JB, atol=1e-7)
    # The space Jacobian does not depend on the home pose M of the last link.
    M = _se3.translation([0.5, -0.1, 0.3]) @ _se3.rot_y(0.4)
    model2 = model_of(_design_of(_serial_type("mr_rrrr_m", MR_SLIST, M)))
    np.testing.assert_allclose(space_jacobian(model2, MR_THETA, end), MR_JS, atol=1e-7)


def test_planar_3r_golden():
    """Planar 3R (MR ch. 5): axes z through (0,0), (L1,0), (L1+L2,0) at home."""
    L1, L2, L3 = 0.5, 0.3, 0.2
    pts = [(0, 0, 0), (L1, 0, 0), (L1 + L2, 0, 0)]
    screws = [list(_se3.twist_from_point([0, 0, 1], p)) for p in pts]
    d = _design_of(_serial_type("planar3r", screws, _se3.translation([L1 + L2 + L3, 0, 0])))
    model = model_of(d)
    q = np.array([0.3, -0.8, 1.1])
    end = model.index[LinkRef("m1", 3)]
    a1, a12, a123 = q[0], q[0] + q[1], q.sum()
    joints = [np.zeros(2), L1 * np.array([np.cos(a1), np.sin(a1)]),
              L1 * np.array([np.cos(a1), np.sin(a1)]) + L2 * np.array([np.cos(a12), np.sin(a12)])]
    p_end = joints[2] + L3 * np.array([np.cos(a123), np.sin(a123)])
    Js_want = np.array([[0, 0, 1, j[1], -j[0], 0] for j in joints]).T  # v = -w x q_i
    np.testing.assert_allclose(space_jacobian(model, q, end), Js_want, atol=1e-12)
    Jp_want = np.array([[-(p_end[1] - j[1]), p_end[0] - j[0], 0] for j in joints]).T  # z x (p - q_i)
    np.testing.assert_allclose(point_jacobian(model, q, end), Jp_want, atol=1e-12)
    np.testing.assert_allclose(model.fk(q)[end][:2, 3], p_end, atol=1e-12)
    # Planar position Jacobian (rows x, y): Yoshikawa's measure = L1 L2 |sin q2| for 2R; here
    # check the general statement: rank 2 in the plane, product of singular values = sqrt(det(J J^T)).
    m = manipulability(Jp_want[:2])
    assert m["rank"] == 2
    assert m["measure"] == pytest.approx(np.sqrt(np.linalg.det(Jp_want[:2] @ Jp_want[:2].T)))
    lm = link_manipulability(model, q, end)
    assert lm["rotational"]["rank"] == 1 and lm["translational"]["rank"] == 2 and lm["full"]["rank"] == 3


# ------------------------------------------------------------ manipulability
def test_manipulability_on_known_matrices():
    m = manipulability(np.diag([1.0, 2.0, 0.0]))
    assert m["rank"] == 2
    assert m["measure"] == pytest.approx(2.0)
    assert m["condition"] == pytest.approx(2.0)
    assert m["min_singular"] == pytest.approx(1.0)
    assert m["yoshikawa"] == 0.0
    full = manipulability(np.array([[3.0, 0, 0, 0], [0, 0.5, 0, 0]]))
    assert full["rank"] == 2 and full["yoshikawa"] == pytest.approx(1.5) and full["measure"] == pytest.approx(1.5)
    zero = manipulability(np.zeros((6, 3)))
    assert zero["rank"] == 0 and zero["measure"] == 0.0 and zero["condition"] is None


def test_manipulability_of_robmat_links():
    import json

    # One RobMAT module: a spherical wrist, so the end link can turn in 3
    # directions and its origin moves on a sphere (translational rank 2).
    model = model_of(DESIGNS["single"]())
    q = np.array([0.3, 0.4, -0.5])
    lm = link_manipulability(model, q, 1)
    assert lm["rotational"]["rank"] == 3
    assert lm["translational"]["rank"] == 2
    assert lm["full"]["rank"] == 3
    json.dumps(lm)
    # Two spherical wrists in series: the middle link can spin about the line
    # through both wrist centres without moving the end, so the rank is 5.
    model2 = model_of(DESIGNS["chain_tool"]())
    q2 = random_q(model2, np.random.default_rng(2))
    assert link_manipulability(model2, q2, model2.n_links - 1)["full"]["rank"] == 5


# ------------------------------------------------------------ properties
@st.composite
def small_trees(draw):
    """Random small trees of robmat / platform / tool with random ports and twists."""
    d = Design().place(draw(st.sampled_from(["robmat", "platform"])))
    for _ in range(draw(st.integers(1, 3))):
        hosts = [m.id for m in d.modules if d.free_ports(m.id) and d.module(m.id).type != "tool"]
        if not hosts:
            break
        host = draw(st.sampled_from(hosts))
        port = draw(st.sampled_from(d.free_ports(host)))
        t = draw(st.sampled_from(["robmat", "robmat", "tool"]))
        d = d.attach(t, draw(st.sampled_from(d.catalog[t].port_numbers)), (host, port), twist=draw(st.integers(0, 3)))
    return d


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(d=small_trees(), seed=st.integers(0, 2**31 - 1))
def test_property_jacobians_match_finite_differences(d, seed):
    model = model_of(d)
    rng = np.random.default_rng(seed)
    q = random_q(model, rng)
    link = int(rng.integers(model.n_links))
    Js = space_jacobian(model, q, link)
    np.testing.assert_allclose(Js, fd_space(model, q, link), atol=1e-6)
    T = model.fk(q)[link]
    np.testing.assert_allclose(body_jacobian(model, q, link), _se3.adjoint(_se3.inv(T)) @ Js, atol=1e-12)
    # Columns off the path are exactly zero; on the path each is a unit screw (|w| = 1).
    on = set(path_axes(model, link).tolist())
    for a in range(model.n_axes):
        if a in on:
            assert np.linalg.norm(Js[:3, a]) == pytest.approx(1.0)
        else:
            assert np.all(Js[:, a] == 0.0)
