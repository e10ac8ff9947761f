"""Damped least squares IK: reachable targets, limits, position-only, unreachable, loops."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from designer.core import Design, LinkRef, _se3, model_of, solve_closure, tol
from designer.motion import IKResult, solve_ik
from designer.motion._ik import moving_axes

from .strategies import loop_design


def random_q(model, rng):
    return rng.uniform(model.limits[:, 0], model.limits[:, 1])


def within_limits(model, q):
    return bool(np.all(q >= model.limits[:, 0] - 1e-12) and np.all(q <= model.limits[:, 1] + 1e-12))


def check_reached(model, r: IKResult, link, target, *, position_only=False, tol_pos=1e-5, tol_rot=1e-4):
    assert r.success, r.message
    T = model.fk(r.q)[link]
    d, a = _se3.pose_error(T, target) if target.shape == (4, 4) else (np.linalg.norm(T[:3, 3] - target), 0.0)
    assert d <= tol_pos and r.position_error_m == pytest.approx(d, abs=1e-12)
    if not position_only:
        assert a <= tol_rot * 1.01
    assert within_limits(model, r.q)


def test_single_module_full_pose():
    d = Design().place("robmat")
    model = model_of(d)
    rng = np.random.default_rng(0)
    for _ in range(15):
        target = model.fk(random_q(model, rng))[1]
        r = solve_ik(model, d.q_vector(), 1, target, restarts=2, rng=1)
        check_reached(model, r, 1, target)
        assert r.iterations >= 1 and "converged" in r.message


def test_chain_with_tool_full_pose_and_untouched_axes():
    d = (
        Design().place("platform")
        .attach("robmat", 1, ("m1", 6))
        .attach("robmat", 1, ("m2", 4), twist=1)
        .attach("tool", 1, ("m3", 4))
        .attach("robmat", 1, ("m1", 2))  # a second arm the IK must not move
    )
    model = model_of(d)
    tool = model.index[LinkRef("m4", 0)]
    rng = np.random.default_rng(1)
    q0 = d.q_vector()
    q0[d.layout.axis_slices["m5"]] = [0.1, 0.2, 0.3]
    other = d.layout.axis_slices["m5"]
    for _ in range(8):
        target = model.fk(random_q(model, rng))[tool]
        r = solve_ik(model, q0, tool, target, restarts=8, rng=2)
        check_reached(model, r, tool, target)
        np.testing.assert_array_equal(r.q[other], q0[other])


def test_position_only_point_and_pose_targets():
    d = Design().place("robmat").attach("robmat", 1, ("m1", 4)).attach("tool", 1, ("m2", 4))
    model = model_of(d)
    tool = model.n_links - 1
    rng = np.random.default_rng(2)
    for _ in range(8):
        T = model.fk(random_q(model, rng))[tool]
        r = solve_ik(model, d.q_vector(), tool, T[:3, 3], position_only=True, restarts=4, rng=0)
        check_reached(model, r, tool, T[:3, 3], position_only=True)
        assert np.isnan(r.rotation_error_rad)
        r2 = solve_ik(model, d.q_vector(), tool, T, position_only=True, restarts=4, rng=0)
        check_reached(model, r2, tool, T, position_only=True)
        assert r2.rotation_error_rad >= 0.0  # reported, not required
    with pytest.raises(AssertionError):
        solve_ik(model, d.q_vector(), tool, T[:3, 3])  # a bare point needs position_only


def test_joint_limits_are_respected_on_a_narrow_range():
    """A target outside the q2 range (+-90 deg) is not reached by leaving the range."""
    d = Design().place("robmat")
    model = model_of(d)
    q_out = np.array([0.0, 2.5, 0.0])  # beyond the q2 limit
    target = model.fk(q_out)[1]
    r = solve_ik(model, d.q_vector(), 1, target)
    assert within_limits(model, r.q)
    # The same pose is reachable another way (q1 + pi, pi - q2, q3 + pi), so it may
    # succeed, but never through values outside the limits.
    if r.success:
        assert _se3.poses_agree(model.fk(r.q)[1], target) or _se3.pose_error(model.fk(r.q)[1], target)[0] < 1e-5


def test_unreachable_target_reports_failure_with_residual():
    d = Design().place("robmat").attach("robmat", 1, ("m1", 4))
    model = model_of(d)
    link = model.n_links - 1
    far = _se3.translation([2.0, 0.0, 1.0])
    r = solve_ik(model, d.q_vector(), link, far, max_iter=100)
    assert not r.success
    assert r.position_error_m > 1.5
    assert "failed" in r.message and "mm" in r.message
    assert within_limits(model, r.q)
    rp = solve_ik(model, d.q_vector(), link, far[:3, 3], position_only=True, restarts=2, rng=0)
    assert not rp.success and rp.position_error_m > 1.5


def test_link_without_axes_and_result_is_frozen():
    d = Design().place("robmat")
    model = model_of(d)
    r = solve_ik(model, d.q_vector(), 0, _se3.translation([0.1, 0, 0]))
    assert not r.success and r.iterations == 0 and "no joint axis" in r.message
    r0 = solve_ik(model, d.q_vector(), 0, model.fk(d.q_vector())[0])
    assert r0.success
    with pytest.raises(dataclasses.FrozenInstanceError):
        r0.success = False


# ------------------------------------------------------------ loops

def closed_random_q(model, rng):
    while True:
        q, err = solve_closure(model, random_q(model, rng))
        if err <= tol.closure:
            return q


def test_loop_model_moves_loop_axes_and_stays_closed():
    d = loop_design()
    model = model_of(d)
    assert any(not c.rigid for c in model.chords)
    tool = model.index[LinkRef("m5", 0)]
    free, chords = moving_axes(model, tool)
    s3 = d.layout.axis_slices["m3"]
    assert set(range(s3.start, s3.stop)) <= set(free.tolist())  # off the tree path but on the loop
    assert len(chords) == 1
    rng = np.random.default_rng(4)
    for position_only in (False, True):
        for _ in range(4):
            T = model.fk(closed_random_q(model, rng))[tool]
            r = solve_ik(model, d.q_vector(), tool, T, position_only=position_only, restarts=6, rng=0)
            check_reached(model, r, tool, T, position_only=position_only)
            res = np.linalg.norm(model.closure_residual(model.fk(r.q)))
            assert res <= 10 * tol.closure and r.closure_residual == pytest.approx(res, abs=1e-12)


def test_loop_broken_is_reported():
    """With the closure rows switched off the solver may break the loop: then success is False."""
    d = loop_design()
    model = model_of(d)
    tool = model.index[LinkRef("m5", 0)]
    T = model.fk(d.q_vector())[tool] @ _se3.translation([0.0, 0.05, 0.05])
    r = solve_ik(model, d.q_vector(), tool, T, position_only=True, closure_weight=0.0)
    res = float(np.linalg.norm(model.closure_residual(model.fk(r.q))))
    assert r.closure_residual == pytest.approx(res, abs=1e-12)
    assert res > 10 * tol.closure  # the target is met by tearing the ring open ...
    assert r.position_error_m < 1e-5
    assert not r.success and "loop" in r.message  # ... which is reported as a failure
    # With the closure rows the same target is reached with the ring closed.
    ok = solve_ik(model, d.q_vector(), tool, T, position_only=True)
    check_reached(model, ok, tool, T, position_only=True)
    assert np.linalg.norm(model.closure_residual(model.fk(ok.q))) <= 10 * tol.closure
    # An unreachable target in a loop design fails and keeps reporting the closure.
    far = solve_ik(model, d.q_vector(), tool, _se3.translation([3.0, 0, 0]), max_iter=50)
    assert not far.success and far.position_error_m > 2.0
