"""Forward kinematics by the product of exponentials, through the ports.

``compile_design`` turns a design into flat arrays once per edit (jaxlie /
pyroki style): links in topological order, the parent of each link, and for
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
from collections import deque
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from . import _se3
from ._design import Connection, Design, LinkRef, PortRef
from ._errors import EditError, LoopClosureError
from ._forest import UnionFind
from ._tolerance import tol

K_MAX = 3  # most axes any internal joint has (spherical)


_KERNELS = None


def _kernels():
    """designer.core._fk_kernels, imported on first use (it imports numba,
    a tenth of a second, and numba's first call sets up its compiler, a
    third: ``designer --version`` and the commands without FK need not pay)."""
    global _KERNELS
    if _KERNELS is None:
        from . import _fk_kernels

        _KERNELS = _fk_kernels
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
    """A model's FK as the kernel runs it (designer.core._fk_kernels): link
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

    links: tuple[LinkRef, ...]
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
        configuration (designer.core._fk_kernels.walk), the same code for one
        configuration and for a batch. float32 and integer q are converted
        to float64; the result is float64."""
        q = joint_array(q, self.n_axes)
        batch = q.shape[:-1]
        B = math.prod(batch)
        Q = kernel_array(q.reshape(B, self.n_axes))
        out = np.empty((B, self.n_links, 4, 4))
        _kernels().walk(Q, self._every_link, True, *self._program, out, np.empty((B, 6, 0)))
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


def _connector_link(design: Design, ref: PortRef) -> LinkRef:
    t = design.type_of(ref.module)
    return LinkRef(ref.module, t.link_index(t.port(ref.port).link))


def _link_tree(design: Design):
    """Spanning forest over links, and the loop-closing connections (chords).

    First, connections alone: one that joins links already joined by
    connections closes a *rigid loop* (its cycle holds only rigid links, in
    whatever order the connections were made). Then the tree proper:
    internal joints first, then the other connections in design order; one
    that joins links already joined closes a loop through joints."""
    cat = design.catalog
    links = design.layout.links
    pos = {l: i for i, l in enumerate(links)}
    conn_ends = [(pos[_connector_link(design, c.a)], pos[_connector_link(design, c.b)])
                 for c in design.connections]
    rigid_uf = UnionFind(len(links))
    rigid = {ci for ci, (u, v) in enumerate(conn_ends) if not rigid_uf.union(u, v)}
    edges = []  # (u, v, kind, data)
    for m in design.modules:
        t = cat[m.type]
        for ji, j in enumerate(t.joints):
            u = pos[LinkRef(m.id, t.link_index(j.parent))]
            v = pos[LinkRef(m.id, t.link_index(j.child))]
            edges.append((u, v, "internal", (m.id, ji)))
    edges += [(u, v, "connector", ci) for ci, (u, v) in enumerate(conn_ends) if ci not in rigid]
    uf = UnionFind(len(links))
    tree, chords = [], []
    for e in edges:
        (tree if uf.union(e[0], e[1]) else chords).append(e)
    chords += [(u, v, "connector", ci) for ci, (u, v) in enumerate(conn_ends) if ci in rigid]
    return links, pos, tree, chords, rigid


def rigid_path_transform(design: Design, a: LinkRef, b: LinkRef, skip: int | None = None) -> np.ndarray | None:
    """T_a_b through connections alone (fixed transforms, no joint), or None
    if no chain of connections joins them. ``skip`` leaves one connection out."""
    frontier = [(a, np.eye(4))]
    seen = {a}
    while frontier:
        x, T = frontier.pop()
        if x == b:
            return T
        for ci, c in enumerate(design.connections):
            if ci == skip or not c.touches(x.module):
                continue
            for near, far in ((c.a, c.b), (c.b, c.a)):
                if near.module == x.module and _connector_link(design, near) == x:
                    y = _connector_link(design, far)
                    if y not in seen:
                        seen.add(y)
                        frontier.append((y, T @ connector_transform(design, ci, near.module, near)))
    return None


def connector_transform(design: Design, ci: int, from_module: str, near: PortRef | None = None) -> np.ndarray:
    """T_A_B across connection ``ci``, from the link of ``from_module``'s port
    (or of the end ``near``) to the link of the other end."""
    c = design.connections[ci]
    if near is None:
        near = c.a if c.a.module == from_module else c.b
    far = c.b if near == c.a else c.a
    tn, tf = design.type_of(near.module), design.type_of(far.module)
    return _se3.docking_transform(tn.port(near.port).matrix, tf.port(far.port).matrix, c.twist)


def compile_design(design: Design) -> KinematicModel:
    links, pos, tree, chord_edges, rigid_chords = _link_tree(design)
    n = len(links)
    adj: list[list[tuple[int, str, object, bool]]] = [[] for _ in range(n)]
    for u, v, kind, data in tree:
        adj[u].append((v, kind, data, True))  # walked u -> v (forward)
        adj[v].append((u, kind, data, False))
    axis_start = {m: s.start for m, s in design.layout.axis_slices.items()}

    order: list[int] = []
    parent_of: dict[int, int] = {}
    pre = {}
    post = {}
    scr = {}
    qix = {}
    # Axes on the path from each link up to its root, for loop classification.
    path_axes: dict[int, frozenset] = {}
    via: dict[int, int] = {}
    root_pose = design.root_poses
    for root_mod, _ in design.roots:
        start = pos[LinkRef(root_mod, 0)]
        order.append(start)
        parent_of[start] = -1
        pre[start] = root_pose[root_mod]
        post[start] = np.eye(4)
        scr[start] = np.zeros((K_MAX, 6))
        qix[start] = -np.ones(K_MAX, dtype=int)
        path_axes[start] = frozenset()
        queue = deque([start])
        while queue:
            u = queue.popleft()
            for v, kind, data, forward in adj[u]:
                if v in parent_of:
                    continue
                parent_of[v] = u
                S = np.zeros((K_MAX, 6))
                qi = -np.ones(K_MAX, dtype=int)
                if kind == "internal":
                    mod, ji = data
                    t = design.type_of(mod)
                    j = t.joints[ji]
                    base = axis_start[mod] + sum(len(jj.axes) for jj in t.joints[:ji])
                    k = len(j.axes)
                    idx = np.arange(base, base + k)
                    if forward:
                        S[:k] = j.twists
                        qi[:k] = idx
                        pre[v], post[v] = np.eye(4), j.home_matrix
                    else:
                        S[:k] = -j.twists[::-1]
                        qi[:k] = idx[::-1]
                        pre[v], post[v] = _se3.inv(j.home_matrix), np.eye(4)
                    path_axes[v] = path_axes[u] | frozenset(idx.tolist())
                else:
                    c = design.connections[data]
                    near = c.a if _connector_link(design, c.a) == links[u] else c.b
                    pre[v], post[v] = connector_transform(design, data, near.module, near), np.eye(4)
                    path_axes[v] = path_axes[u]
                    via[v] = data
                scr[v], qix[v] = S, qi
                order.append(v)
                queue.append(v)
    if len(order) != n:
        missing = [design.layout.link_labels[links[i]] for i in range(n) if i not in parent_of]
        raise EditError(f"links {', '.join(missing)} belong to no molecule with a root")
    new_index = {old: k for k, old in enumerate(order)}
    link_list = tuple(links[i] for i in order)
    labels = tuple(design.layout.link_labels[l] for l in link_list)
    chords = []
    for u, v, kind, data in chord_edges:
        if kind == "internal":
            raise EditError("an internal joint closes a loop; the module type's links are not a tree")
        c = design.connections[data]
        T_A_B = connector_transform(design, data, c.a.module, c.a)
        assert links[u] == _connector_link(design, c.a)
        rigid = data in rigid_chords
        axes = () if rigid else tuple(sorted(path_axes[u] ^ path_axes[v]))  # the axes on the path between them
        chords.append(Chord(data, new_index[u], new_index[v], T_A_B, rigid=rigid, axes=axes))
    return KinematicModel(
        links=link_list,
        labels=labels,
        parent=np.array([new_index[parent_of[i]] if parent_of[i] >= 0 else -1 for i in order], dtype=int),
        pre=np.stack([pre[i] for i in order]) if n else np.zeros((0, 4, 4)),
        screws=np.stack([scr[i] for i in order]) if n else np.zeros((0, K_MAX, 6)),
        qidx=np.stack([qix[i] for i in order]) if n else np.zeros((0, K_MAX), dtype=int),
        post=np.stack([post[i] for i in order]) if n else np.zeros((0, 4, 4)),
        chords=tuple(chords),
        n_axes=design.n_axes,
        axis_names=design.layout.axis_names,
        limits=design.axis_limits(),
        index={l: k for k, l in enumerate(link_list)},
        via=np.array([via.get(i, -1) for i in order], dtype=int),
    )


def model_of(design: Design) -> KinematicModel:
    """The compiled model of a design, cached on the (immutable) design."""
    m = design.__dict__.get("_kinematic_model")
    if m is None:
        m = compile_design(design)
        design.__dict__["_kinematic_model"] = m  # like functools.cached_property
    return m


def forward_kinematics_design(design: Design, q: np.ndarray | None = None) -> dict[tuple[str, int], np.ndarray]:
    """T_world_link keyed by (module id, link index), at q or the design's values."""
    model = model_of(design)
    poses = model.fk(design.q_vector() if q is None else q)
    return {(l.module, l.index): poses[i] for i, l in enumerate(model.links)}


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


