"""Every non-isomorphic tree assembly of 1 to N modules, each exactly once.

Generation is by canonical augmentation (McKay's canonical construction
path), depth first:

- a tree of n + 1 modules has one *canonical parent*: the tree without its
  canonical leaf, the last module of its canonical labelling's pre-order
  (``_canonical.py``; a leaf, and never the root, which comes first);
- each accepted tree P is extended by one module in every way (a new module
  of an allowed type, by any of its ports that mates with a free port of P,
  with every twist); a child C is kept only if its canonical leaf's removal
  gives P's canonical form back, and only once among P's children (the
  children of one parent that are the same robot differ by an automorphism
  of P; a set local to P keeps the first).

Why each robot comes out exactly once: by induction on n. Every tree C of
n + 1 modules has a canonical parent class, which (induction) is produced
exactly once, as P; attaching to P the leaf that C's canonical leaf
corresponds to gives a tree isomorphic to C, whose canonical parent is P:
so C is produced. It is produced only from P (any other tree of n modules is
not its canonical parent) and only once among P's children. Nothing is
collected and deduplicated globally; memory is the current path's children.

Filters that are closed under removing a leaf keep this exact: the type
counts, the allowed twists (below) and ``collision_free`` (an assembly that
interpenetrates at home pose still does with a module more; removing one
never creates a contact).

Twists. A connector's twist must be allowed by both types (``twists``) and
by the run (``twists=0``: only 0). With symmetric types a robot has several
labellings whose twists differ (a symmetry adds its offsets), so a robot is
kept when *some* labelling has every twist allowed (a small dynamic
programme over the tree), and it is written in such a labelling. For a cube
with its 24 rotations every twist can be undone by turning the cube about
the connector, so ``twists=0`` and ``all`` give the same robots.

The fast path. When the robot is rooted and no type has a symmetry but the
identity (the built-in catalog), a tree's canonical labelling is its
pre-order with each module's children in the order of its ports (nothing
else can be permuted: every child hangs from a port of its own). Its
canonical leaf is then the last module of that pre-order, so the children
of P that pass the test above are exactly P extended at a free port of a
module on its rightmost path (root to last module) above every port that
already holds a child of that module: they are generated directly, already
in canonical form, with no labelling computed and no test made. The hash is
made from the form's JSON written out piece by piece (the same bytes as
``form_hash``). ``tests/test_enumerate_fast.py`` checks it robot by robot
against the general construction.

Subtrees. The trees at one depth of the augmentation tree root independent
subtrees (``plan`` / ``subtree_robots``): ``_enumerate_run.py`` hands them
to Dask workers and merges what they write.

Roots. By default (``rooted``) the root, the module welded to the ground,
is part of the robot (as in the canonical form): an arm on its base and the
same arm standing on its tip are two robots. ``rooted=False`` counts free
assemblies.
"""

from __future__ import annotations

import json
import time
from bisect import bisect_left
from dataclasses import dataclass, field
from hashlib import sha256
from typing import Iterator, Sequence

import numpy as np

from ..model import Catalog, Connection, Design, DesignerError, Module, PortRef
from ..model._parts import IDENTITY, as_matrix_tuple
from ._canonical import _adjacency, _Groups, _tree_labelling, form_hash
from ._symmetry import Symmetry

__all__ = ["EnumeratedRobot", "enumerate_robots", "count_robots", "assembly_design", "admissible_labelling",
           "make_run", "plan", "subtree_robots"]


@dataclass(frozen=True)
class EnumeratedRobot:
    """One robot: its canonical hash, and a labelled tree (types by index,
    connections ``(parent, port, child, port, twist)``, root 0) whose twists
    are all allowed."""

    hash: str
    types: tuple[str, ...]
    conns: tuple[tuple[int, int, int, int, int], ...]

    @property
    def n_modules(self) -> int:
        return len(self.types)

    def design(self, catalog: Catalog, T_world_root=None) -> Design:
        return assembly_design(self.types, self.conns, catalog, T_world_root)


def assembly_design(types: Sequence[str], conns, catalog: Catalog, T_world_root=None) -> Design:
    """A Design from a labelled tree (no edit checks: the caller has made them)."""
    ids = [f"m{i + 1}" for i in range(len(types))]
    root = IDENTITY if T_world_root is None else as_matrix_tuple(np.asarray(T_world_root, dtype=float))
    return Design(
        modules=tuple(Module(i, t) for i, t in zip(ids, types)),
        connections=tuple(Connection(PortRef(ids[a], p), PortRef(ids[b], q), int(k)) for a, p, b, q, k in conns),
        roots=((ids[0], root),),
        joint_values=tuple((i, (0.0,) * catalog[t].n_axes) for i, t in zip(ids, types) if catalog[t].n_axes),
        catalog=catalog,
    )


