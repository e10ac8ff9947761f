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
Reading rebuilds the design through the ordinary edits, so a file can never
hold a design that the editor would refuse (occupied port, loop that does
not close, ...).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pydantic
from pydantic import BaseModel, ConfigDict, Field

from . import _se3
from ._catalog import BUILTIN_TYPES, Catalog, builtin_catalog
from ._design import Design
from ._errors import EditError, FileFormatError
from ._tolerance import tol

DESIGN_FORMAT = "modular-designer/design"
AIM_FORMAT = "modular-designer/aim"


class _Strict(BaseModel):
    """File sections: unknown keys and loosely typed values are refused."""

    model_config = ConfigDict(extra="forbid", strict=True)


MODULE_ID = r"^[A-Za-z0-9_.-]+$"  # ids name scene nodes (/design/<id>/...): no '/'

Row4 = Annotated[list[float], Field(min_length=4, max_length=4)]


class PortRefModel(_Strict):
    module: str
    port: int


class ConnectionModel(_Strict):
    a: PortRefModel
    b: PortRefModel
    twist: int = Field(default=0, ge=0, le=3)


class ModuleModel(_Strict):
    id: str = Field(min_length=1, pattern=MODULE_ID)
    type: str


class RootModel(_Strict):
    module: str
    T_world_root: Annotated[list[Row4], Field(min_length=4, max_length=4)] = Field(
        default_factory=lambda: np.eye(4).tolist())


class DesignSection(_Strict):
    title: str | None = None
    notes: str | None = None
    modules: list[ModuleModel]
    connections: list[ConnectionModel] = Field(default_factory=list)
    roots: list[RootModel] = Field(default_factory=list)
    joint_values: dict[str, list[float]] = Field(default_factory=dict)
    catalog: list[dict[str, Any]] = Field(default_factory=list)


class DesignDocument(DesignSection):
    format: Literal["modular-designer/design"]
    version: Literal[1]


def pydantic_message(source: str, err: pydantic.ValidationError, prefix: str = "") -> str:
    lines = [f"{source}: malformed file"]
    for e in err.errors():
        loc = ".".join(str(x) for x in (prefix,) + tuple(e["loc"]) if x != "") or "(top level)"
        lines.append(f"  at {loc}: {e['msg']}")
    return "\n".join(lines)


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
    return out


def design_document(design: Design, **kw) -> dict:
    return {"format": DESIGN_FORMAT, "version": 1, **design_to_dict(design, **kw)}


