"""AIM JSON files (format ``modular-designer/aim``): written from a design, read into one.

A full AIM file carries the design section beside the matrix (it must agree
with it); a bare one holds only the matrix, labels and types, from which a
design of catalog module types is formed (ports, twists and which module
each link belongs to are inferred; where none or several fit, the message
says why).
"""

from __future__ import annotations

import itertools
from collections import Counter, deque
from typing import Any, Literal

import numpy as np
import pydantic
from pydantic import BaseModel, ConfigDict, Field

from ..geometry import _se3
from ..graph import AIM, build_aim
from ..model import (
    Catalog,
    Design,
    FileFormatError,
    ModuleType,
    builtin_catalog,
    limits,
)
from ..model._forest import UnionFind
from ._design_file import (
    AIM_FORMAT,
    DesignSection,
    check_section_sizes,
    design_from_section,
    design_to_dict,
    pydantic_message,
)


# ------------------------------------------------------------- AIM JSON
class AimEntry(BaseModel):
    """A link or a joint of an AIM file: a label and a type. Other keys are
    kept for other programs; in a full AIM file the ones the exporter writes
    (module, link, joint, axes, twist, ends) must agree with the design."""

    model_config = ConfigDict(extra="allow", strict=True)
    label: str
    type: str


class AimDocument(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)
    format: Literal["modular-designer/aim"]
    version: Literal[1]
    links: list[AimEntry] = Field(max_length=limits.aim_links)
    joints: list[AimEntry] = Field(max_length=limits.aim_joints)
    matrix: list[list[int]] = Field(max_length=limits.aim_links, description=(
        "One row per link, one entry per joint: -1, 0, 1 or a port number (1 to 999)."))
    design: DesignSection | None = None


def _aim_entries(design: Design) -> tuple[list[dict], list[dict], AIM]:
    """The links and joints of the design's AIM JSON (labels, types and the
    keys other programs use), and the AIM."""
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
    return links, joints, aim


def aim_document(design: Design, **kw) -> dict:
    """AIM JSON: the matrix with labelled links and joints plus the design section."""
    links, joints, aim = _aim_entries(design)
    return {
        "format": AIM_FORMAT,
        "version": 1,
        "links": links,
        "joints": joints,
        "matrix": aim.matrix.tolist(),
        "design": design_to_dict(design, **kw),
    }


def _check_aim_sizes(data: Any, source: str) -> None:
    """Refuse an AIM (raw JSON data) beyond the limits, before validation."""
    if not isinstance(data, dict):
        return
    for key, limit in (("links", limits.aim_links), ("joints", limits.aim_joints)):
        v = data.get(key)
        if isinstance(v, list) and len(v) > limit:
            raise FileFormatError(f"{source}: at {key}: an AIM has at most {limit} {key}, this file has {len(v)}")
    m = data.get("matrix")
    if isinstance(m, list):
        if len(m) > limits.aim_links:
            raise FileFormatError(f"{source}: at matrix: an AIM has at most {limits.aim_links} rows, this file has {len(m)}")
        n = sum(len(r) for r in m if isinstance(r, list))
        if n > limits.aim_entries:
            raise FileFormatError(f"{source}: at matrix: an AIM has at most {limits.aim_entries} entries, "
                                  f"this file has {n}")
    check_section_sizes(data.get("design"), source, "design.")


def _check_shape(doc: AimDocument, source: str) -> np.ndarray:
    N, M = len(doc.links), len(doc.joints)
    if len(doc.matrix) != N:
        raise FileFormatError(f"{source}: at matrix: {len(doc.matrix)} rows for {N} links")
    for i, row in enumerate(doc.matrix):
        if len(row) != M:
            raise FileFormatError(f"{source}: at matrix.{i} ({doc.links[i].label}): {len(row)} entries for {M} joints")
    lo, hi = -1, limits.port_number
    for i, row in enumerate(doc.matrix):
        if row and (min(row) < lo or max(row) > hi):
            j = next(j for j, v in enumerate(row) if not lo <= v <= hi)
            raise FileFormatError(f"{source}: at matrix.{i}.{j} ({doc.links[i].label}, {doc.joints[j].label}): "
                                  f"{row[j]} is not an AIM entry (-1, 0, 1 or a port number up to {hi})")
    for what, items in (("links", doc.links), ("joints", doc.joints)):
        dup = sorted(x for x, n in Counter(x.label for x in items).items() if n > 1)
        if dup:
            raise FileFormatError(f"{source}: at {what}: labels repeat: {', '.join(dup[:10])}"
                                  + (f" and {len(dup) - 10} more" if len(dup) > 10 else ""))
    return np.array(doc.matrix, dtype=int).reshape(N, M)


