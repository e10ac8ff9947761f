"""The compiled RNEA kernel (numba) of designer.motion._dynamics, which
imports it on first use; declared with the FK kernels' ``_njit`` (cached
machine code, nogil, the same cache folder rules)."""

from __future__ import annotations

import numpy as np

from ..kinematics._kernels import _njit

__all__ = ["rnea"]


@_njit
def rnea(P, S, Qd, Qdd, parent, lo, axis, mass, com, inertia, g, tau):
    """RNEA for every configuration b: P (B, n, 4, 4) link poses, S (B, 6,
    n_axes) world screws, Qd, Qdd (B, n_axes); the program's ``parent``,
    ``lo``, ``axis``; per link ``mass`` (n,), ``com`` (n, 3), ``inertia``
    (n, 3, 3) in the link frame; gravity ``g`` along -z. Writes tau (B,
    n_axes)."""
    n = parent.shape[0]
    V = np.empty((n, 6))
    A = np.empty((n, 6))
    F = np.empty((n, 6))
    for b in range(P.shape[0]):
        for i in range(n):
            p = parent[i]
            if p < 0:
                for k in range(6):
                    V[i, k] = 0.0
                    A[i, k] = 0.0
                A[i, 5] = g
            else:
                for k in range(6):
                    V[i, k] = V[p, k]
                    A[i, k] = A[p, k]
            for o in range(lo[i], lo[i + 1]):
                j = axis[o]
                qd = Qd[b, j]
                qdd = Qdd[b, j]
                sw0, sw1, sw2 = S[b, 0, j], S[b, 1, j], S[b, 2, j]
                sv0, sv1, sv2 = S[b, 3, j], S[b, 4, j], S[b, 5, j]
                w0, w1, w2, v0, v1, v2 = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
                # V x S (motion cross product): (w x sw, w x sv + v x sw)
                c0 = w1 * sw2 - w2 * sw1
                c1 = w2 * sw0 - w0 * sw2
                c2 = w0 * sw1 - w1 * sw0
                c3 = w1 * sv2 - w2 * sv1 + v1 * sw2 - v2 * sw1
                c4 = w2 * sv0 - w0 * sv2 + v2 * sw0 - v0 * sw2
                c5 = w0 * sv1 - w1 * sv0 + v0 * sw1 - v1 * sw0
                A[i, 0] += sw0 * qdd + c0 * qd
                A[i, 1] += sw1 * qdd + c1 * qd
                A[i, 2] += sw2 * qdd + c2 * qd
                A[i, 3] += sv0 * qdd + c3 * qd
                A[i, 4] += sv1 * qdd + c4 * qd
                A[i, 5] += sv2 * qdd + c5 * qd
                V[i, 0] += sw0 * qd
                V[i, 1] += sw1 * qd
                V[i, 2] += sw2 * qd
                V[i, 3] += sv0 * qd
                V[i, 4] += sv1 * qd
                V[i, 5] += sv2 * qd
            m = mass[i]
            for k in range(6):
                F[i, k] = 0.0
            if m <= 0.0:
                continue
            # world centre of mass c = R com + t; world inertia Ic = R I R^T
            R = P[b, i]
            c0 = R[0, 0] * com[i, 0] + R[0, 1] * com[i, 1] + R[0, 2] * com[i, 2] + R[0, 3]
            c1 = R[1, 0] * com[i, 0] + R[1, 1] * com[i, 1] + R[1, 2] * com[i, 2] + R[1, 3]
            c2 = R[2, 0] * com[i, 0] + R[2, 1] * com[i, 1] + R[2, 2] * com[i, 2] + R[2, 3]
            w0, w1, w2, v0, v1, v2 = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
            a0, a1, a2, l0, l1, l2 = A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5]
            # Ic w and Ic alpha as R (I (R^T x))
            x0 = R[0, 0] * w0 + R[1, 0] * w1 + R[2, 0] * w2
            x1 = R[0, 1] * w0 + R[1, 1] * w1 + R[2, 1] * w2
            x2 = R[0, 2] * w0 + R[1, 2] * w1 + R[2, 2] * w2
            y0 = R[0, 0] * a0 + R[1, 0] * a1 + R[2, 0] * a2
            y1 = R[0, 1] * a0 + R[1, 1] * a1 + R[2, 1] * a2
            y2 = R[0, 2] * a0 + R[1, 2] * a1 + R[2, 2] * a2
            I = inertia[i]
            ix0 = I[0, 0] * x0 + I[0, 1] * x1 + I[0, 2] * x2
            ix1 = I[1, 0] * x0 + I[1, 1] * x1 + I[1, 2] * x2
            ix2 = I[2, 0] * x0 + I[2, 1] * x1 + I[2, 2] * x2
            iy0 = I[0, 0] * y0 + I[0, 1] * y1 + I[0, 2] * y2
            iy1 = I[1, 0] * y0 + I[1, 1] * y1 + I[1, 2] * y2
            iy2 = I[2, 0] * y0 + I[2, 1] * y1 + I[2, 2] * y2
            Lw0 = R[0, 0] * ix0 + R[0, 1] * ix1 + R[0, 2] * ix2
            Lw1 = R[1, 0] * ix0 + R[1, 1] * ix1 + R[1, 2] * ix2
            Lw2 = R[2, 0] * ix0 + R[2, 1] * ix1 + R[2, 2] * ix2
            La0 = R[0, 0] * iy0 + R[0, 1] * iy1 + R[0, 2] * iy2
            La1 = R[1, 0] * iy0 + R[1, 1] * iy1 + R[1, 2] * iy2
            La2 = R[2, 0] * iy0 + R[2, 1] * iy1 + R[2, 2] * iy2
            # momentum p = m (v + w x c), angular momentum about the origin L = Ic w + c x p
            p0 = m * (v0 + w1 * c2 - w2 * c1)
            p1 = m * (v1 + w2 * c0 - w0 * c2)
            p2 = m * (v2 + w0 * c1 - w1 * c0)
            L0 = Lw0 + c1 * p2 - c2 * p1
            L1 = Lw1 + c2 * p0 - c0 * p2
            L2 = Lw2 + c0 * p1 - c1 * p0
            # I A: force m (a + alpha x c), moment Ic alpha + c x force
            f0 = m * (l0 + a1 * c2 - a2 * c1)
            f1 = m * (l1 + a2 * c0 - a0 * c2)
            f2 = m * (l2 + a0 * c1 - a1 * c0)
            # f = I A + V x* (I V): (n + w x L + v x p, f + w x p)
            F[i, 0] = La0 + c1 * f2 - c2 * f1 + w1 * L2 - w2 * L1 + v1 * p2 - v2 * p1
            F[i, 1] = La1 + c2 * f0 - c0 * f2 + w2 * L0 - w0 * L2 + v2 * p0 - v0 * p2
            F[i, 2] = La2 + c0 * f1 - c1 * f0 + w0 * L1 - w1 * L0 + v0 * p1 - v1 * p0
            F[i, 3] = f0 + w1 * p2 - w2 * p1
            F[i, 4] = f1 + w2 * p0 - w0 * p2
            F[i, 5] = f2 + w0 * p1 - w1 * p0
        for i in range(n - 1, -1, -1):
            for o in range(lo[i], lo[i + 1]):
                j = axis[o]
                tau[b, j] = (S[b, 0, j] * F[i, 0] + S[b, 1, j] * F[i, 1] + S[b, 2, j] * F[i, 2]
                             + S[b, 3, j] * F[i, 3] + S[b, 4, j] * F[i, 4] + S[b, 5, j] * F[i, 5])
            p = parent[i]
            if p >= 0:
                for k in range(6):
                    F[p, k] += F[i, k]
