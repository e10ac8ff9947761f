"""From one robot to another: the fewest docking steps, in an order and at poses that are feasible.

The edit model (docs in the README, "designer plan"). A design here is one
molecule whose root module is welded to the ground. One step is one
connector operation or one placement:

- ``place``: put a module on the ground as the root (only into an empty design);
- ``attach``: dock a new module by one of its ports to a free port of the molecule;
- ``connect``: dock two free ports of modules already in the molecule (closes a loop);
- ``disconnect``: undock a connector whose two modules stay joined through the rest (opens a loop);
- ``detach``: undock a module's last connector and take it away;
- ``remove``: lift the lone root off the ground (only when its type differs from the target's root).

Nothing ever floats: after every step every module is joined to the root
(a module undocked from everything is taken away; undocking that would cut
off a piece of two or more modules is not a step of this model). Modules of
one type are interchangeable, and each module may be relabelled by a
symmetry of its type (``_symmetry.py``): the plan ends at a design that is
the same robot as B (``_canonical.same_robot``).

Fewest steps. Map some modules of A onto modules of B (same type, root onto
root, each with a symmetry): the connectors of A whose image is a connector
of B are *kept*, every other connector of A is undocked once and every other
connector of B docked once, so a plan keeping K connectors has
``m_A + m_B - 2 K`` steps (m = connectors; plus ``remove`` and ``place``
when the roots' types differ, or ``place`` from empty). No edit sequence
under the rules is shorter than the best K allows, because a connector that
is in A and, untouched, in the result is a kept one; but the best K cannot
always be ordered (its kept connectors may hang off a connector that
changes: undocking it would leave them floating, and no docking of B joins
them to the root first). So the mappings are taken most kept first, each
distinct by the image and symmetry of the root and of every module with a
kept connector (``_key``): the common rooted sub-assembly grown from the
root, then a branch and bound over every mapping, one number of kept
connectors at a time. A mapping no order can do by structure alone
(``_orderable``, on the graph) is passed over; the first that can be
ordered sets the fewest steps (``Plan.structural_length``), and its steps
are ordered on the real design. ``exact`` says whether every search
finished within its budget. The test suite confirms the lengths against a
breadth-first search over every edit sequence for designs up to 4 modules
(tests/test_plan.py; 600 random pairs agreed when this was written).

Order and poses. The steps of a mapping are ordered by a depth-first search
that applies them to the real design with the editor's own edits
(``Design.attach``, ``Design.connect`` which solves loops through joints,
``Design.remove``) and, at each step, picks a pose (joint values) at which
the state before and after the step has no collision (links, floor,
obstacles: ``physics.collisions``) and every joint is within its torque
limit (``physics.load_ratios`` <= 1): the current pose, the target's own
joint values, the home pose, then seeded random poses within the limits.
The robot stays where A stands, in A's surroundings (floor, obstacles);
built from empty (or after ``remove``), it stands at B's root pose in B's.
An order that cannot continue is backed out of; when no order of any of the
best mappings works, the plan is infeasible and names the step that got
furthest and why. The motion between two poses is not checked.

May import designer.model, .physics and the rest of designer.explore.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..model import Connection, Design, DesignerError, EditError, PortRef, model_of
from ..physics import collisions, load_ratios
from ._canonical import _Groups, canonical_hash
from ._symmetry import Symmetry

__all__ = ["Plan", "PlanStep", "PlanDocument", "plan", "structural_plan", "PLAN_FORMAT", "MAX_MAPPING_NODES"]

PLAN_FORMAT = "modular-designer/plan"
MAX_MAPPING_NODES = 200_000  # branch-and-bound nodes of the mapping search before it keeps the best so far
MAX_ORDER_NODES = 2_000  # states the order search may visit per mapping
RANDOM_POSES = 24  # seeded random poses tried at a step after the current, target and home poses
MAX_MAPPINGS_TRIED = 6  # mappings (best first, each orderable by structure) whose orders are searched on the
# real design before the plan is called infeasible
MAX_MAPPINGS_PER_LEVEL = 4_096  # distinct mappings collected per number of kept connectors

Edge = tuple[str, int, str, int, int]  # (module, port, module, port, twist), ends ordered


def _edge(a: str, p: int, b: str, q: int, k: int) -> Edge:
    return (a, p, b, q, k % 4) if (a, p) <= (b, q) else (b, q, a, p, k % 4)


def _molecule_check(d: Design, what: str) -> None:
    if len(d.molecules) > 1:
        raise DesignerError(f"{what}: has {len(d.molecules)} molecules; a plan rebuilds one molecule "
                            "(split the colony into files of one molecule each)")


# ------------------------------------------------------------------ mappings
@dataclass
class _Side:
    ids: list[str]
    types: dict[str, str]
    edges: list[Edge]
    root: str | None
    adj: dict[str, list[tuple[int, str, int, int]]]  # module -> (its port, other, other's port, twist)

    @classmethod
    def of(cls, d: Design) -> "_Side":
        ids = [m.id for m in d.modules]
        edges = [_edge(c.a.module, c.a.port, c.b.module, c.b.port, c.twist) for c in d.connections]
        adj: dict[str, list] = {m: [] for m in ids}
        for a, p, b, q, k in edges:
            adj[a].append((p, b, q, k))
            adj[b].append((q, a, p, k))
        return cls(ids, {m.id: m.type for m in d.modules}, edges, d.roots[0][0] if d.roots else None, adj)

    def bfs(self) -> list[str]:
        if self.root is None:
            return []
        order, seen = [self.root], {self.root}
        i = 0
        while i < len(order):
            for _, o, _, _ in sorted(self.adj[order[i]]):
                if o not in seen:
                    seen.add(o)
                    order.append(o)
            i += 1
        return order


@dataclass
class _Mapping:
    """A's module -> (B's module, symmetry of the A module that relabels it as B's); ``kept``: A's edges kept."""

    phi: dict[str, tuple[str, Symmetry]]
    kept: list[Edge]


def _image(e: Edge, phi) -> Edge | None:
    a, p, b, q, k = e
    if a not in phi or b not in phi:
        return None
    (ya, ga), (yb, gb) = phi[a], phi[b]
    return _edge(ya, ga.perm[p], yb, gb.perm[q], k + ga.add.get(p, 0) + gb.add.get(q, 0))


def _kept(A: _Side, phi, b_edges: set) -> list[Edge]:
    return [e for e in A.edges if _image(e, phi) in b_edges]


def _grown(A: _Side, B: _Side, groups: _Groups, g_root: Symmetry) -> dict:
    """The common rooted sub-assembly grown from the root along connectors that match exactly."""
    phi = {A.root: (B.root, g_root)}
    b_used = {B.root}
    b_at = {(m, p): (o, q, k) for m in B.ids for p, o, q, k in B.adj[m]}
    queue = [A.root]
    while queue:
        x = queue.pop(0)
        y, g = phi[x]
        for p, z, q, k in sorted(A.adj[x]):
            if z in phi:
                continue
            hit = b_at.get((y, g.perm[p]))
            if hit is None:
                continue
            w, qb, kb = hit
            if w in b_used or B.types[w] != A.types[z]:
                continue
            for h in groups(A.types[z]):
                if h.perm[q] == qb and (k + g.add.get(p, 0) + h.add.get(q, 0)) % 4 == kb:
                    phi[z] = (w, h)
                    b_used.add(w)
                    queue.append(z)
                    break
    return phi


def _key(phi) -> tuple:
    """What decides a mapping's steps: the image and symmetry of the root and of each module with a kept
    connector (the ports its other connectors are docked again at depend on it, the root's too)."""
    return tuple(sorted((x, y, g.key) for x, (y, g) in phi.items()))


def _mappings(A: _Side, B: _Side, groups: _Groups, budget: int, floor: int | None = None,
              cap: int = 64) -> tuple[list[_Mapping], bool]:
    """Mappings of A's modules onto B's (root onto root), most kept connectors first, and whether the
    branch and bound finished within ``budget`` nodes (and ``cap`` mappings).

    ``floor`` None: the best (most kept connectors) found, with up to ``cap`` mappings that keep as many.
    ``floor`` K: every mapping that keeps K connectors or more, distinct by ``_key`` (up to ``cap``)."""
    b_edges = set(B.edges)
    found: dict[tuple, _Mapping] = {}
    complete = [True]

    def record(phi):
        kept = _kept(A, phi, b_edges)
        if floor is not None and len(kept) < floor:
            return
        touched = {A.root} | {e[0] for e in kept} | {e[2] for e in kept}
        phi = {x: v for x, v in phi.items() if x in touched}  # a mapped module with no kept connector is as
        key = _key(phi)  # good as a new one: all its connectors are undocked and docked again anyway
        if key in found:
            return
        if floor is None and found and len(kept) > max(len(m.kept) for m in found.values()):
            found.clear()  # a better mapping: the ones before it are not kept
        if len(found) >= cap:
            complete[0] = False
            return
        found[key] = _Mapping(dict(phi), kept)

    root_syms = groups(A.types[A.root])
    for g in root_syms:
        record(_grown(A, B, groups, g))
    best = [max((len(m.kept) for m in found.values()), default=0) if floor is None else floor]
    order = A.bfs()
    by_type: dict[str, list[str]] = {}
    for m in B.ids:
        by_type.setdefault(B.types[m], []).append(m)
    nodes = [0]
    # A's edges whose later end (in ``order``) is module i: decided once i is.
    pos = {m: i for i, m in enumerate(order)}
    closes_at: dict[int, list[Edge]] = {}
    for e in A.edges:
        closes_at.setdefault(max(pos[e[0]], pos[e[2]]), []).append(e)
    undecided_after = [0] * (len(order) + 1)
    for i in range(len(order) - 1, -1, -1):
        undecided_after[i] = undecided_after[i + 1] + len(closes_at.get(i, ()))

    def dfs(i, phi, used, kept_n):
        nodes[0] += 1
        if nodes[0] > budget:
            complete[0] = False
            return
        if kept_n + undecided_after[i] < best[0]:
            return
        if i == len(order):
            if kept_n >= best[0]:
                if floor is None:
                    best[0] = kept_n
                record(phi)
            return
        x = order[i]
        options = []
        for y in by_type.get(A.types[x], ()):
            if y in used:
                continue
            for g in groups(A.types[x]):
                phi[x] = (y, g)
                gain = sum(1 for e in closes_at.get(i, ()) if _image(e, phi) in b_edges)
                del phi[x]
                options.append((gain, y, g))
        options.sort(key=lambda o: -o[0])
        for gain, y, g in options:
            phi[x] = (y, g)
            used.add(y)
            dfs(i + 1, phi, used, kept_n + gain)
            used.discard(y)
            del phi[x]
            if nodes[0] > budget:
                return
        dfs(i + 1, phi, used, kept_n)  # x not mapped: taken away

    if A.types[A.root] == B.types[B.root]:
        for g in root_syms:
            dfs(1, {A.root: (B.root, g)}, {B.root}, 0)
            if nodes[0] > budget:
                break
    ranked = sorted(found.values(), key=lambda m: -len(m.kept))
    return ranked, complete[0]


def _ranked_mappings(A: _Side, B: _Side, groups: _Groups, budget: int, cap: int, exact: list[bool]):
    """Every mapping (distinct by ``_key``), most kept connectors first: the best ones, then those
    keeping one connector fewer, and so on down to none. ``exact[0]`` becomes False when a search ran out of
    its budget or cap (the mappings are then the best found, not all)."""
    best, ok = _mappings(A, B, groups, budget)
    exact[0] = exact[0] and ok
    seen = set()
    top = max((len(m.kept) for m in best), default=0)
    for m in best:  # what the bound search found first: usually one of these can be ordered
        if len(m.kept) == top:
            seen.add(_key(m.phi))
            yield m
    for floor in range(top, 0, -1):  # then all of each number of kept connectors
        level, ok = _mappings(A, B, groups, budget, floor, cap)
        exact[0] = exact[0] and ok
        for m in level:
            if len(m.kept) != floor:
                continue
            key = _key(m.phi)
            if key not in seen:
                seen.add(key)
                yield m
    # Keeping nothing but the root: take A down to its root, build B on it (always orderable).
    root_only = _Mapping({A.root: (B.root, next(g for g in groups(A.types[A.root]) if g.is_identity))}, [])
    if _key(root_only.phi) not in seen:
        yield root_only


def _orderable(A: _Side, ops: list["_Op"], types: dict[str, str], limit: int = MAX_ORDER_NODES) -> bool | None:
    """Whether the ops can be done one at a time by structure alone (nothing floats, a port docks once),
    by a depth-first search over what is done (None: gave up after ``limit`` states). The graph only: it
    tells the mappings worth ordering on the real design (``_Planner.order``) from those no order can do."""
    root = A.root
    n = len(ops)
    failed: set[frozenset] = set()
    visits = [0]

    def connected(mods: set[str], edges: set) -> bool:
        if not mods:
            return True
        adj: dict[str, list[str]] = {m: [] for m in mods}
        for a, _, b, _, _ in edges:
            adj[a].append(b)
            adj[b].append(a)
        seen, stack = {root}, [root]
        while stack:
            for y in adj[stack.pop()]:
                if y not in seen:
                    seen.add(y)
                    stack.append(y)
        return len(seen) == len(mods)

    def rec(mods: frozenset, edges: frozenset, done: frozenset) -> bool | None:
        if len(done) == n:
            return True
        if done in failed:
            return False
        visits[0] += 1
        if visits[0] > limit:
            return None
        used = {(e[0], e[1]) for e in edges} | {(e[2], e[3]) for e in edges}
        gave_up = False
        for i, op in enumerate(ops):
            if i in done:
                continue
            a, p, b, q, _ = op.edge
            if op.kind == "add_edge":
                if (a in mods) + (b in mods) == 0 or (a, p) in used or (b, q) in used:
                    continue
                m2, e2 = mods | {a, b}, edges | {op.edge}
            else:
                e2 = edges - {op.edge}
                m2 = mods
                if not connected(set(mods), set(e2)):
                    lone = [m for m in (a, b) if m != root and not any(m in (c[0], c[2]) for c in e2)]
                    if not lone:
                        continue
                    m2 = mods - {lone[0]}
                    if not connected(set(m2), set(e2)):
                        continue
            r = rec(m2, e2, done | {i})
            if r:
                return True
            gave_up = gave_up or r is None
        if gave_up:
            return None
        failed.add(done)
        return False

    return rec(frozenset(A.ids) if root else frozenset(), frozenset(A.edges), frozenset())


# ------------------------------------------------------------------ steps
@dataclass
class _Op:
    kind: Literal["remove_edge", "add_edge"]
    edge: Edge  # working labels
    target: dict[str, str]  # working module id -> B module id (for the modules of this edge)


@dataclass
class PlanStep:
    action: str  # place, attach, connect, disconnect, detach, remove
    module: str
    module_type: str
    port: int | None = None
    to: PortRef | None = None
    to_type: str | None = None
    twist: int | None = None
    genders: tuple[str, str] | None = None  # (module's port, to port)
    target_module: str | None = None  # what the module is in B
    pose: dict[str, list[float]] = field(default_factory=dict)  # joint values per module after the step
    max_load_ratio: float | None = None
    worst_axis: str | None = None
    min_clearance_mm: float | None = None
    note: str = ""
    design: Design | None = field(default=None, repr=False)  # the state after the step

    @property
    def male_side(self) -> str | None:
        if self.genders is None:
            return None
        if self.genders[0] == "male":
            return "module"
        if self.genders[1] == "male":
            return "to"
        return None

    def describe(self) -> str:
        if self.action == "place":
            return f"place {self.module} ({self.module_type}) on the ground as the root"
        if self.action == "remove":
            return f"lift the root {self.module} ({self.module_type}) off the ground and take it away"
        verb = {"attach": "attach", "connect": "connect", "disconnect": "disconnect", "detach": "detach"}[self.action]
        mid = {"attach": "by its port", "connect": "port", "disconnect": "port", "detach": "from its port"}[self.action]
        to = {"attach": "to port", "connect": "to port", "disconnect": "from port", "detach": "at port"}[self.action]
        text = (f"{verb} {self.module} ({self.module_type}) {mid} {self.port} {to} {self.to.port} of "
                f"{self.to.module} ({self.to_type}), twist {self.twist}")
        side = self.male_side
        if side is not None:
            text += f" ({'the module' if side == 'module' else self.to.module} carries the male side)"
        return text

    def as_dict(self) -> dict:
        out = {"action": self.action, "module": self.module, "module_type": self.module_type}
        if self.port is not None:
            out.update({"port": self.port, "to": {"module": self.to.module, "port": self.to.port},
                        "to_type": self.to_type, "twist": self.twist,
                        "genders": {"module_port": self.genders[0], "to_port": self.genders[1]},
                        "male_side": self.male_side})
        out.update({"target_module": self.target_module, "text": self.describe(),
                    "pose": {m: [round(v, 9) for v in q] for m, q in self.pose.items()},
                    "max_load_ratio": None if self.max_load_ratio is None else round(self.max_load_ratio, 6),
                    "worst_axis": self.worst_axis,
                    "min_clearance_mm": self.min_clearance_mm, "note": self.note})
        return out


@dataclass
class Plan:
    steps: list[PlanStep]
    feasible: bool
    kept_connectors: int
    kept_modules: list[tuple[str, str]]  # (A module, B module)
    exact: bool  # the mapping search finished (the length is the minimum of the edit model)
    failure: dict | None = None  # {"step": index (1-based), "action", "text", "reason"}
    from_hash: str | None = None
    to_hash: str = ""
    seconds: float = 0.0
    structural_length: int = 0  # the fewest steps by structure alone (= length when that order is feasible)
    final: Design | None = field(default=None, repr=False)

    @property
    def length(self) -> int:
        return len(self.steps)

    def counts(self) -> dict[str, int]:
        out = {k: 0 for k in ("place", "attach", "connect", "disconnect", "detach", "remove")}
        for s in self.steps:
            out[s.action] += 1
        return out


# ------------------------------------------------------------------ physics at a step
def _check(d: Design, meshes) -> tuple[bool, str, dict]:
    """Is ``d`` at its own pose collision-free and within every torque limit? (ok, reason, figures)."""
    if not d.modules:
        return True, "", {}
    contacts = collisions(d, meshes=meshes)
    ratios = load_ratios(d) if d.n_axes else np.zeros(0)
    ok_r = ~np.isnan(ratios)
    figures = {}
    if ok_r.any():
        k = int(np.argmax(np.where(ok_r, ratios, -np.inf)))
        figures = {"max_load_ratio": float(ratios[k]), "worst_axis": d.layout.axis_names[k]}
    if contacts:
        c = contacts[0]
        more = f" (and {len(contacts) - 1} more)" if len(contacts) > 1 else ""
        return False, f"{c.pair(d)} interpenetrate by {c.depth_m * 1000:.1f} mm{more}", figures
    if figures and figures["max_load_ratio"] > 1.0:
        return False, (f"joint axis {figures['worst_axis']} would need {figures['max_load_ratio']:.2f} times its "
                       "torque limit to hold the pose"), figures
    return True, "", figures


def _has_joint_loops(d: Design) -> bool:
    return any(not c.rigid for c in model_of(d).chords) if d.modules else False


def _poses(d: Design, target_q: dict[str, tuple[float, ...]], rng: np.random.Generator):
    """Candidate joint vectors for ``d``: its own, the target's values, home, then random ones."""
    q0 = d.q_vector()
    yield q0
    if _has_joint_loops(d):
        return  # a loop through joints fixes the other axes: only the closed pose
    yield _target_vector(d, target_q)
    yield np.zeros_like(q0)
    lim = d.axis_limits()
    for _ in range(RANDOM_POSES):
        yield rng.uniform(lim[:, 0], lim[:, 1]) if len(q0) else q0


def _target_vector(d: Design, target_q: dict[str, tuple[float, ...]]) -> np.ndarray:
    """``d``'s joint vector with every module the target knows at the target's values."""
    q = d.q_vector()
    for m, vals in target_q.items():
        s = d.layout.axis_slices.get(m)
        if s is not None and s.stop - s.start == len(vals):
            q[s] = vals
    return q


# ------------------------------------------------------------------ the search
class _Planner:
    def __init__(self, A: Design | None, B: Design, meshes, check: bool):
        self.B = B
        self.meshes = meshes
        self.check = check
        self.best_failure: tuple[int, dict] | None = None

    def _fail(self, depth: int, info: dict) -> None:
        if self.best_failure is None or depth > self.best_failure[0]:
            self.best_failure = (depth, info)

    def order(self, start: Design, ops: list[_Op], types: dict[str, str], target_q: dict, root_target: dict,
              prefix: list[PlanStep]) -> list[PlanStep] | None:
        """Steps doing every op once, in a feasible order (depth-first, failed states remembered)."""
        failed: set[frozenset] = set()
        visits = [0]
        n_ops = len(ops)
        rng = np.random.default_rng(0)

        def edges_of(d: Design) -> set:
            return {_edge(c.a.module, c.a.port, c.b.module, c.b.port, c.twist) for c in d.connections}

        def rec(d: Design, done: frozenset, steps: list[PlanStep]) -> list[PlanStep] | None:
            if len(done) == n_ops:
                return steps
            if done in failed or visits[0] > MAX_ORDER_NODES:
                return None
            visits[0] += 1
            present = {m.id for m in d.modules}
            cur = edges_of(d)
            used = {(e[0], e[1]) for e in cur} | {(e[2], e[3]) for e in cur}
            cands = []
            for i, op in enumerate(ops):
                if i in done:
                    continue
                a, p, b, q, k = op.edge
                if op.kind == "remove_edge":
                    cands.append((0, i))
                else:
                    if (a in present) + (b in present) == 0 or (a, p) in used or (b, q) in used:
                        continue
                    cands.append((1 if (a in present and b in present) else 2, i))
            cands.sort()
            for _, i in cands:
                op = ops[i]
                made = self.apply(d, op, types, target_q, rng, len(prefix) + len(steps) + 1)
                if made is None:
                    continue
                out = rec(made.design, done | {i}, steps + [made])
                if out is not None:
                    return out
            failed.add(done)
            return None

        return rec(start, frozenset(), [])

    def apply(self, d: Design, op: _Op, types: dict[str, str], target_q: dict, rng, index: int) -> PlanStep | None:
        a, p, b, q, k = op.edge
        present = {m.id for m in d.modules}
        try:
            if op.kind == "add_edge":
                if a in present and b in present:
                    action, mod, port, to = "connect", b, q, PortRef(a, p)
                    if not self.check:  # by structure alone: the loop's geometry is not asked
                        after = dataclasses.replace(d, connections=d.connections + (
                            Connection(to, PortRef(mod, port), k % 4),))
                        pre_poses = []
                    else:
                        pre_poses = [d]
                    if pre_poses and not _has_joint_loops(d):
                        pre_poses.append(d.with_q_vector(_target_vector(d, target_q)))
                    err = None
                    for pd in pre_poses:
                        try:
                            after = pd.connect(to, PortRef(mod, port), twist=k)
                            break
                        except EditError as e:
                            err = e
                    else:
                        if err is not None:
                            raise err
                else:
                    if b in present:
                        a, p, b, q = b, q, a, p
                    action, mod, port, to = "attach", b, q, PortRef(a, p)
                    after = d.attach(types[b], q, to, twist=k, module_id=b)
            else:
                conns = tuple(c for c in d.connections
                              if _edge(c.a.module, c.a.port, c.b.module, c.b.port, c.twist) != op.edge)
                opened = dataclasses.replace(d, connections=conns)
                pieces = opened.molecules
                if len(pieces) == 1:
                    action, after = "disconnect", opened
                    mod, port, to = b, q, PortRef(a, p)
                else:
                    lone = [pc for pc in pieces if len(pc) == 1 and pc[0] != d.roots[0][0]]
                    if len(pieces) != 2 or not lone:
                        return None  # would cut off a piece of several modules: not a step of this model
                    mod = lone[0][0]
                    port, to = (q, PortRef(a, p)) if mod == b else (p, PortRef(b, q))
                    action, after = "detach", d.remove(mod)
        except EditError as e:
            self._fail(index, {"action": op.kind, "edge": list(op.edge), "reason": str(e)})
            return None
        before = d
        figures: dict = {}
        chosen = None
        if not self.check:
            chosen = after
        else:
            tried, first_contact, least_over = 0, "", None
            for qv in _poses(after, target_q, rng):
                tried += 1
                trial = after if np.array_equal(qv, after.q_vector()) else after.with_q_vector(qv)
                ok, why, figs = _check(trial, self.meshes)
                if ok and action in ("attach", "detach", "disconnect", "connect"):
                    # the state before the step, held at the same pose, must be feasible too
                    pre = _restrict(before, trial)
                    if pre is not None:
                        ok2, why2, figs2 = _check(pre, self.meshes)
                        if not ok2:
                            ok, why, figs = False, f"before the step: {why2}", figs2
                if ok:
                    chosen, figures = trial, figs
                    break
                if "interpenetrate" in why:
                    first_contact = first_contact or why
                elif figs and (least_over is None or figs["max_load_ratio"] < least_over[0]):
                    least_over = (figs["max_load_ratio"], figs["worst_axis"], why.startswith("before"))
            if chosen is None:
                parts = []
                if least_over is not None:
                    r, axis, pre_state = least_over
                    parts.append(f"at the least loaded collision-free pose, joint axis {axis} would need {r:.2f} "
                                 f"times its torque limit{' before the step' if pre_state else ''}")
                if first_contact:
                    parts.append(f"where nothing is overloaded: {first_contact}" if least_over else first_contact)
                self._fail(index, {"action": action, "module": mod, "reason": f"none of the {tried} poses tried is "
                                   f"feasible: " + "; ".join(parts)})
                return None
        mt = types.get(mod) or before.type_of(mod).name
        step = PlanStep(action, mod, mt, port, to, types.get(to.module) or before.type_of(to.module).name, k,
                        (_gender(before if action in ("detach", "disconnect") else chosen, mod, port, types),
                         _gender(before, to.module, to.port, types)),
                        op.target.get(mod), _pose_of(chosen), figures.get("max_load_ratio"),
                        figures.get("worst_axis"), design=chosen)
        if action == "connect":
            step.note = "closes a loop"
        elif action == "disconnect":
            step.note = "opens a loop"
        return step


def _restrict(before: Design, trial: Design) -> Design | None:
    """``before`` at ``trial``'s joint values (the modules both have)."""
    if not before.modules:
        return None
    tq = trial.q_by_module
    q = before.q_vector()
    for m in before.modules:
        s = before.layout.axis_slices[m.id]
        if m.id in tq and s.stop > s.start:
            q[s] = tq[m.id]
    if _has_joint_loops(before):
        return None  # its loops decide its pose; the after state was checked
    return before.with_q_vector(q)


def _gender(d: Design, module: str, port: int, types: dict[str, str]) -> str:
    t = d.catalog[types.get(module) or d.type_of(module).name]
    return t.port(port).gender


def _pose_of(d: Design) -> dict[str, list[float]]:
    return {m: [float(x) for x in v] for m, v in d.joint_values}


# ------------------------------------------------------------------ public
def _ops_for(A: _Side, B: _Side, mp: _Mapping) -> tuple[list[_Op], dict[str, str], dict[str, str]]:
    """The ops of a mapping (A's unkept edges undocked, B's uncovered edges docked, in working labels),
    the working module types and the working -> B module names."""
    kept_images = {_image(e, mp.phi) for e in mp.kept}
    inv = {y: (x, g) for x, (y, g) in mp.phi.items()}
    taken = set(A.ids)
    work_of: dict[str, tuple[str, Symmetry | None]] = {}
    n = 0
    for y in B.ids:
        if y in inv:
            work_of[y] = inv[y]
        else:
            wid = y
            while wid in taken:
                n += 1
                wid = f"n{n}"
            taken.add(wid)
            work_of[y] = (wid, None)
    types = dict(A.types)
    for y, (w, g) in work_of.items():
        types[w] = B.types[y]
    target = {w: y for y, (w, _) in work_of.items()}
    ops = [_Op("remove_edge", e, {}) for e in A.edges if e not in set(mp.kept)]
    for e in B.edges:
        if e in kept_images:
            continue
        ya, pb, yb, qb, kb = e
        (wa, ga), (wb, gb) = work_of[ya], work_of[yb]
        pa = _inverse_port(ga, pb)
        qa = _inverse_port(gb, qb)
        k = kb - (ga.add.get(pa, 0) if ga else 0) - (gb.add.get(qa, 0) if gb else 0)
        ops.append(_Op("add_edge", _edge(wa, pa, wb, qa, k), target))
    for op in ops:
        if not op.target:
            op.target = target
    return ops, types, target


def _inverse_port(g: Symmetry | None, p_b: int) -> int:
    if g is None:
        return p_b
    return next(p for p, pp in g.perm.items() if pp == p_b)


def _target_q(B: Design, target: dict[str, str]) -> dict[str, tuple[float, ...]]:
    qb = B.q_by_module
    return {w: qb[y] for w, y in target.items() if y in qb}


def plan(A: Design | None, B: Design, *, meshes=None, check: bool = True,
         mapping_budget: int = MAX_MAPPING_NODES) -> Plan:
    """The fewest steps from ``A`` (None: from empty) to ``B`` in a feasible order (module doc).

    ``check=False`` orders the steps by the structure alone (no collision or statics)."""
    t0 = time.perf_counter()
    if not B.modules:
        raise DesignerError("the target design has no modules")
    _molecule_check(B, "the target design")
    if A is not None and A.modules:
        _molecule_check(A, "the design to start from")
    else:
        A = None
    planner = _Planner(A, B, meshes, check)
    Bs = _Side.of(B)
    groups = _Groups(B.catalog, meshes)
    steps: list[PlanStep] = []
    kept_modules: list[tuple[str, str]] = []
    kept_n = 0
    exact = True
    env = B.environment  # a robot built from empty stands in B's surroundings, at B's root pose
    root_pose = B.root_poses[Bs.root]
    start: Design
    feasible = True

    def from_empty(prefix: list[PlanStep]) -> list[PlanStep] | None:
        d0 = Design(catalog=B.catalog, environment=env)
        rid = Bs.root
        d1 = d0.place(Bs.types[rid], module_id=rid, T_world_root=root_pose)
        d1 = d1.with_q_vector(_target_vector(d1, {rid: B.q_by_module.get(rid, ())})) if d1.n_axes else d1
        place = PlanStep("place", rid, Bs.types[rid], target_module=rid, pose=_pose_of(d1), design=d1)
        if check:
            ok, why, figs = _check(d1, meshes)
            if not ok:
                planner._fail(len(prefix) + 1, {"action": "place", "module": rid, "reason": why})
                return None
            place.max_load_ratio, place.worst_axis = figs.get("max_load_ratio"), figs.get("worst_axis")
        empty = _Side([], {}, [], None, {})
        ops, types, target = _ops_for(empty, Bs, _Mapping({}, []))
        types[rid] = Bs.types[rid]
        rest = planner.order(d1, ops, types, _target_q(B, target), target, prefix + [place])
        return None if rest is None else [place] + rest

    if A is None:
        out = from_empty([])
        structural = 1 + len(Bs.edges)
        if out is None:
            feasible = False
        else:
            steps = out
    else:
        As = _Side.of(A)
        start = A  # a robot rebuilt from A stays where A stands, in A's surroundings
        rebuild = len(As.edges) + 2 + len(Bs.edges)
        exact_box = [True]
        maps = (_ranked_mappings(As, Bs, groups, mapping_budget, MAX_MAPPINGS_PER_LEVEL, exact_box)
                if As.types[As.root] == Bs.types[Bs.root] else iter(()))
        structural = None
        found = None
        ordered = 0
        for mp in maps:
            n_steps = len(As.edges) + len(Bs.edges) - 2 * len(mp.kept)
            if n_steps > rebuild or (structural is not None and ordered >= MAX_MAPPINGS_TRIED):
                break
            ops, types, target = _ops_for(As, Bs, mp)
            can = _orderable(As, ops, types)
            if can is False:
                continue  # no order of these steps keeps everything joined to the root
            if can is None:
                exact_box[0] = False
            if structural is None:
                structural = n_steps
            ordered += 1
            out = planner.order(start, ops, types, _target_q(B, target), target, [])
            if out is not None:
                found = (mp, out)
                break
        exact = exact_box[0]
        structural = rebuild if structural is None else min(structural, rebuild)
        if found is not None:
            mp, steps = found
            kept_n = len(mp.kept)
            kept_modules = sorted((x, y) for x, (y, _) in mp.phi.items()
                                  if any(x in (e[0], e[2]) for e in mp.kept) or x == As.root)
        else:
            # Dismantle A to its root, lift it away, build B from empty.
            ops = [_Op("remove_edge", e, {}) for e in As.edges]
            down = planner.order(start, ops, dict(As.types), {}, {}, [])
            if down is not None:
                rm = PlanStep("remove", As.root, As.types[As.root], design=Design(catalog=B.catalog, environment=env))
                up = from_empty(down + [rm])
                if up is not None:
                    steps = down + [rm] + up
            if not steps:
                feasible = False
            else:
                kept_n = 0
    failure = None
    if not feasible:
        steps = []
        depth, info = planner.best_failure or (0, {"reason": "no order of the steps was found"})
        failure = {"step": depth, **info}
    final = steps[-1].design if steps else (A if A is not None else None)
    to_hash = canonical_hash(B)
    if feasible and final is not None:
        got = canonical_hash(final)
        assert got == to_hash, f"internal error: the plan ends at {got}, not at the target {to_hash}"
    return Plan(steps, feasible, kept_n, kept_modules, exact, failure,
                canonical_hash(A) if A is not None else None, to_hash, time.perf_counter() - t0, structural, final)


def structural_plan(A: Design | None, B: Design, *, mapping_budget: int = MAX_MAPPING_NODES) -> Plan:
    """The plan by structure alone: no collision or statics checks (the length the edit model allows)."""
    return plan(A, B, check=False, mapping_budget=mapping_budget)


# ------------------------------------------------------------------ plan.json
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PortRefDoc(_Strict):
    module: str
    port: int


class GendersDoc(_Strict):
    module_port: Literal["male", "female", "genderless"]
    to_port: Literal["male", "female", "genderless"]


class StepDoc(_Strict):
    action: Literal["place", "attach", "connect", "disconnect", "detach", "remove"]
    module: str = Field(description="The module the step places, docks or takes away (or one end of a connect).")
    module_type: str
    port: int | None = Field(default=None, description="The module's port that docks (or undocks).")
    to: PortRefDoc | None = Field(default=None, description="The port it docks to (or undocks from).")
    to_type: str | None = None
    twist: int | None = Field(default=None, ge=0, le=3, description="Connector twist, quarter turns.")
    genders: GendersDoc | None = None
    male_side: Literal["module", "to"] | None = Field(default=None, description="Which side carries the male "
                                                      "connector; null when both are genderless.")
    target_module: str | None = Field(default=None, description="The module of B this one becomes.")
    text: str
    pose: dict[str, list[float]] = Field(description="Joint values (rad) per module after the step: the pose to "
                                                     "hold the robot in while the step is made.")
    max_load_ratio: float | None = None
    worst_axis: str | None = None
    min_clearance_mm: float | None = None
    note: str = ""


class FailureDoc(BaseModel):
    model_config = ConfigDict(extra="allow")
    step: int = Field(description="1-based index of the step that could not be made feasible.")
    reason: str


class EndDoc(_Strict):
    file: str | None
    hash: str | None = Field(description="Rooted canonical hash (designer canonical); null for empty.")


class PlanDocument(_Strict):
    format: Literal["modular-designer/plan"] = PLAN_FORMAT
    version: Literal[1] = 1
    source: EndDoc = Field(alias="from")
    target: EndDoc = Field(alias="to")
    feasible: bool
    length: int = Field(ge=0, description="Number of steps.")
    fewest_steps: int = Field(ge=0, description="The fewest steps by structure alone (connectivity and free "
                                                "ports, no collision or statics): no plan under the edit model "
                                                "has fewer; equal to length when those steps could be ordered "
                                                "feasibly.")
    exact: bool = Field(description="The mapping search finished (else fewest_steps is the best found within "
                                    "its budget, not a proven bound).")
    counts: dict[str, int]
    kept_connectors: int = Field(ge=0)
    kept_modules: list[tuple[str, str]] = Field(description="(module of A, module of B) pairs kept in place.")
    steps: list[StepDoc]
    failure: FailureDoc | None = None
    planning_s: float

    model_config = ConfigDict(extra="forbid", populate_by_name=True)


def plan_document(p: Plan, from_file: str | None, to_file: str | None) -> dict:
    doc = {"format": PLAN_FORMAT, "version": 1,
           "from": {"file": from_file, "hash": p.from_hash}, "to": {"file": to_file, "hash": p.to_hash},
           "feasible": p.feasible, "length": p.length, "fewest_steps": p.structural_length, "exact": p.exact,
           "counts": p.counts(), "kept_connectors": p.kept_connectors,
           "kept_modules": [list(x) for x in p.kept_modules], "steps": [s.as_dict() for s in p.steps],
           "failure": p.failure, "planning_s": round(p.seconds, 3)}
    PlanDocument.model_validate(doc)
    return doc
