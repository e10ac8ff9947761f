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

from collections import deque
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import _se3
from ._design import Connection, Design, LinkRef, PortRef
from ._errors import EditError, LoopClosureError
from ._forest import UnionFind
from ._tolerance import tol

K_MAX = 3  # most axes any internal joint has (spherical)
FK_CHUNK = 512  # configurations per batched walk (bench/bench_fk.py measures the effect)


def _screw_frame(S: np.ndarray) -> tuple[np.ndarray, int, float]:
    """A frame G with exp([S] t) = G J(t) G^-1, J a z rotation (with pitch h
    times t along z) for |w| = 1, or a z translation for w = 0."""
    w, v = S[:3], S[3:]
    nw = np.linalg.norm(w)
    if nw > 0.5:
        z = w / nw
        h = float(z @ v)
        origin = np.cross(z, v)  # the point on the axis closest to the origin
        kind = 1
    else:
        z = v / np.linalg.norm(v)
        h, origin, kind = 0.0, np.zeros(3), 2
    x = np.cross(z, [1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    G = np.eye(4)
    G[:3, 0], G[:3, 1], G[:3, 2], G[:3, 3] = x, y, z, origin
    return G, kind, h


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
    def _factors(self):
        """Each link's relative transform factored as
        ``A0 @ J(q_a) @ A1 @ J(q_b) @ A2 @ J(q_c) @ A3`` where J is a rotation
        about (or translation along) z: every screw exp([S] t) = G J(t) G^-1
        with G a fixed frame whose z axis is the screw axis. Padding slots
        have J = I (their q index picks an appended zero)."""
        n = self.n_links
        A = np.tile(np.eye(4), (n, K_MAX + 1, 1, 1))
        kind = np.zeros((n, K_MAX), dtype=np.int8)  # 0 none, 1 revolute, 2 prismatic
        pitch = np.zeros((n, K_MAX))
        for i in range(n):
            left = self.pre[i]
            for k in range(K_MAX):
                if self.qidx[i, k] < 0:
                    continue
                G, kd, h = _screw_frame(self.screws[i, k])
                A[i, k] = left @ G
                left = _se3.inv(G)
                kind[i, k], pitch[i, k] = kd, h
            A[i, K_MAX] = left @ self.post[i]
        # The same factors as a program per link for the batched walk. Active
        # slots come first (compile_design fills them in order).
        program = []
        for i in range(n):
            active = [k for k in range(K_MAX) if self.qidx[i, k] >= 0]
            assert active == list(range(len(active))), "active screw slots must come first"
            ops = []
            for k in active:
                after = A[i, k + 1] if k + 1 < len(active) else A[i, K_MAX]
                ops.append((int(self.qidx[i, k]), int(kind[i, k]), float(pitch[i, k]), after.copy()))
            A0 = A[i, 0] if active else A[i, 0] @ A[i, K_MAX]
            program.append((int(self.parent[i]), A0.copy(), ops))
        return A, kind, pitch, program

    @cached_property
    def _child_counts(self) -> np.ndarray:
        return np.bincount(self.parent[self.parent >= 0], minlength=self.n_links)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """T_world_link for every link: q (..., n_axes) -> (..., n_links, 4, 4).

        Two evaluation orders give the same poses: for one or a few
        configurations, all relative transforms are built at once across
        links and then composed down the tree; for a large batch, the tree is
        walked once and every step is vectorised across the batch (batch-last
        3x4 poses, one small GEMM per fixed factor)."""
        q = np.asarray(q, dtype=float)
        assert q.shape[-1] == self.n_axes, f"expected {self.n_axes} joint values, got shape {q.shape}"
        batch = q.shape[:-1]
        B = int(np.prod(batch)) if batch else 1
        flat = q.reshape(B, self.n_axes)
        if B < 8:
            out = np.stack([self._fk_one(x) for x in flat])
        else:  # chunks keep each step's arrays in cache
            buf = np.empty((self.n_links, 4, B, 4))  # [link, row, config, column]
            buf[:, 3, :, :3] = 0.0
            buf[:, 3, :, 3] = 1.0
            for k in range(0, B, FK_CHUNK):
                self._fk_batched(flat[k:k + FK_CHUNK], buf[:, :, k:k + FK_CHUNK])
            out = buf.transpose(2, 0, 1, 3)
        shape = batch + (self.n_links, 4, 4)
        return out if out.shape == shape else out.reshape(shape)

    def _fk_one(self, q: np.ndarray) -> np.ndarray:
        A, kind, pitch, _ = self._factors
        n = self.n_links
        qv = np.append(q, 0.0)[self.qidx]  # (n, K); padding picks the zero
        J = np.tile(np.eye(4), (n, K_MAX, 1, 1))
        rev = kind == 1
        c, s = np.cos(qv), np.sin(qv)
        J[..., 0, 0] = np.where(rev, c, 1.0)
        J[..., 1, 1] = J[..., 0, 0]
        J[..., 0, 1] = np.where(rev, -s, 0.0)
        J[..., 1, 0] = np.where(rev, s, 0.0)
        J[..., 2, 3] = np.where(kind == 2, qv, 0.0) + pitch * qv
        rel = A[:, 0] @ J[:, 0] @ A[:, 1] @ J[:, 1] @ A[:, 2] @ J[:, 2] @ A[:, 3]
        rel_list = list(rel)
        T = [None] * n
        for i, p in enumerate(self.parent.tolist()):
            T[i] = rel_list[i] if p < 0 else T[p] @ rel_list[i]
        return np.stack(T) if n else np.zeros((0, 4, 4))

    def _fk_batched(self, q: np.ndarray, buf: np.ndarray) -> None:
        """Poses for q (B, n_axes) into ``buf`` (n_links, 4, B, 4), [link,
        row, config, column], walking the tree once.

        A pose is kept as (3, B, 4): rows, configurations, columns. A fixed
        factor A is then one GEMM ((3B, 4) @ A), and a z rotation is one
        complex multiply: columns (x, y) viewed as x + iy turn into
        (x c + y s) + i (y c - x s) = (x + iy) e^{-i q}."""
        _, _, _, program = self._factors
        B = q.shape[0]
        rot = np.exp(-1j * q.T)  # (n_axes, B)
        qT = q.T
        cols: dict[int, np.ndarray] = {}
        pending = self._child_counts.copy()
        for i, (p, A0, ops) in enumerate(program):
            if p < 0:
                T = np.repeat(A0[None, :3, :], B, axis=0).transpose(1, 0, 2).copy()  # (3, B, 4)
            else:
                T = (cols[p].reshape(-1, 4) @ A0).reshape(3, B, 4)
                pending[p] -= 1
                if not pending[p]:
                    del cols[p]
            for a, kd, h, Ak in ops:
                if kd == 1:
                    T.view(np.complex128)[..., 0] *= rot[a]
                    if h:
                        T[..., 3] += T[..., 2] * (h * qT[a])
                else:
                    T[..., 3] += T[..., 2] * qT[a]
                T = (T.reshape(-1, 4) @ Ak).reshape(3, B, 4)
            if pending[i]:
                cols[i] = T
            buf[i, :3] = T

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