@dataclass
class _Run:
    catalog: Catalog
    types: tuple[str, ...]
    max_modules: int
    twist_filter: frozenset[int]
    collision_free: bool
    rooted: bool
    root_types: tuple[str, ...]
    max_counts: dict[str, int]
    groups: _Groups
    meshes: object = None
    allowed: dict = field(default_factory=dict)
    trivial: dict = field(default_factory=dict)
    fast: bool = False  # rooted, every type without symmetry: children made directly (see the module doc)
    ports: dict = field(default_factory=dict)  # type -> its port numbers
    mates_of: dict = field(default_factory=dict)  # (type, port) -> [(type, port, twists allowed)]
    tjson: dict = field(default_factory=dict)  # type -> its name as JSON

    def allowed_twists(self, ta: str, tb: str) -> frozenset[int]:
        key = (ta, tb)
        a = self.allowed.get(key)
        if a is None:
            a = self.allowed[key] = frozenset(self.catalog[ta].twists) & frozenset(self.catalog[tb].twists) & self.twist_filter
        return a

    def is_trivial(self, t: str) -> bool:
        v = self.trivial.get(t)
        if v is None:
            v = self.trivial[t] = len(self.groups(t)) == 1
        return v


def admissible_labelling(types, conns, groups, allowed) -> list[Symmetry] | None:
    """Symmetries (one per module) under which every connector's twist is in
    ``allowed(type_a, type_b)``, or None if there are none. ``conns`` is a
    tree rooted at module 0, each ``(parent, port, child, port, twist)``."""
    n = len(types)
    kids: list[list] = [[] for _ in range(n)]
    for a, p, b, q, k in conns:
        kids[a].append((p, b, q, k))
    order = [0]
    for m in order:
        order.extend(b for _, b, _, _ in kids[m])
    ok: list[list[bool]] = [None] * n  # ok[m][gi]
    pick: list[list[dict]] = [None] * n
    for m in reversed(order):
        G = groups(types[m])
        okm, pm = [], []
        for g in G:
            good, choice = True, {}
            for p, c, q, k in kids[m]:
                A = allowed(types[m], types[c])
                H = groups(types[c])
                hit = next((hi for hi, h in enumerate(H) if ok[c][hi] and (k + g.add[p] + h.add[q]) % 4 in A), None)
                if hit is None:
                    good = False
                    break
                choice[c] = hit
            okm.append(good)
            pm.append(choice)
        ok[m], pick[m] = okm, pm
    if not any(ok[0]):
        return None
    out: list = [None] * n
    out[0] = ok[0].index(True)
    for m in order:
        for c, hi in pick[m][out[m]].items():
            out[c] = hi
    return [groups(types[m])[gi] for m, gi in enumerate(out)]


def _relabel(conns, syms):
    return tuple((a, syms[a].perm[p], b, syms[b].perm[q], (k + syms[a].add[p] + syms[b].add[q]) % 4)
                 for a, p, b, q, k in conns)


class _Tree:
    __slots__ = ("types", "conns", "used", "key")

    def __init__(self, types, conns, used, key=None):
        self.types = types
        self.conns = conns
        self.used = used  # set of (module, port)
        self.key = key


def _labelling(run: _Run, types, conns):
    n = len(types)
    adj = _adjacency(n, conns)
    code = {t: i for i, t in enumerate(sorted(set(types)))}  # as canonical_form codes a molecule's types
    if run.rooted:
        return _tree_labelling(0, types, adj, run.groups, code)
    return min((_tree_labelling(r, types, adj, run.groups, code) for r in range(n)), key=lambda lab: lab.key)


def _without(types, conns, leaf):
    """The tree without module ``leaf`` (a leaf), indices closed up."""
    keep = [i for i in range(len(types)) if i != leaf]
    new = {old: i for i, old in enumerate(keep)}
    return (tuple(types[i] for i in keep),
            [(new[a], p, new[b], q, k) for a, p, b, q, k in conns if a != leaf and b != leaf])


def _admissible(run: _Run, types, conns) -> bool:
    if all(run.is_trivial(t) for t in types) or all(len(run.allowed_twists(types[a], types[b])) == 4
                                                    for a, _, b, _, _ in conns):
        return all(k in run.allowed_twists(types[a], types[b]) for a, _, b, _, k in conns)
    return admissible_labelling(types, conns, run.groups, run.allowed_twists) is not None


