"""Small SE(3) toolbox: homogeneous matrices and twists.

Conventions (docs/conventions.md): ``T_a_b`` is the pose of frame b in frame a,
twists are ordered ``(w, v)`` with ``v = -w x q`` (Lynch & Park).
All functions accept leading batch dimensions where noted.
"""

from __future__ import annotations

import numpy as np

from ._tolerance import tol

DOCK = np.diag([1.0, -1.0, -1.0, 1.0])
"""The paper's docking matrix D: a half turn about x."""


def _check(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    assert T.shape[-2:] == (4, 4), f"expected (..., 4, 4), got {T.shape}"
    return T


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[0, 0], T[0, 2], T[2, 0], T[2, 2] = c, s, -s, c
    return T


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[0:2, 0:2] = [[c, -s], [s, c]]
    return T


def rot_z_quarter(k: int) -> np.ndarray:
    """Exact Rz(k * 90 deg) (no rounding noise)."""
    c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][k % 4]
    T = np.eye(4)
    T[0:2, 0:2] = [[c, -s], [s, c]]
    return T


def translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def inv(T: np.ndarray) -> np.ndarray:
    """Inverse of (a batch of) rigid transforms."""
    T = _check(T)
    R = T[..., :3, :3]
    p = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, p)
    out[..., 3, 3] = 1.0
    return out


def skew(w: np.ndarray) -> np.ndarray:
    w = np.asarray(w, dtype=float)
    assert w.shape[-1] == 3
    z = np.zeros(w.shape[:-1])
    return np.stack(
        [
            np.stack([z, -w[..., 2], w[..., 1]], -1),
            np.stack([w[..., 2], z, -w[..., 0]], -1),
            np.stack([-w[..., 1], w[..., 0], z], -1),
        ],
        -2,
    )


def twist_from_point(w, q) -> np.ndarray:
    """Unit-rotation twist (w, v) with v = -w x q for an axis w through q."""
    w = np.asarray(w, dtype=float)
    q = np.asarray(q, dtype=float)
    return np.concatenate([w, -np.cross(w, q)])


def exp_twist(S: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """exp([S] theta) for twists S (..., 6) and angles theta (...).

    A twist with |w| = 1 is a revolute screw (pitch 0 or not), with w = 0 and
    |v| = 1 a pure translation. Shapes broadcast; result (..., 4, 4).
    """
    S = np.asarray(S, dtype=float)
    theta = np.asarray(theta, dtype=float)
    assert S.shape[-1] == 6, f"twist must have 6 entries, got {S.shape}"
    S, theta = np.broadcast_arrays(S, theta[..., None])
    theta = theta[..., 0]
    w = S[..., :3]
    v = S[..., 3:]
    W = skew(w)
    W2 = W @ W
    st = np.sin(theta)[..., None, None]
    ct = (1.0 - np.cos(theta))[..., None, None]
    th = theta[..., None, None]
    eye = np.eye(3)
    R = eye + st * W + ct * W2
    G = eye * th + ct * W + (th - st) * W2
    # Prismatic (w = 0): R = I and G = I theta, which the formulas above give.
    out = np.zeros(S.shape[:-1] + (4, 4))
    out[..., :3, :3] = R
    out[..., :3, 3] = np.einsum("...ij,...j->...i", G, v)
    out[..., 3, 3] = 1.0
    return out


def adjoint(T: np.ndarray) -> np.ndarray:
    """6x6 adjoint of T acting on (w, v) twists."""
    T = _check(T)
    R = T[..., :3, :3]
    p = T[..., :3, 3]
    out = np.zeros(T.shape[:-2] + (6, 6))
    out[..., :3, :3] = R
    out[..., 3:, 3:] = R
    out[..., 3:, :3] = skew(p) @ R
    return out


def log_rotation(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle) of a 3x3 rotation."""
    R = np.asarray(R, dtype=float)
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(c))
    if angle < 1e-9:
        return np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    if np.pi - angle < 1e-6:
        # Near a half turn: axis from the diagonal.
        M = (R + np.eye(3)) / 2.0
        i = int(np.argmax(np.diag(M)))
        axis = M[:, i] / np.sqrt(max(M[i, i], 1e-300))
        return axis / np.linalg.norm(axis) * angle
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return axis / (2.0 * np.sin(angle)) * angle


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(distance in metres, angle in radians) between two poses."""
    T_a = _check(T_a)
    T_b = _check(T_b)
    d = float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]))
    a = float(np.linalg.norm(log_rotation(T_a[:3, :3].T @ T_b[:3, :3])))
    return d, a


def poses_agree(T_a: np.ndarray, T_b: np.ndarray) -> bool:
    d, a = pose_error(T_a, T_b)
    return d <= tol.position and a <= tol.angle


def is_rigid(T: np.ndarray, eps: float = 1e-6) -> bool:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return (
        np.allclose(R.T @ R, np.eye(3), atol=eps)
        and abs(np.linalg.det(R) - 1.0) < eps
        and np.allclose(T[3], [0, 0, 0, 1], atol=eps)
    )


def docking_transform(T_A_a: np.ndarray, T_B_b: np.ndarray, twist: int) -> np.ndarray:
    """T_A_B for port a of link A docked to port b of link B with twist k."""
    return T_A_a @ DOCK @ rot_z_quarter(twist) @ inv(T_B_b)
