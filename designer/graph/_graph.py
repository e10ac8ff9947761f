"""The kinematic graph (links = vertices, joints = edges) and its metrics.

``kinematic_graph`` is a networkx MultiGraph labelled as in the paper's
Section 3: vertices carry the link type, edges the joint type; connector
edges carry the port number at each end (``ports = {link label: port}``)
and the twist; internal-joint edges are directed from the -1 link to the 1
link (``source``/``target``). ``module_graph`` is the module-level view.

Metrics (docs/metrics.md gives the definitions):

- ``links`` N, ``joints`` M, ``joints_by_type``;
- ``dof``: sum of joint freedoms f_i (s = 3, r = p = 1, c = 0);
- ``loops``: independent cycles M - N + C (C molecules);
- ``mobility_gruebler``: Gruebler-Kutzbach, dof - 6 * loops;
- ``rigid_loops``: loops that hold only rigid links (connectors between
  links of one rigid body, like the paper's Fig. 3(b) ring);
- ``mobility_effective``: dof - 6 * (loops - rigid_loops). A rigid loop
  that closes is a geometric fact of the assembly and removes no freedom,
  so Gruebler's count, which charges it 6, is the lower figure;
- ``complexity``: the paper's measure N + M;
- ``longest_chain``: links on the longest root-to-leaf path (shortest paths
  from each molecule's root link, longest over leaves);
- ``diameter``: the largest, over molecules, graph diameter in edges;
- ``end_effectors``: leaf links other than a root link, plus tool links;
- ``branch_points``: links with three or more joints;
- ``molecules``: connected components;
- ``repeated_pattern``: the smallest sub-assembly (two or more modules) of
  which the design is k >= 2 copies joined together, or null.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import networkx as nx
from networkx.algorithms import isomorphism as iso

from ..model import Design, LinkRef
from ..model._catalog import AXES_PER_JOINT_TYPE

FREEDOM = dict(AXES_PER_JOINT_TYPE, c=0)


def kinematic_graph(design: Design) -> nx.MultiGraph:
    lay = design.layout
    g = nx.MultiGraph()
    for l in lay.links:
        t = design.type_of(l.module)
        spec = t.links[l.index]
        g.add_node(lay.link_labels[l], type=spec.type, module=l.module, link=spec.name,
                   end_effector=spec.end_effector)
    for jr in lay.joints:
        label = lay.joint_labels[jr]
        if jr.kind == "internal":
            t = design.type_of(jr.module)
            js = t.joints[jr.index]
            u = lay.link_labels[LinkRef(jr.module, t.link_index(js.parent))]
            v = lay.link_labels[LinkRef(jr.module, t.link_index(js.child))]
            g.add_edge(u, v, key=label, label=label, type=js.type, source=u, target=v, module=jr.module,
                       freedom=FREEDOM[js.type])
        else:
            c = design.connections[jr.index]
            ends = []
            for e in (c.a, c.b):
                t = design.type_of(e.module)
                ends.append(lay.link_labels[LinkRef(e.module, t.link_index(t.port(e.port).link))])
            g.add_edge(ends[0], ends[1], key=label, label=label, type="c", ports={ends[0]: c.a.port, ends[1]: c.b.port}
                       if ends[0] != ends[1] else {ends[0]: (c.a.port, c.b.port)}, twist=c.twist, freedom=0)
    return g


def module_graph(design: Design) -> nx.MultiGraph:
    """Modules as vertices, connections as edges (ports at each end, twist)."""
    g = nx.MultiGraph()
    for m in design.modules:
        g.add_node(m.id, type=m.type)
    for k, c in enumerate(design.connections):
        g.add_edge(c.a.module, c.b.module, key=k, ports={c.a.module: c.a.port, c.b.module: c.b.port}
                   if c.a.module != c.b.module else {c.a.module: (c.a.port, c.b.port)}, twist=c.twist)
    return g


def _simple(g: nx.MultiGraph) -> nx.Graph:
    s = nx.Graph()
    s.add_nodes_from(g.nodes)
    s.add_edges_from((u, v) for u, v in g.edges() if u != v)
    return s


def _bfs_far(adj, start) -> tuple[Any, int, int]:
    """Breadth-first from ``start``: the farthest vertex, its distance, and
    how many vertices were reached."""
    dist = {start: 0}
    queue = deque([start])
    far = start
    while queue:
        u = queue.popleft()
        for v in adj[u]:
            if v not in dist:
                dist[v] = dist[u] + 1
                if dist[v] > dist[far]:
                    far = v
                queue.append(v)
    return far, dist[far], len(dist)


def _diameter(s: nx.Graph, comp: set) -> int:
    """Graph diameter of one component: two breadth-first sweeps (exact on a
    tree); on a component with cycles, networkx's bounding algorithm
    (Takes and Kosters: exact, a few sweeps on the graphs designs make,
    where all-pairs eccentricities took seconds)."""
    if len(comp) < 2:
        return 0
    adj = s.adj
    if sum(len(adj[u]) for u in comp) // 2 == len(comp) - 1:  # a tree
        far, _, _ = _bfs_far(adj, next(iter(comp)))
        return _bfs_far(adj, far)[1]
    return nx.diameter(nx.Graph(s.subgraph(comp)), usebounds=True)


def metrics(design: Design, *, pattern_budget: int = 20000) -> dict[str, Any]:
    g = kinematic_graph(design)
    lay = design.layout
    N, M = g.number_of_nodes(), g.number_of_edges()
    by_type: dict[str, int] = {}
    for _, _, d in g.edges(data=True):
        by_type[d["type"]] = by_type.get(d["type"], 0) + 1
    C = nx.number_connected_components(g) if N else 0
    dof = sum(d["freedom"] for _, _, d in g.edges(data=True))
    loops = M - N + C
    s = _simple(g)
    root_links = [lay.link_labels[LinkRef(r, 0)] for r, _ in design.roots]
    roots = set(root_links)
    degree = dict(g.degree())
    leaves = [n for n in g.nodes if degree[n] <= 1 and n not in roots]
    tools = [n for n, d in g.nodes(data=True) if d["end_effector"]]  # (leaves or not)
    ee = set(leaves) | set(tools)
    end_effectors = sorted(ee, key=lambda x: int(x[1:]))
    longest = 0
    for r in root_links:
        dist = nx.single_source_shortest_path_length(s, r)
        ends = [n for n in dist if n in ee] or list(dist)
        longest = max(longest, 1 + max(dist[n] for n in ends))
    diameter = max((_diameter(s, comp) for comp in nx.connected_components(s)), default=0)
    from ..model import model_of

    rigid_loops = sum(1 for c in model_of(design).chords if c.rigid) if design.modules else 0
    return {
        "modules": len(design.modules),
        "links": N,
        "joints": M,
        "joints_by_type": dict(sorted(by_type.items())),
        "dof": dof,
        "loops": loops,
        "mobility_gruebler": dof - 6 * loops,
        "rigid_loops": rigid_loops,
        "mobility_effective": dof - 6 * (loops - rigid_loops),
        "complexity": N + M,
        "longest_chain": longest,
        "diameter": diameter,
        "end_effectors": end_effectors,
        "branch_points": sorted((n for n in g.nodes if degree[n] >= 3), key=lambda x: int(x[1:])),
        "molecules": C,
        "repeated_pattern": repeated_pattern(design, budget=pattern_budget),
    }


# ------------------------------------------------------------ patterns
def _incidence(design: Design, modules: set[str], conns_of: dict[str, list[int]]) -> nx.Graph:
    """Sub-assembly as a bipartite graph: module nodes (type) and connection
    nodes (twist), edges labelled with the port used, so that isomorphism
    respects ports."""
    g = nx.Graph()
    for m in modules:
        g.add_node(("m", m), kind="module", type=design.module(m).type)
    for m in modules:
        for k in conns_of[m]:
            c = design.connections[k]
            if c.a.module in modules and c.b.module in modules and ("c", k) not in g:
                g.add_node(("c", k), kind="conn", type=str(c.twist))
                g.add_edge(("m", c.a.module), ("c", k), port=c.a.port)
                g.add_edge(("m", c.b.module), ("c", k), port=c.b.port)
    return g


def _signature(design: Design, modules: frozenset, conns_of: dict[str, list[int]]) -> tuple:
    """A cheap invariant of a sub-assembly: equal for isomorphic ones."""
    types = sorted(design.module(m).type for m in modules)
    ks = {k for m in modules for k in conns_of[m]}
    inner = []
    for k in ks:
        c = design.connections[k]
        if c.a.module in modules and c.b.module in modules:
            ends = sorted([(design.module(c.a.module).type, c.a.port), (design.module(c.b.module).type, c.b.port)])
            inner.append((tuple(ends), c.twist))
    inner.sort()
    return tuple(types), tuple(inner)


def _same(g1: nx.Graph, g2: nx.Graph) -> bool:
    if g1.number_of_nodes() != g2.number_of_nodes() or g1.number_of_edges() != g2.number_of_edges():
        return False
    return iso.GraphMatcher(g1, g2, node_match=lambda a, b: a["type"] == b["type"] and a["kind"] == b["kind"],
                            edge_match=lambda a, b: a["port"] == b["port"]).is_isomorphic()


def repeated_pattern(design: Design, *, budget: int = 20000) -> dict[str, Any] | None:
    """The smallest connected sub-assembly of s >= 2 modules such that the
    design's modules split into k = n/s >= 2 copies of it (same types, same
    internal connections with the same ports and twists). The connections
    between copies may differ, as in the paper's Fig. 4. Search is bounded by
    ``budget`` steps; returns None when no pattern is found within it."""
    ids = [m.id for m in design.modules]
    n = len(ids)
    if n < 4:
        return None
    adj: dict[str, set[str]] = {m: set() for m in ids}
    conns_of: dict[str, list[int]] = {m: [] for m in ids}
    for k, c in enumerate(design.connections):
        conns_of[c.a.module].append(k)
        if c.b.module != c.a.module:
            conns_of[c.b.module].append(k)
            adj[c.a.module].add(c.b.module)
            adj[c.b.module].add(c.a.module)
    type_count: dict[str, int] = {}
    for m in design.modules:
        type_count[m.type] = type_count.get(m.type, 0) + 1
    steps = [0]

    def connected_sets(seed: str, size: int, allowed: set[str]):
        """Connected subsets of ``allowed`` of ``size`` containing ``seed``."""
        seen = set()

        def grow(cur: frozenset, frontier: set[str]):
            steps[0] += 1
            if steps[0] > budget:
                return
            if len(cur) == size:
                if cur not in seen:
                    seen.add(cur)
                    yield cur
                return
            for x in sorted(frontier):
                nxt = cur | {x}
                if nxt in seen:
                    continue
                yield from grow(nxt, (frontier | (adj[x] & allowed)) - nxt)

        yield from grow(frozenset([seed]), adj[seed] & allowed)

    for s in range(2, n // 2 + 1):
        if n % s:
            continue
        for pattern in connected_sets(ids[0], s, set(ids)):
            # Every type must split evenly into the copies.
            k = n // s
            ptypes: dict[str, int] = {}
            for m in pattern:
                ptypes[design.module(m).type] = ptypes.get(design.module(m).type, 0) + 1
            if any(ptypes.get(t, 0) * k != c for t, c in type_count.items()):
                continue
            gp = _incidence(design, set(pattern), conns_of)
            sig = _signature(design, pattern, conns_of)

            def cover(remaining: list[str], groups: list[frozenset]) -> list[frozenset] | None:
                if not remaining:
                    return groups
                for cand in connected_sets(remaining[0], s, set(remaining)):
                    if _signature(design, cand, conns_of) == sig and _same(gp, _incidence(design, set(cand), conns_of)):
                        res = cover([m for m in remaining if m not in cand], groups + [cand])
                        if res:
                            return res
                    if steps[0] > budget:
                        return None
                return None

            groups = cover([m for m in ids if m not in pattern], [pattern])
            if groups:
                order = {m: i for i, m in enumerate(ids)}
                return {
                    "unit_modules": s,
                    "copies": len(groups),
                    "unit_types": sorted(design.module(m).type for m in pattern),
                    "groups": [sorted(gr, key=order.__getitem__) for gr in groups],
                }
            if steps[0] > budget:
                return None
    return None
