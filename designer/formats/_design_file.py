"""Design files (JSON): the canonical state written out, validated on read.

A design document::

    {"format": "modular-designer/design", "version": 1,
     "title": "...", "notes": "...",
     "modules": [{"id": "m1", "type": "robmat"}, ...],
     "connections": [{"a": {"module": "m1", "port": 4},
                      "b": {"module": "m2", "port": 4}, "twist": 0}, ...],
     "roots": [{"module": "m1", "T_world_root": [[...4x4...]]}],
     "joint_values": {"m1": [q1, q2, q3], ...},      # radians, per module
     "catalog": [ ...module types that are not built in... ]}

The ``design`` section of an AIM JSON file has the same fields.
Reading checks everything the ordinary edits check, so a file can never
hold a design that the editor would refuse (occupied port, loop that does
not close, ...), within the limits of ``_limits.py`` (docs/limits.md),
checked before any other work.
"""

from __future__ import annotations

import json
from collections import Counter, deque
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pydantic
from pydantic import BaseModel, ConfigDict, Field

from ..geometry import _se3, tol
from ..kinematics._model import _describe_error
from ..model import (
    Catalog,
    Connection,
    Design,
    EditError,
    Environment,
    FileFormatError,
    LoopClosureError,
    Module,
    PortRef,
    builtin_catalog,
    limits,
    parse_module_type,
)
from ..model._catalog import BUILTIN_TYPES, validation_lines
from ..model._limits import check_size, parse_json, read_text
from ..model._loops import closing_twists
from ..model._parts import as_matrix_tuple

DESIGN_FORMAT = "modular-designer/design"
AIM_FORMAT = "modular-designer/aim"


class _Strict(BaseModel):
    """File sections: unknown keys and loosely typed values are refused."""

    model_config = ConfigDict(extra="forbid", strict=True)


MODULE_ID = r"^[A-Za-z0-9_.-]+$"  # ids name scene nodes (/design/<id>/...): no '/'

Row4 = Annotated[list[float], Field(min_length=4, max_length=4)]


class PortRefModel(_Strict):
    module: str
    port: int = Field(ge=0, le=limits.port_number)


class ConnectionModel(_Strict):
    a: PortRefModel
    b: PortRefModel
    twist: int = Field(default=0, ge=0, le=3)


class ModuleModel(_Strict):
    id: str = Field(min_length=1, max_length=limits.module_id_chars, pattern=MODULE_ID)
    type: str


class RootModel(_Strict):
    module: str
    T_world_root: Annotated[list[Row4], Field(min_length=4, max_length=4)] = Field(
        default_factory=lambda: np.eye(4).tolist())


class DesignSection(_Strict):
    title: str | None = None
    notes: str | None = None
    modules: list[ModuleModel] = Field(max_length=limits.modules)
    connections: list[ConnectionModel] = Field(default_factory=list, max_length=limits.connections)
    roots: list[RootModel] = Field(default_factory=list, max_length=limits.modules)
    joint_values: dict[str, list[float]] = Field(default_factory=dict, max_length=limits.modules)
    catalog: list[dict[str, Any]] = Field(default_factory=list, max_length=limits.catalog_types)
    environment: Environment | None = Field(default=None, description=(
        "The robot's surroundings: a floor and obstacles (designer.model._environment). Without it: none."))


class DesignDocument(DesignSection):
    format: Literal["modular-designer/design"]
    version: Literal[1]


def pydantic_message(source: str, err: pydantic.ValidationError, prefix: str = "") -> str:
    return "\n".join([f"{source}: malformed file", *validation_lines(err, (prefix,))])