_EXTRA_KEYS = ("module", "link", "joint", "axes", "twist", "ends")


def _first_difference(theirs: Any, mine: Any, path: str) -> tuple[str, Any, Any] | None:
    """The first place where two JSON values differ (types included: 1 is
    not 1.0 nor true), as (path, theirs, mine)."""
    if isinstance(theirs, dict) and isinstance(mine, dict):
        for k in list(theirs) + [k for k in mine if k not in theirs]:
            if k not in theirs or k not in mine:
                return f"{path}.{k}", theirs.get(k, _MISSING), mine.get(k, _MISSING)
            d = _first_difference(theirs[k], mine[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(theirs, list) and isinstance(mine, list) and len(theirs) == len(mine):
        for i, (a, b) in enumerate(zip(theirs, mine)):
            d = _first_difference(a, b, f"{path}.{i}")
            if d:
                return d
        return None
    if type(theirs) is type(mine) and theirs == mine:
        return None
    return path, theirs, mine


class _Missing:
    def __repr__(self) -> str:
        return "nothing"


_MISSING = _Missing()


def _check_against_design(doc: AimDocument, A: np.ndarray, design: Design, source: str) -> None:
    """A full AIM file's links, joints (labels, types and the optional keys
    the exporter writes) and matrix must be what its design section gives."""
    mine_links, mine_joints, mine = _aim_entries(design)
    for what, theirs, ours in (("links", doc.links, mine_links), ("joints", doc.joints, mine_joints)):
        if len(theirs) != len(ours):
            raise FileFormatError(f"{source}: at {what}: the file lists {len(theirs)} {what}, "
                                  f"its design section gives {len(ours)}")
        for i, (t, o) in enumerate(zip(theirs, ours)):
            extra = t.model_extra or {}
            keys = ["label", "type"] + [k for k in _EXTRA_KEYS if k in extra]
            d = _first_difference({k: getattr(t, k) if k in ("label", "type") else extra[k] for k in keys},
                                  {k: o[k] for k in keys if k in o}, f"{what}.{i}")
            if d:
                where, a, b = d
                gives = f"gives {b!r}" if b is not _MISSING else "gives no such value here"
                raise FileFormatError(f"{source}: at {where}: the file says {a!r}, its design section {gives}")
    if mine.matrix.shape != A.shape or not np.array_equal(mine.matrix, A):
        if mine.matrix.shape == A.shape:
            i, j = map(int, np.argwhere(mine.matrix != A)[0])
            diff = (f"; first difference at row {doc.links[i].label}, column {doc.joints[j].label}: "
                    f"file {A[i, j]}, design gives {mine.matrix[i, j]}")
        else:
            diff = (f"; the design gives a {mine.matrix.shape[0]}x{mine.matrix.shape[1]} matrix, "
                    f"the file {A.shape[0]}x{A.shape[1]}")
        raise FileFormatError(f"{source}: at matrix: the matrix does not match the design section{diff}")


def design_from_aim_data(data: Any, source: str, *, module_type: str = "robmat", catalog: Catalog | None = None,
                         strict_module_type: bool = False) -> Design:
    """The design of an AIM JSON document: its design section (which the
    rest of the file must agree with), or, for a bare AIM, a design rebuilt
    from the matrix with ``module_type`` preferred for its modules.

    With ``strict_module_type`` (a type the user asked for by name), a bare
    AIM none of whose modules ``module_type`` can form is refused with the
    reason and the types that would fit, instead of using others silently.
    """
    _check_aim_sizes(data, source)
    try:
        doc = AimDocument.model_validate(data)
    except pydantic.ValidationError as e:
        raise FileFormatError(pydantic_message(source, e)) from None
    A = _check_shape(doc, source)
    if doc.design is not None:
        design = design_from_section(doc.design, f"{source}: design", catalog)
        _check_against_design(doc, A, design, source)
        return design
    return design_from_bare_aim(doc, A, source, module_type=module_type, catalog=catalog,
                                strict_module_type=strict_module_type)


def _match_type(cat: Catalog, preferred: str, link_types: list[str], joint_types: list[str]) -> list[ModuleType]:
    def ok(t: ModuleType) -> bool:
        return len(t.links) == len(link_types) and len(t.joints) == len(joint_types) and \
            sorted(l.type for l in t.links) == sorted(link_types) and sorted(j.type for j in t.joints) == sorted(joint_types)

    first = [cat[preferred]] if preferred in cat and ok(cat[preferred]) else []
    return first + [t for t in cat.types() if t.name != preferred and ok(t)]


def _count(n: int, what: str) -> str:
    return f"{n} {what}" + ("" if n == 1 else "s")


def _cannot_form(cat: Catalog, module_type: str, doc: AimDocument, rows: list[int], js, fits: list[str],
                 source: str) -> FileFormatError:
    """Why ``module_type`` forms none of a bare AIM's modules (shown for its
    first module), and which types would."""
    t = cat[module_type]
    links = ", ".join(doc.links[i].label for i in rows)
    ltypes = ", ".join(doc.links[i].type for i in rows)
    jtypes = [doc.joints[j].type for j, _, _ in js]
    if js:
        need = (f"{links} ({ltypes}) joined by {', '.join(doc.joints[j].label for j, _, _ in js)} "
                f"({', '.join(jtypes)}) need a type of {_count(len(rows), 'link')} and "
                f"{_count(len(js), 'internal joint')}")
    else:
        need = f"{links} ({ltypes}) is one link with no internal joint"
    have = f"{t.name} has {_count(len(t.links), 'link')} ({', '.join(l.type for l in t.links)}) and " + (
        f"{_count(len(t.joints), 'internal joint')} ({', '.join(j.type for j in t.joints)})" if t.joints
        else "no internal joint")
    if t.name in fits:
        why = (f"{links} match {t.name}'s links and joints, but the port numbers the matrix writes on them "
               f"are not ports of those links")
        fits = [f for f in fits if f != t.name]
    else:
        why = f"{need}, but {have}"
    return FileFormatError(f"{source}: module type {module_type!r} cannot form this AIM's modules: {why}; "
                           f"types that fit: {', '.join(fits) if fits else 'none in the catalog'}")


def design_from_bare_aim(doc: AimDocument, A: np.ndarray, source: str, *, module_type: str = "robmat",
                         catalog: Catalog | None = None, strict_module_type: bool = False) -> Design:
    """Rebuild a design from a matrix alone.

    Internal joints (-1 on one link, 1 on another) pair links into modules of
    a catalog type with the same link and joint types (``module_type`` first);
    a link with no internal joint is a one-link module (platform, tool) of
    its link type. Each connector column holds two port numbers, checked
    against the links they sit on. Missing twists are chosen so that loops
    of rigid links close where they can. With ``strict_module_type``, an AIM
    none of whose modules ``module_type`` can form is refused, saying why.
    """
    cat = catalog or builtin_catalog()
    if module_type not in cat:
        raise FileFormatError(f"unknown module type {module_type!r} (catalog: {', '.join(cat.names)})")
    N, M = A.shape
    L = [l.label for l in doc.links]
    # 1. internal joints group links into modules
    uf = UnionFind(N)
    internal: list[tuple[int, int, int]] = []  # (column, from link, to link)
    connectors: list[tuple[int, int, int]] = []  # (column, link, link)
    for j, jt in enumerate(doc.joints):
        col = A[:, j]
        nz = np.flatnonzero(col)
        where = f"{source}: at matrix column {jt.label}"
        if jt.type == "c":
            if len(nz) != 2 or np.any(col[nz] <= 0):
                raise FileFormatError(f"{where}: a connector needs two positive port numbers, got {col[nz].tolist()[:8]} "
                                      f"on {[L[i] for i in nz[:8]]}")
            connectors.append((j, int(nz[0]), int(nz[1])))
        else:
            if len(nz) != 2 or sorted(col[nz].tolist()) != [-1, 1]:
                raise FileFormatError(f"{where}: an internal joint ({jt.type}) needs -1 on one link and 1 on another, "
                                      f"got {col[nz].tolist()[:8]}")
            a, b = int(nz[col[nz] == -1][0]), int(nz[col[nz] == 1][0])
            internal.append((j, a, b))
            uf.union(a, b)
    group_of = [uf.find(i) for i in range(N)]
    groups: dict[int, list[int]] = {}
    for i in range(N):
        groups.setdefault(group_of[i], []).append(i)
    joints_of: dict[int, list[tuple[int, int, int]]] = {}
    for jab in internal:
        joints_of.setdefault(group_of[jab[1]], []).append(jab)
    ports_of: list[set[int]] = [set() for _ in range(N)]
    for j, a, b in connectors:
        ports_of[a].add(int(A[a, j]))
        ports_of[b].add(int(A[b, j]))
    module_of: dict[int, str] = {}
    link_name: dict[int, str] = {}
    modules: list[tuple[str, str]] = []
    matches: dict[tuple, list[ModuleType]] = {}
    first_group = None
    for gi, rows in enumerate(sorted(groups.values(), key=lambda r: r[0])):
        mid = f"m{gi + 1}"
        js = joints_of.get(group_of[rows[0]], [])
        ltypes, jtypes = [doc.links[i].type for i in rows], [doc.joints[j].type for j, _, _ in js]
        key = (tuple(sorted(ltypes)), tuple(sorted(jtypes)))
        if key not in matches:
            matches[key] = _match_type(cat, module_type, ltypes, jtypes)
        cands = matches[key]
        if first_group is None or (js and not first_group[1]):
            first_group = (rows, js, [c.name for c in cands])
        if not cands:
            desc = ", ".join(f"{L[i]} ({doc.links[i].type})" for i in rows)
            raise FileFormatError(f"{source}: no module type in the catalog has links {desc} joined by joints of types "
                                  f"{jtypes or 'none'}")
        # Map the group's links onto a type's links: the same tree of joints
        # (directed from the -1 link to the 1 link), the same link and joint
        # types, and, where possible, every port number written on a link one
        # of that link's ports (this picks among symmetric matches).
        t, names = cands[0], None
        for strict_ports in (True, False):
            for cand in cands:
                names = _map_links(cand, rows, js, doc, ports_of, strict_ports)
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
    if strict_module_type and modules and not any(t == module_type for _, t in modules):
        rows, js, fits = first_group
        raise _cannot_form(cat, module_type, doc, rows, js, fits, source)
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


def _map_links(t: ModuleType, rows: list[int], js, doc, ports_of: list[set[int]], strict_ports: bool):
    """Row index -> link name of type ``t``, or None if the group does not match."""
    import networkx as nx  # here, not at the top: reading a design file needs no networkx (issue 19)
    from networkx.algorithms.isomorphism import DiGraphMatcher

    g = nx.DiGraph()
    for i in rows:
        g.add_node(i, type=doc.links[i].type, ports=ports_of[i])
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
    """Twist assignments as (positions, values): the positions whose twist is
    not 0 and their twists, in order of how many are non-zero (positions
    where 0 is not allowed always among them), generated lazily: the search
    stops long before 4^k for large k."""
    n = len(allowed)
    required = tuple(i for i in range(n) if 0 not in allowed[i])
    others = [i for i in range(n) if 0 in allowed[i]]
    choices = [[v for v in a if v] for a in allowed]
    for r in range(len(required), n + 1):
        for extra in itertools.combinations(others, r - len(required)):
            positions = tuple(sorted(required + extra))
            for values in itertools.product(*[choices[i] for i in positions]):
                yield positions, values


def _choose_twists(cat: Catalog, modules, conns, source: str, budget: int | None = None) -> list[int]:
    """Twists for connectors: 0 unless a loop of rigid links needs others.

    Rigid loops are the connections that close a cycle of connections (in
    their order, as the kinematic model finds them); each is checked along
    one chain of the other connections. The search runs over the connectors
    on those chains, fewest non-zero twists first (lazily, at most
    ``budget`` assignments, ``limits.twist_trials`` by default). A trial
    re-checks only the loops whose chain holds a changed connector, each in
    as many matrix products as it has changed connectors (products of the
    all-zero chain are kept per loop), so the search costs nothing like
    trials x loops x chain length. The caller then builds the design with
    the ordinary checks, which also solve any loop through joints."""
    budget = limits.twist_trials if budget is None else budget
    types = {m: cat[t] for m, t in modules}

    def link(end) -> tuple[str, int]:
        t = types[end["module"]]
        return end["module"], t.link_index(t.port(end["port"]).link)

    ends = [(link(c["a"]), link(c["b"])) for c in conns]
    index: dict[tuple[str, int], int] = {}
    for u, v in ends:
        index.setdefault(u, len(index))
        index.setdefault(v, len(index))
    uf = UnionFind(len(index))
    rigid = [ci for ci, (u, v) in enumerate(ends) if not uf.union(index[u], index[v])]
    twists = [0] * len(conns)
    if not rigid:
        return twists
    adj: list[list[tuple[int, int, bool]]] = [[] for _ in index]
    for ci, (u, v) in enumerate(ends):
        adj[index[u]].append((ci, index[v], True))
        adj[index[v]].append((ci, index[u], False))

    def chain(ch: int) -> list[tuple[int, bool]]:
        """(connection, walked a to b) from the chord's a link to its b link
        through the other connections: breadth first, in connection order."""
        src, dst = index[ends[ch][0]], index[ends[ch][1]]
        prev: dict[int, tuple | None] = {src: None}
        queue = deque([src])
        while queue:
            x = queue.popleft()
            if x == dst:
                break
            for ci, y, fwd in adj[x]:
                if ci != ch and y not in prev:
                    prev[y] = (x, ci, fwd)
                    queue.append(y)
        steps, x = [], dst
        while prev.get(x) is not None:
            x, ci, fwd = prev[x]
            steps.append((ci, fwd))
        return steps[::-1]

    chains = {ch: chain(ch) for ch in rigid}
    cyc = sorted(set(rigid) | {ci for ch in rigid for ci, _ in chains[ch]})

    def dock(ci: int, k: int) -> np.ndarray:
        c = conns[ci]
        ta, tb = types[c["a"]["module"]], types[c["b"]["module"]]
        return _se3.docking_transform(ta.port(c["a"]["port"]).matrix, tb.port(c["b"]["port"]).matrix, k)

    D = {ci: [dock(ci, k) for k in range(4)] for ci in cyc}
    Dinv = {ci: [_se3.inv(T) for T in D[ci]] for ci in cyc}

    def step(ci: int, fwd: bool, k: int) -> np.ndarray:
        return D[ci][k] if fwd else Dinv[ci][k]

    prefix, prefix_inv, position, chords_of = {}, {}, {}, {ci: [] for ci in cyc}
    for ch in rigid:
        P = [np.eye(4)]
        for ci, fwd in chains[ch]:
            P.append(P[-1] @ step(ci, fwd, 0))
        prefix[ch], prefix_inv[ch] = P, [_se3.inv(T) for T in P]
        position[ch] = {ci: p + 1 for p, (ci, _) in enumerate(chains[ch])}
        for ci in {ch, *position[ch]}:
            chords_of[ci].append(ch)

    def closes(ch: int, trial: dict[int, int]) -> bool:
        P, Pinv, pos = prefix[ch], prefix_inv[ch], position[ch]
        T, last = np.eye(4), 0
        for p in sorted(pos[ci] for ci in trial if ci in pos):
            ci, fwd = chains[ch][p - 1]
            T = T @ (Pinv[last] @ P[p - 1]) @ step(ci, fwd, trial[ci])
            last = p
        T = T @ (Pinv[last] @ P[-1])
        return _se3.poses_agree(D[ch][trial.get(ch, 0)], T)

    failing = [ch for ch in rigid if not closes(ch, {})]  # with every twist 0
    allowed = [sorted(set(types[conns[k]["a"]["module"]].twists) & set(types[conns[k]["b"]["module"]].twists))
               for k in cyc]
    tried = 0
    for positions, values in _twist_assignments(allowed):
        tried += 1
        if tried > budget:
            break
        trial = {cyc[p]: v for p, v in zip(positions, values)}
        touched = {ch for ci in trial for ch in chords_of[ci]}
        if any(ch not in touched for ch in failing):
            continue  # a loop that does not close with all twists 0, and no twist on it changed
        if all(closes(ch, trial) for ch in touched):
            for ci, v in trial.items():
                twists[ci] = v
            return twists
    labels = ", ".join(f"{c['a']['module']}:{c['a']['port']}-{c['b']['module']}:{c['b']['port']}"
                       for c in (conns[k] for k in cyc[:12])) + (f" and {len(cyc) - 12} more" if len(cyc) > 12 else "")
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
