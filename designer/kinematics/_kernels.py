"""The compiled hot loop of the kinematics (numba): FK and space-Jacobian screws.

This module is the one implementation of forward kinematics: ``walk``, which
``KinematicModel.fk`` and ``designer.kinematics._jacobian.space_jacobian`` call
after checking shapes. It is imported on first use (``designer.core`` itself
does not import numba), and the kernel is compiled on its first call:
``cache=True`` stores the machine code, so later processes load it instead
of compiling (bench/README.md gives the costs). A one-shot command
(``designer fk``, ``designer check``) runs this same source uncompiled,
without importing numba (``designer.kinematics._kernel_mode``).

The program the kernel runs is built once per compiled model
(``KinematicModel._program``). Link ``i`` (topological order, parent before
child) has the relative transform

    T_parent_i(q) = A0[i] @ J(q[axis[o0]]) @ A[o0] @ J(q[axis[o1]]) @ A[o1] ...

for its ops ``o = lo[i] .. lo[i+1]-1`` (one per joint axis), where ``J`` is a
rotation about z with ``pitch`` times the angle along z (kind 1, revolute) or
a translation along z (kind 2, prismatic), and ``A0``, ``A`` are fixed rigid
transforms stored as their top 3x4 rows, row-major (12 numbers).

Where numba caches: beside this file (``__pycache__``) when that folder is
writable (numba's default), else, when ``NUMBA_CACHE_DIR`` is not set, in
``$XDG_CACHE_HOME/modular-designer/numba`` (``~/.cache/...``), else in a
per-user folder under the temp dir; with none writable the kernel is
compiled in every process (a warning says so). Only this module's kernels
are redirected: numba's setting is restored once they are declared.
"""

from __future__ import annotations

import getpass
import math
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from ._kernel_mode import interpreted

# designer.kinematics._kernel_mode: a one-shot command runs this source as plain Python, without numba.
INTERPRETED = interpreted()
if not INTERPRETED:
    import numba
    from numba.core import config as _numba_config

__all__ = ["CACHE_DIR", "INTERPRETED", "sincos", "walk"]