def design_to_dict(design: Design, *, title: str | None = None, notes: str | None = None) -> dict:
    """The design section (no format/version keys)."""
    used = {m.type for m in design.modules}
    custom = [design.catalog[t].model_dump(mode="json") for t in sorted(used)
              if t not in BUILTIN_TYPES or design.catalog[t] != builtin_catalog()[t]]
    out: dict[str, Any] = {}
    if title:
        out["title"] = title
    if notes:
        out["notes"] = notes
    out["modules"] = [{"id": m.id, "type": m.type} for m in design.modules]
    out["connections"] = [
        {"a": {"module": c.a.module, "port": c.a.port}, "b": {"module": c.b.module, "port": c.b.port}, "twist": c.twist}
        for c in design.connections
    ]
    out["roots"] = [{"module": r, "T_world_root": [list(row) for row in T]} for r, T in design.roots]
    out["joint_values"] = {m: list(v) for m, v in design.joint_values}
    if custom:
        out["catalog"] = custom
    env = design.environment
    if env is not None and not env.empty:
        out["environment"] = env.model_dump(mode="json", exclude_defaults=True)
        if env.floor is not None:
            out["environment"]["floor"] = {"z": env.floor.z}
    return out


def design_document(design: Design, **kw) -> dict:
    return {"format": DESIGN_FORMAT, "version": 1, **design_to_dict(design, **kw)}


def check_section_sizes(data: Any, source: str, prefix: str = "") -> None:
    """Refuse a design section (raw JSON data) beyond the limits, before any
    validation: counts only, so it costs nothing."""
    if not isinstance(data, dict):
        return
    for key, limit, what in (("modules", limits.modules, "modules"),
                             ("connections", limits.connections, "connections"),
                             ("roots", limits.modules, "roots"),
                             ("joint_values", limits.modules, "modules with joint values"),
                             ("catalog", limits.catalog_types, "module types")):
        v = data.get(key)
        if isinstance(v, (list, dict)) and len(v) > limit:
            raise FileFormatError(f"{source}: at {prefix}{key}: a design holds at most {limit} {what}, "
                                  f"this file has {len(v)}")


def _repeats(values: list[str]) -> list[str]:
    return sorted(v for v, n in Counter(values).items() if n > 1)


def _listed(names: list[str], most: int = 10) -> str:
    more = f" and {len(names) - most} more" if len(names) > most else ""
    return ", ".join(names[:most]) + more


class _RigidFrames:
    """Links joined by connections alone (rigid bodies), with each link's
    pose in its body's frame: a union-find whose links carry T_parent_link
    (path compression and union by size: near-linear in all)."""

    def __init__(self):
        self.parent: dict = {}
        self.T: dict = {}  # link -> T_parent_link
        self.size: dict = {}

    def find(self, x) -> tuple[Any, np.ndarray]:
        """(body root, T_root_x)."""
        path = []
        while self.parent.get(x, x) != x:
            path.append(x)
            x = self.parent[x]
        acc = np.eye(4)
        for node in reversed(path):  # nearest the root first
            acc = acc @ self.T[node]
            self.T[node], self.parent[node] = acc, x
        return x, (self.T[path[0]] if path else np.eye(4))

    def union(self, a, b, T_a_b: np.ndarray) -> None:
        ra, Ta = self.find(a)
        rb, Tb = self.find(b)
        if ra == rb:
            return
        T_ra_rb = Ta @ T_a_b @ _se3.inv(Tb)
        if self.size.get(ra, 1) < self.size.get(rb, 1):
            ra, rb, T_ra_rb = rb, ra, _se3.inv(T_ra_rb)
        self.parent[rb], self.T[rb] = ra, T_ra_rb
        self.size[ra] = self.size.get(ra, 1) + self.size.get(rb, 1)


def design_from_section(sec: DesignSection, source: str, catalog: Catalog | None = None) -> Design:
    """The design a section describes (see _structure_from_section), with its environment."""
    design = _structure_from_section(sec, source, catalog)
    return design.with_environment(sec.environment) if sec.environment is not None else design


