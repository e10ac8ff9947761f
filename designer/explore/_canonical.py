"""Same robot: a canonical form of a design, and its hash.

Two designs are the same robot when a relabelling of modules, together with
one symmetry of each module (``_symmetry.py``), maps one onto the other: the
same module types, the same connections once each module's symmetry has
renumbered its ports and added its offsets to the connectors' twists, and
the same module welded to the ground in each molecule. The canonical form is
a pure function of that structure:

- it holds, per molecule, the module types in a canonical order and the
  connections as ``[i, port_i, j, port_j, twist]`` between canonical indices
  (ports and twists as the chosen symmetries renumber them);
- module 0 of each molecule is its root, the module welded to the ground
  (``rooted=False`` drops that and takes the least form over all roots);
- the roots' base poses are not in it (a robot is the same robot wherever
  its base sits), nor joint values, module ids, titles or the order of edits;
- a colony is the sorted list of its molecules' forms;
- types are named, not compared by content (a catalog that redefines
  ``robmat`` gives the same hashes).

The hash is the first 16 hex digits of the SHA-256 of the form's compact
JSON (sorted keys).

Algorithm. A tree molecule is encoded bottom-up: the code of a module given
its symmetry g lists its children in the order of their (renumbered) port,
each with the child's best code for the twist it is entered with; the best
code minimises over the child's symmetries, and the root's over its own.
This is exact (subtrees are independent) and takes O(n |G| log n). A
molecule with loops is walked breadth-first from the root for every root
symmetry; each module met for the first time takes the symmetries that
minimise (twist, port) of the connector it is met through, branching where
several do; the least complete labelling wins. Both only ever choose among
equivalent labellings, so isomorphic designs get the same form.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Sequence

from ..model import Catalog, Connection, Design, DesignerError, Module, PortRef
from ._symmetry import Symmetry, symmetry_group

__all__ = ["Assembly", "CanonicalForm", "canonical_form", "canonical_hash", "canonical_design", "same_robot",
           "SameResult", "form_hash"]

MAX_BRANCHES = 200_000  # labellings a loop molecule may try before the form is refused


@dataclass
class Assembly:
    """A light molecule or colony: module types by index, connections
    ``(i, port_i, j, port_j, twist)`` and the root index of each molecule."""

    types: list[str]
    conns: list[tuple[int, int, int, int, int]]
    roots: list[int]

    @classmethod
    def of(cls, design: Design) -> tuple["Assembly", list[str]]:
        ids = [m.id for m in design.modules]
        index = {m: i for i, m in enumerate(ids)}
        conns = [(index[c.a.module], c.a.port, index[c.b.module], c.b.port, c.twist) for c in design.connections]
        return cls([m.type for m in design.modules], conns, [index[r] for r, _ in design.roots]), ids


@dataclass(frozen=True)
class Labelling:
    """One molecule's canonical labelling: ``order[i]`` is the module (index
    into the assembly) at canonical index i, ``sym[i]`` its symmetry."""

    key: tuple
    order: tuple[int, ...]
    sym: tuple[Symmetry, ...]
    types: tuple[str, ...]
    conns: tuple[tuple[int, int, int, int, int], ...]

    def as_dict(self) -> dict:
        return {"modules": list(self.types), "connections": [list(c) for c in self.conns]}


class _Groups:
    def __init__(self, catalog: Catalog, meshes=None):
        self.catalog = catalog
        self.meshes = meshes
        self._g: dict[str, tuple[Symmetry, ...]] = {}

    def __call__(self, type_name: str) -> tuple[Symmetry, ...]:
        g = self._g.get(type_name)
        if g is None:
            g = self._g[type_name] = symmetry_group(self.catalog[type_name], self.meshes)
        return g


def _adjacency(n: int, conns) -> list[list[tuple[int, int, int, int, int]]]:
    """adj[i]: (port of i, other module, its port, twist, connection index)."""
    adj: list[list] = [[] for _ in range(n)]
    for ci, (a, p, b, q, k) in enumerate(conns):
        adj[a].append((p, b, q, k, ci))
        if b != a or p != q:
            adj[b].append((q, a, p, k, ci))
    return adj


def _components(n: int, adj) -> list[list[int]]:
    seen = [False] * n
    out = []
    for s in range(n):
        if seen[s]:
            continue
        comp, stack = [], [s]
        seen[s] = True
        while stack:
            x = stack.pop()
            comp.append(x)
            for _, y, _, _, _ in adj[x]:
                if not seen[y]:
                    seen[y] = True
                    stack.append(y)
        out.append(sorted(comp))
    return out


# ------------------------------------------------------------------ trees
def _tree_labelling(root: int, types: Sequence[str], adj, groups: _Groups, type_code: dict[str, int]) -> Labelling:
    """Canonical labelling of a tree molecule rooted at ``root``."""
    # Parent pointers and a post-order, without recursion.
    parent = {root: None}
    enter = {root: None}  # (port of the module that its parent's connector uses, twist) -- child side
    order = [root]
    i = 0
    while i < len(order):
        m = order[i]
        i += 1
        for p, c, q, k, _ in adj[m]:
            if c not in parent:
                parent[c] = m
                enter[c] = q
                order.append(c)
    children: dict[int, list] = {m: [] for m in order}
    for m in order:
        for p, c, q, k, _ in adj[m]:
            if parent.get(c) == m and enter[c] == q:
                children[m].append((p, c, q, k))
    # best[c][kin] = (code string, symmetry index) for c entered with twist kin at its port enter[c].
    best: dict[int, list] = {}
    subs: dict[int, list[str]] = {}
    for m in reversed(order):
        G = groups(types[m])
        sub = []
        for g in G:
            parts = []
            for p, c, q, k in children[m]:
                parts.append((g.perm[p], c, (k + g.add[p]) % 4))
            parts.sort()
            sub.append("(" + "".join(f"{P}.{type_code[types[c]]}.{best[c][kin][0]}" for P, c, kin in parts) + ")")
        subs[m] = sub
        if m == root:
            continue
        q = enter[m]
        row = []
        for kin in range(4):
            row.append(min((f"{(kin + g.add[q]) % 4}.{g.perm[q]}.{sub[gi]}", gi) for gi, g in enumerate(G)))
        best[m] = row
    G = groups(types[root])
    code, gi = min((f"{type_code[types[root]]}.{s}", gi) for gi, s in enumerate(subs[root]))
    # Unfold the code into a labelling: pre-order, children by renumbered port.
    out_order, out_sym, conns = [], [], []
    stack = [(root, gi, None)]
    while stack:
        m, gi, link = stack.pop()
        idx = len(out_order)
        g = groups(types[m])[gi]
        out_order.append(m)
        out_sym.append(g)
        if link is not None:
            pi, P, Q, kk = link
            conns.append((pi, P, idx, Q, kk))
        kids = []
        for p, c, q, k in children[m]:
            kin = (k + g.add[p]) % 4
            cgi = best[c][kin][1]
            h = groups(types[c])[cgi]
            kids.append((g.perm[p], c, cgi, h.perm[q], (kin + h.add[q]) % 4))
        kids.sort()
        for P, c, cgi, Q, kk in reversed(kids):  # first child on top of the stack
            stack.append((c, cgi, (idx, P, Q, kk)))
    lab_types = tuple(types[m] for m in out_order)
    # The code names types by their rank among the molecule's types: the key carries the names too.
    return Labelling(("t", tuple(sorted(type_code)), code), tuple(out_order), tuple(out_sym), lab_types,
                     tuple(sorted(conns)))


# ------------------------------------------------------------------ loops
def _loop_labelling(root: int, types: Sequence[str], adj, comp_conns, groups: _Groups) -> Labelling:
    """Canonical labelling of a molecule with loops, rooted at ``root`` (see the module doc)."""
    best = [None]
    branches = [0]

    def finish(order, sym):
        idx = {m: i for i, m in enumerate(order)}
        conns = []
        for a, p, b, q, k in comp_conns:
            ga, gb = sym[idx[a]], sym[idx[b]]
            e1 = (idx[a], ga.perm[p])
            e2 = (idx[b], gb.perm[q])
            kk = (k + ga.add[p] + gb.add[q]) % 4
            lo, hi = min(e1, e2), max(e1, e2)
            conns.append((lo[0], lo[1], hi[0], hi[1], kk))
        conns.sort()
        key = (tuple(types[m] for m in order), tuple(conns))
        if best[0] is None or key < best[0][0]:
            best[0] = (key, tuple(order), tuple(sym), tuple(conns))

    def walk(order, sym, idx, head, done_ports):
        # Deterministic breadth-first labelling until a module can be entered several equivalent ways.
        while head < len(order):
            m = order[head]
            g = sym[head]
            edges = sorted(adj[m], key=lambda e: (g.perm[e[0]], e[4]))
            for e in edges[done_ports:]:
                done_ports += 1
                p, c, q, k, _ = e
                if c in idx:
                    continue
                kin = (k + g.add[p]) % 4
                G = groups(types[c])
                scored = [((kin + h.add[q]) % 4, h.perm[q]) for h in G]
                low = min(scored)
                cands = [h for h, s in zip(G, scored) if s == low]
                if len(cands) > 1:
                    for h in cands:
                        branches[0] += 1
                        if branches[0] > MAX_BRANCHES:
                            raise DesignerError(f"the canonical form of this design needs more than {MAX_BRANCHES} "
                                                "labellings (too many symmetric modules on loops)")
                        idx2 = dict(idx)
                        idx2[c] = len(order)
                        walk(order + [c], sym + [h], idx2, head, done_ports)
                    return
                idx[c] = len(order)
                order.append(c)
                sym.append(cands[0])
            head += 1
            done_ports = 0
        finish(order, sym)

    for g in groups(types[root]):
        walk([root], [g], {root: 0}, 0, 0)
    key, order, sym, conns = best[0]
    return Labelling(("l",) + key, order, sym, key[0], conns)


# ------------------------------------------------------------------ forms
@dataclass(frozen=True)
class CanonicalForm:
    """The canonical form of a design: ``molecules`` are canonical labellings
    (sorted), ``source`` maps each to the design's module ids in canonical order."""

    rooted: bool
    molecules: tuple[Labelling, ...]
    ids: tuple[tuple[str, ...], ...]

    def as_dict(self) -> dict:
        return {"format": "modular-designer/canonical", "version": 1, "rooted": self.rooted,
                "molecules": [m.as_dict() for m in self.molecules]}

    @property
    def hash(self) -> str:
        return form_hash(self.as_dict())


