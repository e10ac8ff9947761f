"""Jacobians and manipulability of a compiled design (Lynch & Park, ch. 5).

Every link of a :class:`~designer.kinematics._model.KinematicModel` has the
pose

    T_world_link(q) = prod over the tree path root -> link of
                      pre_j @ exp([S_j1] q_a) @ exp([S_j2] q_b) @ exp([S_j3] q_c) @ post_j

so a joint axis on that path contributes the world-frame (space) screw

    J_s[:, axis] = Ad(T_world_before) @ S

where ``T_world_before`` is the pose of the frame *just before* that
exponential (the parent link's world pose, times ``pre``, times the earlier
exponentials of the same joint). This is the chain rule applied to
``d/dq_i T = T_before [S] exp(..) T_after = [Ad(T_before) S] T``. A module
entered through its end link is compiled with ``pre = H^-1`` and the negated
screws in reverse order, so the same walk gives the right columns without a
special case. Axes that are not on the root-to-link path get zero columns.

Twists are (w, v) (conventions.md). The space twist ``V_s = J_s qdot``
satisfies ``Tdot T^-1 = [V_s]``: its ``v`` is the velocity of the (possibly
imaginary) point of the moving body that is passing through the *world
origin*, **not** the velocity of the link origin. Use
:func:`point_jacobian` for that (``p_dot = v_s + w_s x p``), and
:func:`body_jacobian` for the twist in the link's own frame
(``T^-1 Tdot = [V_b]``, ``V_b = Ad(T^-1) V_s``).

The walk itself (world screws of the axes on the path) is the compiled
kernel ``designer.kinematics._kernels.walk``, the same walk as FK, over the
links of the path from their parents' poses; the rest is numpy. Pure: no state, inputs are not modified.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import _se3
from ._model import ShapeError, _kernels, joint_array, kernel_array

__all__ = [
    "body_jacobian",
    "geometric_jacobian",
    "link_manipulability",
    "manipulability",
    "path_axes",
    "tree_path",
    "point_jacobian",
    "space_jacobian",
]


def _check_q(model, q) -> np.ndarray:
    return joint_array(q, model.n_axes)


def _check_link(model, link) -> int:
    link = int(link)
    if not 0 <= link < model.n_links:
        raise ShapeError(f"link index {link} out of range (model has {model.n_links} links)")
    return link


def tree_path(model, link: int) -> list[int]:
    """Link indices from the molecule's root down to ``link`` (inclusive)."""
    link = _check_link(model, link)
    path = []
    i = link
    while i >= 0:
        path.append(i)
        i = int(model.parent[i])
    return path[::-1]


def path_axes(model, link: int) -> np.ndarray:
    """Sorted indices of the joint axes on the root-to-``link`` tree path:
    the only axes that move the link (all other Jacobian columns are zero)."""
    axes = [int(a) for j in tree_path(model, link) for a in model.qidx[j] if a >= 0]
    return np.array(sorted(axes), dtype=int)


def space_jacobian(model, q: np.ndarray, link: int, poses: np.ndarray | None = None) -> np.ndarray:
    """Space Jacobian of ``T_world_link`` at ``q``: (..., 6, n_axes), rows (w, v).

    ``V_s = J_s @ qdot`` with ``[V_s] = Tdot @ T^-1``. Column i is the world
    screw of axis i in the current configuration (zero if axis i does not
    move this link). ``q`` may carry leading batch dimensions; ``poses``
    (the matching ``model.fk(q)``) can be passed to avoid recomputing it.
    """
    q = _check_q(model, q)
    link = _check_link(model, link)
    batch = q.shape[:-1]
    shape = batch + (model.n_links, 4, 4)
    poses = model.fk(q) if poses is None else np.asarray(poses, dtype=np.float64)
    if poses.shape != shape:
        raise ShapeError(f"poses must be fk(q), of shape {shape}, got shape {poses.shape}")
    B = math.prod(batch)
    prog = model._program
    path = model._axis_path(link)
    J = np.zeros((B, 6, model.n_axes))
    if path.size:
        _kernels(model.n_links).walk(kernel_array(q.reshape(B, model.n_axes)), path, False, *prog,
                        kernel_array(poses.reshape((B,) + shape[-3:])), J)
    return J.reshape(batch + (6, model.n_axes))


def body_jacobian(model, q: np.ndarray, link: int, poses: np.ndarray | None = None) -> np.ndarray:
    """Body Jacobian (..., 6, n_axes): ``V_b = J_b qdot``, ``[V_b] = T^-1 Tdot``,
    the link's twist in its own frame; ``J_b = Ad(T_world_link^-1) J_s``."""
    q = _check_q(model, q)
    link = _check_link(model, link)
    if poses is None:
        poses = model.fk(q)
    Js = space_jacobian(model, q, link, poses)
    return _se3.adjoint(_se3.inv(poses[..., link, :, :])) @ Js