def _robot(run: _Run, lab) -> EnumeratedRobot:
    """The robot of a canonical labelling, written with allowed twists."""
    types, conns = lab.types, lab.conns
    form = {"format": "modular-designer/canonical", "version": 1, "rooted": run.rooted, "molecules": [lab.as_dict()]}
    h = form_hash(form)
    if not all(k in run.allowed_twists(types[a], types[b]) for a, _, b, _, k in conns):
        syms = admissible_labelling(types, conns, run.groups, run.allowed_twists)
        conns = tuple(sorted(_relabel(conns, syms)))
    return EnumeratedRobot(h, tuple(types), tuple(conns))


def _collides(run: _Run, types, conns) -> bool:
    from ..model import model_of
    from ..physics import collision_model_of

    d = assembly_design(types, conns, run.catalog)
    return collision_model_of(d, run.meshes).any_contact(model_of(d).fk(d.q_vector()))


def _mates(run: _Run, ta: str, pa: int, tb: str, pb: int) -> bool:
    a, b = run.catalog[ta].port(pa), run.catalog[tb].port(pb)
    return (a.connector, a.size) == (b.connector, b.size) and run.catalog.genders_mate(a.gender, b.gender)


def make_run(catalog: Catalog, types: Sequence[str], max_modules: int, *, twists: str | Sequence[int] = "all",
             collision_free: bool = False, rooted: bool = True, root_types: Sequence[str] | None = None,
             max_counts: dict[str, int] | None = None, meshes=None, general: bool = False) -> _Run:
    """The checked parameters of one enumeration (``enumerate_robots``'s).
    ``general`` turns the fast path off (tests compare the two)."""
    types = tuple(dict.fromkeys(types))
    for t in types:
        if t not in catalog:
            raise DesignerError(f"unknown module type {t!r} (catalog: {', '.join(catalog.names)})")
    for t in root_types or ():
        if t not in types:
            raise DesignerError(f"root type {t!r} is not one of the types ({', '.join(types)})")
    if max_modules < 1:
        raise DesignerError(f"the number of modules must be at least 1, got {max_modules}")
    if twists in ("all", None):
        tf = frozenset(range(4))
    elif twists in (0, "0"):
        tf = frozenset([0])
    else:
        tf = frozenset(int(k) for k in twists)
        if not tf or not tf <= {0, 1, 2, 3}:
            raise DesignerError(f"twists must be 'all', 0, or quarter turns 0-3, got {twists!r}")
    run = _Run(catalog, types, max_modules, tf, collision_free, rooted, tuple(dict.fromkeys(root_types or types)),
               dict(max_counts or {}), _Groups(catalog, meshes), meshes)
    for t in types:
        run.groups(t)  # a bad symmetry is refused before any output
    run.fast = rooted and not general and all(run.is_trivial(t) for t in types)
    for t in types:
        run.ports[t] = tuple(catalog[t].port_numbers)
        run.tjson[t] = json.dumps(t)
    for t in types:
        for p in run.ports[t]:
            run.mates_of[(t, p)] = [(u, q, tuple(sorted(run.allowed_twists(t, u)))) for u in types
                                    for q in run.ports[u] if _mates(run, t, p, u, q) and run.allowed_twists(t, u)]
    return run


def enumerate_robots(catalog: Catalog, types: Sequence[str], max_modules: int, *, twists: str | Sequence[int] = "all",
                     collision_free: bool = False, rooted: bool = True, root_types: Sequence[str] | None = None,
                     max_counts: dict[str, int] | None = None, meshes=None,
                     general: bool = False) -> Iterator[EnumeratedRobot]:
    """Every non-isomorphic tree assembly of 1 to ``max_modules`` modules of
    ``types``, each once (see the module doc), depth first.

    ``twists``: "all" (each type's twists), 0 or "0" (twist 0 only), or a
    list of quarter turns. ``root_types``: types the root may have (default
    all of ``types``). ``max_counts``: most modules of a type."""
    run = make_run(catalog, types, max_modules, twists=twists, collision_free=collision_free, rooted=rooted,
                   root_types=root_types, max_counts=max_counts, meshes=meshes, general=general)
    for r, node in _tops(run):
        yield r
        yield from _descend(run, node)