def _writable(folder: Path) -> bool:
    """Whether files can be created in ``folder`` (made if missing)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def choose_cache_dir(here: Path, env=os.environ, writable=_writable) -> str | None:
    """The folder numba should cache these kernels in, or None for numba's
    own choice (``NUMBA_CACHE_DIR`` when set, else ``here/__pycache__``).
    "" means no writable folder was found."""
    if env.get("NUMBA_CACHE_DIR") or writable(here / "__pycache__"):
        return None
    home = env.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    uid = os.getuid() if hasattr(os, "getuid") else getpass.getuser()
    for folder in (Path(home) / "modular-designer" / "numba",
                   Path(tempfile.gettempdir()) / f"modular-designer-numba-{uid}"):
        if writable(folder):
            return str(folder)
    return ""


CACHE_DIR = choose_cache_dir(Path(__file__).resolve().parent)
if CACHE_DIR == "" and not INTERPRETED:
    warnings.warn("modular-designer: no writable folder for numba's cache (package folder, ~/.cache, temp dir); "
                  "the FK kernels are compiled anew in this process. Set NUMBA_CACHE_DIR to keep them.",
                  RuntimeWarning, stacklevel=2)

_OPTIONS = dict(nogil=True, fastmath={"contract"})  # contract: fused multiply-adds, no reordering


def _njit(fn=None, **kw):
    """``numba.njit(cache=True, nogil=True, ...)``, caching where CACHE_DIR
    says. numba picks a function's cache folder when it is declared, so
    the setting is changed for the declaration only."""
    if fn is None:
        return lambda f: _njit(f, **kw)
    if INTERPRETED:
        return fn
    kw = {**_OPTIONS, **kw}
    if CACHE_DIR == "":
        return numba.njit(cache=False, **kw)(fn)
    if CACHE_DIR is None:
        return numba.njit(cache=True, **kw)(fn)
    saved = _numba_config.CACHE_DIR
    _numba_config.CACHE_DIR = CACHE_DIR
    try:
        return numba.njit(cache=True, **kw)(fn)
    finally:
        _numba_config.CACHE_DIR = saved


# ------------------------------------------------------------------ sin, cos
# fdlibm's kernels (|r| <= pi/4) after a 3-part Cody-Waite reduction by
# pi/2: branch-free, so the loop over a configuration's axes vectorises
# (3 ns per angle instead of 15 for libm's sin and cos). Within 2 ulp of
# libm for |x| < 2^19; larger or non-finite angles go to libm.
_S1, _S2, _S3, _S4, _S5, _S6 = (-1.66666666666666324348e-01, 8.33333333332248946124e-03,
                                -1.98412698298579493134e-04, 2.75573137070700676789e-06,
                                -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C1, _C2, _C3, _C4, _C5, _C6 = (4.16666666666666019037e-02, -1.38888888888741095749e-03,
                                2.48015872894767294178e-05, -2.75573143513906633035e-07,
                                2.08757232129817482790e-09, -1.13596475577881948265e-11)
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1, _PIO2_2, _PIO2_3 = 1.57079632673412561417e+00, 6.07710050630396597660e-11, 2.02226624871116645580e-21
_BIG = 2.0 ** 19


@_njit(inline="always")
def _sincos(x, c, s):
    """c[j], s[j] = cos(x[j]), sin(x[j])."""
    for j in range(x.shape[0]):
        v = x[j]
        k = math.floor(v * _INV_PIO2 + 0.5)  # v = k pi/2 + r
        r = ((v - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
        z = r * r
        sr = r + (z * r) * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
        cr = 1.0 - (0.5 * z - z * (z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))))
        quad = k - 4.0 * math.floor(k * 0.25)  # 0, 1, 2, 3
        odd = (quad == 1.0) | (quad == 3.0)
        ss = cr if odd else sr
        cc = sr if odd else cr
        s[j] = -ss if quad >= 2.0 else ss
        c[j] = -cc if (quad == 1.0) | (quad == 2.0) else cc
    for j in range(x.shape[0]):
        if not abs(x[j]) < _BIG:
            c[j] = math.cos(x[j])
            s[j] = math.sin(x[j])


@_njit
def sincos(x, c, s):
    """The kernels' cos and sin of x (n,) into c, s (for the tests)."""
    _sincos(x, c, s)


# ------------------------------------------------------------------ kernels
@_njit(inline="always")
def _start(P, parent, A0, i):
    """T_world_parent @ A0[i] as 12 numbers (3x4 rows), from the parent's
    pose in P (n, 4, 4); A0[i] alone for a root link (parent -1)."""
    p = parent[i]
    if p < 0:
        return (A0[i, 0], A0[i, 1], A0[i, 2], A0[i, 3], A0[i, 4], A0[i, 5],
                A0[i, 6], A0[i, 7], A0[i, 8], A0[i, 9], A0[i, 10], A0[i, 11])
    return _times(P[p, 0, 0], P[p, 0, 1], P[p, 0, 2], P[p, 0, 3], P[p, 1, 0], P[p, 1, 1], P[p, 1, 2], P[p, 1, 3],
                  P[p, 2, 0], P[p, 2, 1], P[p, 2, 2], P[p, 2, 3], A0, i)


@_njit(inline="always")
def _times(t00, t01, t02, t03, t10, t11, t12, t13, t20, t21, t22, t23, A, o):
    """The pose t (3x4 rows) times the fixed factor A[o]."""
    a0, a1, a2, a3, a4, a5 = A[o, 0], A[o, 1], A[o, 2], A[o, 3], A[o, 4], A[o, 5]
    a6, a7, a8, a9, a10, a11 = A[o, 6], A[o, 7], A[o, 8], A[o, 9], A[o, 10], A[o, 11]
    return (t00 * a0 + t01 * a4 + t02 * a8, t00 * a1 + t01 * a5 + t02 * a9,
            t00 * a2 + t01 * a6 + t02 * a10, t00 * a3 + t01 * a7 + t02 * a11 + t03,
            t10 * a0 + t11 * a4 + t12 * a8, t10 * a1 + t11 * a5 + t12 * a9,
            t10 * a2 + t11 * a6 + t12 * a10, t10 * a3 + t11 * a7 + t12 * a11 + t13,
            t20 * a0 + t21 * a4 + t22 * a8, t20 * a1 + t21 * a5 + t22 * a9,
            t20 * a2 + t21 * a6 + t22 * a10, t20 * a3 + t21 * a7 + t22 * a11 + t23)


