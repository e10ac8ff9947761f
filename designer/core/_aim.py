"""The Assembly Incidence Matrix (paper Section 3.2; Chen & Yang).

For N links and M joints the AIM is (N+1) x (M+1): entry (i, j) is the port
number where link i meets connector j; for a module's internal joint, -1 on
the link it starts from (its parent) and 1 on the link it ends at; 0
elsewhere. The extra column holds the link types, the extra row the joint
types. Rows and columns follow ``Design.layout`` (L1.., J1..).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Literal

import networkx as nx
import numpy as np
import pydantic
from pydantic import BaseModel, ConfigDict

from ._catalog import Catalog, ModuleType, builtin_catalog
from ._design import Design, LinkRef
from ._errors import EditError, FileFormatError
from ._forest import UnionFind
from ._io import (
    AIM_FORMAT,
    DesignSection,
    design_from_section,
    design_to_dict,
    pydantic_message,
)


@dataclass(frozen=True)
class AIM:
    matrix: np.ndarray  # (N, M) int
    link_labels: tuple[str, ...]
    link_types: tuple[str, ...]
    joint_labels: tuple[str, ...]
    joint_types: tuple[str, ...]

    def table(self) -> list[list[str]]:
        """The full (N+1) x (M+1) matrix as strings, as the paper prints it."""
        rows = [[str(int(v)) for v in row] + [t] for row, t in zip(self.matrix, self.link_types)]
        rows.append(list(self.joint_types) + ["0"])
        return rows

    def to_text(self) -> str:
        """Plain-text rendering with J labels on top and L labels at the right."""
        table = self.table()
        head = list(self.joint_labels) + [""]
        cols = len(head)
        width = [max(len(head[j]), *(len(r[j]) for r in table)) for j in range(cols)]
        fmt = lambda cells: "  ".join(c.rjust(width[j]) for j, c in enumerate(cells))
        lines = ["      " + fmt(head)]
        for i, row in enumerate(table):
            label = self.link_labels[i] if i < len(self.link_labels) else ""
            lines.append("AIM = " + fmt(row) + "  " + label if i == len(table) // 2 else "      " + fmt(row) + "  " + label)
        return "\n".join(l.rstrip() for l in lines)

    def to_markdown(self) -> str:
        head = "| | " + " | ".join(self.joint_labels) + " | type |"
        sep = "|---" * (len(self.joint_labels) + 2) + "|"
        rows = [
            f"| **{lab}** | " + " | ".join(str(int(v)) for v in row) + f" | {t} |"
            for lab, row, t in zip(self.link_labels, self.matrix, self.link_types)
        ]
        rows.append("| **type** | " + " | ".join(self.joint_types) + " | 0 |")
        return "\n".join([head, sep, *rows])


def build_aim(design: Design) -> AIM:
    lay = design.layout
    cat = design.catalog
    row = {l: i for i, l in enumerate(lay.links)}
    M = np.zeros((len(lay.links), len(lay.joints)), dtype=int)
    jtypes = []
    for j, jr in enumerate(lay.joints):
        if jr.kind == "internal":
            t = cat[design.module(jr.module).type]
            js = t.joints[jr.index]
            M[row[LinkRef(jr.module, t.link_index(js.parent))], j] = -1
            M[row[LinkRef(jr.module, t.link_index(js.child))], j] = 1
            jtypes.append(js.type)
        else:
            c = design.connections[jr.index]
            for end in (c.a, c.b):
                t = cat[design.module(end.module).type]
                M[row[LinkRef(end.module, t.link_index(t.port(end.port).link))], j] = end.port
            jtypes.append("c")
    ltypes = tuple(cat[design.module(l.module).type].links[l.index].type for l in lay.links)
    return AIM(M, tuple(lay.link_labels[l] for l in lay.links), ltypes,
               tuple(lay.joint_labels[j] for j in lay.joints), tuple(jtypes))


# ------------------------------------------------------------- AIM JSON
class AimEntry(BaseModel):
    """A link or a joint of an AIM file: a label and a type; other keys
    (module, port ends, axes...) are kept for other programs and ignored."""

    model_config = ConfigDict(extra="allow")
    label: str
    type: str


class AimDocument(BaseModel):
    model_config = ConfigDict(extra="allow")
    format: Literal["modular-designer/aim"]
    version: Literal[1]
    links: list[AimEntry]
    joints: list[AimEntry]
    matrix: list[list[int]]
    design: DesignSection | None = None


def aim_document(design: Design, **kw) -> dict:
    """AIM JSON: the matrix with labelled links and joints plus the design section."""
    aim = build_aim(design)
    lay = design.layout
    links = []
    for l, lab, typ in zip(lay.links, aim.link_labels, aim.link_types):
        t = design.type_of(l.module)
        links.append({"label": lab, "type": typ, "module": l.module, "link": t.links[l.index].name})
    joints = []
    for jr, lab, typ in zip(lay.joints, aim.joint_labels, aim.joint_types):
        if jr.kind == "internal":
            t = design.type_of(jr.module)
            js = t.joints[jr.index]
            joints.append({"label": lab, "type": typ, "module": jr.module, "joint": js.name,
                           "axes": [f"{lab}_q{k + 1}" for k in range(len(js.axes))]})
        else:
            c = design.connections[jr.index]
            joints.append({"label": lab, "type": "c", "twist": c.twist,
                           "ends": [{"module": c.a.module, "port": c.a.port}, {"module": c.b.module, "port": c.b.port}]})
    return {
        "format": AIM_FORMAT,
        "version": 1,
        "links": links,
        "joints": joints,
        "matrix": aim.matrix.tolist(),
        "design": design_to_dict(design, **kw),
    }


def _check_shape(doc: AimDocument, source: str) -> np.ndarray:
    N, M = len(doc.links), len(doc.joints)
    if len(doc.matrix) != N:
        raise FileFormatError(f"{source}: at matrix: {len(doc.matrix)} rows for {N} links")
    for i, row in enumerate(doc.matrix):
        if len(row) != M:
            raise FileFormatError(f"{source}: at matrix.{i} ({doc.links[i].label}): {len(row)} entries for {M} joints")
    for what, items in (("links", doc.links), ("joints", doc.joints)):
        labels = [x.label for x in items]
        dup = sorted({x for x in labels if labels.count(x) > 1})
        if dup:
            raise FileFormatError(f"{source}: at {what}: labels repeat: {', '.join(dup)}")
    return np.array(doc.matrix, dtype=int).reshape(N, M)


def design_from_aim_data(data: Any, source: str, *, module_type: str = "robmat", catalog: Catalog | None = None) -> Design:
    try:
        doc = AimDocument.model_validate(data)
    except pydantic.ValidationError as e:
        raise FileFormatError(pydantic_message(source, e)) from None
    A = _check_shape(doc, source)
    if doc.design is not None:
        design = design_from_section(doc.design, f"{source}: design", catalog)
        mine = build_aim(design)
        if mine.matrix.shape != A.shape or not np.array_equal(mine.matrix, A):
            diff = ""
            if mine.matrix.shape == A.shape:
                i, j = map(int, np.argwhere(mine.matrix != A)[0])
                diff = f"; first difference at row {doc.links[i].label}, column {doc.joints[j].label}: file {A[i, j]}, design gives {mine.matrix[i, j]}"
            else:
                diff = f"; the design gives a {mine.matrix.shape[0]}x{mine.matrix.shape[1]} matrix, the file {A.shape[0]}x{A.shape[1]}"
            raise FileFormatError(f"{source}: at matrix: the matrix does not match the design section{diff}")
        return design
    return design_from_bare_aim(doc, A, source, module_type=module_type, catalog=catalog)


def _match_type(cat: Catalog, preferred: str, link_types: list[str], joint_types: list[str]) -> list[ModuleType]:
    def ok(t: ModuleType) -> bool:
        return len(t.links) == len(link_types) and len(t.joints) == len(joint_types) and \
            sorted(l.type for l in t.links) == sorted(link_types) and sorted(j.type for j in t.joints) == sorted(joint_types)

    first = [cat[preferred]] if preferred in cat and ok(cat[preferred]) else []
    return first + [t for t in cat.types() if t.name != preferred and ok(t)]


def design_from_bare_aim(doc: AimDocument, A: np.ndarray, source: str, *, module_type: str = "robmat",
                         catalog: Catalog | None = None) -> Design:
    """Rebuild a design from a matrix alone.

    Internal joints (-1 on one link, 1 on another) pair links into modules of
    a catalog type with the same link and joint types (``module_type`` first);
    a link with no internal joint is a one-link module (platform, tool) of
    its link type. Each connector column holds two port numbers, checked
    against the links they sit on. Missing twists are chosen so that loops
    of rigid links close where they can.
    """
    cat = catalog or builtin_catalog()
    if module_type not in cat:
        raise FileFormatError(f"unknown module type {module_type!r} (catalog: {', '.join(cat.names)})")
    N, M = A.shape
    L = [l.label for l in doc.links]
    # 1. internal joints group links into modules
    parent = list(range(N))

    def find(x):
        while parent[x] != x:
            x = parent[x]
        return x

    internal: list[tuple[int, int, int]] = []  # (column, from link, to link)
    connectors: list[tuple[int, int, int]] = []  # (column, link, link)
    for j, jt in enumerate(doc.joints):
        col = A[:, j]
        nz = np.flatnonzero(col)
        where = f"{source}: at matrix column {jt.label}"
        if jt.type == "c":
            if len(nz) != 2 or np.any(col[nz] <= 0):
                raise FileFormatError(f"{where}: a connector needs two positive port numbers, got {col[nz].tolist()} on {[L[i] for i in nz]}")
            connectors.append((j, int(nz[0]), int(nz[1])))
        else:
            if sorted(col[nz].tolist()) != [-1, 1]:
                raise FileFormatError(f"{where}: an internal joint ({jt.type}) needs -1 on one link and 1 on another, got {col[nz].tolist()}")
            a, b = int(nz[col[nz] == -1][0]), int(nz[col[nz] == 1][0])
            internal.append((j, a, b))
            parent[find(a)] = find(b)
    groups: dict[int, list[int]] = {}
    for i in range(N):
        groups.setdefault(find(i), []).append(i)
    module_of: dict[int, str] = {}
    link_name: dict[int, str] = {}
    modules: list[tuple[str, str]] = []
    for gi, rows in enumerate(sorted(groups.values(), key=min)):
        mid = f"m{gi + 1}"
        js = [(j, a, b) for (j, a, b) in internal if a in rows]
        cands = _match_type(cat, module_type, [doc.links[i].type for i in rows], [doc.joints[j].type for j, _, _ in js])
        if not cands:
            desc = ", ".join(f"{L[i]} ({doc.links[i].type})" for i in rows)
            raise FileFormatError(f"{source}: no module type in the catalog has links {desc} joined by joints of types "
                                  f"{[doc.joints[j].type for j, _, _ in js] or 'none'}")
        # Map the group's links onto a type's links: the same tree of joints
        # (directed from the -1 link to the 1 link), the same link and joint
        # types, and, where possible, every port number written on a link one
        # of that link's ports (this picks among symmetric matches).
        t, names = cands[0], None
        for strict_ports in (True, False):
            for cand in cands:
                names = _map_links(cand, rows, js, doc, A, connectors, strict_ports)
                if names is not None:
                    t = cand
                    break
            if names is not None:
                break
        if names is None:
            raise FileFormatError(f"{source}: links {', '.join(L[i] for i in rows)} joined by "
                                  f"{', '.join(doc.joints[j].label for j, _, _ in js)} match no catalog module type")
        for i in rows:
            module_of[i], link_name[i] = mid, names[i]
        modules.append((mid, t.name))
    types = dict(modules)
    # 2. connector ports must sit on the link they are written on
    conns = []
    for j, a, b in connectors:
        ends = []
        for i in (a, b):
            t = cat[types[module_of[i]]]
            port = int(A[i, j])
            if port not in t.port_numbers:
                raise FileFormatError(f"{source}: at matrix row {L[i]}, column {doc.joints[j].label}: "
                                      f"{t.name} has no port {port} (ports: {', '.join(map(str, t.port_numbers))})")
            on = t.port(port).link
            if on != link_name[i]:
                here = [p.number for p in t.ports if p.link == link_name[i]]
                raise FileFormatError(f"{source}: at matrix row {L[i]}, column {doc.joints[j].label}: port {port} is on the "
                                      f"{on} link of {t.name}, but {L[i]} is its {link_name[i]} link (ports {', '.join(map(str, here))})")
            ends.append({"module": module_of[i], "port": port})
        conns.append({"a": ends[0], "b": ends[1]})
    twists = _choose_twists(cat, modules, conns, source)
    for c, k in zip(conns, twists):
        c["twist"] = k
    sec = DesignSection(modules=[{"id": m, "type": t} for m, t in modules], connections=conns)
    return design_from_section(sec, source, cat)


def _map_links(t: ModuleType, rows: list[int], js, doc, A: np.ndarray, connectors, strict_ports: bool):
    """Row index -> link name of type ``t``, or None if the group does not match."""
    from networkx.algorithms.isomorphism import DiGraphMatcher

    g = nx.DiGraph()
    for i in rows:
        ports = {int(A[i, j]) for j, a, b in connectors if i in (a, b)}
        g.add_node(i, type=doc.links[i].type, ports=ports)
    for j, a, b in js:
        g.add_edge(a, b, type=doc.joints[j].type)
    h = nx.DiGraph()
    for link in t.links:
        h.add_node(link.name, type=link.type, ports={p.number for p in t.ports if p.link == link.name})
    for joint in t.joints:
        h.add_edge(joint.parent, joint.child, type=joint.type)
    if g.number_of_nodes() != h.number_of_nodes():
        return None
    gm = DiGraphMatcher(
        g, h,
        node_match=lambda x, y: x["type"] == y["type"] and (not strict_ports or x["ports"] <= y["ports"]),
        edge_match=lambda x, y: x["type"] == y["type"],
    )
    for mapping in gm.isomorphisms_iter():
        return dict(mapping)
    return None


def _twist_assignments(allowed: list[list[int]]):
    """Twist tuples in order of how many are non-zero (0 where allowed),
    generated lazily: the search stops long before 4^k for large k."""
    n = len(allowed)
    for r in range(n + 1):
        for positions in itertools.combinations(range(n), r):
            rest = [i for i in range(n) if i not in positions]
            if any(0 not in allowed[i] for i in rest):
                continue
            for values in itertools.product(*[[v for v in allowed[i] if v] for i in positions]):
                ks = [0] * n
                for i, v in zip(positions, values):
                    ks[i] = v
                yield tuple(ks)


def _choose_twists(cat: Catalog, modules, conns, source: str, budget: int = 20000) -> list[int]:
    """Twists for connectors: 0 unless a loop of rigid links needs others.

    Searches the connectors on rigid loops' cycles, fewest non-zero twists
    first (lazily, at most ``budget`` assignments), checking only the rigid
    loops (fixed transforms: fast); the caller then builds the design with
    the ordinary edits, which also solves any loop through joints."""
    from ._design import IDENTITY, Connection, Design, Module, PortRef
    from ._kinematics import (
        _connector_link,
        _rigid_chord_closes,
        compile_design,
        connectors_between,
    )

    ids = [m for m, _ in modules]
    uf = UnionFind(len(ids))
    index = {m: i for i, m in enumerate(ids)}
    for c in conns:
        uf.union(index[c["a"]["module"]], index[c["b"]["module"]])
    roots, seen = [], set()
    for m in ids:
        r = uf.find(index[m])
        if r not in seen:
            seen.add(r)
            roots.append((m, IDENTITY))
    base = Design(
        modules=tuple(Module(m, t) for m, t in modules),
        connections=tuple(Connection(PortRef(c["a"]["module"], c["a"]["port"]), PortRef(c["b"]["module"], c["b"]["port"]), 0)
                          for c in conns),
        roots=tuple(roots),
        catalog=cat,
    )
    try:
        model = compile_design(base)
    except EditError as e:
        raise FileFormatError(f"{source}: {e}") from None
    rigid = [ch for ch in model.chords if ch.rigid]
    twists = [0] * len(conns)
    if not rigid:
        return twists
    cyc = sorted({ci for ch in rigid for ci in [ch.connection] + connectors_between(
        base, _connector_link(base, base.connections[ch.connection].a),
        _connector_link(base, base.connections[ch.connection].b), skip=ch.connection)})
    allowed = [sorted(set(cat[base.module(base.connections[k].a.module).type].twists)
                      & set(cat[base.module(base.connections[k].b.module).type].twists)) for k in cyc]
    tried = 0
    for ks in _twist_assignments(allowed):
        tried += 1
        if tried > budget:
            break
        conns_t = list(base.connections)
        for k, v in zip(cyc, ks):
            conns_t[k] = Connection(conns_t[k].a, conns_t[k].b, v)
        trial = base._replace(connections=tuple(conns_t))
        if all(_rigid_chord_closes(trial, ch) for ch in rigid):
            for k, v in zip(cyc, ks):
                twists[k] = v
            return twists
    labels = ", ".join(f"{c['a']['module']}:{c['a']['port']}-{c['b']['module']}:{c['b']['port']}"
                       for c in (conns[k] for k in cyc))
    raise FileFormatError(f"{source}: no choice of twists on the connectors of its rigid loops ({labels}) closes "
                          f"them (tried {min(tried, budget)} assignments, fewest non-zero twists first)")


def paper_fig3b_aim() -> dict:
    """The paper's Fig. 3(b) AIM typed in as a bare AIM JSON document."""
    rows = [
        [-1, 0, 0, 0, 0, 0, 0, 0],
        [1, 4, 0, 6, 0, 0, 0, 0],
        [0, 4, 1, 0, 0, 0, 5, 0],
        [0, 0, -1, 0, 0, 0, 0, 0],
        [0, 0, 0, 0, -1, 0, 0, 0],
        [0, 0, 0, 5, 1, 4, 0, 0],
        [0, 0, 0, 0, 0, 1, 2, -1],
        [0, 0, 0, 0, 0, 0, 0, 1],
    ]
    jt = ["s", "c", "s", "c", "s", "c", "c", "s"]
    return {
        "format": AIM_FORMAT,
        "version": 1,
        "links": [{"label": f"L{i + 1}", "type": "P"} for i in range(8)],
        "joints": [{"label": f"J{j + 1}", "type": t} for j, t in enumerate(jt)],
        "matrix": rows,
    }