def _structure_from_section(sec: DesignSection, source: str, catalog: Catalog | None = None) -> Design:
    """The design a section describes, with every check the editor makes.

    A file can never hold a design the editor would refuse: each connection
    of the breadth-first tree from each molecule's root is checked as
    ``Design.attach`` checks it, every other one as ``Design.connect`` does
    (ports exist and are free, genders mate, twists allowed, rigid loops
    meet, loops through joints close), in the order the editor would meet
    them and in its words. The checks run in bulk and the Design is built
    once, so reading costs time linear in the file (plus one numerical solve
    per loop through joints, at most ``limits.joint_loops``)."""
    check_section_sizes({"modules": sec.modules, "connections": sec.connections, "roots": sec.roots,
                         "joint_values": sec.joint_values, "catalog": sec.catalog}, source)
    cat = catalog or builtin_catalog()
    if sec.catalog:
        cat = cat.with_types([parse_module_type(t, f"{source}: catalog.{i}") for i, t in enumerate(sec.catalog)])
    ids = [m.id for m in sec.modules]
    dup = _repeats(ids)
    if dup:
        raise FileFormatError(f"{source}: at modules: module ids repeat: {_listed(dup)}")
    for i, m in enumerate(sec.modules):
        if m.type not in cat:
            raise FileFormatError(f"{source}: at modules.{i}.type: unknown module type {m.type!r} (catalog: {', '.join(cat.names)})")
    types = {m.id: cat[m.type] for m in sec.modules}
    conns = sec.connections
    for i, c in enumerate(conns):
        for end in ("a", "b"):
            ref = getattr(c, end)
            if ref.module not in types:
                raise FileFormatError(f"{source}: at connections.{i}.{end}.module: unknown module {ref.module!r}")
    roots: dict[str, Any] = {}
    for i, r in enumerate(sec.roots):
        if r.module not in types:
            raise FileFormatError(f"{source}: at roots.{i}.module: unknown module {r.module!r}")
        if r.module in roots:
            raise FileFormatError(f"{source}: at roots.{i}.module: module {r.module} is listed as a root twice")
        if not _se3.is_rigid(np.asarray(r.T_world_root, dtype=float)):
            raise FileFormatError(f"{source}: at roots.{i}.T_world_root: not a rigid transform (rotation part must "
                                  "be orthonormal with determinant 1, last row 0 0 0 1, all entries finite)")
        roots[r.module] = r.T_world_root

    checker = Design(catalog=cat)  # its mating check reads only the catalog
    port_use: dict[PortRef, PortRef] = {}  # used port -> the port docked to it
    made: dict[int, Connection] = {}  # connection index -> the design's connection

    def check_port(ref: PortRef) -> None:  # as Design._check_port
        t = types[ref.module]
        if ref.port not in t.port_numbers:
            raise EditError(f"module {ref.module} ({t.name}) has no port {ref.port} "
                            f"(ports: {', '.join(map(str, t.port_numbers))})")
        o = port_use.get(ref)
        if o is not None:
            raise EditError(f"port {ref.port} of module {ref.module} is already used (docked to port {o.port} of {o.module})")

    def use(ci: int, a: PortRef, b: PortRef, twist: int) -> None:
        port_use[a], port_use[b] = b, a
        made[ci] = Connection(a, b, int(twist))

    # 1. Each molecule: its root (the file's, else its first module), then a
    # breadth-first walk attaching modules as Design.attach would.
    order = {m: k for k, m in enumerate(ids)}
    adj: dict[str, list[int]] = {m: [] for m in ids}
    for ci, c in enumerate(conns):
        adj[c.a.module].append(ci)
        adj[c.b.module].append(ci)
    placed: set[str] = set()
    root_poses: list[tuple[str, Any]] = []
    try:
        for start in ids:
            if start in placed:
                continue
            comp, stack = [start], [start]
            seen = {start}
            while stack:
                x = stack.pop()
                for ci in adj[x]:
                    c = conns[ci]
                    for y in (c.a.module, c.b.module):
                        if y not in seen:
                            seen.add(y)
                            comp.append(y)
                            stack.append(y)
            declared = sorted((m for m in comp if m in roots), key=order.__getitem__)
            if len(declared) > 1:
                raise FileFormatError(f"{source}: at roots: modules {', '.join(declared)} are roots of the same molecule")
            root = declared[0] if declared else min(comp, key=order.__getitem__)
            placed.add(root)
            T = roots.get(root)
            root_poses.append((root, as_matrix_tuple(np.eye(4) if T is None else np.asarray(T, dtype=float))))
            queue = deque([root])
            while queue:
                x = queue.popleft()
                for ci in adj[x]:
                    if ci in made:
                        continue
                    c = conns[ci]
                    near, far = (c.a, c.b) if c.a.module == x else (c.b, c.a)
                    if far.module in placed:
                        continue
                    near, far = PortRef(near.module, near.port), PortRef(far.module, far.port)
                    t = types[far.module]
                    try:  # as Design.attach(t, far.port, near, twist=c.twist, module_id=far.module)
                        check_port(near)
                        if far.port not in t.port_numbers:
                            raise EditError(f"module type {t.name} has no port {far.port} "
                                            f"(ports: {', '.join(map(str, t.port_numbers))})")
                        checker._check_mate(types[near.module], near.port, t, far.port, c.twist,
                                            f"attach {t.name} port {far.port} to {near}")
                    except EditError as e:
                        raise EditError(f"at connections.{ci}: {e}") from None
                    use(ci, near, far, c.twist)
                    placed.add(far.module)
                    queue.append(far.module)
    except EditError as e:
        raise FileFormatError(f"{source}: {e}") from None

    # 2. Joint values (loops are closed starting from them).
    q = {}
    for mid, vals in sec.joint_values.items():
        if mid not in types:
            raise FileFormatError(f"{source}: at joint_values.{mid}: unknown module {mid!r}")
        t = types[mid]
        n = t.n_axes
        if len(vals) != n:
            raise FileFormatError(f"{source}: at joint_values.{mid}: module {mid} ({t.name}) has {n} joint axes, got {len(vals)} values")
        for k, (v, (lo, hi)) in enumerate(zip(vals, t.axis_limits)):
            if not np.isfinite(v) or v < lo - tol.angle or v > hi + tol.angle:
                raise FileFormatError(f"{source}: at joint_values.{mid}.{k}: {v!r} rad is not within the axis "
                                      f"limits [{lo:.4g}, {hi:.4g}] rad")
        q[mid] = tuple(float(v) for v in vals)
    tree = sorted(made)
    design = Design(
        modules=tuple(Module(m.id, m.type) for m in sec.modules),
        connections=tuple(made[ci] for ci in tree),
        roots=tuple(sorted(root_poses, key=lambda r: order[r[0]])),
        joint_values=tuple((m.id, q.get(m.id, (0.0,) * types[m.id].n_axes)) for m in sec.modules if types[m.id].n_axes),
        catalog=cat,
    )
    chords = [ci for ci in range(len(conns)) if ci not in made]
    if not chords:
        return design

    # 3. The other connections close loops, in the file's order, as
    # Design.connect would: a loop of rigid links must meet (checked here on
    # the rigid bodies' frames), a loop through joints is solved by connect.
    def link_of(ref: PortRef) -> tuple[str, int]:
        t = types[ref.module]
        return ref.module, t.link_index(t.port(ref.port).link)

    def across(c: Connection) -> np.ndarray:  # T_linkA_linkB
        ta, tb = types[c.a.module], types[c.b.module]
        return _se3.docking_transform(ta.port(c.a.port).matrix, tb.port(c.b.port).matrix, c.twist)

    frames = _RigidFrames()
    for ci in tree:
        frames.union(link_of(made[ci].a), link_of(made[ci].b), across(made[ci]))
    joint_loops: list[int] = []  # the connections, in the file's order, that close loops through joints
    try:
        for k, ci in enumerate(chords):
            c = conns[ci]
            a, b = PortRef(c.a.module, c.a.port), PortRef(c.b.module, c.b.port)
            where = f"connect {a} to {b}"
            try:  # as Design.connect(a, b, twist=c.twist)
                check_port(a)
                check_port(b)
                if a == b:
                    raise EditError(f"cannot connect port {a} to itself")
                checker._check_mate(types[a.module], a.port, types[b.module], b.port, c.twist, where)
                if a.module == b.module and len(types[a.module].links) == 1:
                    raise EditError(f"{where}: both ports are on the same rigid link")
                la, lb = link_of(a), link_of(b)
                ra, Ta = frames.find(la)
                rb, Tb = frames.find(lb)
                T_A_B = across(Connection(a, b, int(c.twist)))
                if ra == rb:  # a loop of rigid links: its port frames must meet
                    T_path = _se3.inv(Ta) @ Tb
                    d, ang = _se3.pose_error(T_A_B, T_path)
                    if d > tol.position or ang > tol.angle:
                        so_far = design._replace(connections=tuple(made[i] for i in tree + chords[:k]))
                        ks = closing_twists(so_far, a, b, T_path)
                        if not ks and len(made) < limits.hint_connections:
                            so_far.connect(a, b, twist=c.twist)  # the editor's own message, with its hint
                        hint = (f"; twist {', '.join(map(str, ks))} would close it" if ks else
                                "; no twist of this connector closes it")
                        raise LoopClosureError(f"{where}: this loop holds only rigid links and its port frames are "
                                               f"{_describe_error(d, ang)}{hint}", d, ang, ks)
                else:  # a loop through joints: closed below, all at once
                    joint_loops.append(ci)
                    if len(joint_loops) > limits.joint_loops:
                        raise EditError(f"a design holds at most {limits.joint_loops} loops through joints, "
                                        "this is one more")
                    frames.union(la, lb, T_A_B)
            except EditError as e:
                raise EditError(f"at connections.{ci}: {e}") from None
            use(ci, a, b, c.twist)
    except EditError as e:
        raise FileFormatError(f"{source}: {e}") from None
    final = design._replace(connections=tuple(made[ci] for ci in range(len(conns))))
    if joint_loops:
        final = _close_joint_loops(design, final, tree, chords, set(joint_loops), made, source)
    return final