def _tops(run: _Run) -> list:
    """The one-module robots, each with its tree."""
    out = []
    firsts = run.root_types if run.rooted else run.types
    for t in dict.fromkeys(firsts):
        if run.max_counts.get(t, 1) < 1:
            continue
        if run.collision_free and _collides(run, (t,), []):
            continue
        if run.fast:
            node = _FNode((t,), [], [], run.tjson[t], [_NONE], [_NONE], [0], {t: 1})
            form = {"format": "modular-designer/canonical", "version": 1, "rooted": True,
                    "molecules": [{"modules": [t], "connections": []}]}
            out.append((EnumeratedRobot(form_hash(form), (t,), ()), node))
            continue
        tree = _Tree((t,), [], frozenset())
        lab = _labelling(run, tree.types, tree.conns)
        tree.key = lab.key
        out.append((_robot(run, lab), tree))
    return out


def _descend(run: _Run, node) -> Iterator[EnumeratedRobot]:
    """The robots below ``node`` in the augmentation tree (not ``node``'s own), depth first."""
    if node is None or len(node.types) >= run.max_modules:
        return
    kids = _fast_kids(run, node) if run.fast else _kids(run, node)
    for r, _ in kids:
        yield r
    for _, child in kids:
        if child is not None:
            yield from _descend(run, child)


# ------------------------------------------------------------ subtrees
def plan(run: _Run, min_subtrees: int = 64, max_subtrees: int = 4096) -> tuple[list[EnumeratedRobot], list[tuple]]:
    """Split the augmentation tree: the robots above the cut (listed here),
    and the trees at the cut, each as ``(types, conns)``, whose subtrees
    (``subtree_robots``) hold every other robot once. The cut is the
    shallowest depth with at least ``min_subtrees`` trees (or the last depth
    with children), never one with more than ``max_subtrees``: it depends on
    the enumeration only, not on the workers."""
    above: list[EnumeratedRobot] = []
    level = _tops(run)
    while True:
        depth = len(level[0][1].types) if level else run.max_modules
        if len(level) >= min_subtrees or depth >= run.max_modules - 1 or not level:
            break
        nxt = [kid for _, node in level for kid in (_fast_kids(run, node) if run.fast else _kids(run, node))]
        if len(nxt) > max_subtrees:
            break
        above.extend(r for r, _ in level)
        level = nxt
    return above + [r for r, _ in level], [_node_key(node) for _, node in level]


def subtree_robots(run: _Run, key: tuple) -> Iterator[EnumeratedRobot]:
    """The robots strictly below the tree ``key`` (from ``plan``)."""
    return _descend(run, _node_of(run, key))


def _node_key(node) -> tuple:
    return (tuple(node.types), tuple(tuple(c) for c in node.conns))


def _node_of(run: _Run, key: tuple):
    types, conns = tuple(key[0]), [tuple(c) for c in key[1]]
    if run.fast:
        n = len(types)
        entry, maxc, parent = [_NONE] * n, [_NONE] * n, [-1] * n
        for a, p, b, q, _ in conns:
            entry[b], parent[b] = q, a
            maxc[a] = max(maxc[a], p)
        path = [n - 1]
        while parent[path[-1]] >= 0:
            path.append(parent[path[-1]])
        counts: dict[str, int] = {}
        for t in types:
            counts[t] = counts.get(t, 0) + 1
        return _FNode(types, conns, [_conn_json(c) for c in conns], ",".join(run.tjson[t] for t in types), entry, maxc,
                      path[::-1], counts)
    used = frozenset((a, p) for a, p, _, _, _ in conns) | frozenset((b, q) for _, _, b, q, _ in conns)
    tree = _Tree(types, conns, used)
    tree.key = _labelling(run, types, conns).key
    return tree


# ------------------------------------------------------------ the fast path
_NONE = -(1 << 62)  # no port
_HEAD = '{"format":"modular-designer/canonical","molecules":[{"connections":['
_TAIL = ']}],"rooted":true,"version":1}'


def _conn_json(c) -> str:
    return "[%d,%d,%d,%d,%d]" % tuple(c)


class _FNode:
    """A tree in canonical form (fast path): types and sorted connections in
    canonical pre-order, each connection's JSON, the types' JSON, each
    module's entry port and largest child port, the rightmost path, the type counts."""

    __slots__ = ("types", "conns", "cstr", "mstr", "entry", "maxc", "path", "counts")

    def __init__(self, types, conns, cstr, mstr, entry, maxc, path, counts):
        self.types, self.conns, self.cstr, self.mstr = types, conns, cstr, mstr
        self.entry, self.maxc, self.path, self.counts = entry, maxc, path, counts


