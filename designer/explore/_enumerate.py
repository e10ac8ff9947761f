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

Roots. By default (``rooted``) the root, the module welded to the ground,
is part of the robot (as in the canonical form): an arm on its base and the
same arm standing on its tip are two robots. ``rooted=False`` counts free
assemblies.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Iterator, Sequence

import numpy as np

from ..model import Catalog, Connection, Design, DesignerError, Module, PortRef
from ..model._parts import IDENTITY, as_matrix_tuple
from ._canonical import _adjacency, _Groups, _tree_labelling, form_hash
from ._symmetry import Symmetry

__all__ = ["EnumeratedRobot", "enumerate_robots", "count_robots", "assembly_design", "admissible_labelling"]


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


def enumerate_robots(catalog: Catalog, types: Sequence[str], max_modules: int, *, twists: str | Sequence[int] = "all",
                     collision_free: bool = False, rooted: bool = True, root_types: Sequence[str] | None = None,
                     max_counts: dict[str, int] | None = None, meshes=None) -> Iterator[EnumeratedRobot]:
    """Every non-isomorphic tree assembly of 1 to ``max_modules`` modules of
    ``types``, each once (see the module doc), depth first.

    ``twists``: "all" (each type's twists), 0 or "0" (twist 0 only), or a
    list of quarter turns. ``root_types``: types the root may have (default
    all of ``types``). ``max_counts``: most modules of a type."""
    types = tuple(dict.fromkeys(types))
    for t in types:
        if t not in catalog:
            raise DesignerError(f"unknown module type {t!r} (catalog: {', '.join(catalog.names)})")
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
    run = _Run(catalog, types, max_modules, tf, collision_free, rooted, tuple(root_types or types),
               dict(max_counts or {}), _Groups(catalog, meshes), meshes)
    for t in types:
        run.groups(t)  # a bad symmetry is refused before any output
    firsts = run.root_types if rooted else types
    done_roots = set()
    for t in firsts:
        if t in done_roots or run.max_counts.get(t, 1) < 1:
            continue
        done_roots.add(t)
        tree = _Tree((t,), [], frozenset())
        lab = _labelling(run, tree.types, tree.conns)
        tree.key = lab.key
        if collision_free and _collides(run, tree.types, tree.conns):
            continue
        yield _robot(run, lab)
        yield from _extend(run, tree)


def _extend(run: _Run, parent: _Tree) -> Iterator[EnumeratedRobot]:
    n = len(parent.types)
    if n >= run.max_modules:
        return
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
                        children.append(child)
                        yield _robot(run, lab)
    seen.clear()
    for child in children:
        yield from _extend(run, child)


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