@_njit(inline="always")
def _walk(t, q, cq, sq, lo, hi, axis, kind, pitch, A, screws):
    """Apply ops lo..hi-1 to the pose t (12 numbers): t @ J(q) @ A[o] each,
    with cq, sq the cosines and sines of q. If ``screws`` (6, n_axes) is not
    empty, the world screw of each op's axis (the z axis of the frame just
    before its J) goes to its column."""
    (t00, t01, t02, t03, t10, t11, t12, t13, t20, t21, t22, t23) = t
    want = screws.shape[1] > 0
    for o in range(lo, hi):
        j = axis[o]
        x = q[j]
        if want:  # w = z, v = p x z + h z (revolute); w = 0, v = z (prismatic)
            if kind[o] == 1:
                h = pitch[o]
                screws[0, j] = t02
                screws[1, j] = t12
                screws[2, j] = t22
                screws[3, j] = t13 * t22 - t23 * t12 + h * t02
                screws[4, j] = t23 * t02 - t03 * t22 + h * t12
                screws[5, j] = t03 * t12 - t13 * t02 + h * t22
            else:
                screws[0, j] = 0.0
                screws[1, j] = 0.0
                screws[2, j] = 0.0
                screws[3, j] = t02
                screws[4, j] = t12
                screws[5, j] = t22
        if kind[o] == 1:  # t @ Rz(x): columns 0 and 1 turn; a pitch moves along column 2
            c = cq[j]
            s = sq[j]
            t00, t01 = c * t00 + s * t01, c * t01 - s * t00
            t10, t11 = c * t10 + s * t11, c * t11 - s * t10
            t20, t21 = c * t20 + s * t21, c * t21 - s * t20
            d = pitch[o] * x
        else:  # prismatic: along column 2
            d = x
        if d != 0.0:
            t03 += d * t02
            t13 += d * t12
            t23 += d * t22
        (t00, t01, t02, t03, t10, t11, t12, t13, t20, t21, t22, t23) = _times(
            t00, t01, t02, t03, t10, t11, t12, t13, t20, t21, t22, t23, A, o)
    return (t00, t01, t02, t03, t10, t11, t12, t13, t20, t21, t22, t23)


@_njit(inline="always")
def _store(P, i, t):
    P[i, 0, 0], P[i, 0, 1], P[i, 0, 2], P[i, 0, 3] = t[0], t[1], t[2], t[3]
    P[i, 1, 0], P[i, 1, 1], P[i, 1, 2], P[i, 1, 3] = t[4], t[5], t[6], t[7]
    P[i, 2, 0], P[i, 2, 1], P[i, 2, 2], P[i, 2, 3] = t[8], t[9], t[10], t[11]
    P[i, 3, 0], P[i, 3, 1], P[i, 3, 2], P[i, 3, 3] = 0.0, 0.0, 0.0, 1.0


@_njit
def walk(Q, links, store, parent, A0, lo, axis, kind, pitch, A, P, J):
    """The one walk, for every configuration b (rows of Q, (B, n_axes)) and
    every link i in ``links`` (parents before children): the link's world
    pose from its parent's in P[b] (P (B, n, 4, 4)), stored to P[b, i] if
    ``store``; and if J (B, 6, n_axes or 0) has columns, the world screws
    (w, v) of the link's axes into their columns of J[b].

    FK: every link, store, J without columns. Space Jacobian of a link: the
    links on its path that carry axes, P = their poses (fk), no store."""
    cq = np.empty(Q.shape[1])
    sq = np.empty(Q.shape[1])
    for b in range(Q.shape[0]):
        q = Q[b]
        Pb = P[b]
        Jb = J[b]
        _sincos(q, cq, sq)
        for i in links:
            t = _walk(_start(Pb, parent, A0, i), q, cq, sq, lo[i], lo[i + 1], axis, kind, pitch, A, Jb)
            if store:
                _store(Pb, i, t)