_new_robot = object.__new__
_set = object.__setattr__


def _fast_kids(run: _Run, nd: _FNode) -> list:
    """``nd``'s children in the augmentation tree, each with its robot (no
    tree when it is at the largest size): a new module at a free port above
    every child port of a module on the rightmost path (see the module doc)."""
    n = len(nd.types)
    last = n + 1 >= run.max_modules
    out = []
    append = out.append
    limits = run.max_counts
    counts = nd.counts
    mates_of = run.mates_of
    collide = run.collision_free
    for depth, v in enumerate(nd.path):
        tv = nd.types[v]
        pos = bisect_left(nd.conns, (v + 1,))
        left, right = nd.cstr[:pos], nd.cstr[pos:]
        pre = _HEAD + "".join(c + "," for c in left)
        post = "".join("," + c for c in right) + '],"modules":[' + nd.mstr + ","
        cpre, cpost = tuple(nd.conns[:pos]), tuple(nd.conns[pos:])
        above, entry = nd.maxc[v], nd.entry[v]
        for p in run.ports[tv]:
            if p <= above or p == entry:
                continue
            for u, q, ks in mates_of[(tv, p)]:
                if u in limits and counts.get(u, 0) >= limits[u]:
                    continue
                types = nd.types + (u,)
                tail = post + run.tjson[u] + _TAIL
                for k in ks:
                    cs = "[%d,%d,%d,%d,%d]" % (v, p, n, q, k)
                    conns = cpre + ((v, p, n, q, k),) + cpost
                    if collide and _collides(run, types, conns):
                        continue
                    r = _new_robot(EnumeratedRobot)
                    _set(r, "hash", sha256((pre + cs + tail).encode()).hexdigest()[:16])
                    _set(r, "types", types)
                    _set(r, "conns", conns)
                    if last:
                        append((r, None))
                        continue
                    maxc = nd.maxc + [_NONE]
                    maxc[v] = p
                    c2 = dict(counts)
                    c2[u] = c2.get(u, 0) + 1
                    append((r, _FNode(types, list(conns), left + [cs] + right, nd.mstr + "," + run.tjson[u],
                                      nd.entry + [q], maxc, nd.path[:depth + 1] + [n], c2)))
    return out


# ------------------------------------------------------------ the general construction
def _kids(run: _Run, parent: _Tree) -> list:
    """``parent``'s children in the augmentation tree, each with its robot."""
    n = len(parent.types)
    cat = run.catalog
    counts: dict[str, int] = {}
    for t in parent.types:
        counts[t] = counts.get(t, 0) + 1
    seen: set = set()
    children = []
    for m in range(n):
        tm = parent.types[m]
        for p in cat[tm].port_numbers:
            if (m, p) in parent.used:
                continue
            for u in run.types:
                if counts.get(u, 0) >= run.max_counts.get(u, 1 << 30):
                    continue
                for q in cat[u].port_numbers:
                    if not _mates(run, tm, p, u, q):
                        continue
                    # Between two types without symmetry no relabelling changes the twist: only allowed ones.
                    ks = run.allowed_twists(tm, u) if run.is_trivial(tm) and run.is_trivial(u) else range(4)
                    for k in sorted(ks):
                        types = parent.types + (u,)
                        conns = parent.conns + [(m, p, n, q, k)]
                        if not _admissible(run, types, conns):
                            continue
                        lab = _labelling(run, types, conns)
                        if lab.key in seen:
                            continue
                        leaf = lab.order[-1]
                        if leaf != n:
                            t2, c2 = _without(types, conns, leaf)
                            if _labelling(run, t2, c2).key != parent.key:
                                continue
                        seen.add(lab.key)
                        if run.collision_free and _collides(run, types, conns):
                            continue
                        child = _Tree(types, conns, parent.used | {(m, p), (n, q)}, lab.key)
                        children.append((_robot(run, lab), child))
    return children


def count_robots(catalog: Catalog, types: Sequence[str], max_modules: int, **kw) -> dict[int, int]:
    """How many robots of each size ``enumerate_robots`` lists."""
    counts = {n: 0 for n in range(1, max_modules + 1)}
    for r in enumerate_robots(catalog, types, max_modules, **kw):
        counts[r.n_modules] += 1
    return counts


def timed_counts(catalog: Catalog, types: Sequence[str], max_modules: int, **kw) -> tuple[dict[int, int], float]:
    t0 = time.perf_counter()
    c = count_robots(catalog, types, max_modules, **kw)
    return c, time.perf_counter() - t0