def design_from_section(sec: DesignSection, source: str, catalog: Catalog | None = None) -> Design:
    """Rebuild a design through the editor's own edits (so every check applies)."""
    from ._catalog import parse_module_type

    cat = catalog or builtin_catalog()
    if sec.catalog:
        cat = cat.with_types([parse_module_type(t, f"{source}: catalog[{i}]") for i, t in enumerate(sec.catalog)])
    ids = [m.id for m in sec.modules]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise FileFormatError(f"{source}: at modules: module ids repeat: {', '.join(dup)}")
    for i, m in enumerate(sec.modules):
        if m.type not in cat:
            raise FileFormatError(f"{source}: at modules.{i}.type: unknown module type {m.type!r} (catalog: {', '.join(cat.names)})")
    types = {m.id: m.type for m in sec.modules}
    for i, c in enumerate(sec.connections):
        for end in ("a", "b"):
            ref = getattr(c, end)
            if ref.module not in types:
                raise FileFormatError(f"{source}: at connections.{i}.{end}.module: unknown module {ref.module!r}")
    roots = {r.module: r.T_world_root for r in sec.roots}
    for i, r in enumerate(sec.roots):
        if r.module not in types:
            raise FileFormatError(f"{source}: at roots.{i}.module: unknown module {r.module!r}")
        if [x.module for x in sec.roots].count(r.module) > 1:
            raise FileFormatError(f"{source}: at roots.{i}.module: module {r.module} is listed as a root twice")
        if not _se3.is_rigid(np.asarray(r.T_world_root, dtype=float)):
            raise FileFormatError(f"{source}: at roots.{i}.T_world_root: not a rigid transform (rotation part must "
                                  "be orthonormal with determinant 1, last row 0 0 0 1, all entries finite)")

    # Place roots, attach by breadth-first walk from each root, then close loops.
    design = Design(catalog=cat)
    order = {m: k for k, m in enumerate(ids)}
    adj: dict[str, list[int]] = {m: [] for m in ids}
    for ci, c in enumerate(sec.connections):
        adj[c.a.module].append(ci)
        adj[c.b.module].append(ci)
    placed: set[str] = set()
    used: set[int] = set()
    pending_roots = [m for m in ids if m in roots]
    try:
        for start in ids:
            if start in placed:
                continue
            # The molecule's root: the file's, else its first module.
            comp, stack = {start}, [start]
            while stack:
                x = stack.pop()
                for ci in adj[x]:
                    c = sec.connections[ci]
                    for y in (c.a.module, c.b.module):
                        if y not in comp:
                            comp.add(y)
                            stack.append(y)
            declared = [m for m in pending_roots if m in comp]
            if len(declared) > 1:
                raise FileFormatError(f"{source}: at roots: modules {', '.join(declared)} are roots of the same molecule")
            root = declared[0] if declared else min(comp, key=order.__getitem__)
            design = design.place(types[root], module_id=root, T_world_root=roots.get(root))
            placed.add(root)
            queue = [root]
            while queue:
                x = queue.pop(0)
                for ci in sorted(adj[x]):
                    if ci in used:
                        continue
                    c = sec.connections[ci]
                    near, far = (c.a, c.b) if c.a.module == x else (c.b, c.a)
                    if far.module in placed:
                        continue
                    used.add(ci)
                    try:
                        design = design.attach(types[far.module], far.port, (near.module, near.port),
                                               twist=c.twist, module_id=far.module)
                    except EditError as e:
                        raise EditError(f"at connections.{ci}: {e}") from None
                    placed.add(far.module)
                    queue.append(far.module)
        # Reorder modules and connections to the file's order (numbering follows it).
        by_id = {m.id: m for m in design.modules}
        conn_of = {}
        for c in design.connections:
            conn_of[frozenset([(c.a.module, c.a.port), (c.b.module, c.b.port)])] = c
        tree_conns = []
        for ci in sorted(used):
            fc = sec.connections[ci]
            tree_conns.append((ci, conn_of[frozenset([(fc.a.module, fc.a.port), (fc.b.module, fc.b.port)])]))
        design = design._replace(
            modules=tuple(by_id[m] for m in ids),
            connections=tuple(c for _, c in tree_conns),
            roots=tuple(sorted(design.roots, key=lambda r: order[r[0]])),
        )
        # Joint values before loops are closed: closures start from them.
        q = {}
        for mid, vals in sec.joint_values.items():
            if mid not in types:
                raise FileFormatError(f"{source}: at joint_values.{mid}: unknown module {mid!r}")
            t = cat[types[mid]]
            n = t.n_axes
            if len(vals) != n:
                raise FileFormatError(f"{source}: at joint_values.{mid}: module {mid} ({types[mid]}) has {n} joint axes, got {len(vals)} values")
            for k, (v, (lo, hi)) in enumerate(zip(vals, t.axis_limits)):
                if not np.isfinite(v) or v < lo - tol.angle or v > hi + tol.angle:
                    raise FileFormatError(f"{source}: at joint_values.{mid}.{k}: {v!r} rad is not within the axis "
                                          f"limits [{lo:.4g}, {hi:.4g}] rad")
            q[mid] = tuple(float(v) for v in vals)
        design = design._replace(joint_values=tuple((m.id, q.get(m.id, (0.0,) * cat[m.type].n_axes))
                                                    for m in design.modules if cat[m.type].n_axes))
        for ci, c in enumerate(sec.connections):
            if ci in used:
                continue
            try:
                design = design.connect((c.a.module, c.a.port), (c.b.module, c.b.port), twist=c.twist)
            except EditError as e:
                raise EditError(f"at connections.{ci}: {e}") from None
        # Put the connections in the file's order.
        key = {frozenset([(c.a.module, c.a.port), (c.b.module, c.b.port)]): k for k, c in enumerate(sec.connections)}
        design = design._replace(connections=tuple(sorted(
            design.connections, key=lambda c: key[frozenset([(c.a.module, c.a.port), (c.b.module, c.b.port)])])))
    except EditError as e:
        raise FileFormatError(f"{source}: {e}") from None
    return design


def _load_json(path_or_text: str | Path | bytes, source: str | None = None) -> tuple[Any, str]:
    if isinstance(path_or_text, bytes):
        text, source = path_or_text.decode("utf-8", errors="replace"), source or "<upload>"
    elif isinstance(path_or_text, Path) or (isinstance(path_or_text, str) and not path_or_text.lstrip().startswith("{")):
        p = Path(path_or_text)
        source = source or str(p)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as e:
            raise FileFormatError(f"{source}: cannot read: {e.strerror or e}") from None
        except UnicodeDecodeError as e:
            raise FileFormatError(f"{source}: not UTF-8 text (byte {e.start}); expected a JSON file") from None
    else:
        text, source = path_or_text, source or "<text>"
    try:
        return json.loads(text), source
    except json.JSONDecodeError as e:
        raise FileFormatError(f"{source}: not valid JSON: {e.msg} at line {e.lineno} column {e.colno}") from None


def parse_design_document(data: Any, source: str, catalog: Catalog | None = None) -> Design:
    try:
        doc = DesignDocument.model_validate(data)
    except pydantic.ValidationError as e:
        raise FileFormatError(pydantic_message(source, e)) from None
    return design_from_section(doc, source, catalog)


def load(path_or_text: str | Path | bytes, source: str | None = None, catalog: Catalog | None = None) -> Design:
    """Load a design file or an AIM JSON file (full or bare) into a Design."""
    from ._aim import design_from_aim_data

    data, source = _load_json(path_or_text, source)
    if not isinstance(data, dict):
        raise FileFormatError(f"{source}: expected a JSON object at the top level, got {type(data).__name__}")
    fmt = data.get("format")
    if fmt == DESIGN_FORMAT:
        return parse_design_document(data, source, catalog)
    if fmt == AIM_FORMAT:
        return design_from_aim_data(data, source, catalog=catalog)
    raise FileFormatError(
        f"{source}: at format: expected {DESIGN_FORMAT!r} or {AIM_FORMAT!r}, got {fmt!r}"
    )


def dumps(doc: dict) -> str:
    return json.dumps(doc, indent=2) + "\n"
