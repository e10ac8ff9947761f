"""Module catalog: module types are data files validated with pydantic.

A module type file (JSON) holds the type's links, internal joints (screws as
(w, q) or (w, v)), home poses, numbered ports with their frames ``T_link_port``
and genders, and the connector twists it allows. Numbers in matrices and
vectors may be arithmetic expressions over the file's ``parameters``
(``"w/2"``, ``"-L/2"``), so a file can read like the paper.
"""

from __future__ import annotations

import ast
import json
import math
import operator
import warnings
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pydantic
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ..geometry import _se3
from ._errors import CatalogError
from ._limits import limits, parse_json, read_text
from ._paths import _plain_relative
from ._shapes import Collision

Gender = Literal["male", "female", "genderless"]
JointType = Literal["s", "r", "p"]
AXES_PER_JOINT_TYPE: dict[str, int] = {"s": 3, "r": 1, "p": 1}
DEFAULT_MATES: tuple[tuple[str, str], ...] = (("male", "female"), ("genderless", "genderless"))

# ---------------------------------------------------------------- expressions
_OPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
    ast.USub: operator.neg,
    ast.UAdd: operator.pos,
}
ARITHMETIC = "numbers, parameters, + - * / ** and parentheses"


class FieldError(ValueError):
    """A problem with one value inside the data being validated; ``loc`` is
    its place below the model that raised it (joints.0.home.0.3), so the
    message can name the field as pydantic names the others."""

    def __init__(self, loc: tuple, message: str):
        super().__init__(message)
        self.loc = tuple(loc)
        self.message = message


def _short(expr: str, n: int = 40) -> str:
    return repr(expr) if len(expr) <= n else repr(expr[:n]) + "..."


def _tree_size(tree: ast.AST) -> tuple[int, int]:
    """(nodes, depth) of a syntax tree, without recursion."""
    nodes, depth, stack = 0, 0, [(tree, 1)]
    while stack:
        node, d = stack.pop()
        nodes += 1
        depth = max(depth, d)
        stack.extend((child, d + 1) for child in ast.iter_child_nodes(node))
    return nodes, depth