def form_hash(form: dict) -> str:
    text = json.dumps(form, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def molecule_labelling(asm: Assembly, comp: list[int], root: int | None, groups: _Groups, adj=None) -> Labelling:
    """The canonical labelling of one molecule ``comp`` (module indices) of
    ``asm`` rooted at ``root``, or over every root when ``root`` is None."""
    adj = adj if adj is not None else _adjacency(len(asm.types), asm.conns)
    members = set(comp)
    comp_conns = [c for c in asm.conns if c[0] in members]
    type_code = {t: i for i, t in enumerate(sorted({asm.types[m] for m in comp}))}
    tree = len(comp_conns) == len(comp) - 1
    roots = comp if root is None else [root]
    best = None
    for r in roots:
        if tree:
            lab = _tree_labelling(r, asm.types, adj, groups, type_code)
        else:
            lab = _loop_labelling(r, asm.types, adj, comp_conns, groups)
        if best is None or lab.key < best.key:
            best = lab
    return best


def assembly_form(asm: Assembly, catalog: Catalog, *, rooted: bool = True, meshes=None,
                  ids: Sequence[str] | None = None) -> CanonicalForm:
    groups = _Groups(catalog, meshes)
    adj = _adjacency(len(asm.types), asm.conns)
    comps = _components(len(asm.types), adj)
    roots = set(asm.roots)
    labs = []
    for comp in comps:
        r = [m for m in comp if m in roots]
        if rooted and len(r) != 1:
            raise DesignerError(f"a molecule has {len(r)} roots (modules {', '.join(str(x) for x in comp[:5])}...)")
        labs.append(molecule_labelling(asm, comp, r[0] if rooted else None, groups, adj))
    names = list(ids) if ids is not None else [str(i) for i in range(len(asm.types))]
    pairs = sorted(((json.dumps(lab.as_dict(), sort_keys=True), lab) for lab in labs), key=lambda x: x[0])
    return CanonicalForm(rooted, tuple(lab for _, lab in pairs), tuple(tuple(names[m] for m in lab.order)
                                                                        for _, lab in pairs))


def canonical_form(design: Design, *, rooted: bool = True, meshes=None) -> CanonicalForm:
    """The canonical form of ``design`` (see the module doc)."""
    asm, ids = Assembly.of(design)
    return assembly_form(asm, design.catalog, rooted=rooted, meshes=meshes, ids=ids)


def canonical_hash(design: Design, *, rooted: bool = True) -> str:
    return canonical_form(design, rooted=rooted).hash


def canonical_design(design: Design, form: CanonicalForm | None = None) -> Design:
    """The design in canonical form: modules m1.. in canonical order, ports
    and twists as the canonical symmetries renumber them, every root at the
    identity pose, joint values zero (built directly: the twists are the
    canonical ones even where a type would allow others only)."""
    form = form or canonical_form(design)
    modules, conns, roots, q = [], [], [], []
    cat = design.catalog
    for lab in form.molecules:
        base = len(modules)
        for i, t in enumerate(lab.types):
            mid = f"m{base + i + 1}"
            modules.append(Module(mid, t))
            if cat[t].n_axes:
                q.append((mid, (0.0,) * cat[t].n_axes))
        for a, p, b, pb, k in lab.conns:
            conns.append(Connection(PortRef(f"m{base + a + 1}", p), PortRef(f"m{base + b + 1}", pb), k))
        roots.append((f"m{base + 1}", tuple(tuple(float(x == y) for y in range(4)) for x in range(4))))
    return Design(modules=tuple(modules), connections=tuple(conns), roots=tuple(roots), joint_values=tuple(q),
                  catalog=cat)


# ------------------------------------------------------------------- same
@dataclass(frozen=True)
class SameResult:
    same: bool
    message: str
    hash_a: str
    hash_b: str
    notes: tuple[str, ...] = ()


def _counts(design: Design) -> dict[str, int]:
    out: dict[str, int] = {}
    for m in design.modules:
        out[m.type] = out.get(m.type, 0) + 1
    return dict(sorted(out.items()))


def _say_counts(c: dict[str, int]) -> str:
    return ", ".join(f"{n} {t}" for t, n in c.items()) or "no modules"


def _port_orbits(design: Design) -> dict[tuple[str, tuple[int, ...]], int]:
    """How many connector ends use each orbit of ports (under the type's symmetries), per type."""
    out: dict = {}
    for c in design.connections:
        for e in (c.a, c.b):
            t = design.type_of(e.module)
            orbit = tuple(sorted({g.perm[e.port] for g in symmetry_group(t)}))
            out[(t.name, orbit)] = out.get((t.name, orbit), 0) + 1
    return out


def _describe_conn(ids: Sequence[str], lab: Labelling, c) -> str:
    a, p, b, q, k = c
    return f"{ids[a]} port {p} to {ids[b]} port {q}, twist {k}"


def same_robot(a: Design, b: Design) -> SameResult:
    """Whether ``a`` and ``b`` are the same robot, and if not the first difference found."""
    fa, fb = canonical_form(a), canonical_form(b)
    notes = []
    if fa.hash == fb.hash:
        pa = sorted(tuple(map(tuple, T)) for _, T in a.roots)
        pb = sorted(tuple(map(tuple, T)) for _, T in b.roots)
        if pa != pb:
            notes.append("the base poses differ (ignored: a robot is the same robot wherever its base sits)")
        return SameResult(True, f"same robot (canonical hash {fa.hash})", fa.hash, fb.hash, tuple(notes))

    def diff(msg):
        return SameResult(False, f"not the same robot: {msg}", fa.hash, fb.hash)

    ca, cb = _counts(a), _counts(b)
    if ca != cb:
        return diff(f"A has {_say_counts(ca)}, B has {_say_counts(cb)}")
    if len(a.molecules) != len(b.molecules):
        return diff(f"A has {len(a.molecules)} molecule(s), B has {len(b.molecules)}")
    if len(a.connections) != len(b.connections):
        return diff(f"A has {len(a.connections)} connections, B has {len(b.connections)}")
    oa, ob = _port_orbits(a), _port_orbits(b)
    if oa != ob:
        for key in sorted(set(oa) | set(ob)):
            if oa.get(key, 0) != ob.get(key, 0):
                t, orbit = key
                which = f"port {orbit[0]}" if len(orbit) == 1 else f"ports {', '.join(map(str, orbit))}"
                return diff(f"A connects {oa.get(key, 0)} time(s) at {t} {which}, B {ob.get(key, 0)} time(s)")
    ua, ub = canonical_form(a, rooted=False), canonical_form(b, rooted=False)
    if ua.hash == ub.hash:
        # Same assembly, welded to the ground elsewhere: name the roots and their counterparts.
        for lab_a, ids_a, lab_b, ids_b in zip(ua.molecules, ua.ids, ub.molecules, ub.ids):
            ra = next(r for r, _ in a.roots if r in ids_a)
            rb = next(r for r, _ in b.roots if r in ids_b)
            ia, ib = ids_a.index(ra), ids_b.index(rb)
            if ia != ib:
                return diff(f"the same assembly welded to the ground at a different module: A's root is {ra} "
                            f"({a.module(ra).type}), which is B's {ids_b[ia]}; B's root is {rb} "
                            f"({b.module(rb).type}), which is A's {ids_a[ib]}")
        return diff("the same assembly, welded to the ground at modules that no symmetry maps onto each other")
    for lab_a, ids_a, lab_b, ids_b in zip(fa.molecules, fa.ids, fb.molecules, fb.ids):
        if lab_a.types != lab_b.types:
            i = next(i for i, (x, y) in enumerate(zip(lab_a.types, lab_b.types)) if x != y)
            return diff(f"in canonical order, module {i + 1} is A's {ids_a[i]} ({lab_a.types[i]}) but B's "
                        f"{ids_b[i]} ({lab_b.types[i]})")
        for ca_, cb_ in zip(lab_a.conns, lab_b.conns):
            if ca_ != cb_:
                return diff(f"A joins {_describe_conn(ids_a, lab_a, _orig(a, ids_a, lab_a, ca_))}, where B joins "
                            f"{_describe_conn(ids_b, lab_b, _orig(b, ids_b, lab_b, cb_))} (and no relabelling "
                            "or symmetry of the modules matches them)")
    return diff("the structures differ")


def _orig(design: Design, ids, lab: Labelling, c):
    """A canonical connection in the design's own port numbers and twist."""
    a, _, b, _, _ = c
    ma, mb = ids[a], ids[b]
    for conn in design.connections:
        ends = {conn.a.module, conn.b.module}
        if ends == {ma, mb}:
            ea, eb = (conn.a, conn.b) if conn.a.module == ma else (conn.b, conn.a)
            return (a, ea.port, b, eb.port, conn.twist)
    return c
