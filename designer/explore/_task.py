"""Task files (``"format": "modular-designer/task"``): what a search looks for.

::

    {"format": "modular-designer/task", "version": 1,
     "title": "...", "notes": "...",
     "base": [[...4x4 T_world_root...]],                 # where the root module is welded (default identity)
     "targets": [{"name": "a", "position": [x, y, z], "tolerance": 0.005},
                 {"name": "b", "pose": [[...4x4...]], "tolerance": 0.005, "angle_tolerance": 0.05}],
     "obstacles": [{"name": "wall", "size": [sx, sy, sz], "T_world": [[...4x4...]]}],   # boxes
     "floor": {"z": "auto"},                              # optional: a floor plane (designer.model._environment)
     "modules": {"robmat": 3, "tool": {"min": 0, "max": 1}},  # the types and how many of each may be used
     "max_modules": 3, "root_types": ["robmat"], "twists": "all" | 0,
     "objective": ["modules", "manipulability", "torque_margin"],
     "ik": {"seeds": 8, "max_iter": 200, "seed": 0},
     "moves": [["a", "b"]],                               # optional: moves a candidate must make (designer move)
     "collision_free": true, "exhaustive": false,
     "catalog": [ ...module types of one's own, as in a design file... ]}

Loaded with the checks and limits of the other file formats (bad input
names the field and the reason; schema in ``schemas/task.schema.json``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pydantic
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ..formats._design_file import _load_json, pydantic_message
from ..geometry import _se3
from ..model import (
    Catalog,
    Environment,
    FileFormatError,
    Floor,
    Obstacle,
    builtin_catalog,
    parse_module_type,
)

TASK_FORMAT = "modular-designer/task"
MAX_TARGETS = 64
MAX_MODULES = 8  # the search enumerates every robot up to this size: more is not a search, it is a wait

Row4 = Annotated[list[float], Field(min_length=4, max_length=4)]
Matrix4 = Annotated[list[Row4], Field(min_length=4, max_length=4)]
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
IDENTITY = np.eye(4).tolist()


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


def _rigid(v):
    if v is not None and not _se3.is_rigid(np.asarray(v, dtype=float)):
        raise ValueError("not a rigid transform (rotation part orthonormal with determinant 1, last row 0 0 0 1)")
    return v


class Target(_Strict):
    name: str | None = Field(default=None, pattern=r"^[A-Za-z_][A-Za-z0-9_.-]{0,63}$",
                             description="A name for reports and the 3-D view (default t1, t2, ...): a letter or _ "
                                         "first, then letters, digits, _ . -; at most 64.")
    position: Vec3 | None = Field(default=None, description="World position the end-effector's link origin must reach (m).")
    pose: Matrix4 | None = Field(default=None, description="World pose T_world_link the end-effector must reach.")
    tolerance: float = Field(default=0.005, gt=0, le=1, description="Largest position error that counts as reached (m).")
    angle_tolerance: float = Field(default=0.05, gt=0, le=np.pi,
                                   description="Largest rotation error that counts as reached (rad; pose targets).")

    _pose = field_validator("pose")(classmethod(lambda cls, v: _rigid(v)))

    @model_validator(mode="after")
    def _one(self) -> "Target":
        if (self.position is None) == (self.pose is None):
            raise ValueError("give exactly one of 'position' or 'pose'")
        if self.position is not None and not np.all(np.isfinite(self.position)):
            raise ValueError("the position must be finite")
        return self

    @property
    def point(self) -> np.ndarray:
        return np.asarray(self.position if self.position is not None else np.asarray(self.pose)[:3, 3], dtype=float)


class BoxObstacle(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$", description="Unique in the task.")
    size: Vec3 = Field(description="Edge lengths along the box frame's x, y, z (m).")
    T_world: Matrix4 = Field(default_factory=lambda: [list(r) for r in IDENTITY],
                             description="Pose of the box's centre frame in the world.")

    _pose = field_validator("T_world")(classmethod(lambda cls, v: _rigid(v)))

    @field_validator("size")
    @classmethod
    def _sizes(cls, v):
        if not all(np.isfinite(x) and x > 0 for x in v):
            raise ValueError("box sizes must be positive lengths in metres")
        return v


class TypeLimit(_Strict):
    min: int = Field(default=0, ge=0, le=MAX_MODULES)
    max: int = Field(ge=0, le=MAX_MODULES)

    @model_validator(mode="after")
    def _order(self) -> "TypeLimit":
        if self.min > self.max:
            raise ValueError(f"min {self.min} is more than max {self.max}")
        return self


class IKSettings(_Strict):
    seeds: int = Field(default=8, ge=1, le=256, description="IK starts per target: the home pose, then random ones.")
    max_iter: int = Field(default=200, ge=1, le=10000, description="Levenberg-Marquardt iterations per start.")
    seed: int = Field(default=0, ge=0, description="Seed of the random starts (with each candidate's hash).")


Objective = Literal["modules", "manipulability", "torque_margin"]


class TaskDocument(_Strict):
    format: Literal["modular-designer/task"]
    version: Literal[1]
    title: str | None = None
    notes: str | None = None
    base: Matrix4 = Field(default_factory=lambda: [list(r) for r in IDENTITY],
                          description="T_world_root: where the root module is welded to the ground.")
    targets: list[Target] = Field(min_length=1, max_length=MAX_TARGETS)
    obstacles: list[BoxObstacle] = Field(default_factory=list, max_length=256)
    floor: Floor | None = Field(default=None, description="A floor plane the robot must not reach into.")
    modules: dict[str, int | TypeLimit] = Field(min_length=1, max_length=16, description=(
        "Module types the candidates are built from and how many of each may be used: a number (at most that "
        "many) or {min, max}."))
    max_modules: int | None = Field(default=None, ge=1, le=MAX_MODULES,
                                    description="Most modules in a candidate (default: the sum of the types' maxima).")
    root_types: list[str] | None = Field(default=None, description="Types the root may have (default: any listed).")
    twists: Literal["all", 0] = Field(default="all", description="0: connectors at twist 0 only; all: each type's twists.")
    objective: list[Objective] = Field(default_factory=lambda: ["modules", "manipulability", "torque_margin"],
                                       min_length=1, max_length=3, description=(
        "Order of what is compared among the candidates that reach every target: fewest modules, largest minimum "
        "manipulability over the targets, best torque margin (1 - the largest load ratio over the targets' poses)."))
    moves: list[Annotated[list[str], Field(min_length=2, max_length=2)]] = Field(
        default_factory=list, max_length=MAX_TARGETS, description=(
            "Moves between targets (by name) a candidate must make (designer move: collision-free, timed to the "
            "servos): candidates whose moves are all feasible rank first among those reaching every target, "
            "and a smaller peak torque fraction along the moves breaks ties after the objective."))
    ik: IKSettings = Field(default_factory=IKSettings)
    collision_free: bool = Field(default=True, description="A target counts only at a pose without self-collision "
                                 "or contact with the floor and obstacles.")
    exhaustive: bool = Field(default=False, description=(
        "Evaluate every candidate. By default, when the objective starts with 'modules', sizes beyond the first "
        "that gives --top K candidates reaching every target are not evaluated (they cannot rank higher)."))
    catalog: list[dict[str, Any]] = Field(default_factory=list, max_length=16, description="Module types of one's own.")

    _base = field_validator("base")(classmethod(lambda cls, v: _rigid(v)))

    @field_validator("modules")
    @classmethod
    def _some_module(cls, v):
        for name, x in v.items():
            if isinstance(x, int) and not 0 <= x <= MAX_MODULES:
                raise ValueError(f"{name}: the most of a type is 0 to {MAX_MODULES}, got {x}")
        if sum(x if isinstance(x, int) else x.max for x in v.values()) < 1:
            raise ValueError("at least one module must be allowed: every type's most is 0")
        return v

    @model_validator(mode="after")
    def _checks(self) -> "TaskDocument":
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            raise ValueError("obstacle names repeat")
        tnames = [t.name for t in self.targets if t.name]
        if len(set(tnames)) != len(tnames):
            raise ValueError("target names repeat")
        known = set(self.target_names())
        for i, (a, b) in enumerate(self.moves):
            for name in (a, b):
                if name not in known:
                    raise ValueError(f"moves.{i}: no target named {name!r} (targets: {', '.join(sorted(known))})")
            if a == b:
                raise ValueError(f"moves.{i}: a move from {a!r} to itself")
        if len(set(self.objective)) != len(self.objective):
            raise ValueError("an objective is listed twice")
        if self.max_modules is None and sum(self.limits[t][1] for t in self.limits) > MAX_MODULES:
            raise ValueError(f"give max_modules (at most {MAX_MODULES}): the types' maxima add up to more")
        return self

    # ---------------------------------------------------------- derived
    @property
    def limits(self) -> dict[str, tuple[int, int]]:
        return {t: (0, v) if isinstance(v, int) else (v.min, v.max) for t, v in self.modules.items()}

    @property
    def size(self) -> int:
        return self.max_modules or min(MAX_MODULES, sum(hi for _, hi in self.limits.values()))

    def target_names(self) -> list[str]:
        return [t.name or f"t{i + 1}" for i, t in enumerate(self.targets)]

    def environment(self) -> Environment | None:
        obs = tuple(Obstacle(name=o.name, shape={"type": "box", "size": tuple(o.size)},
                             T_world=tuple(tuple(r) for r in o.T_world)) for o in self.obstacles)
        env = Environment(floor=self.floor, obstacles=obs)
        return None if env.empty else env


def task_catalog(task: TaskDocument, source: str, base: Catalog | None = None) -> Catalog:
    cat = base or builtin_catalog()
    if task.catalog:
        cat = cat.with_types([parse_module_type(t, f"{source}: catalog.{i}") for i, t in enumerate(task.catalog)])
    for where, names in (("modules", list(task.modules)), ("root_types", task.root_types or [])):
        for t in names:
            if t not in cat:
                raise FileFormatError(f"{source}: at {where}: unknown module type {t!r} (catalog: {', '.join(cat.names)})")
    for t in task.root_types or []:
        if t not in task.modules:
            raise FileFormatError(f"{source}: at root_types: {t!r} is not one of the task's modules")
    return cat


def parse_task(data: Any, source: str) -> TaskDocument:
    if not isinstance(data, dict):
        raise FileFormatError(f"{source}: expected a JSON object at the top level")
    if data.get("format") != TASK_FORMAT:
        raise FileFormatError(f"{source}: at format: expected {TASK_FORMAT!r}, got {data.get('format')!r}")
    try:
        return TaskDocument.model_validate(data)
    except pydantic.ValidationError as e:
        raise FileFormatError(pydantic_message(source, e)) from None


def load_task(path: str | Path) -> tuple[TaskDocument, str]:
    data, source = _load_json(Path(path))
    return parse_task(data, source), source
