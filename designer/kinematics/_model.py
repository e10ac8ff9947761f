"""Forward kinematics by the product of exponentials, on a compiled model.

``designer.model.compile_design`` turns a design into flat arrays once per
edit (jaxlie / pyroki style): links in topological order, the parent of each link, and for
each link the relative transform

    T_parent_link(q) = pre @ exp([S_1] q_a) @ exp([S_2] q_b) @ exp([S_3] q_c) @ post

where an internal joint walked from its parent link has pre = I, the type's
screws and post = H (home pose); walked from its child link (a module entered
through its end link) pre = H^-1, the negated screws in reverse order and
post = I; and a connector has pre = T_A_a @ D @ Rz(k 90deg) @ inv(T_B_b) and
no screws. ``fk`` is then a pure function of the joint vector, batched over
any leading dimensions.

Connections that close loops are not in the tree: they are kept as closure
constraints (chords) that the joint values must satisfy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from ..geometry import _se3
from ..geometry._tolerance import tol

K_MAX = 3  # most axes any internal joint has (spherical)


_KERNELS = None


def _kernels(n_links: int | None = None):
    """designer.kinematics._kernels, imported on first use (it imports numba,
    a tenth of a second, and numba's first call sets up its compiler, a
    third: ``designer --version`` and the commands without FK need not pay).
    ``n_links``: the size of the model about to run, for a one-shot command
    that runs small designs uncompiled (designer.kinematics._kernel_mode)."""
    global _KERNELS
    if _KERNELS is None:
        from . import _kernel_mode

        _kernel_mode.decide(n_links)
        from . import _kernels as kernels

        _KERNELS = kernels
    return _KERNELS


class ShapeError(ValueError, AssertionError):
    """An array of the wrong shape or kind given to the kinematics. Raised
    (not asserted, so also under ``python -O``): the compiled kernels index
    without bounds checks. An AssertionError too, as the checks once were."""


def joint_array(q, n_axes: int) -> np.ndarray:
    """q as float64 with last dimension ``n_axes`` (any leading batch
    dimensions; float32 and integer values are converted, complex refused)."""
    a = np.asarray(q)
    if a.dtype.kind == "c":
        raise ShapeError(f"joint values must be real, got dtype {a.dtype}")
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != n_axes:
        raise ShapeError(f"expected {n_axes} joint values (shape (..., {n_axes})), got shape {a.shape}")
    return a


def kernel_array(a, dtype=np.float64) -> np.ndarray:
    """``a`` as the one array type the kernel is compiled for: C-contiguous,
    writable, of ``dtype`` (a read-only or strided array would make numba
    compile the kernel a second time for it)."""
    a = np.ascontiguousarray(a, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def _screw_frames(S: np.ndarray):
    """Frames G (m, 4, 4) with exp([S] t) = G J(t) G^-1 for twists S (m, 6):
    J a z rotation (with pitch h times t along z) for |w| = 1 (kind 1), or a
    z translation for w = 0 (kind 2). Returns (G, kind, pitch)."""
    w, v = S[:, :3], S[:, 3:]
    nw = np.linalg.norm(w, axis=1)
    rev = nw > 0.5
    nv = np.linalg.norm(v, axis=1)
    z = np.where(rev[:, None], w / np.where(rev, nw, 1.0)[:, None], v / np.where(rev | (nv == 0), 1.0, nv)[:, None])
    pitch = np.where(rev, np.einsum("ij,ij->i", z, v), 0.0)
    origin = np.where(rev[:, None], np.cross(z, v), 0.0)  # the point on the axis closest to the origin
    ref = np.where((np.abs(z[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    x = np.cross(z, ref)
    x /= np.linalg.norm(x, axis=1)[:, None]
    y = np.cross(z, x)
    G = np.zeros((len(S), 4, 4))
    G[:, :3, 0], G[:, :3, 1], G[:, :3, 2], G[:, :3, 3], G[:, 3, 3] = x, y, z, origin, 1.0
    return G, np.where(rev, 1, 2).astype(np.int64), pitch


class Program(NamedTuple):
    """A model's FK as the kernel runs it (designer.kinematics._kernels): link
    i's relative transform is A0[i] @ J(q[axis[o]]) @ A[o] @ ... over its ops
    o = lo[i] .. lo[i+1]-1; fixed factors are 3x4 rows, row-major (12)."""

    parent: np.ndarray  # (n,) int64, -1 for a root link
    A0: np.ndarray  # (n, 12)
    lo: np.ndarray  # (n + 1,) int64
    axis: np.ndarray  # (m,) int64 index into q
    kind: np.ndarray  # (m,) int64: 1 revolute (with pitch), 2 prismatic
    pitch: np.ndarray  # (m,)
    A: np.ndarray  # (m, 12)


@dataclass(frozen=True, eq=False)
class Chord:
    """A connection that closes a loop: T_world_A @ T_A_B must equal T_world_B."""

    connection: int  # index in design.connections
    link_a: int  # index into KinematicModel.links
    link_b: int
    T_A_B: np.ndarray  # docking transform from link A's frame to link B's
    rigid: bool  # the loop holds only rigid links (no joint axis on its tree path)
    axes: tuple[int, ...]  # joint axes on the tree path between A and B


@dataclass(frozen=True, eq=False)
class KinematicModel:
    """A design compiled into flat arrays. Links are in topological order."""

    links: tuple  # the design's links (designer.model.LinkRef), in topological order
    labels: tuple[str, ...]
    parent: np.ndarray  # (n,) int, -1 for a molecule's root link
    pre: np.ndarray  # (n, 4, 4)
    screws: np.ndarray  # (n, K_MAX, 6) zero-padded
    qidx: np.ndarray  # (n, K_MAX) index into q, -1 for padding
    post: np.ndarray  # (n, 4, 4)
    chords: tuple[Chord, ...]
    n_axes: int
    axis_names: tuple[str, ...]
    limits: np.ndarray  # (n_axes, 2)
    index: dict  # LinkRef -> position in links
    via: np.ndarray  # (n,) int: index in design.connections of the connector a link is reached by, else -1

    @property
    def n_links(self) -> int:
        return len(self.links)

    # -------------------------------------------------------------- FK
    @cached_property
    def _program(self) -> Program:
        """Each link's relative transform ``pre @ exp(S_1 q_a) .. @ post``
        factored as ``A0 @ J(q_a) @ A1 @ J(q_b) .. @ A_last``: every screw is
        exp([S] t) = G J(t) G^-1 with G a fixed frame whose z axis is the
        screw axis, J a rotation about (or translation along) z. Built once
        per compiled model, for all links at once."""
        n = self.n_links
        active = self.qidx >= 0
        na = active.sum(axis=1)
        assert np.array_equal(active, np.arange(K_MAX) < na[:, None]), "active screw slots must come first"
        lo = np.zeros(n + 1, dtype=np.int64)
        lo[1:] = np.cumsum(na)
        m = int(lo[-1])
        link = np.repeat(np.arange(n), na)  # link of each op (ops are in link, slot order)
        G, kind, pitch = _screw_frames(self.screws[active])
        A0 = self.pre @ self.post
        has = na > 0
        A0[has] = self.pre[has] @ G[lo[:-1][has]]
        last = np.arange(m) == lo[link + 1] - 1
        right = np.where(last[:, None, None], self.post[link], G[np.minimum(np.arange(m) + 1, m - 1)])
        A = _se3.inv(G) @ right
        axis = kernel_array(self.qidx[active], np.int64)
        parent = kernel_array(self.parent, np.int64)
        # The kernel does not check bounds: every index it follows must be valid.
        if m and not (axis.min() >= 0 and axis.max() < self.n_axes):
            raise ValueError(f"joint axis indices outside 0..{self.n_axes - 1}")
        if parent.shape != (n,) or not np.all((parent >= -1) & (parent < np.arange(n))):
            raise ValueError("links are not in topological order (each parent before its children)")
        return Program(parent, kernel_array(A0[:, :3, :].reshape(-1, 12)), lo, axis, kind, kernel_array(pitch),
                       kernel_array(A[:, :3, :].reshape(-1, 12)))

    def fk(self, q: np.ndarray) -> np.ndarray:
        """T_world_link for every link: q (..., n_axes) -> (..., n_links, 4, 4).

        A pure function of q: one compiled walk down the tree per
        configuration (designer.kinematics._kernels.walk), the same code for one
        configuration and for a batch. float32 and integer q are converted
        to float64; the result is float64."""
        q = joint_array(q, self.n_axes)
        batch = q.shape[:-1]
        B = math.prod(batch)
        Q = kernel_array(q.reshape(B, self.n_axes))
        out = np.empty((B, self.n_links, 4, 4))
        _kernels(self.n_links).walk(Q, self._every_link, True, *self._program, out, np.empty((B, 6, 0)))
        return out.reshape(batch + (self.n_links, 4, 4))

    @cached_property
    def _every_link(self) -> np.ndarray:
        return np.arange(self.n_links, dtype=np.int64)

    def _axis_path(self, link: int) -> np.ndarray:
        """The links on the root-to-``link`` tree path that carry joint axes,
        root first (int64): what the space Jacobian walks. Kept per link."""
        paths = self.__dict__.setdefault("_axis_paths", {})
        path = paths.get(link)
        if path is None:
            parent, lo = self.parent.tolist(), self._program.lo.tolist()
            out, i = [], link
            while i >= 0:
                if lo[i + 1] > lo[i]:
                    out.append(i)
                i = parent[i]
            path = paths[link] = np.array(out[::-1], dtype=np.int64)
        return path

    def closure_residual(self, poses: np.ndarray, chords=None) -> np.ndarray:
        """Stacked 6-vectors (rotation vector, translation) of loop errors."""
        res = []
        for c in self.chords if chords is None else chords:
            T_want = poses[c.link_a] @ c.T_A_B
            T_have = poses[c.link_b]
            E = _se3.inv(T_want) @ T_have
            res.append(np.concatenate([_se3.log_rotation(E[:3, :3]), E[:3, 3]]))
        return np.concatenate(res) if res else np.zeros(0)


# ------------------------------------------------------------------ loops
def solve_closure(
    model: KinematicModel,
    q0: np.ndarray,
    held: list[int] | tuple[int, ...] = (),
    *,
    max_iter: int = 100,
    damping: float = 1e-4,
) -> tuple[np.ndarray, float]:
    """Solve the joint-loop closures by damped least squares (Levenberg-
    Marquardt with a numerical Jacobian), moving only the loop axes that are
    not ``held`` and staying within limits. Returns (q, residual norm)."""
    chords = [c for c in model.chords if not c.rigid]
    q = np.array(q0, dtype=float)
    if not chords:
        return q, 0.0
    free = sorted(set(a for c in chords for a in c.axes) - set(held))
    lo, hi = model.limits[:, 0], model.limits[:, 1]

    def residual(qq):
        return model.closure_residual(model.fk(qq), chords)

    r = residual(q)
    err = float(np.linalg.norm(r))
    if not free:
        return q, err
    lam = damping
    h = 1e-7
    for _ in range(max_iter):
        if err < tol.closure:
            break
        J = np.empty((r.size, len(free)))
        for k, a in enumerate(free):
            dq = q.copy()
            dq[a] += h
            J[:, k] = (residual(dq) - r) / h
        A = J.T @ J
        g = J.T @ r
        improved = False
        for _ in range(12):
            step = np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-9), -g)
            qn = q.copy()
            qn[free] = np.clip(q[free] + step, lo[free], hi[free])
            rn = residual(qn)
            en = float(np.linalg.norm(rn))
            if en < err:
                q, r, err = qn, rn, en
                lam = max(lam / 3.0, 1e-12)
                improved = True
                break
            lam *= 4.0
        if not improved:
            break
    return q, err


def _describe_error(d: float, a: float) -> str:
    return f"{d * 1000:.3f} mm and {np.degrees(a):.3f} deg apart"
