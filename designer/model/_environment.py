"""The robot's surroundings: a floor and obstacles (part of the design).

A design may carry an environment (the ``environment`` section of a design
file, and of an AIM file's ``design`` section)::

    "environment": {
      "floor": {"z": "auto"},                      # or a height in metres; omit for no floor
      "obstacles": [
        {"name": "table", "shape": {"type": "box", "size": [0.4, 0.3, 0.02]},
         "T_world": [[1, 0, 0, 0.25], [0, 1, 0, 0], [0, 0, 1, 0.1], [0, 0, 0, 1]]}
      ]
    }

``"z": "auto"`` is the plane through the bottom of the first root module
(its root link's collision shapes at the root's base pose), so the robot
stands on it; new designs get one, files without an environment have none.
Obstacles are collision shapes (box, sphere, cylinder, capsule, or a mesh
file's convex hull: ``{"type": "mesh", "file": "fixture.stl"}``, a file
inside the designer's trusted mesh folders, checked when the design is
opened, like a module type's meshes) with a pose in the world. Every physical check treats them like links: a link that
reaches into the floor or an obstacle deeper than ``tol.contact`` collides
(a root module resting on the floor touches it, within that tolerance; only
the links no joint moves rest on it, ``CollisionModel.resting``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ..geometry import _se3
from ._shapes import LinkShape, Matrix4

_IDENTITY: Matrix4 = tuple(tuple(float(x) for x in r) for r in np.eye(4))
OBSTACLE_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
FLOOR = "floor"
MAX_OBSTACLES = 256


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Floor(_Frozen):
    z: float | Literal["auto"] = Field(default="auto", description=(
        "Height of the floor plane in the world (m), or 'auto': through the bottom of the first root module."))

    @field_validator("z")
    @classmethod
    def _finite(cls, v):
        if v != "auto" and not np.isfinite(v):
            raise ValueError("the floor height must be a finite number of metres or 'auto'")
        return v


class Obstacle(_Frozen):
    name: str = Field(description="Unique in the design; letters, digits, '_', '.', '-'.")
    shape: LinkShape
    T_world: Matrix4 = Field(default=_IDENTITY, description="Pose of the shape's frame in the world.")

    @field_validator("name")
    @classmethod
    def _name(cls, v):
        if not OBSTACLE_NAME.match(v) or v == FLOOR:
            raise ValueError(f"an obstacle name is 1-64 letters, digits, '_', '.' or '-' (and not {FLOOR!r}), got {v!r}")
        return v

    @field_validator("T_world")
    @classmethod
    def _rigid(cls, v):
        if len(v) != 4 or any(len(r) != 4 for r in v) or not _se3.is_rigid(np.array(v, dtype=float)):
            raise ValueError("T_world is not a rigid 4x4 transform")
        return v

    @property
    def matrix(self) -> np.ndarray:
        """Pose of the shape itself in the world (its own T_link_shape applied)."""
        return np.array(self.T_world, dtype=float) @ self.shape.matrix


class Environment(_Frozen):
    floor: Floor | None = None
    obstacles: tuple[Obstacle, ...] = Field(default=(), max_length=MAX_OBSTACLES)

    @model_validator(mode="after")
    def _unique(self) -> "Environment":
        names = [o.name for o in self.obstacles]
        dup = sorted({n for n in names if names.count(n) > 1}) if len(names) < 1000 else []
        if dup:
            raise ValueError(f"obstacle names repeat: {', '.join(dup)}")
        return self

    def obstacle(self, name: str) -> Obstacle:
        for o in self.obstacles:
            if o.name == name:
                return o
        raise KeyError(name)

    @property
    def empty(self) -> bool:
        return self.floor is None and not self.obstacles

    @property
    def mesh_files(self) -> tuple[tuple[str, str], ...]:
        """(obstacle name, mesh file) of the obstacles that are meshes."""
        return tuple((o.name, o.shape.file) for o in self.obstacles if o.shape.type == "mesh")


@dataclass(frozen=True, order=True)
class ObstacleRef:
    """The floor or an obstacle, as one side of a contact."""

    name: str

    @property
    def is_floor(self) -> bool:
        return self.name == FLOOR

    def __str__(self) -> str:
        return "the floor" if self.is_floor else f"obstacle {self.name!r}"


def new_design_environment() -> Environment:
    """What a new design starts with: a floor under its first root module."""
    return Environment(floor=Floor(z="auto"))


__all__ = ["Environment", "FLOOR", "Floor", "Obstacle", "ObstacleRef", "new_design_environment"]
