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

from dataclasses import dataclass

import numpy as np

from . import _se3
from ._design import Design, LinkRef, PortRef
from ._errors import EditError, LoopClosureError
from ._tolerance import tol

K_MAX = 3  # most axes any internal joint has (spherical)


@dataclass(frozen=True)
class Chord:
    """A connection that closes a loop: T_world_A @ T_A_B must equal T_world_B."""

    connection: int  # index in design.connections
    link_a: int  # index into KinematicModel.links
    link_b: int
    T_A_B: np.ndarray  # docking transform from link A's frame to link B's
    rigid: bool  # the loop holds only rigid links (no joint axis on its tree path)
    axes: tuple[int, ...]  # joint axes on the tree path between A and B


@dataclass(frozen=True)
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

    @property
    def n_links(self) -> int:
        return len(self.links)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """T_world_link for every link: q (..., n_axes) -> (..., n_links, 4, 4)."""
        q = np.asarray(q, dtype=float)
        assert q.shape[-1] == self.n_axes, f"expected {self.n_axes} joint values, got shape {q.shape}"
        batch = q.shape[:-1]
        # Padding indices are -1: they pick the appended zero.
        qv = np.concatenate([q, np.zeros(batch + (1,))], -1)[..., self.qidx]  # (..., n, K)
        E = _se3.exp_twist(self.screws, qv)  # (..., n, K, 4, 4)
        rel = self.pre @ E[..., 0, :, :] @ E[..., 1, :, :] @ E[..., 2, :, :] @ self.post
        out = np.empty(batch + (self.n_links, 4, 4))
        parent = self.parent
        for i in range(self.n_links):
            p = parent[i]
            if p < 0:
                out[..., i, :, :] = rel[..., i, :, :]
            else:
                out[..., i, :, :] = out[..., p, :, :] @ rel[..., i, :, :]
        return out

    def closure_residual(self, poses: np.ndarray, chords=None) -> np.ndarray:
        """Stacked 6-vectors (rotation vector, translation) of loop errors."""
        res = []
        for c in self.chords if chords is None else chords:
            T_want = poses[c.link_a] @ c.T_A_B
            T_have = poses[c.link_b]
            E = _se3.inv(T_want) @ T_have
            res.append(np.concatenate([_se3.log_rotation(E[:3, :3]), E[:3, 3]]))
        return np.concatenate(res) if res else np.zeros(0)


def _link_tree(design: Design):
    """Spanning forest over links: internal joints first, then connections in
    design order; an edge that joins links already joined becomes a chord."""
    cat = design.catalog
    links = design.layout.links
    pos = {l: i for i, l in enumerate(links)}
    parent_uf = list(range(len(links)))

    def find(x):
        while parent_uf[x] != x:
            parent_uf[x] = parent_uf[parent_uf[x]]
            x = parent_uf[x]
        return x

    edges = []  # (u, v, kind, data)
    for m in design.modules:
        t = cat[m.type]
        for ji, j in enumerate(t.joints):
            u = pos[LinkRef(m.id, t.link_index(j.parent))]
            v = pos[LinkRef(m.id, t.link_index(j.child))]
            edges.append((u, v, "internal", (m.id, ji)))
    for ci, c in enumerate(design.connections):
        ta, tb = cat[design.module(c.a.module).type], cat[design.module(c.b.module).type]
        u = pos[LinkRef(c.a.module, ta.link_index(ta.port(c.a.port).link))]
        v = pos[LinkRef(c.b.module, tb.link_index(tb.port(c.b.port).link))]
        edges.append((u, v, "connector", ci))
    tree, chords = [], []
    for e in edges:
        ru, rv = find(e[0]), find(e[1])
        if ru == rv:
            chords.append(e)
        else:
            parent_uf[ru] = rv
            tree.append(e)
    return links, pos, tree, chords


def connector_transform(design: Design, ci: int, from_module: str) -> np.ndarray:
    """T_A_B across connection ``ci``, from the link of ``from_module``'s port."""
    c = design.connections[ci]
    near, far = (c.a, c.b) if c.a.module == from_module else (c.b, c.a)
    tn, tf = design.type_of(near.module), design.type_of(far.module)
    return _se3.docking_transform(tn.port(near.port).matrix, tf.port(far.port).matrix, c.twist)


def compile_design(design: Design) -> KinematicModel:
    cat = design.catalog
    links, pos, tree, chord_edges = _link_tree(design)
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
        queue = [start]
        while queue:
            u = queue.pop(0)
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
                    from_mod = links[u].module
                    pre[v], post[v] = connector_transform(design, data, from_mod), np.eye(4)
                    path_axes[v] = path_axes[u]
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
        T_A_B = connector_transform(design, data, links[u].module)
        axes = path_axes[u] ^ path_axes[v]  # symmetric difference: axes on the path between them
        chords.append(Chord(data, new_index[u], new_index[v], T_A_B, rigid=not axes, axes=tuple(sorted(axes))))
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
        if held:
            # Try again from the held values with the rest at the old solution.
            pass
        names = ", ".join(model.axis_names[i] for i in held) or "the joint values"
        raise EditError(
            f"the requested pose cannot close the loop(s): with {names} held, the best closure leaves a residual of "
            f"{err:.3g} (rad/m); the design is unchanged"
        )
    return design.with_q_vector(q)


def closing_twists(design: Design, a: PortRef, b: PortRef, poses) -> list[int]:
    """Twists k for which docking a to b would close at the current pose."""
    out = []
    ta, tb = design.type_of(a.module), design.type_of(b.module)
    la = (a.module, ta.link_index(ta.port(a.port).link))
    lb = (b.module, tb.link_index(tb.port(b.port).link))
    for k in range(4):
        if k not in ta.twists or k not in tb.twists:
            continue
        T = poses[la] @ _se3.docking_transform(ta.port(a.port).matrix, tb.port(b.port).matrix, k)
        if _se3.poses_agree(T, poses[lb]):
            out.append(k)
    return out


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
    chord = next(ch for ch in model.chords if ch.connection == len(candidate.connections) - 1)
    poses = model.fk(candidate.q_vector())
    T_want = poses[chord.link_a] @ chord.T_A_B
    d, ang = _se3.pose_error(T_want, poses[chord.link_b])
    where = f"connect {c.a} to {c.b}"
    if chord.rigid:
        if d <= tol.position and ang <= tol.angle:
            return candidate
        before_poses = forward_kinematics_design(before)
        ks = closing_twists(before, c.a, c.b, before_poses)
        hint = f"; twist {', '.join(map(str, ks))} would close it" if ks else "; no twist closes it"
        raise LoopClosureError(
            f"{where}: this loop holds only rigid links and its port frames are {_describe_error(d, ang)}{hint}",
            d, ang, ks,
        )
    q, err = solve_closure(model, candidate.q_vector(), held=())
    if err > tol.closure * 10:
        raise LoopClosureError(
            f"{where}: no joint values within limits close this loop (best residual {err:.3g}; "
            f"port frames now {_describe_error(d, ang)})",
            d, ang, [],
        )
    return candidate.with_q_vector(q)
