"""The compiled inner loop of the IK (numba): one damped least-squares solve of a link on a tree.

``lm_tree`` is ``designer.motion._ik._solve_once`` step for step, for the
case without loops through joints (no closure rows): the same task error
(world frame), the same Jacobian (the link's geometric Jacobian over the
moving axes, its rotation rows premultiplied by J_l^-1(-e_w)), the same
Levenberg-Marquardt schedule (lambda / 3 on a step that lowers |b|^2, x 5
and retried up to 15 times otherwise, stalled when none does), the same
one-pass active set at the limits and the same wrapping of full-turn axes.
FK and the space screws are the FK kernel's own walk
(``designer.kinematics._kernels``) over the root-to-link path only, so a
pose here is bit for bit the pose ``KinematicModel.fk`` gives. The linear
solves are Gaussian elimination with partial pivoting (what LAPACK's gesv
does), so the steps agree with numpy's to rounding, not bit for bit.

Imported on first use by ``_ik`` (numba is not loaded for commands that do
not solve IK); compiled once and cached like the FK kernels.
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics._kernels import _njit, _sincos, _start, _store, _walk

TWO_PI = 2.0 * math.pi


@_njit(inline="always")
def _log_rotation(R, out):
    """designer.geometry._se3.log_rotation of the 3x3 R into out (3,)."""
    c = (R[0, 0] + R[1, 1] + R[2, 2] - 1.0) / 2.0
    c = min(max(c, -1.0), 1.0)
    angle = math.acos(c)
    ax = R[2, 1] - R[1, 2]
    ay = R[0, 2] - R[2, 0]
    az = R[1, 0] - R[0, 1]
    if angle < 1e-9:
        out[0], out[1], out[2] = ax / 2.0, ay / 2.0, az / 2.0
        return
    if math.pi - angle < 1e-6:
        i = 0
        best = (R[0, 0] + 1.0) / 2.0
        for k in range(1, 3):
            m = (R[k, k] + 1.0) / 2.0
            if m > best:
                best, i = m, k
        d = math.sqrt(max(best, 1e-300))
        v0 = (R[0, i] + (1.0 if i == 0 else 0.0)) / 2.0 / d
        v1 = (R[1, i] + (1.0 if i == 1 else 0.0)) / 2.0 / d
        v2 = (R[2, i] + (1.0 if i == 2 else 0.0)) / 2.0 / d
        n = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        out[0], out[1], out[2] = v0 / n * angle, v1 / n * angle, v2 / n * angle
        return
    s = 2.0 * math.sin(angle)
    out[0], out[1], out[2] = ax / s * angle, ay / s * angle, az / s * angle


@_njit(inline="always")
def _left_jacobian_inverse(phi, out):
    """_ik._left_jacobian_inverse(phi) into out (3, 3)."""
    t = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    P = np.zeros((3, 3))
    P[0, 1], P[0, 2] = -phi[2], phi[1]
    P[1, 0], P[1, 2] = phi[2], -phi[0]
    P[2, 0], P[2, 1] = -phi[1], phi[0]
    if t > math.pi - 1e-6:
        for r in range(3):
            for k in range(3):
                out[r, k] = 1.0 if r == k else 0.0
        return
    small = t < 1e-6
    f = 0.0 if small else 1.0 / t ** 2 - (1.0 + math.cos(t)) / (2.0 * t * math.sin(t))
    for r in range(3):
        for k in range(3):
            if small:  # (P @ P) / 12
                x = (P[r, 0] * P[0, k] + P[r, 1] * P[1, k] + P[r, 2] * P[2, k]) / 12.0
            else:  # (f P) @ P
                x = (f * P[r, 0]) * P[0, k] + (f * P[r, 1]) * P[1, k] + (f * P[r, 2]) * P[2, k]
            out[r, k] = (1.0 if r == k else 0.0) - 0.5 * P[r, k] + x


@_njit(inline="always")
def _lu_solve(M, g, n, out):
    """out[:n] = M[:n, :n]^-1 g[:n] by Gaussian elimination with partial pivoting (M, g are overwritten)."""
    for k in range(n):
        p = k
        big = abs(M[k, k])
        for r in range(k + 1, n):
            if abs(M[r, k]) > big:
                big, p = abs(M[r, k]), r
        if p != k:
            for c in range(n):
                M[k, c], M[p, c] = M[p, c], M[k, c]
            g[k], g[p] = g[p], g[k]
        piv = M[k, k]
        for r in range(k + 1, n):
            f = M[r, k] / piv
            if f != 0.0:
                for c in range(k + 1, n):
                    M[r, c] -= f * M[k, c]
                g[r] -= f * g[k]
    for k in range(n - 1, -1, -1):
        s = g[k]
        for c in range(k + 1, n):
            s -= M[k, c] * out[c]
        out[k] = s / M[k, k]


@_njit(inline="always")
def _limit(q, lo, hi, wrap):
    for a in range(q.shape[0]):
        x = q[a]
        if wrap[a] and (x < lo[a] or x > hi[a]):
            q[a] = lo[a] + (x - lo[a]) % TWO_PI  # Python's float modulo: numpy's np.mod
        else:
            q[a] = min(max(x, lo[a]), hi[a])


@_njit(inline="always")
def _evaluate(q, cq, sq, path, parent, A0, lo_ops, axis, kind, pitch, A, P, S, link, has_R, rot_rows, R_t, p_t,
              e_w, e_p, b, RRt):
    """Poses of the path links into P, their axes' world screws into S, the errors and b; returns |b|^2."""
    _sincos(q, cq, sq)
    for k in range(path.shape[0]):
        i = path[k]
        _store(P, i, _walk(_start(P, parent, A0, i), q, cq, sq, lo_ops[i], lo_ops[i + 1], axis, kind, pitch, A, S))
    for r in range(3):
        e_p[r] = p_t[r] - P[link, r, 3]
    if has_R:
        for r in range(3):
            for c in range(3):
                RRt[r, c] = R_t[r, 0] * P[link, c, 0] + R_t[r, 1] * P[link, c, 1] + R_t[r, 2] * P[link, c, 2]
        _log_rotation(RRt, e_w)
    else:
        e_w[0], e_w[1], e_w[2] = 0.0, 0.0, 0.0
    m = 0
    if rot_rows:
        for r in range(3):
            b[r] = e_w[r]
        m = 3
    for r in range(3):
        b[m + r] = e_p[r]
    cost = 0.0
    for r in range(m + 3):
        cost += b[r] * b[r]
    return cost


