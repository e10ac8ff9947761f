"""The compiled FK / Jacobian kernels (designer.kinematics._kernels) against an
independent reference: the product of scipy's matrix exponentials of the
twist matrices along the tree. Also prismatic and pitched screw axes,
batch shapes, dtypes, empty designs, the kernels' sin/cos, and where numba
caches. (Timings are in bench/bench_fk.py, not here.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from designer.core import (
    Design,
    EditError,
    LinkRef,
    _se3,
    builtin_catalog,
    model_of,
    parse_module_type,
)
from designer.kinematics import (
    ShapeError,
    body_jacobian,
    point_jacobian,
    space_jacobian,
)

from .strategies import tree_designs
from .test_jacobian import fd_body, fd_point, fd_space


# ------------------------------------------------------------ the reference
def twist_matrix(S) -> np.ndarray:
    M = np.zeros((4, 4))
    M[:3, :3] = _se3.skew(S[:3])
    M[:3, 3] = S[3:]
    return M


def reference_fk(model, q) -> np.ndarray:
    """T_world_link = T_world_parent @ pre @ expm([S_1] q_a) @ ... @ post, link by link."""
    q = np.asarray(q, dtype=float)
    out = np.zeros((model.n_links, 4, 4))
    for i in range(model.n_links):
        T = model.pre[i].copy()
        for S, a in zip(model.screws[i], model.qidx[i]):
            if a >= 0:
                T = T @ expm(twist_matrix(S) * q[a])
        T = T @ model.post[i]
        p = int(model.parent[i])
        out[i] = T if p < 0 else out[p] @ T
    return out


def random_q(model, rng, size=None, spread=1.0):
    lo, hi = model.limits[:, 0], model.limits[:, 1]
    mid, half = (lo + hi) / 2, (hi - lo) / 2 * spread
    return rng.uniform(mid - half, mid + half, size=None if size is None else (*size, model.n_axes))


# ------------------------------------------------------------ custom module types
EYE = np.eye(4).tolist()
PORT_DOWN = [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]  # faces -z at the link origin


def _port_up(z):
    return [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, z], [0, 0, 0, 1]]


def _side_port(y):
    return [[1, 0, 0, 0], [0, 0, -1, y], [0, 1, 0, 0.02], [0, 0, 0, 1]]  # Rx(90 deg): faces -y


# A slide (prismatic along a slanted direction) carrying a lead screw (a
# revolute axis with pitch 0.05 m/rad, off the origin); then a plain hinge.
H = 0.05
SCREW_Q = np.array([0.01, -0.02, 0.0])
SCREW_W = np.array([0.0, 0.6, 0.8])
SCREW_V = -np.cross(SCREW_W, SCREW_Q) + H * SCREW_W
SLIDE_V = np.array([1.0, 2.0, 2.0]) / 3.0
SLIDE_SCREW = {
    "name": "slide_screw",
    "links": [{"name": "base", "type": "P"}, {"name": "carriage", "type": "P"}, {"name": "nut", "type": "R"}],
    "joints": [
        {"name": "slide", "type": "p", "parent": "base", "child": "carriage",
         "axes": [{"w": [0, 0, 0], "v": SLIDE_V.tolist(), "limits": [-0.1, 0.3]}],
         "home": _port_up(0.04)},
        {"name": "screw", "type": "r", "parent": "carriage", "child": "nut",
         "axes": [{"w": SCREW_W.tolist(), "v": SCREW_V.tolist(), "limits": [-3, 3]}],
         "home": (_se3.translation([0.0, 0.01, 0.03]) @ _se3.rot_x(0.3)).tolist()},
    ],
    "ports": [
        {"number": 1, "link": "base", "T_link_port": PORT_DOWN},
        {"number": 2, "link": "nut", "T_link_port": _port_up(0.05)},
        {"number": 3, "link": "carriage", "T_link_port": _side_port(0.03)},
    ],
}
HINGE = {
    "name": "hinge2",
    "links": [{"name": "base", "type": "P"}, {"name": "arm", "type": "R"}],
    "joints": [{"name": "j", "type": "r", "parent": "base", "child": "arm",
                "axes": [{"w": [1, 0, 0], "q": [0, 0, 0.02], "limits": [-2, 2]}], "home": _port_up(0.04)}],
    "ports": [{"number": 1, "link": "base", "T_link_port": PORT_DOWN},
              {"number": 2, "link": "arm", "T_link_port": _port_up(0.03)}],
}
CUSTOM = builtin_catalog().with_types([parse_module_type(SLIDE_SCREW), parse_module_type(HINGE)])
CUSTOM_TYPES = ("slide_screw", "slide_screw", "hinge2", "robmat", "tool")


def custom_design() -> Design:
    """slide_screw -> robmat (entered through its end port) -> slide_screw
    entered through its nut (negated, reversed screws) -> hinge -> tool."""
    ROOT = _se3.translation([0.2, -0.1, 0.3]) @ _se3.rot_y(0.5)
    return (Design(catalog=CUSTOM).place("slide_screw", T_world_root=ROOT)
            .attach("robmat", 4, ("m1", 2), twist=1)
            .attach("slide_screw", 2, ("m2", 1), twist=3)
            .attach("hinge2", 1, ("m3", 3), twist=2)
            .attach("tool", 1, ("m4", 2)))


@st.composite
def custom_trees(draw, max_modules: int = 6):
    """Random trees of the custom types (and robmat, tool), random ports and twists."""
    d = Design(catalog=CUSTOM).place(draw(st.sampled_from(["slide_screw", "hinge2", "robmat"])))
    for _ in range(draw(st.integers(0, max_modules - 1))):
        hosts = [m.id for m in d.modules if d.free_ports(m.id)]
        if not hosts:
            break
        host = draw(st.sampled_from(hosts))
        t = draw(st.sampled_from(CUSTOM_TYPES))
        try:
            d = d.attach(t, draw(st.sampled_from(d.catalog[t].port_numbers)),
                         (host, draw(st.sampled_from(d.free_ports(host)))), twist=draw(st.integers(0, 3)))
        except EditError:
            pass
    return d


# ------------------------------------------------------------ FK = reference
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree_designs(max_modules=8, max_molecules=2, root_poses=True), st.integers(0, 2**31 - 1))
def test_fk_equals_expm_product_on_random_trees(d, seed):
    model = model_of(d)
    rng = np.random.default_rng(seed)
    for spread in (1.0, 3.0):  # within the limits and beyond them
        q = random_q(model, rng, spread=spread)
        np.testing.assert_allclose(model.fk(q), reference_fk(model, q), rtol=0, atol=1e-12)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(custom_trees(), st.integers(0, 2**31 - 1))
def test_fk_equals_expm_product_with_prismatic_and_pitched_axes(d, seed):
    model = model_of(d)
    q = random_q(model, np.random.default_rng(seed), spread=2.0)
    np.testing.assert_allclose(model.fk(q), reference_fk(model, q), rtol=0, atol=1e-12)


def test_custom_design_has_prismatic_pitched_and_reversed_axes():
    d = custom_design()
    model = model_of(d)
    prog = model._program
    assert set(prog.kind.tolist()) == {1, 2}
    assert np.any(np.isclose(np.abs(prog.pitch), H))
    # m3 is entered through its nut: its screws are walked negated and reversed.
    m3 = model.index[LinkRef("m3", 0)]
    assert np.allclose(model.pre[m3], _se3.inv(d.catalog["slide_screw"].joints[0].home_matrix))
    q = random_q(model, np.random.default_rng(1))
    np.testing.assert_allclose(model.fk(q), reference_fk(model, q), rtol=0, atol=1e-12)
    # The slide moves the carriage along SLIDE_V (in the base frame) by exactly q.
    base, carriage = model.index[LinkRef("m1", 0)], model.index[LinkRef("m1", 1)]
    a = d.layout.axis_slices["m1"].start
    q0, q1 = q.copy(), q.copy()
    q0[a], q1[a] = 0.0, 0.25
    P0, P1 = model.fk(q0), model.fk(q1)
    shift = _se3.inv(P0[base]) @ (P1[carriage][:, 3] - P0[carriage][:, 3])
    np.testing.assert_allclose(shift[:3], 0.25 * SLIDE_V, atol=1e-12)


# ------------------------------------------------------------ shapes and dtypes
def test_batch_equals_single_and_leading_dimensions():
    model = model_of(custom_design())
    Q = random_q(model, np.random.default_rng(2), size=(2, 3))
    P = model.fk(Q)
    assert P.shape == (2, 3, model.n_links, 4, 4) and P.dtype == np.float64 and P.flags.c_contiguous
    for i in range(2):
        for j in range(3):
            assert np.array_equal(P[i, j], model.fk(Q[i, j]))  # one kernel: the same bits
    assert np.array_equal(model.fk(Q.reshape(6, -1)), P.reshape(6, model.n_links, 4, 4))
    assert model.fk(Q[:0]).shape == (0, 3, model.n_links, 4, 4)
    assert model.fk(Q[0, 0].tolist()).shape == (model.n_links, 4, 4)
    # Views and non-contiguous input give the same.
    Qf = np.asfortranarray(Q.reshape(6, -1))
    assert np.array_equal(model.fk(Qf), P.reshape(6, model.n_links, 4, 4))
    assert np.array_equal(model.fk(Q[:, ::2]), P[:, ::2])


def test_dtypes_float32_int_accepted_complex_refused():
    model = model_of(custom_design())
    q = random_q(model, np.random.default_rng(3))
    q32 = q.astype(np.float32)
    assert np.array_equal(model.fk(q32), model.fk(q32.astype(np.float64)))
    assert model.fk(q32).dtype == np.float64
    assert np.array_equal(model.fk(np.zeros(model.n_axes, dtype=int)), model.fk(np.zeros(model.n_axes)))
    with pytest.raises(ShapeError, match="real"):
        model.fk(q.astype(complex))
    for bad in (np.zeros(model.n_axes + 1), np.zeros((model.n_axes, 2)), 0.0):
        with pytest.raises(ShapeError, match=f"expected {model.n_axes} joint values"):
            model.fk(bad)
        with pytest.raises(ValueError):  # ShapeError is a ValueError, and an AssertionError as before
            model.fk(bad)
    with pytest.raises(ShapeError, match="poses must be fk"):
        space_jacobian(model, q, 1, poses=np.zeros((2, 4, 4)))


def test_one_kernel_signature_for_every_kind_of_input():
    """Read-only, strided, Fortran-ordered, float32 input, batches and the
    Jacobian all run the one compiled signature (no second compile)."""
    from designer.kinematics import _kernels as K

    model = model_of(custom_design())
    Q = random_q(model, np.random.default_rng(7), size=(4,))
    ro = Q.copy()
    ro.flags.writeable = False
    for x in (Q, ro, ro[0], Q[:, ::-1][:, ::-1], np.asfortranarray(Q), Q.astype(np.float32)):
        model.fk(x)
        space_jacobian(model, x, model.n_links - 1)
    P = model.fk(ro)
    P.flags.writeable = False
    space_jacobian(model, ro, 2, poses=P)
    assert len(K.walk.signatures) == 1


def test_empty_design_and_design_without_joint_axes():
    empty = model_of(Design())
    assert empty.fk(np.zeros(0)).shape == (0, 4, 4)
    assert empty.fk(np.zeros((2, 3, 0))).shape == (2, 3, 0, 4, 4)
    d = Design().place("platform", T_world_root=_se3.rot_z(0.3)).attach("tool", 1, ("m1", 2)).attach("tool", 1, ("m1", 6))
    model = model_of(d)
    assert model.n_axes == 0
    np.testing.assert_allclose(model.fk([]), reference_fk(model, []), atol=1e-15)
    assert model.fk(np.zeros((4, 0))).shape == (4, model.n_links, 4, 4)
    assert space_jacobian(model, [], model.n_links - 1).shape == (6, 0)


def test_non_finite_and_large_joint_values():
    model = model_of(Design().place("robmat").attach("robmat", 1, ("m1", 4)))
    q = np.array([np.nan, 0.1, 0.2, 0.3, 0.4, 0.5])
    P = model.fk(q)
    assert np.isnan(P[1]).any() and np.isfinite(P[0]).all()
    q = np.array([1e6, -3e5, 2.0**19, 7.0, -1e3, 0.5])  # beyond the kernels' reduction: libm
    np.testing.assert_allclose(model.fk(q), reference_fk(model, q), atol=1e-9)


def test_kernel_sin_cos():
    from designer.kinematics import _kernels as K

    rng = np.random.default_rng(4)
    k = np.arange(-50, 51)
    x = np.concatenate([
        rng.uniform(-4, 4, 4000), rng.uniform(-1e5, 1e5, 4000),
        k * np.pi / 2, k * np.pi / 2 + 1e-9, k * np.pi / 4, [0.0, -0.0, 1e-300, 5e-324, 2.0**19 - 1],
    ])
    c, s = np.empty_like(x), np.empty_like(x)
    K.sincos(x, c, s)
    np.testing.assert_allclose(c, np.cos(x), rtol=0, atol=3e-16)
    np.testing.assert_allclose(s, np.sin(x), rtol=0, atol=3e-16)
    x = np.array([2.0**19, -1e6, 1e300, np.inf, -np.inf, np.nan])
    c, s = np.empty_like(x), np.empty_like(x)
    K.sincos(x, c, s)
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(c, np.cos(x))
        np.testing.assert_array_equal(s, np.sin(x))


# ------------------------------------------------------------ Jacobian
def test_jacobians_with_prismatic_and_pitched_axes_match_finite_differences():
    model = model_of(custom_design())
    rng = np.random.default_rng(5)
    for _ in range(3):
        q = random_q(model, rng)
        for link in range(model.n_links):
            np.testing.assert_allclose(space_jacobian(model, q, link), fd_space(model, q, link), atol=1e-7)
            np.testing.assert_allclose(body_jacobian(model, q, link), fd_body(model, q, link), atol=1e-7)
            pt = np.array([0.01, 0.02, -0.03])
            np.testing.assert_allclose(point_jacobian(model, q, link, pt), fd_point(model, q, link, pt), atol=1e-7)


def test_jacobian_batched_and_with_given_poses():
    model = model_of(custom_design())
    Q = random_q(model, np.random.default_rng(6), size=(2, 3))
    link = model.n_links - 1
    J = space_jacobian(model, Q, link)
    assert J.shape == (2, 3, 6, model.n_axes)
    assert np.array_equal(J, space_jacobian(model, Q, link, poses=model.fk(Q)))
    for i in range(2):
        for j in range(3):
            assert np.array_equal(J[i, j], space_jacobian(model, Q[i, j], link))
    # Prismatic columns are (0, direction); revolute ones unit w.
    prog = model._program
    w = np.linalg.norm(J[0, 0, :3], axis=0)
    for a, kind in zip(prog.axis, prog.kind):
        assert w[a] == pytest.approx(0.0 if kind == 2 else 1.0)


# ------------------------------------------------------------ lazy import, cache
def test_designer_core_does_not_import_numba():
    code = "import sys, designer.core, designer.cli; assert 'numba' not in sys.modules, 'numba imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_cache_dir_choice():
    from designer.kinematics._kernels import choose_cache_dir

    here = Path("/pkg/designer/core")
    assert choose_cache_dir(here, env={}, writable=lambda p: True) is None  # numba's own: beside the file
    assert choose_cache_dir(here, env={"NUMBA_CACHE_DIR": "/x"}, writable=lambda p: False) is None
    ro = {here / "__pycache__"}
    got = choose_cache_dir(here, env={"XDG_CACHE_HOME": "/home/u/.cache"}, writable=lambda p: p not in ro)
    assert got == "/home/u/.cache/modular-designer/numba"
    got = choose_cache_dir(here, env={"XDG_CACHE_HOME": "/ro"}, writable=lambda p: str(p).startswith("/tmp"))
    assert got is not None and "modular-designer-numba" in got
    assert choose_cache_dir(here, env={}, writable=lambda p: False) == ""


CHILD = """
import json, sys, time
import numpy as np
t0 = time.perf_counter()
from designer.core import Design, model_of
from designer.kinematics import _kernels as K
model = model_of(Design().place("robmat").attach("robmat", 1, ("m1", 4)))
t1 = time.perf_counter()
model.fk(np.zeros(6))
from designer.kinematics import space_jacobian
space_jacobian(model, np.zeros(6), 3)
t2 = time.perf_counter()
print(json.dumps({"hits": sum(K.walk.stats.cache_hits.values()),
                  "first_fk_s": t2 - t1, "cache_dir": K.CACHE_DIR}))
"""


def test_kernels_are_cached_between_processes(tmp_path):
    """A fresh process compiles and stores the kernels; the next one loads them."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}

    def run():
        out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    cold = run()
    assert cold["hits"] == 0 and cold["cache_dir"] is None
    assert list(tmp_path.rglob("*.nbi")), "numba wrote no cache index"
    warm = run()
    assert warm["hits"] == 1  # one kernel, one signature: FK and Jacobian