def _close_joint_loops(design: Design, final: Design, tree: list[int], chords: list[int], joint_loops: set[int],
                       made: dict[int, Connection], source: str) -> Design:
    """The file's loops through joints closed as Design.connect closes them.

    If the file's joint values close every loop already (as every file the
    designer writes does: the residuals of all loops together below
    ``tol.closure``), the editor's solver would leave them as they are; the
    residuals are found here on every link's pose relative to its molecule
    (joints at the file's values, one pass). Otherwise the loops are solved
    connection by connection as the editor solves them, which runs the whole
    design's FK many times per loop, so only in small designs
    (``limits.solve_loops``, ``limits.solve_modules``)."""
    cat = final.catalog
    frames = _RigidFrames()  # here: links joined by internal joints too, at the file's joint values
    moving = [m for m in final.modules if cat[m.type].joints]
    q = final.q_by_module
    screws = [S for m in moving for j in cat[m.type].joints for S in j.twists]
    E = iter(_se3.exp_twist(np.array(screws), np.concatenate([q[m.id] for m in moving])) if screws else [])
    for m in moving:  # T_parent_child(q) = exp(S1 q1) ... exp(Sk qk) @ home, all exponentials in one batch
        t = cat[m.type]
        for j in t.joints:
            T = np.eye(4)
            for _ in j.axes:
                T = T @ next(E)
            frames.union((m.id, t.link_index(j.parent)), (m.id, t.link_index(j.child)), T @ j.home_matrix)

    def link_of(ref: PortRef) -> tuple[str, int]:
        t = cat[final.module(ref.module).type]
        return ref.module, t.link_index(t.port(ref.port).link)

    def across(c: Connection) -> np.ndarray:
        ta, tb = cat[final.module(c.a.module).type], cat[final.module(c.b.module).type]
        return _se3.docking_transform(ta.port(c.a.port).matrix, tb.port(c.b.port).matrix, c.twist)

    for ci in tree:
        frames.union(link_of(made[ci].a), link_of(made[ci].b), across(made[ci]))
    open_loops = []  # (connection, residual, T_A_B, T_path)
    for ci in chords:
        c = made[ci]
        la, lb = link_of(c.a), link_of(c.b)
        T_A_B = across(c)
        (ra, Ta), (rb, Tb) = frames.find(la), frames.find(lb)
        if ra != rb:  # cannot happen (a chord joins links of one molecule); kept for safety
            frames.union(la, lb, T_A_B)
            continue
        if ci in joint_loops:
            T_path = _se3.inv(Ta) @ Tb
            E = _se3.inv(T_A_B) @ T_path
            r = float(np.linalg.norm(np.concatenate([_se3.log_rotation(E[:3, :3]), E[:3, 3]])))
            open_loops.append((ci, r, T_A_B, T_path))
    if float(np.linalg.norm([r for _, r, _, _ in open_loops])) < tol.closure:
        return final
    if len(joint_loops) > limits.solve_loops or len(final.modules) > limits.solve_modules:
        ci, _, T_A_B, T_path = next((x for x in open_loops if x[1] >= tol.closure), max(open_loops, key=lambda x: x[1]))
        d, ang = _se3.pose_error(T_A_B, T_path)
        raise FileFormatError(
            f"{source}: at connections.{ci}: the loop through joints it closes is open at the file's joint values "
            f"({_describe_error(d, ang)}); loops are solved on reading only in designs of at most "
            f"{limits.solve_modules} modules and {limits.solve_loops} loops through joints, so this file must give "
            "joint values that close its loops (as the designer saves them)")
    try:  # the editor's candidates: the tree's connections, then the others in the file's order
        for k, ci in enumerate(chords):
            if ci in joint_loops:
                c = made[ci]
                so_far = design._replace(connections=tuple(made[i] for i in tree + chords[:k]))
                try:
                    design = design._replace(joint_values=so_far.connect(c.a, c.b, twist=c.twist).joint_values)
                except EditError as e:
                    raise EditError(f"at connections.{ci}: {e}") from None
    except EditError as e:
        raise FileFormatError(f"{source}: {e}") from None
    return final._replace(joint_values=design.joint_values)


