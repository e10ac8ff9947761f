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
import operator
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pydantic
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from . import _se3
from ._errors import CatalogError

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


def evaluate(expr: Any, parameters: dict[str, float]) -> float:
    """A number, or an arithmetic expression over named parameters ("-w/2")."""
    if isinstance(expr, bool):
        raise ValueError(f"expected a number, got {expr!r}")
    if isinstance(expr, (int, float)):
        return float(expr)
    if not isinstance(expr, str):
        raise ValueError(f"expected a number or an expression, got {expr!r}")
    names = dict(parameters)
    names.setdefault("pi", float(np.pi))

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id not in names:
                raise ValueError(f"unknown parameter {node.id!r} in {expr!r} (known: {sorted(names)})")
            return float(names[node.id])
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            return _OPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _OPS:
            return _OPS[type(node.op)](ev(node.operand))
        raise ValueError(f"not a plain arithmetic expression: {expr!r}")

    try:
        tree = ast.parse(expr, mode="eval")
    except SyntaxError as e:
        raise ValueError(f"cannot parse expression {expr!r}") from e
    try:
        value = ev(tree)
    except (ArithmeticError, TypeError) as e:
        raise ValueError(f"cannot evaluate {expr!r}: {e}") from None
    if not np.isfinite(value):
        raise ValueError(f"{expr!r} is not a finite number")
    return value


def _resolve(value: Any, parameters: dict[str, float]) -> Any:
    if isinstance(value, list):
        return [_resolve(v, parameters) for v in value]
    return evaluate(value, parameters)


# -------------------------------------------------------------------- models
class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class LinkSpec(_Frozen):
    name: str
    type: str = Field(description="Link type code for the AIM's type column, e.g. 'P'.")
    mesh: str | None = Field(default=None, description="Mesh file in static_meshes/, in the link frame.")
    color: tuple[int, int, int] = (180, 180, 190)
    end_effector: bool = Field(default=False, description="This link marks an end-effector (a tool).")


class AxisSpec(_Frozen):
    """One screw axis, given in the parent link frame at the home pose.

    Either ``q`` (a point on a rotation axis, v = -w x q) or ``v`` is given.
    For a prismatic axis, w = 0 and v is the unit direction.
    """

    w: tuple[float, float, float]
    q: tuple[float, float, float] | None = None
    v: tuple[float, float, float] | None = None
    limits: tuple[float, float] = (-np.pi, np.pi)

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

    @property
    def home_matrix(self) -> np.ndarray:
        return np.array(self.home, dtype=float)

    @property
    def twists(self) -> np.ndarray:
        return np.stack([a.twist for a in self.axes])


class PortSpec(_Frozen):
    number: int = Field(ge=1)
    link: str
    T_link_port: tuple[tuple[float, float, float, float], ...]
    gender: Gender = "genderless"

    @field_validator("T_link_port")
    @classmethod
    def _rigid(cls, v):
        if not _se3.is_rigid(np.array(v)):
            raise ValueError("T_link_port is not a rigid transform")
        return v

    @property
    def matrix(self) -> np.ndarray:
        return np.array(self.T_link_port, dtype=float)


class ModuleType(_Frozen):
    """A module type from the catalog (RobMAT module, platform, tool, ...)."""

    name: str
    description: str = ""
    role: Literal["module", "accessory", "tool"] = "module"
    parameters: dict[str, float] = Field(default_factory=dict)
    links: tuple[LinkSpec, ...] = Field(min_length=1)
    joints: tuple[JointSpec, ...] = ()
    ports: tuple[PortSpec, ...] = Field(min_length=1)
    twists: tuple[int, ...] = (0, 1, 2, 3)

    @model_validator(mode="before")
    @classmethod
    def _expressions(cls, data: Any) -> Any:
        """Resolve arithmetic expressions over 'parameters' in numeric fields."""
        if not isinstance(data, dict):
            return data
        params = data.get("parameters") or {}
        if not isinstance(params, dict):
            return data
        params = {k: evaluate(v, {}) for k, v in params.items()}
        data = dict(data)
        joints = []
        for j in data.get("joints") or []:
            if isinstance(j, dict):
                j = dict(j)
                if "home" in j:
                    j["home"] = _resolve(j["home"], params)
                axes = []
                for a in j.get("axes") or []:
                    if isinstance(a, dict):
                        a = {k: (_resolve(v, params) if k in ("w", "q", "v", "limits") and v is not None else v) for k, v in a.items()}
                    axes.append(a)
                j["axes"] = axes
            joints.append(j)
        if "joints" in data:
            data["joints"] = joints
        ports = []
        for p in data.get("ports") or []:
            if isinstance(p, dict) and "T_link_port" in p:
                p = dict(p)
                p["T_link_port"] = _resolve(p["T_link_port"], params)
            ports.append(p)
        if "ports" in data:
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
        if not self.twists or any(k not in (0, 1, 2, 3) for k in self.twists):
            raise ValueError(f"twists must be a non-empty subset of 0, 1, 2, 3, got {list(self.twists)}")
        return self

    # Derived lookups ------------------------------------------------------
    def port(self, number: int) -> PortSpec:
        for p in self.ports:
            if p.number == number:
                return p
        raise KeyError(number)

    @cached_property
    def port_numbers(self) -> tuple[int, ...]:
        return tuple(p.number for p in self.ports)

    def link_index(self, name: str) -> int:
        return [l.name for l in self.links].index(name)

    @cached_property
    def n_axes(self) -> int:
        return sum(len(j.axes) for j in self.joints)

    @cached_property
    def axis_limits(self) -> np.ndarray:
        lim = [a.limits for j in self.joints for a in j.axes]
        return np.array(lim, dtype=float).reshape(-1, 2)


class CatalogFile(_Frozen):
    """A catalog file: module types and the gender mating rule."""

    format: Literal["modular-designer/catalog"] = "modular-designer/catalog"
    version: Literal[1] = 1
    mates: tuple[tuple[Gender, Gender], ...] = DEFAULT_MATES
    types: tuple[ModuleType, ...]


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

def _format_validation_error(source: str, err: pydantic.ValidationError) -> str:
    lines = [f"{source}: invalid catalog data"]
    for e in err.errors():
        loc = ".".join(str(x) for x in e["loc"]) or "(top level)"
        lines.append(f"  at {loc}: {e['msg']}")
    return "\n".join(lines)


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
    a type with a built-in's name replaces it. A malformed file raises
    CatalogError naming the file, the field and the reason.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as e:
        raise CatalogError(f"{path}: cannot read: {e.strerror}") from None
    except json.JSONDecodeError as e:
        raise CatalogError(f"{path}: not JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
    base = base if base is not None else builtin_catalog()
    if isinstance(data, dict) and "types" in data:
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
        folder = resources.files("designer.core") / "catalog"
        for name in BUILTIN_TYPES:
            text = (folder / f"{name}.json").read_text()
            types[name] = parse_module_type(json.loads(text), f"built-in catalog/{name}.json")
        _BUILTIN = Catalog(types)
    return _BUILTIN