def close_loops(design: Design, held: list[int]) -> Design:
    """Solve joint-loop closures holding the axes in ``held``; refuse if it cannot close."""
    model = model_of(design)
    if not any(not c.rigid for c in model.chords):
        return design
    q, err = solve_closure(model, design.q_vector(), held)
    if err > tol.closure * 10:
        names = ", ".join(model.axis_names[i] for i in held) or "the joint values"
        raise EditError(
            f"the requested pose cannot close the loop(s): with {names} held, the best closure leaves a residual of "
            f"{err:.3g} (rad/m); the design is unchanged"
        )
    return design.with_q_vector(q)


def closing_twists(design: Design, a: PortRef, b: PortRef, T_a_b: np.ndarray) -> list[int]:
    """Twists k for which docking port a to port b gives ``T_a_b``, the
    transform the rest of the rigid loop already fixes between their links."""
    ta, tb = design.type_of(a.module), design.type_of(b.module)
    return [k for k in range(4) if k in ta.twists and k in tb.twists and _se3.poses_agree(
        _se3.docking_transform(ta.port(a.port).matrix, tb.port(b.port).matrix, k), T_a_b)]


def _closing_changes(candidate: Design, chord: Chord, model: KinematicModel, limit: int = 8) -> list[tuple[int, int, int]]:
    """(connection, twist, closing twist) triples: re-twisting one other
    connector of the rigid loop to ``twist`` and this one to ``closing twist``
    closes it, and every other rigid loop stays closed."""
    out = []
    last = len(candidate.connections) - 1
    a, b = model.links[chord.link_a], model.links[chord.link_b]
    on_loop = connectors_between(candidate, a, b, skip=last)
    for ci in on_loop[:limit]:
        c = candidate.connections[ci]
        for k in range(4):
            if k == c.twist:
                continue
            conns = list(candidate.connections)
            conns[ci] = Connection(c.a, c.b, k)
            for k2 in range(4):
                conns[last] = Connection(conns[last].a, conns[last].b, k2)
                trial = candidate._replace(connections=tuple(conns))
                if all(_rigid_chord_closes(trial, ch) for ch in compile_design(trial).chords if ch.rigid):
                    out.append((ci, k, k2))
    return out