def evaluate(expr: Any, parameters: dict[str, float]) -> float:
    """A number, or an arithmetic expression over named parameters ("-w/2").

    Raises ValueError saying, in a user's terms, what is wrong: not a number
    (true, null, a string that is not arithmetic), too long or too deeply
    nested (see docs/limits.md), an unknown parameter, division by zero, a
    power too large, a result too large or without a real value."""
    if isinstance(expr, bool) or expr is None:
        raise ValueError(f"{json.dumps(expr)} is not a number (expected a number or an arithmetic expression)")
    if isinstance(expr, (int, float)):
        try:
            value = float(expr)
        except OverflowError:
            raise ValueError("the number is too large") from None
        if not math.isfinite(value):
            raise ValueError(f"{expr!r} is not a finite number")
        return value
    if not isinstance(expr, str):
        kind = {list: "a list", tuple: "a list", dict: "an object"}.get(type(expr), type(expr).__name__)
        raise ValueError(f"expected a number or an arithmetic expression, got {kind}")
    if len(expr) > limits.expression_chars:
        raise ValueError(f"the expression {_short(expr)} is too long: an expression has at most "
                         f"{limits.expression_chars} characters, this one has {len(expr)}")
    if not expr.strip():
        raise ValueError(f"{expr!r} is empty (expected a number or an arithmetic expression)")
    try:
        with warnings.catch_warnings():  # e.g. "invalid decimal literal" for "1e": refused below, not warned
            warnings.simplefilter("ignore")
            tree = ast.parse(expr.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        raise ValueError(f"{expr!r} cannot be read as arithmetic ({ARITHMETIC})") from None
    nodes, depth = _tree_size(tree)
    if nodes > limits.expression_nodes:
        raise ValueError(f"{expr!r} is too complex: {nodes} parts, at most {limits.expression_nodes}")
    if depth > limits.expression_depth:
        raise ValueError(f"{expr!r} is nested {depth} deep, at most {limits.expression_depth}")
    names = dict(parameters)
    names.setdefault("pi", math.pi)

    class _Refused(Exception):
        pass

    def fail(why: str):
        raise _Refused(f"cannot evaluate {expr!r}: {why}")

    def checked(x) -> float:
        if isinstance(x, complex):
            fail("it has no real value (a negative number to a fractional power)")
        if not math.isfinite(x):
            fail("the result is too large")
        return x

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                part = ast.get_source_segment(expr.strip(), node) or repr(v)
                if part == expr.strip():
                    raise _Refused(f"{expr!r} is not a number")
                raise _Refused(f"{expr!r}: {part!r} is not a number")
            try:
                return checked(float(v))
            except OverflowError:
                fail("the result is too large")
        if isinstance(node, ast.Name):
            if node.id not in names:
                raise _Refused(f"unknown parameter {node.id!r} in {expr!r} "
                               f"(parameters: {', '.join(sorted(names))})")
            return float(names[node.id])
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            a, b = ev(node.left), ev(node.right)
            if isinstance(node.op, ast.Pow) and abs(b) > limits.exponent:
                fail(f"it raises to the power {b:g} (at most {limits.exponent:g})")
            try:
                return checked(_OPS[type(node.op)](a, b))
            except ZeroDivisionError:
                fail("it divides by zero")
            except OverflowError:
                fail("the result is too large")
        if isinstance(node, ast.UnaryOp) and type(node.op) in _OPS:
            return checked(_OPS[type(node.op)](ev(node.operand)))
        raise _Refused(f"{expr!r} is not plain arithmetic ({ARITHMETIC})")

    try:
        return ev(tree)
    except _Refused as e:
        raise ValueError(str(e)) from None


def _resolve(value: Any, parameters: dict[str, float], loc: tuple) -> Any:
    """Numbers and expressions in (nested lists of) ``value`` evaluated;
    a problem raises FieldError at its place."""
    if isinstance(value, (list, tuple)):
        return [_resolve(v, parameters, loc + (i,)) for i, v in enumerate(value)]
    try:
        return evaluate(value, parameters)
    except ValueError as e:
        raise FieldError(loc, str(e)) from None


# -------------------------------------------------------------------- models
class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    def __eq__(self, other) -> bool:
        """Equal fields (pydantic's own first compares ``__dict__``, which also holds the
        cached derived arrays, and numpy refuses to say whether two arrays are equal)."""
        if self is other:
            return True
        if type(other) is not type(self):
            return NotImplemented
        return all(getattr(self, k) == getattr(other, k) for k in type(self).model_fields)

    __hash__ = BaseModel.__hash__  # (defining __eq__ would otherwise drop it)


def inertia_matrix(v) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = (float(x) for x in v)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


class Payload(_Frozen):
    """A point mass a link carries (e.g. what a tool holds), in the link frame."""

    mass: float = Field(ge=0, description="kg")
    com: tuple[float, float, float] = Field(default=(0.0, 0.0, 0.0), description="where it sits in the link frame (m)")


class LinkSpec(_Frozen):
    name: str
    type: str = Field(description="Link type code for the AIM's type column, e.g. 'P'.")
    mesh: str | None = Field(default=None, description="Mesh file in the link frame: a file name (or a relative "
                             "path) inside a trusted mesh folder such as static_meshes/; no absolute paths, no '..'.")
    color: tuple[int, int, int] = (180, 180, 190)
    end_effector: bool = Field(default=False, description="This link marks an end-effector (a tool).")
    collision: Collision | None = Field(
        default=None, description="Collision shapes in the link frame (box, sphere, cylinder, capsule), or 'mesh' "
        "for the convex hull of the link's mesh. Without it the link is not collision-checked.")
    mass: float | None = Field(default=None, ge=0, description="Mass of the link (kg).")
    com: tuple[float, float, float] = Field(default=(0.0, 0.0, 0.0), description="Centre of mass in the link frame (m).")
    inertia: tuple[float, float, float, float, float, float] | None = Field(
        default=None, description="Inertia about the centre of mass, link-frame axes (kg m^2): ixx, iyy, izz, ixy, ixz, iyz.")
    payload: Payload | None = Field(default=None, description="A load the link carries (a tool's work piece).")

    @field_validator("inertia")
    @classmethod
    def _inertia(cls, v):
        if v is None:
            return v
        I = inertia_matrix(v)
        ev = np.linalg.eigvalsh(I)
        if not np.all(np.isfinite(I)) or ev.min() < -1e-12 or any(ev[i] > ev[(i + 1) % 3] + ev[(i + 2) % 3] + 1e-12
                                                                  for i in range(3)):
            raise ValueError("the inertia is not physical (it must be positive semi-definite and its principal "
                             "moments must satisfy the triangle inequality)")
        return v

    @model_validator(mode="after")
    def _inertia_needs_mass(self) -> "LinkSpec":
        if self.inertia is not None and self.mass is None:
            raise ValueError("an inertia needs the link's mass")
        return self

    @property
    def inertia_matrix(self) -> np.ndarray:
        return inertia_matrix(self.inertia) if self.inertia is not None else np.zeros((3, 3))

    @field_validator("mesh")
    @classmethod
    def _relative_mesh(cls, v: str | None) -> str | None:
        # Syntactic only, so the message is the same whether or not such a
        # file exists (the app confines opening meshes to trusted folders).
        if v is not None and not _plain_relative(v):
            raise ValueError(f"mesh {_short(v, 80)} must be a file name relative to a trusted mesh folder "
                             "(no absolute paths, no '..')")
        return v


class AxisSpec(_Frozen):
    """One screw axis, given in the parent link frame at the home pose.

    Either ``q`` (a point on a rotation axis, v = -w x q) or ``v`` is given.
    For a prismatic axis, w = 0 and v is the unit direction.
    """

    w: tuple[float, float, float]
    q: tuple[float, float, float] | None = None
    v: tuple[float, float, float] | None = None
    limits: tuple[float, float] = (-np.pi, np.pi)
    effort: float | None = Field(default=None, gt=0, description="Torque the axis can hold (N m; N for prismatic).")
    velocity: float | None = Field(default=None, gt=0, description="Top speed (rad/s; m/s for prismatic).")

    @model_validator(mode="after")
    def _one_of(self) -> "AxisSpec":
        if (self.q is None) == (self.v is None):
            raise ValueError("give exactly one of 'q' (a point on the axis) or 'v'")
        if self.limits[0] > self.limits[1]:
            raise ValueError(f"limits {self.limits} are reversed")
        return self

    @property
    def twist(self) -> np.ndarray:
        w = np.array(self.w, dtype=float)
        if self.q is not None:
            return _se3.twist_from_point(w, self.q)
        return np.concatenate([w, np.array(self.v, dtype=float)])


class JointSpec(_Frozen):
    """A module's internal joint: T_parent_child(q) = exp(S1 q1)...exp(Sk qk) home."""

    name: str
    type: JointType
    parent: str
    child: str
    axes: tuple[AxisSpec, ...]
    home: tuple[tuple[float, float, float, float], ...] = Field(
        description="Pose of the child link frame in the parent frame at q = 0 (H_e^0)."
    )

    @model_validator(mode="after")
    def _check(self) -> "JointSpec":
        n = AXES_PER_JOINT_TYPE[self.type]
        if len(self.axes) != n:
            raise ValueError(f"a joint of type {self.type!r} has {n} axes, got {len(self.axes)}")
        for i, a in enumerate(self.axes):
            w = np.array(a.w)
            if self.type == "p":
                if np.linalg.norm(w) > 1e-9 or a.v is None or abs(np.linalg.norm(a.v) - 1) > 1e-6:
                    raise ValueError(f"axis {i}: a prismatic axis needs w = 0 and a unit 'v'")
            elif abs(np.linalg.norm(w) - 1.0) > 1e-6:
                raise ValueError(f"axis {i}: w must be a unit vector, |w| = {np.linalg.norm(w):.6g}")
        if not _se3.is_rigid(np.array(self.home)):
            raise ValueError("'home' is not a rigid transform (rotation part must be orthonormal, last row 0 0 0 1)")
        return self

    @cached_property
    def home_matrix(self) -> np.ndarray:
        """Read-only (computed once per type)."""
        m = np.array(self.home, dtype=float)
        m.flags.writeable = False
        return m

    @cached_property
    def twists(self) -> np.ndarray:
        """Read-only (computed once per type)."""
        S = np.stack([a.twist for a in self.axes])
        S.flags.writeable = False
        return S


class PortSpec(_Frozen):
    number: int = Field(ge=1, le=limits.port_number)
    link: str
    T_link_port: tuple[tuple[float, float, float, float], ...]
    gender: Gender = "genderless"
    connector: str | None = Field(default=None, max_length=64, description=(
        "Connector type (e.g. Timor's 'ISO 9409-1-A50'); two ports mate only with the same type and size. "
        "None: the catalog's generic connector."))
    size: float | None = Field(default=None, gt=0, description="Connector size (its source's units, e.g. mm); must match too.")

    @field_validator("T_link_port")
    @classmethod
    def _rigid(cls, v):
        if not _se3.is_rigid(np.array(v)):
            raise ValueError("T_link_port is not a rigid transform")
        return v

    @property
    def matrix(self) -> np.ndarray:
        return np.array(self.T_link_port, dtype=float)


class PortPermutation(_Frozen):
    """One symmetry of a module type given by hand: where each port goes, and
    the quarter turns it adds to a connector's twist at that port."""

    ports: dict[int, int] = Field(description="port number -> the port it is mapped to (a permutation of all ports)")
    twist: dict[int, int] = Field(default_factory=dict, description="port number -> quarter turns added (0-3)")


class CollisionExclusions(_Frozen):
    """Link pairs the collision check skips beyond its own rule (the two links
    of each internal joint are never checked), as a module set may give them
    (Timor's ``ignore_collisions``, docs/timor.md)."""

    pairs: tuple[tuple[str, str], ...] = Field(default=(), max_length=limits.links_per_type ** 2, description=(
        "Pairs of this type's link names that are never checked against each other."))
    joints_apart: Literal[0, 1] | None = Field(default=None, description=(
        "Also skip every pair of links of types that give this rule when a path joins them through at most this "
        "many internal joints (connectors and rigid links count none; the smaller number of the two types holds): "
        "0 skips links joined rigidly (Timor's 'via_joint' and 'rigid'), 1 also those one joint apart (Timor's "
        "'rigid_via_joint')."))


class ModuleType(_Frozen):
    """A module type from the catalog (RobMAT module, platform, tool, ...)."""

    name: str
    description: str = ""
    role: Literal["module", "accessory", "tool"] = "module"
    parameters: dict[str, float] = Field(default_factory=dict, max_length=limits.parameters_per_type)
    links: tuple[LinkSpec, ...] = Field(min_length=1, max_length=limits.links_per_type)
    joints: tuple[JointSpec, ...] = Field(default=(), max_length=limits.links_per_type)
    ports: tuple[PortSpec, ...] = Field(min_length=1, max_length=limits.ports_per_type)
    twists: tuple[int, ...] = (0, 1, 2, 3)
    symmetry: Literal["none", "auto"] | tuple[PortPermutation, ...] = Field(default="none", description=(
        "Which relabellings of the type's ports give the same module (same-robot detection): 'none' (every port "
        "distinct), 'auto' (the rotations of the type's frame that map its ports, meshes and joints onto "
        "themselves, derived from the geometry) or an explicit list of port permutations with twist offsets."))
    collision_exclusions: CollisionExclusions | None = Field(default=None, description=(
        "Link pairs the collision check skips beyond the two links of each internal joint (see CollisionExclusions)."))

    @model_validator(mode="before")
    @classmethod
    def _expressions(cls, data: Any) -> Any:
        """Resolve arithmetic expressions over 'parameters' in numeric fields."""
        if not isinstance(data, dict):
            return data
        params = data.get("parameters") or {}
        if not isinstance(params, dict) or len(params) > limits.parameters_per_type:
            return data  # pydantic names the problem
        params = {k: _resolve(v, {}, ("parameters", k)) for k, v in params.items()}
        data = dict(data)
        data["parameters"] = params
        joints = []
        for ji, j in enumerate(_items(data.get("joints")) or []):
            if isinstance(j, dict):
                j = dict(j)
                if "home" in j:
                    j["home"] = _resolve(j["home"], params, ("joints", ji, "home"))
                axes = []
                for ai, a in enumerate(_items(j.get("axes")) or []):
                    if isinstance(a, dict):
                        a = {k: (_resolve(v, params, ("joints", ji, "axes", ai, k))
                                 if k in ("w", "q", "v", "limits", "effort", "velocity") and v is not None else v)
                             for k, v in a.items()}
                    axes.append(a)
                if _items(j.get("axes")) is not None:
                    j["axes"] = axes
            joints.append(j)
        if _items(data.get("joints")) is not None:
            data["joints"] = joints
        links = []
        for li, link in enumerate(_items(data.get("links")) or []):
            if isinstance(link, dict):
                link = dict(link)
                for k in ("mass", "com", "inertia"):
                    if link.get(k) is not None:
                        link[k] = _resolve(link[k], params, ("links", li, k))
                if isinstance(link.get("payload"), dict):
                    link["payload"] = {k: (_resolve(v, params, ("links", li, "payload", k)) if k in ("mass", "com") else v)
                                       for k, v in link["payload"].items()}
                shapes = _items(link.get("collision"))
                if shapes is not None:
                    out = []
                    for si, sh in enumerate(shapes):
                        if isinstance(sh, dict):
                            sh = {k: (_resolve(v, params, ("links", li, "collision", si, k))
                                      if k in ("size", "radius", "length", "center", "T_link_shape") and v is not None
                                      else v) for k, v in sh.items()}
                        out.append(sh)
                    link["collision"] = out
            links.append(link)
        if _items(data.get("links")) is not None:
            data["links"] = links
        ports = []
        for pi, p in enumerate(_items(data.get("ports")) or []):
            if isinstance(p, dict) and "T_link_port" in p:
                p = dict(p)
                p["T_link_port"] = _resolve(p["T_link_port"], params, ("ports", pi, "T_link_port"))
            ports.append(p)
        if _items(data.get("ports")) is not None:
            data["ports"] = ports
        return data

    @model_validator(mode="after")
    def _structure(self) -> "ModuleType":
        names = [l.name for l in self.links]
        if len(set(names)) != len(names):
            raise ValueError(f"link names repeat: {names}")
        numbers = [p.number for p in self.ports]
        if len(set(numbers)) != len(numbers):
            raise ValueError(f"port numbers repeat: {numbers} (a port number is unique within its module type)")
        for p in self.ports:
            if p.link not in names:
                raise ValueError(f"port {p.number} sits on unknown link {p.link!r} (links: {names})")
        # Internal joints must make the links one tree.
        seen_child = set()
        for j in self.joints:
            for end in (j.parent, j.child):
                if end not in names:
                    raise ValueError(f"joint {j.name!r} refers to unknown link {end!r} (links: {names})")
            if j.child in seen_child:
                raise ValueError(f"link {j.child!r} is the child of two joints")
            seen_child.add(j.child)
        if len(self.joints) != len(self.links) - 1:
            raise ValueError(
                f"{len(self.links)} links need {len(self.links) - 1} internal joints to form one body tree, got {len(self.joints)}"
            )
        roots = [n for n in names if n not in seen_child]
        if roots != [names[0]]:
            raise ValueError(f"the first link ({names[0]!r}) must be the only link that is no joint's child")
        reached, frontier = {names[0]}, [names[0]]
        while frontier:
            x = frontier.pop()
            for j in self.joints:
                if j.parent == x and j.child not in reached:
                    reached.add(j.child)
                    frontier.append(j.child)
        if len(reached) != len(names):
            cut = [n for n in names if n not in reached]
            raise ValueError(f"links {', '.join(cut)} cannot be reached from {names[0]!r} through the joints "
                             "(the joints must make the links one tree)")
        if self.collision_exclusions is not None:
            for a, b in self.collision_exclusions.pairs:
                for end in (a, b):
                    if end not in names:
                        raise ValueError(f"collision_exclusions: unknown link {end!r} (links: {names})")
                if a == b:
                    raise ValueError(f"collision_exclusions: a pair needs two links, got {a!r} twice")
        if not self.twists or any(k not in (0, 1, 2, 3) for k in self.twists):
            raise ValueError(f"twists must be a non-empty subset of 0, 1, 2, 3, got {list(self.twists)}")
        if not isinstance(self.symmetry, str):
            ports = set(numbers)
            for i, g in enumerate(self.symmetry):
                if set(g.ports) != ports or set(g.ports.values()) != ports:
                    raise ValueError(f"symmetry {i}: 'ports' must map every port ({sorted(ports)}) onto a port, each once")
                bad = {p: k for p, k in g.twist.items() if p not in ports or k not in (0, 1, 2, 3)}
                if bad:
                    raise ValueError(f"symmetry {i}: 'twist' must give 0-3 quarter turns for ports of the type, got {bad}")
        return self

    # Derived lookups ------------------------------------------------------
    def port(self, number: int) -> PortSpec:
        return self._ports_by_number[number]  # KeyError for a port the type lacks

    @cached_property
    def _ports_by_number(self) -> dict[int, PortSpec]:
        return {p.number: p for p in self.ports}

    @cached_property
    def port_numbers(self) -> tuple[int, ...]:
        return tuple(p.number for p in self.ports)

    def link_index(self, name: str) -> int:
        return self._link_indices[name]

    @cached_property
    def _link_indices(self) -> dict[str, int]:
        return {l.name: i for i, l in enumerate(self.links)}

    @cached_property
    def n_axes(self) -> int:
        return sum(len(j.axes) for j in self.joints)

    @property
    def collision_checked(self) -> bool:
        """Whether the type gives collision shapes (a type without them is not checked)."""
        return any(l.collision is not None for l in self.links)

    @property
    def has_mass(self) -> bool:
        return all(l.mass is not None for l in self.links)

    @cached_property
    def axis_efforts(self) -> np.ndarray:
        """Each axis' torque limit (NaN where the type gives none)."""
        return np.array([np.nan if a.effort is None else a.effort for j in self.joints for a in j.axes], dtype=float)

    @cached_property
    def axis_limits(self) -> np.ndarray:
        lim = [a.limits for j in self.joints for a in j.axes]
        return np.array(lim, dtype=float).reshape(-1, 2)


class CatalogFile(_Frozen):
    """A catalog file: module types and the gender mating rule."""

    format: Literal["modular-designer/catalog"] = "modular-designer/catalog"
    version: Literal[1] = 1
    mates: tuple[tuple[Gender, Gender], ...] = DEFAULT_MATES
    types: tuple[ModuleType, ...] = Field(max_length=limits.catalog_types)


class Catalog:
    """Module types by name plus the rule of which genders mate."""

    def __init__(self, types: dict[str, ModuleType] | None = None, mates=DEFAULT_MATES):
        self._types: dict[str, ModuleType] = dict(types or {})
        self.mates = frozenset(frozenset(m) if m[0] != m[1] else frozenset([m[0]]) for m in mates)

    def __contains__(self, name: str) -> bool:
        return name in self._types

    def __getitem__(self, name: str) -> ModuleType:
        try:
            return self._types[name]
        except KeyError:
            raise KeyError(f"unknown module type {name!r} (catalog has: {', '.join(sorted(self._types))})") from None

    def get(self, name: str) -> ModuleType | None:
        return self._types.get(name)

    @property
    def names(self) -> list[str]:
        return list(self._types)

    def types(self) -> list[ModuleType]:
        return list(self._types.values())

    def genders_mate(self, a: str, b: str) -> bool:
        return frozenset([a, b]) in self.mates

    def with_types(self, types: list[ModuleType]) -> "Catalog":
        merged = dict(self._types)
        for t in types:
            merged[t.name] = t
        out = Catalog(merged)
        out.mates = self.mates
        return out

def _items(v: Any) -> list | None:
    """The items of a list field whose expressions are to be resolved, or
    None: other types, and lists longer than any per-type limit, are left
    as they are for pydantic to refuse."""
    return v if isinstance(v, list) and len(v) <= limits.ports_per_type else None


def _json_kind(value: Any) -> str:
    """What a JSON value is, in a file's terms: ``a number (3)``, ``a string ('x')``, ``an array``."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"{str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"a number ({value!r})"
    if isinstance(value, str):
        return f"a string ({value[:40]!r})"
    if isinstance(value, (list, tuple)):
        return f"an array of {len(value)}"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


# pydantic's error types, said in the terms of a JSON file (no Python or pydantic names: issue 25).
_PLAIN = {
    "missing": "missing: this field is required",
    "extra_forbidden": "unknown field (not one of this object's fields)",
    "model_type": "expected an object", "dict_type": "expected an object", "model_attributes_type": "expected an object",
    "tuple_type": "expected an array", "list_type": "expected an array",
    "string_type": "expected a string", "bool_type": "expected true or false", "bool_parsing": "expected true or false",
    "int_type": "expected a whole number", "int_parsing": "expected a whole number",
    "int_from_float": "expected a whole number", "float_type": "expected a number", "float_parsing": "expected a number",
    "finite_number": "expected a finite number",
}


def plain_message(e: dict) -> str:
    """One pydantic error (an item of ``ValidationError.errors()``) in a user's words."""
    kind, msg = e["type"], e["msg"]
    got = "" if kind in ("missing", "extra_forbidden") or "input" not in e else f", got {_json_kind(e['input'])}"
    if kind in _PLAIN:
        return _PLAIN[kind] + got
    ctx = e.get("ctx") or {}
    if kind == "too_short" and "min_length" in ctx:
        return f"expected at least {ctx['min_length']} item(s), got {ctx.get('actual_length', 'fewer')}"
    if kind == "too_long" and "max_length" in ctx:
        return f"expected at most {ctx['max_length']} item(s), got {ctx.get('actual_length', 'more')}"
    if msg.startswith("Input should be "):  # literal_error, enum, greater_than, ...
        return "expected " + msg[len("Input should be "):] + got
    return msg


def validation_lines(err: pydantic.ValidationError, prefix: tuple = ()) -> list[str]:
    """One ``at <field>: <what is wrong>`` line per problem, in a user's
    terms: a FieldError's own place is added to pydantic's, pydantic's
    "Value error, " prefix is dropped, and its wording ("Input should be a
    valid dictionary or instance of ModuleType") becomes a JSON file's
    ("expected an object, got a number (1)")."""
    lines = []
    for e in err.errors():
        loc = prefix + tuple(e["loc"])
        msg = e["msg"]
        cause = (e.get("ctx") or {}).get("error")
        if isinstance(cause, FieldError):
            loc, msg = loc + cause.loc, cause.message
        elif e["type"] == "value_error" and msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        else:
            msg = plain_message(e)
        where = ".".join(str(x) for x in loc if x != "") or "(top level)"
        lines.append(f"  at {where}: {msg}")
    return lines


def _format_validation_error(source: str, err: pydantic.ValidationError) -> str:
    return "\n".join([f"{source}: invalid catalog data", *validation_lines(err)])


def parse_module_type(data: Any, source: str = "<data>") -> ModuleType:
    try:
        return ModuleType.model_validate(data)
    except pydantic.ValidationError as e:
        raise CatalogError(_format_validation_error(source, e)) from None
    except ValueError as e:
        raise CatalogError(f"{source}: {e}") from None


def load_catalog_file(path: str | Path, base: Catalog | None = None) -> Catalog:
    """Load a user's catalog file (one module type, or a catalog of several).

    Types in the file are added to ``base`` (default: the built-in catalog);
    a type with a built-in's name replaces it. A malformed file (or one
    beyond the limits of docs/limits.md) raises CatalogError naming the
    file, the field and the reason.
    """
    path = Path(path)
    data = parse_json(read_text(path, str(path), CatalogError), str(path), CatalogError)
    base = base if base is not None else builtin_catalog()
    if isinstance(data, dict) and "types" in data:
        types = data["types"]
        if isinstance(types, list) and len(types) > limits.catalog_types:
            raise CatalogError(f"{path}: at types: a catalog file holds at most {limits.catalog_types} module types, "
                               f"this file has {len(types)}")
        try:
            cf = CatalogFile.model_validate(data)
        except pydantic.ValidationError as e:
            raise CatalogError(_format_validation_error(str(path), e)) from None
        out = base.with_types(list(cf.types))
        out.mates = Catalog(mates=cf.mates).mates
        return out
    return base.with_types([parse_module_type(data, str(path))])


_BUILTIN: Catalog | None = None
BUILTIN_TYPES = ("robmat", "robmat_seed", "platform", "tool")


def builtin_catalog() -> Catalog:
    """The built-in catalog: robmat (default), robmat_seed, platform, tool."""
    global _BUILTIN
    if _BUILTIN is None:
        types = {}
        folder = resources.files("designer.model") / "catalog"
        for name in BUILTIN_TYPES:
            text = (folder / f"{name}.json").read_text()
            types[name] = parse_module_type(json.loads(text), f"built-in catalog/{name}.json")
        _BUILTIN = Catalog(types)
    return _BUILTIN