def point_jacobian(
    model, q: np.ndarray, link: int, point=None, poses: np.ndarray | None = None
) -> np.ndarray:
    """Position Jacobian (..., 3, n_axes) of a point fixed to ``link``.

    ``point`` is given in the link frame (default: the link origin). Its world
    velocity is ``p_dot = v_s + w_s x p = J_v qdot - [p] J_w qdot`` with p the
    point's world position: rows 3:6 of the space Jacobian alone are the
    velocity of the body point at the world origin, not of this point.
    """
    q = _check_q(model, q)
    link = _check_link(model, link)
    if poses is None:
        poses = model.fk(q)
    Js = space_jacobian(model, q, link, poses)
    T = poses[..., link, :, :]
    pt = np.zeros(3) if point is None else np.asarray(point, dtype=float)
    assert pt.shape == (3,), f"point must be a 3-vector in the link frame, got shape {pt.shape}"
    p = T[..., :3, :3] @ pt + T[..., :3, 3]
    return Js[..., 3:, :] - _se3.skew(p) @ Js[..., :3, :]


def geometric_jacobian(model, q: np.ndarray, link: int, poses: np.ndarray | None = None) -> np.ndarray:
    """(..., 6, n_axes) with rows (w_world, p_dot_origin): world angular
    velocity and world velocity of the link origin (the "hybrid" or
    "geometric" Jacobian of many textbooks). Used by the IK solver because
    its rows match position and orientation errors expressed in the world."""
    q = _check_q(model, q)
    if poses is None:
        poses = model.fk(q)
    Js = space_jacobian(model, q, link, poses)
    p = poses[..., link, :3, 3]
    out = Js.copy()
    out[..., 3:, :] = Js[..., 3:, :] - _se3.skew(p) @ Js[..., :3, :]
    return out


def manipulability(J: np.ndarray, *, tol: float | None = None) -> dict:
    """Manipulability measures of a Jacobian (m, n), meaningful below 6 DOF.

    With singular values sigma_1 >= ... of J, the ones above ``tol`` (default
    ``max(m, n) * eps * sigma_1``, as numpy's matrix_rank) count as non-zero:

    - ``rank``: how many directions the joints can move the frame in;
    - ``measure``: the product of the non-zero singular values, Yoshikawa's
      ``sqrt(det(J J^T))`` generalised to a rank-deficient or short J (for a
      full-row-rank J it is exactly Yoshikawa's value); 0 when rank is 0;
    - ``yoshikawa``: ``sqrt(det(J J^T))`` itself (0 below full row rank);
    - ``condition``: sigma_max / sigma_min over the non-zero ones (None if
      rank is 0);
    - ``min_singular``: the smallest non-zero singular value (0 if rank 0);
    - ``singular_values``: all of them, largest first.

    Mixing rotation (rad) and translation (m) rows makes the full 6-row
    values depend on the length unit; :func:`link_manipulability` gives the
    rotational and translational parts separately.
    """
    J = np.asarray(J, dtype=float)
    assert J.ndim == 2, f"expected an (m, n) Jacobian, got shape {J.shape}"
    m, n = J.shape
    s = np.linalg.svd(J, compute_uv=False) if J.size else np.zeros(0)
    if tol is None:
        tol = max(m, n) * np.finfo(float).eps * (float(s[0]) if s.size else 0.0)
    nz = s[s > tol]
    rank = int(nz.size)
    full_row = rank == m
    return {
        "rank": rank,
        "rows": int(m),
        "cols": int(n),
        "measure": float(np.prod(nz)) if rank else 0.0,
        "yoshikawa": float(np.prod(s[:m])) if full_row and s.size >= m else 0.0,
        "condition": float(nz[0] / nz[-1]) if rank else None,
        "min_singular": float(nz[-1]) if rank else 0.0,
        "singular_values": [float(x) for x in s],
    }


def link_manipulability(model, q: np.ndarray, link: int, *, tol: float | None = None) -> dict:
    """Manipulability of a link's frame at q, over the axes that move it:
    ``{"axes", "full", "rotational", "translational"}`` where ``full`` uses the
    6-row geometric Jacobian (w, p_dot of the link origin), ``rotational`` its
    rows 0:3 and ``translational`` the position Jacobian of the link origin
    (:func:`point_jacobian`). Columns of axes off the path are dropped so
    ``cols`` counts only the axes that matter. JSON-friendly."""
    q = _check_q(model, q)
    assert q.ndim == 1, "link_manipulability takes one configuration"
    axes = path_axes(model, link)
    G = geometric_jacobian(model, q, link)[:, axes]
    return {
        "axes": [model.axis_names[a] for a in axes],
        "full": manipulability(G, tol=tol),
        "rotational": manipulability(G[:3], tol=tol),
        "translational": manipulability(G[3:], tol=tol),
    }