def _load_json(path_or_text: str | Path | bytes, source: str | None = None) -> tuple[Any, str]:
    """The JSON value of a file (a Path, or a str that is not JSON text), an
    upload (bytes) or a text, within ``limits`` (size, depth, numbers)."""
    if isinstance(path_or_text, bytes):
        source = source or "<upload>"
        check_size(len(path_or_text), source, FileFormatError)
        text = path_or_text.decode("utf-8", errors="replace")
    elif isinstance(path_or_text, Path) or (isinstance(path_or_text, str) and not path_or_text.lstrip().startswith("{")):
        p = Path(path_or_text)
        source = source or str(p)
        text = read_text(p, source, FileFormatError)
    else:
        text, source = path_or_text, source or "<text>"
        check_size(len(text.encode("utf-8", errors="replace")), source, FileFormatError)
    return parse_json(text, source, FileFormatError), source


def parse_design_document(data: Any, source: str, catalog: Catalog | None = None) -> Design:
    check_section_sizes(data, source)
    try:
        doc = DesignDocument.model_validate(data)
    except pydantic.ValidationError as e:
        raise FileFormatError(pydantic_message(source, e)) from None
    return design_from_section(doc, source, catalog)


def dumps(doc: dict, *, compact: bool = False) -> str:
    """A document as JSON text: indented for people (files they save), or
    ``compact`` on one line for machines (the autosave, written after every
    edit: json's C encoder runs only without ``indent``, 6x faster at 256
    modules, and it shares the edit's interpreter)."""
    if compact:
        return json.dumps(doc, separators=(",", ":")) + "\n"
    return json.dumps(doc, indent=2) + "\n"