def _rigid_chord_closes(design: Design, ch: Chord) -> bool:
    c = design.connections[ch.connection]
    a, b = _connector_link(design, c.a), _connector_link(design, c.b)
    T = rigid_path_transform(design, a, b, skip=ch.connection)
    return T is not None and _se3.poses_agree(connector_transform(design, ch.connection, c.a.module, c.a), T)


def connectors_between(design: Design, a: LinkRef, b: LinkRef, skip: int | None = None) -> list[int]:
    """Connections on one chain of connections from link a to link b."""
    frontier = [(a, [])]
    seen = {a}
    while frontier:
        x, path = frontier.pop(0)
        if x == b:
            return path
        for ci, c in enumerate(design.connections):
            if ci == skip:
                continue
            for near, far in ((c.a, c.b), (c.b, c.a)):
                if _connector_link(design, near) == x:
                    y = _connector_link(design, far)
                    if y not in seen:
                        seen.add(y)
                        frontier.append((y, path + [ci]))
    return []


def check_new_connection(before: Design, candidate: Design) -> Design:
    """Accept the last connection of ``candidate`` if its loop closes."""
    c = candidate.connections[-1]
    mol_a = next(m for m in before.molecules if c.a.module in m)
    if c.b.module not in mol_a:
        # Two molecules become one: the second keeps no root of its own and
        # is moved onto the first.
        mol_b = next(m for m in before.molecules if c.b.module in m)
        roots = tuple((r, T) for r, T in candidate.roots if r not in mol_b)
        return candidate._replace(roots=roots)
    model = model_of(candidate)
    last = len(candidate.connections) - 1
    chord = next(ch for ch in model.chords if ch.connection == last)
    where = f"connect {c.a} to {c.b}"
    if chord.rigid:  # compare along the connections alone: no joint value enters
        T_path = rigid_path_transform(candidate, model.links[chord.link_a], model.links[chord.link_b], skip=last)
        d, ang = _se3.pose_error(chord.T_A_B, T_path)
        if d <= tol.position and ang <= tol.angle:
            return candidate
        ks = closing_twists(candidate, c.a, c.b, T_path)
        if ks:
            hint = f"; twist {', '.join(map(str, ks))} would close it"
        else:
            changes = _closing_changes(candidate, chord, model)
            labels = {j.index: lab for j, lab in candidate.layout.joint_labels.items() if j.kind == "connector"}
            if changes:
                ci, k, k2 = changes[0]
                cc = candidate.connections[ci]
                hint = (f"; no twist of this connector closes it, but twist {k} on {labels[ci]} ({cc.a}-{cc.b}) "
                        f"with twist {k2} here would")
            else:
                hint = "; no twist of this connector (or of one other connector on the loop) closes it"
        raise LoopClosureError(
            f"{where}: this loop holds only rigid links and its port frames are {_describe_error(d, ang)}{hint}",
            d, ang, ks,
        )
    poses = model.fk(candidate.q_vector())
    d, ang = _se3.pose_error(poses[chord.link_a] @ chord.T_A_B, poses[chord.link_b])
    q, err = solve_closure(model, candidate.q_vector(), held=())
    if err > tol.closure * 10:
        raise LoopClosureError(
            f"{where}: no joint values within limits close this loop (best residual {err:.3g}; "
            f"port frames now {_describe_error(d, ang)})",
            d, ang, [],
        )
    return candidate.with_q_vector(q)
