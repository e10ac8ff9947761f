"""A design's kinematics: the design compiled to a kinematic model, and its loops.

``compile_design`` walks the design's links (a spanning forest: internal
joints, then connections) into ``designer.kinematics.KinematicModel``'s flat
arrays; connections that close loops become its chords. The loop checks of
the design's edits (``Design.connect``, ``Design.set_joint_values``) are
here: a rigid loop must meet, a loop through joints is solved.

This module never imports ``_design`` (which imports it): it reads a design
through its attributes (``catalog``, ``layout``, ``connections``, ...).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from ..geometry import _se3
from ..geometry._tolerance import tol
from ..kinematics._model import (
    K_MAX,
    Chord,
    KinematicModel,
    _describe_error,
    solve_closure,
)
from ._errors import EditError, LoopClosureError
from ._forest import UnionFind
from ._parts import Connection, LinkRef, PortRef

Design = Any  # a designer.model.Design (its module imports this one)


def _connector_link(design: Design, ref: PortRef) -> LinkRef:
    t = design.type_of(ref.module)
    return LinkRef(ref.module, t.link_index(t.port(ref.port).link))


def _type_tables(t) -> tuple[tuple[tuple[int, int], ...], tuple[int, ...], dict[int, int]]:
    """A module type's numbers that compiling asks per module: each joint's
    (parent, child) link indices and the offset of its first axis in the
    module's axes, and each port's link index. A pure function of the
    (immutable) type, kept with the type as _DOCKED keeps its entries."""
    hit = _TYPE_TABLES.get(id(t))
    if hit is None or hit[0] is not t:
        joint_links = tuple((t.link_index(j.parent), t.link_index(j.child)) for j in t.joints)
        bases, k = [], 0
        for j in t.joints:
            bases.append(k)
            k += len(j.axes)
        port_link = {p.number: t.link_index(p.link) for p in t.ports}
        if len(_TYPE_TABLES) >= 1024:
            _TYPE_TABLES.clear()
        hit = _TYPE_TABLES[id(t)] = (t, (joint_links, tuple(bases), port_link))
    return hit[1]


_TYPE_TABLES: dict[int, tuple] = {}


def _link_tree(design: Design):
    """Spanning forest over links, and the loop-closing connections (chords).

    First, connections alone: one that joins links already joined by
    connections closes a *rigid loop* (its cycle holds only rigid links, in
    whatever order the connections were made). Then the tree proper:
    internal joints first, then the other connections in design order; one
    that joins links already joined closes a loop through joints.

    Links are numbered as ``design.layout.links`` lists them (modules in
    design order, each module's links in type order)."""
    cat = design.catalog
    links = design.layout.links
    first: dict[str, int] = {}  # module id -> the position of its link 0
    tables: dict[str, tuple] = {}  # module id -> its type's _type_tables
    k = 0
    for m in design.modules:
        t = cat[m.type]
        first[m.id], tables[m.id] = k, _type_tables(t)
        k += len(t.links)
    assert k == len(links)

    def end(ref: PortRef) -> int:
        return first[ref.module] + tables[ref.module][2][ref.port]

    conn_ends = [(end(c.a), end(c.b)) for c in design.connections]
    rigid_uf = UnionFind(len(links))
    rigid = {ci for ci, (u, v) in enumerate(conn_ends) if not rigid_uf.union(u, v)}
    edges = []  # (u, v, kind, data)
    for m in design.modules:
        f = first[m.id]
        for ji, (pa, ch) in enumerate(tables[m.id][0]):
            edges.append((f + pa, f + ch, "internal", (m.id, ji)))
    edges += [(u, v, "connector", ci) for ci, (u, v) in enumerate(conn_ends) if ci not in rigid]
    uf = UnionFind(len(links))
    tree, chords = [], []
    for e in edges:
        (tree if uf.union(e[0], e[1]) else chords).append(e)
    chords += [(u, v, "connector", ci) for ci, (u, v) in enumerate(conn_ends) if ci in rigid]
    return links, first, tree, chords, rigid, conn_ends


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
    key = (id(tn), near.port, id(tf), far.port, c.twist)
    hit = _DOCKED.get(key)
    if hit is None or hit[0] is not tn or hit[1] is not tf:
        if len(_DOCKED) >= 4096:
            _DOCKED.clear()
        hit = _DOCKED[key] = (tn, tf, _se3.docking_transform(tn.port(near.port).matrix, tf.port(far.port).matrix,
                                                             c.twist))
    return hit[2].copy()


# T_A_B of a docking, by (type A, port, type B, port, twist): a pure function of the (immutable) types, the same
# for every design that docks them so (compile_design asks it once per connection of every candidate of a
# search). The types are kept with it, so an id is not reused while its entry is here.
_DOCKED: dict[tuple, tuple] = {}


def compile_design(design: Design) -> KinematicModel:
    links, first, tree, chord_edges, rigid_chords, conn_ends = _link_tree(design)
    n = len(links)
    adj: list[list[tuple[int, str, object, bool]]] = [[] for _ in range(n)]
    for u, v, kind, data in tree:
        adj[u].append((v, kind, data, True))  # walked u -> v (forward)
        adj[v].append((u, kind, data, False))
    axis_start = {m: s.start for m, s in design.layout.axis_slices.items()}

    # Rows by link position (layout order), filled as the walk reaches each
    # link, then put in walk order: a link's row holds the edge into it.
    eye = np.eye(4)
    pre = np.broadcast_to(eye, (n, 4, 4)).copy()
    post = pre.copy()
    scr = np.zeros((n, K_MAX, 6))
    qix = np.full((n, K_MAX), -1, dtype=int)
    via = np.full(n, -1, dtype=int)
    order: list[int] = []
    parent_of = [-2] * n  # -2: not reached yet; -1: a root
    # The axes of the tree edge into each link and its depth: a chord's axes
    # are those on the tree path between its ends (walked up to their common
    # ancestor, once per chord; a set per link would cost the depth each).
    edge_axes: list[tuple[int, ...]] = [()] * n
    depth = [0] * n
    root_pose = design.root_poses
    for root_mod, _ in design.roots:
        start = first[root_mod]
        order.append(start)
        parent_of[start] = -1
        pre[start] = root_pose[root_mod]
        queue = deque([start])
        while queue:
            u = queue.popleft()
            for v, kind, data, forward in adj[u]:
                if parent_of[v] != -2:
                    continue
                parent_of[v] = u
                if kind == "internal":
                    mod, ji = data
                    t = design.type_of(mod)
                    j = t.joints[ji]
                    base = axis_start[mod] + _type_tables(t)[1][ji]
                    k = len(j.axes)
                    idx = range(base, base + k)
                    if forward:
                        scr[v, :k] = j.twists
                        qix[v, :k] = idx
                        post[v] = j.home_matrix
                    else:
                        scr[v, :k] = -j.twists[::-1]
                        qix[v, :k] = idx[::-1]
                        pre[v] = _se3.inv(j.home_matrix)
                    edge_axes[v] = tuple(idx)
                else:
                    c = design.connections[data]
                    near = c.a if conn_ends[data][0] == u else c.b
                    pre[v] = connector_transform(design, data, near.module, near)
                    via[v] = data
                depth[v] = depth[u] + 1
                order.append(v)
                queue.append(v)
    if len(order) != n:
        missing = [design.layout.link_labels[links[i]] for i in range(n) if parent_of[i] == -2]
        raise EditError(f"links {', '.join(missing)} belong to no molecule with a root")
    new_index = [0] * n
    for k, old in enumerate(order):
        new_index[old] = k
    link_list = tuple(links[i] for i in order)
    link_labels = design.layout.link_labels
    labels = tuple(link_labels[l] for l in link_list)
    chords = []
    for u, v, kind, data in chord_edges:
        if kind == "internal":
            raise EditError("an internal joint closes a loop; the module type's links are not a tree")
        c = design.connections[data]
        T_A_B = connector_transform(design, data, c.a.module, c.a)
        assert u == conn_ends[data][0]
        rigid = data in rigid_chords
        axes = () if rigid else _path_axes(u, v, parent_of, depth, edge_axes)  # the axes on the path between them
        chords.append(Chord(data, new_index[u], new_index[v], T_A_B, rigid=rigid, axes=axes))
    ix = np.array(order, dtype=int)
    return KinematicModel(
        links=link_list,
        labels=labels,
        parent=np.array([new_index[parent_of[i]] if parent_of[i] >= 0 else -1 for i in order], dtype=int),
        pre=pre[ix],
        screws=scr[ix],
        qidx=qix[ix],
        post=post[ix],
        chords=tuple(chords),
        n_axes=design.n_axes,
        axis_names=design.layout.axis_names,
        limits=design.axis_limits(),
        index={l: k for k, l in enumerate(link_list)},
        via=via[ix],
    )


def _path_axes(u: int, v: int, parent_of: list[int], depth: list[int],
               edge_axes: list[tuple[int, ...]]) -> tuple[int, ...]:
    """The axes on the tree path between links ``u`` and ``v`` (sorted): those
    of the edges from each up to their common ancestor (or to their roots,
    if they hang from different roots)."""
    axes: set[int] = set()
    while u != v and u >= 0 and v >= 0:
        if depth[u] >= depth[v]:
            axes.update(edge_axes[u])
            u = parent_of[u]
        else:
            axes.update(edge_axes[v])
            v = parent_of[v]
    for w in (u, v):  # different trees: the rest of each path up to its root
        while w >= 0 and u != v:
            axes.update(edge_axes[w])
            w = parent_of[w]
    return tuple(sorted(axes))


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
