"""Inverse kinematics of one link by damped least squares (Levenberg-Marquardt).

Task error, in the world frame (so it is independent of where the link frame
sits on the link):

    e = (e_w, e_p),  e_w = log(R_target R^T)  (rotation vector, rad)
                     e_p = p_target - p       (metres)

whose derivative is the geometric Jacobian G = (J_w, J_p) of the link
(:func:`~designer.kinematics._jacobian.geometric_jacobian`): angular velocity and
velocity of the link origin. Each iteration solves

    (A^T A + lambda I) dq = A^T b

over the *moving* axes only, where A stacks G (rows 0:3 dropped in
position-only mode) and the closure rows below, b stacks e and the negated
closure residual. lambda adapts (Levenberg-Marquardt): a step that lowers
|b|^2 is taken and lambda shrinks, otherwise lambda grows and the step is
retried. Steps are clipped to the joint limits; an axis sitting at a limit
whose step would push it further out is frozen for that step (a one-pass
active set), so clipping cannot stall the others.

Moving axes: those on the root-to-link tree path, plus, for every loop
through joints (a non-rigid chord) that shares an axis with them, all axes
of that loop (repeated until nothing is added). Axes elsewhere keep q0.

Loops: a chord from link A to link B with docking transform T_A_B must keep
``E = (T_world_A T_A_B)^-1 T_world_B = I``. Its residual is
``c = (log R_E, p_E)`` (``model.closure_residual``), and with the space
Jacobians J_A, J_B the twist of E in the frame T_world_A T_A_B is
``Ad((T_world_A T_A_B)^-1) (J_B - J_A) qdot``, so near closure
``dc ~ (w_E, v_E + w_E x p_E)``. Those rows are appended (weighted by
``closure_weight``); a result whose closure residual exceeds
``10 * tol.closure`` (the limit the design's own closure solver accepts) is
reported with success False.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import _se3, tol
from ..kinematics import geometric_jacobian, path_axes, space_jacobian
from ..kinematics._jacobian import _check_link, _check_q

__all__ = ["IKResult", "moving_axes", "solve_ik"]


@dataclass(frozen=True)
class IKResult:
    """Outcome of :func:`solve_ik`.

    ``rotation_error_rad`` is the angle between the reached and the target
    orientation (also in position-only mode, when a 4x4 target was given;
    NaN when the target was a bare point). ``closure_residual`` is the norm
    of the loop-closure residual of the loops the solver moved (0 without
    loops through joints).
    """

    q: np.ndarray
    success: bool
    position_error_m: float
    rotation_error_rad: float
    iterations: int
    message: str
    closure_residual: float = 0.0


def moving_axes(model, link: int) -> tuple[np.ndarray, list]:
    """(axes the IK may move, non-rigid chords they touch); see the module doc."""
    free = set(path_axes(model, link).tolist())
    loops = [c for c in model.chords if not c.rigid]
    taken = [False] * len(loops)
    changed = True
    while changed:
        changed = False
        for i, c in enumerate(loops):
            if not taken[i] and free & set(c.axes):
                taken[i] = True
                free |= set(c.axes)
                changed = True
    return np.array(sorted(free), dtype=int), [c for c, t in zip(loops, taken) if t]


def _moving_axes(model, link: int):
    """moving_axes, kept on the model (it is immutable)."""
    cache = model.__dict__.setdefault("_ik_moving", {})
    got = cache.get(link)
    if got is None:
        got = cache[link] = moving_axes(model, link)
    return got


def _left_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    """J_l(phi)^-1 of SO(3): d(log R)/dt = J_l^-1 w for Rdot = [w] R.

    J_l^-1 = I - [phi]/2 + (1/t^2 - (1 + cos t) / (2 t sin t)) [phi]^2, t = |phi|."""
    t = float(np.linalg.norm(phi))
    P = _se3.skew(phi)
    if t < 1e-6:
        return np.eye(3) - 0.5 * P + P @ P / 12.0
    if t > np.pi - 1e-6:  # the log jumps at a half turn; use the first-order rows there
        return np.eye(3)
    return np.eye(3) - 0.5 * P + (1.0 / t**2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t))) * P @ P


def _closure_rows(model, q, poses, chords) -> tuple[np.ndarray, np.ndarray]:
    """Closure residual (6k,) and its Jacobian (6k, n_axes) for ``chords``."""
    if not chords:
        return np.zeros(0), np.zeros((0, model.n_axes))
    res, rows = [], []
    for c in chords:
        T_w = poses[c.link_a] @ c.T_A_B
        E = _se3.inv(T_w) @ poses[c.link_b]
        phi = _se3.log_rotation(E[:3, :3])
        res.append(np.concatenate([phi, E[:3, 3]]))
        Jd = space_jacobian(model, q, c.link_b, poses) - space_jacobian(model, q, c.link_a, poses)
        JE = _se3.adjoint(_se3.inv(T_w)) @ Jd
        JE[3:] = JE[3:] - _se3.skew(E[:3, 3]) @ JE[:3]
        JE[:3] = _left_jacobian_inverse(phi) @ JE[:3]
        rows.append(JE)
    return np.concatenate(res), np.concatenate(rows)


def _wrapping_axes(model) -> np.ndarray:
    """(n_axes,) bool: revolute axes whose limits span a full turn or more.

    Such an axis can reach every angle, so a step past one end continues from
    the other (the value is wrapped into its limits) instead of being clipped;
    clipping would leave the solver stuck at -pi for a target at +pi - eps."""
    wrap = np.zeros(model.n_axes, dtype=bool)
    span = model.limits[:, 1] - model.limits[:, 0]
    for j in range(model.n_links):
        for k, a in enumerate(model.qidx[j]):
            if a >= 0 and np.linalg.norm(model.screws[j, k, :3]) > 0.5:
                wrap[a] = span[a] >= 2 * np.pi - 1e-9
    return wrap


def _limit(q, lo, hi, wrap):
    """Joint values within limits: wrapped on full-turn revolute axes, clipped elsewhere."""
    out = np.clip(q, lo, hi)
    w = wrap & ((q < lo) | (q > hi))
    out[w] = lo[w] + np.mod(q[w] - lo[w], 2 * np.pi)
    return out


def _errors(T, target_R, target_p):
    e_p = target_p - T[:3, 3]
    e_w = _se3.log_rotation(target_R @ T[:3, :3].T) if target_R is not None else np.zeros(3)
    return e_w, e_p


_KERNEL = None


def _kernel():
    """designer.motion._ik_kernel, imported (numba) on the first solve."""
    global _KERNEL
    if _KERNEL is None:
        from . import _ik_kernel

        _KERNEL = _ik_kernel
    return _KERNEL


def _prepared(model, link: int):
    """What the compiled solve needs of ``model`` for ``link``, kept on the model (it is immutable):
    (root-to-link path, limits low, high, wrapping axes)."""
    cache = model.__dict__.setdefault("_ik_prepared", {})
    got = cache.get(link)
    if got is None:
        from ..kinematics import tree_path

        got = cache[link] = (np.array(tree_path(model, link), dtype=np.int64),
                             np.ascontiguousarray(model.limits[:, 0], dtype=float),
                             np.ascontiguousarray(model.limits[:, 1], dtype=float),
                             np.ascontiguousarray(_wrapping_axes(model)))
    return got


def _solve_once(model, q0, link, target_R, target_p, free, chords, *, position_only, max_iter,
                tol_pos, tol_rot, damping, closure_weight):
    """One LM solve from q0: the compiled kernel (``_ik_kernel.lm_tree``, the same steps) when no loop through
    joints is moved, else the numpy loop below."""
    if chords:
        return _solve_once_numpy(model, q0, link, target_R, target_p, free, chords, position_only=position_only,
                                 max_iter=max_iter, tol_pos=tol_pos, tol_rot=tol_rot, damping=damping,
                                 closure_weight=closure_weight)
    path, lo, hi, wrap = _prepared(model, link)
    has_R = target_R is not None
    R_t = np.ascontiguousarray(target_R, dtype=float) if has_R else np.eye(3)
    q = np.empty(model.n_axes)
    err = np.empty(6)
    it, stalled, ok = _kernel().lm_tree(*model._program, path, int(link), np.array(q0, dtype=float),
                                        np.ascontiguousarray(free, dtype=np.int64), lo, hi, wrap, has_R,
                                        bool(has_R and not position_only), R_t,
                                        np.ascontiguousarray(target_p, dtype=float), int(max_iter), float(tol_pos),
                                        float(tol_rot), float(damping), q, err)
    return q, err[:3], err[3:], np.zeros(0), int(it), bool(stalled), bool(ok)


class TreeSolver:
    """Many solves for one link of one model, with what they share prepared once: the lean entry the task
    search uses (``solve_ik`` checks its arguments on every call). Only for a link that no loop through
    joints touches (``usable``); ``solve`` is then ``solve_ik(model, q0, link, target, restarts=0)``'s
    joint values: the same compiled solve, without the checks and the message."""

    def __init__(self, model, link: int):
        free, chords = _moving_axes(model, link)
        self.usable = not chords
        self.model, self.link = model, int(link)
        self._program = model._program
        self._free = np.ascontiguousarray(free, dtype=np.int64)
        self._path, self._lo, self._hi, self._wrap = _prepared(model, link)
        self._q = np.empty(model.n_axes)
        self._err = np.empty(6)
        self._eye = np.eye(3)

    def solve(self, q0, target_R, target_p, *, position_only: bool, max_iter: int, tol_pos: float, tol_rot: float,
              damping: float = 1e-3) -> np.ndarray:
        has_R = target_R is not None
        _kernel().lm_tree(*self._program, self._path, self.link, np.array(q0, dtype=float), self._free, self._lo,
                          self._hi, self._wrap, has_R, has_R and not position_only,
                          target_R if has_R else self._eye, target_p, int(max_iter), float(tol_pos), float(tol_rot),
                          float(damping), self._q, self._err)
        return self._q.copy()


def _solve_once_numpy(model, q0, link, target_R, target_p, free, chords, *, position_only, max_iter,
                      tol_pos, tol_rot, damping, closure_weight):
    lo, hi = model.limits[:, 0], model.limits[:, 1]
    wrap = _wrapping_axes(model)
    q = _limit(np.array(q0, dtype=float), lo, hi, wrap)
    rot_rows = not position_only and target_R is not None

    def evaluate(qq):
        poses = model.fk(qq)
        e_w, e_p = _errors(poses[link], target_R, target_p)
        c, Jc = _closure_rows(model, qq, poses, chords)
        b = np.concatenate([e_w, e_p] if rot_rows else [e_p])
        b = np.concatenate([b, -closure_weight * c])
        return poses, e_w, e_p, c, Jc, b

    def done(e_w, e_p, c):
        ok = np.linalg.norm(e_p) <= tol_pos
        if rot_rows:
            ok = ok and np.linalg.norm(e_w) <= tol_rot
        return ok and (c.size == 0 or np.linalg.norm(c) <= 10 * tol.closure)

    poses, e_w, e_p, c, Jc, b = evaluate(q)
    cost = float(b @ b)
    lam = float(damping)
    it = 0
    stalled = False
    while it < max_iter and not done(e_w, e_p, c) and free.size:
        G = geometric_jacobian(model, q, link, poses)
        if rot_rows:
            # e_w = log(R_t R^T) changes by -J_l^-1(-e_w) w for an angular velocity w.
            G = G.copy()
            G[:3] = _left_jacobian_inverse(-e_w) @ G[:3]
        A = G if rot_rows else G[3:]
        A = np.concatenate([A, closure_weight * Jc])[:, free]
        g = A.T @ b
        H = A.T @ A
        improved = False
        for _ in range(15):
            step = np.linalg.solve(H + lam * np.eye(free.size), g)
            # Freeze axes at a limit that the step would push further out, then re-solve.
            at_lo = (q[free] <= lo[free] + 1e-12) & (step < 0) & ~wrap[free]
            at_hi = (q[free] >= hi[free] - 1e-12) & (step > 0) & ~wrap[free]
            blocked = at_lo | at_hi
            if blocked.any() and not blocked.all():
                keep = ~blocked
                step = np.zeros(free.size)
                step[keep] = np.linalg.solve(H[np.ix_(keep, keep)] + lam * np.eye(int(keep.sum())), g[keep])
            qn = q.copy()
            qn[free] = q[free] + step
            qn = _limit(qn, lo, hi, wrap)
            new = evaluate(qn)
            cn = float(new[-1] @ new[-1])
            if cn < cost:
                q, (poses, e_w, e_p, c, Jc, b), cost = qn, new, cn
                lam = max(lam / 3.0, 1e-12)
                improved = True
                break
            lam *= 5.0
        it += 1
        if not improved:
            stalled = True
            break
    return q, e_w, e_p, c, it, stalled, done(e_w, e_p, c)


def solve_ik(
    model,
    q0: np.ndarray,
    link: int,
    target: np.ndarray,
    *,
    position_only: bool = False,
    max_iter: int = 200,
    tol_pos: float = 1e-5,
    tol_rot: float = 1e-4,
    damping: float = 1e-3,
    closure_weight: float = 1.0,
    restarts: int = 0,
    rng: np.random.Generator | int | None = None,
    collision_free: bool = False,
    collision_model=None,
) -> IKResult:
    """Joint values that put link ``link`` (index into ``model.links``) at ``target``.

    Args:
        model: a compiled :class:`KinematicModel`.
        q0: (n_axes,) start; axes the solver does not move keep these values.
        target: T_world_link (4, 4), or, with ``position_only``, also a bare
            world point (3,) for the link origin.
        position_only: match only the link origin's position.
        max_iter: LM iterations per attempt.
        tol_pos, tol_rot: success thresholds (m, rad) on |e_p| and |e_w|.
        damping: initial LM damping lambda (adapted).
        closure_weight: weight of loop-closure rows against the task rows.
        restarts: extra attempts from random joint values within limits (on
            the moving axes) when an attempt fails; the best is returned.
        rng: generator or seed for the restarts.
        collision_free: never return a pose at which links interpenetrate: a
            converged attempt that collides counts as failed and the solver
            tries other random starts (at least 8 attempts in all); if every
            one collides, the result has success False and says so. Needs the
            design's collision model: pass the ``Design`` itself as ``model``
            or give ``collision_model=collision_model_of(design)``.

    Returns an :class:`IKResult`; ``success`` is False, with the residual in
    the message, when the target is out of reach, the solver stalls in a
    local minimum, or a loop would not stay closed.
    """
    from ..model import Design, model_of
    from ..physics import collision_model_of

    if isinstance(model, Design):
        design = model
        model = model_of(design)
        if collision_free and collision_model is None:
            collision_model = collision_model_of(design)
    if collision_free and collision_model is None:
        raise ValueError("collision_free=True needs the design: pass the Design as model, or collision_model=")
    q0 = _check_q(model, q0)
    assert q0.shape == (model.n_axes,), f"q0 must be one configuration ({model.n_axes},), got {q0.shape}"
    link = _check_link(model, link)
    target = np.asarray(target, dtype=float)
    if target.shape == (3,):
        assert position_only, "a 3-vector target needs position_only=True"
        target_R, target_p = None, target
    else:
        assert target.shape == (4, 4), f"target must be a 4x4 pose (or a 3-vector with position_only), got {target.shape}"
        assert _se3.is_rigid(target), "target is not a rigid transform"
        target_R, target_p = target[:3, :3], target[:3, 3]
    assert max_iter >= 0 and tol_pos > 0 and tol_rot > 0 and damping > 0 and restarts >= 0 and closure_weight >= 0

    free, chords = _moving_axes(model, link)
    gen = rng if isinstance(rng, np.random.Generator) else None  # made at the first restart
    lo, hi = model.limits[:, 0], model.limits[:, 1]

    best = None
    total_it = 0
    collided = 0
    start = np.array(q0, dtype=float)
    attempts = max(restarts + 1, 8) if collision_free else restarts + 1
    for attempt in range(attempts):
        if attempt:
            start = np.array(q0, dtype=float)
            if gen is None:
                gen = np.random.default_rng(rng)
            start[free] = gen.uniform(lo[free], hi[free])
        q, e_w, e_p, c, it, stalled, ok = _solve_once(
            model, start, link, target_R, target_p, free, chords,
            position_only=position_only, max_iter=max_iter, tol_pos=tol_pos, tol_rot=tol_rot,
            damping=damping, closure_weight=closure_weight,
        )
        total_it += it
        if collision_free and collision_model.any_contact(model.fk(q)):
            collided += 1
            # A colliding pose is never returned: this attempt counts as the start, unmoved.
            q = np.array(q0, dtype=float)
            poses0 = model.fk(q)
            e_w, e_p = _errors(poses0[link], target_R, target_p)
            c = _closure_rows(model, q, poses0, chords)[0]
            ok = False
        score = float(e_p @ e_p + (0.0 if position_only else e_w @ e_w) + c @ c)
        if best is None or (ok, -score) > (best[0], -best[1]):
            best = (ok, score, q, e_w, e_p, c, stalled)
        if ok:
            break
    ok, _, q, e_w, e_p, c, stalled = best
    pos_err = float(np.linalg.norm(e_p))
    rot_err = float(np.linalg.norm(e_w)) if target_R is not None else float("nan")
    clo = float(np.linalg.norm(c)) if c.size else 0.0
    desc = f"position error {pos_err * 1000:.4g} mm"
    if target_R is not None:
        desc += f", rotation error {np.degrees(rot_err):.4g} deg"
    if chords:
        desc += f", loop closure residual {clo:.3g}"
    if ok:
        msg = f"converged in {total_it} iterations: {desc}"
    elif free.size == 0:
        msg = f"failed: no joint axis moves this link; {desc}"
    elif chords and clo > 10 * tol.closure:
        msg = f"failed: the loop(s) would not stay closed; {desc}"
    elif collision_free and collided:
        msg = (f"failed: {collided} of {attempts} attempts reached poses where links interpenetrate; "
               f"best collision-free {desc}")
    else:
        why = "stalled (out of reach or a local minimum)" if stalled else f"no convergence in {max_iter} iterations"
        if attempts > 1:
            why += f" after {attempts} attempts"
        msg = f"failed: {why}; best {desc}"
    return IKResult(
        q=q, success=bool(ok), position_error_m=pos_err, rotation_error_rad=rot_err,
        iterations=total_it, message=msg, closure_residual=clo,
    )