@_njit(inline="always")
def _done(e_w, e_p, rot_rows, tol_pos, tol_rot):
    ok = math.sqrt(e_p[0] * e_p[0] + e_p[1] * e_p[1] + e_p[2] * e_p[2]) <= tol_pos
    if rot_rows:
        ok = ok and math.sqrt(e_w[0] * e_w[0] + e_w[1] * e_w[1] + e_w[2] * e_w[2]) <= tol_rot
    return ok


@_njit
def lm_tree(parent, A0, lo_ops, axis, kind, pitch, A, path, link, q0, free, lo, hi, wrap, has_R, rot_rows, R_t, p_t,
            max_iter, tol_pos, tol_rot, damping, q_out, err_out):
    """One solve from q0 (see the module doc). Writes the joint values to q_out (n_axes,) and (e_w, e_p) to
    err_out (6,); returns (iterations, stalled, converged)."""
    n_axes = q0.shape[0]
    nf = free.shape[0]
    P = np.zeros((parent.shape[0], 4, 4))
    S = np.zeros((6, n_axes))
    Sn = np.zeros((6, n_axes))
    cq = np.empty(n_axes)
    sq = np.empty(n_axes)
    q = q0.copy()
    _limit(q, lo, hi, wrap)
    e_w, e_p = np.zeros(3), np.zeros(3)
    en_w, en_p = np.zeros(3), np.zeros(3)
    nb = 6 if rot_rows else 3
    b, bn = np.zeros(6), np.zeros(6)
    RRt = np.zeros((3, 3))
    cost = _evaluate(q, cq, sq, path, parent, A0, lo_ops, axis, kind, pitch, A, P, S, link, has_R, rot_rows, R_t,
                     p_t, e_w, e_p, b, RRt)
    lam = damping
    it = 0
    stalled = False
    G = np.zeros((6, nf))
    Jl = np.zeros((3, 3))
    H = np.zeros((nf, nf))
    g = np.zeros(nf)
    M = np.zeros((nf, nf))
    rhs = np.zeros(nf)
    step = np.zeros(nf)
    sub = np.zeros(nf)
    keep = np.zeros(nf, dtype=np.int64)
    qn = np.empty(n_axes)
    while it < max_iter and not _done(e_w, e_p, rot_rows, tol_pos, tol_rot) and nf:
        px, py, pz = P[link, 0, 3], P[link, 1, 3], P[link, 2, 3]
        for k in range(nf):
            a = free[k]
            wx, wy, wz = S[0, a], S[1, a], S[2, a]
            G[0, k], G[1, k], G[2, k] = wx, wy, wz
            G[3, k] = S[3, a] - (py * wz - pz * wy)
            G[4, k] = S[4, a] - (pz * wx - px * wz)
            G[5, k] = S[5, a] - (px * wy - py * wx)
        r0 = 3
        if rot_rows:
            _left_jacobian_inverse(-e_w, Jl)
            for k in range(nf):
                w0, w1, w2 = G[0, k], G[1, k], G[2, k]
                for r in range(3):
                    G[r, k] = Jl[r, 0] * w0 + Jl[r, 1] * w1 + Jl[r, 2] * w2
            r0 = 0
        for i in range(nf):
            s = 0.0
            for r in range(nb):
                s += G[r0 + r, i] * b[r]
            g[i] = s
            for j in range(i, nf):
                s = 0.0
                for r in range(nb):
                    s += G[r0 + r, i] * G[r0 + r, j]
                H[i, j] = s
                H[j, i] = s
        improved = False
        for _ in range(15):
            for i in range(nf):
                for j in range(nf):
                    M[i, j] = H[i, j]
                M[i, i] += lam
                rhs[i] = g[i]
            _lu_solve(M, rhs, nf, step)
            nk = 0
            for k in range(nf):
                a = free[k]
                blocked = not wrap[a] and ((q[a] <= lo[a] + 1e-12 and step[k] < 0)
                                           or (q[a] >= hi[a] - 1e-12 and step[k] > 0))
                if not blocked:
                    keep[nk] = k
                    nk += 1
            if 0 < nk < nf:
                for i in range(nk):
                    for j in range(nk):
                        M[i, j] = H[keep[i], keep[j]]
                    M[i, i] += lam
                    rhs[i] = g[keep[i]]
                _lu_solve(M, rhs, nk, sub)
                for k in range(nf):
                    step[k] = 0.0
                for i in range(nk):
                    step[keep[i]] = sub[i]
            for a in range(n_axes):
                qn[a] = q[a]
            for k in range(nf):
                qn[free[k]] = q[free[k]] + step[k]
            _limit(qn, lo, hi, wrap)
            cn = _evaluate(qn, cq, sq, path, parent, A0, lo_ops, axis, kind, pitch, A, P, Sn, link, has_R, rot_rows,
                           R_t, p_t, en_w, en_p, bn, RRt)
            if cn < cost:
                q, qn = qn, q
                S, Sn = Sn, S
                e_w, en_w = en_w, e_w
                e_p, en_p = en_p, e_p
                b, bn = bn, b
                cost = cn
                lam = max(lam / 3.0, 1e-12)
                improved = True
                break
            lam *= 5.0
        it += 1
        if not improved:
            stalled = True
            break
    for a in range(n_axes):
        q_out[a] = q[a]
    for r in range(3):
        err_out[r] = e_w[r]
        err_out[3 + r] = e_p[r]
    return it, stalled, _done(e_w, e_p, rot_rows, tol_pos, tol_rot)
