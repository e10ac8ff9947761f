"""Collision shapes of a link, as a module type file gives them.

Each link of a module type may list primitives in its link frame::

    "collision": [
      {"type": "box", "size": ["w", "w", "w"]},
      {"type": "cylinder", "radius": "0.2*w", "length": "L/2 - w/2", "T_link_shape": [...4x4...]},
      {"type": "sphere", "radius": "0.35*w", "center": [0, 0, "L/2"]}
    ]

or ``"collision": "mesh"`` for the convex hull of the link's mesh. Boxes,
cylinders and capsules are centred on their frame, cylinders and capsules
along its z axis (``length`` is the cylinder part). A link's list may also
hold mesh shapes, ``{"type": "mesh", "file": "parts/hull_1.stl",
"T_link_shape": [...]}``: the convex hull of that mesh file (in the shape's
frame), a name inside a trusted mesh folder like a link's own mesh (module
types imported from Timor give their convex decompositions this way). Link
obstacles of the environment are primitives only (``Shape``). Numbers may be
expressions over the type's parameters, as everywhere in a type file.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from ..geometry import _se3

Vec3 = tuple[float, float, float]
Matrix4 = tuple[tuple[float, float, float, float], ...]
_IDENTITY: Matrix4 = tuple(tuple(float(x) for x in r) for r in np.eye(4))


class _Shape(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    T_link_shape: Matrix4 = Field(default=_IDENTITY, description="Pose of the shape's frame in the link frame.")
    center: Vec3 | None = Field(default=None, description="Shorthand for a translation-only T_link_shape.")

    @field_validator("T_link_shape")
    @classmethod
    def _rigid(cls, v):
        if len(v) != 4 or any(len(r) != 4 for r in v) or not _se3.is_rigid(np.array(v, dtype=float)):
            raise ValueError("T_link_shape is not a rigid 4x4 transform")
        return v

    @property
    def matrix(self) -> np.ndarray:
        T = np.array(self.T_link_shape, dtype=float)
        if self.center is not None:
            T = T.copy()
            T[:3, 3] += np.asarray(self.center, dtype=float)
        return T


def _positive(v: float, what: str) -> float:
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{what} must be a positive length in metres, got {v!r}")
    return v


class BoxShape(_Shape):
    type: Literal["box"]
    size: Vec3 = Field(description="Edge lengths along the shape frame's x, y, z (m).")

    @field_validator("size")
    @classmethod
    def _sizes(cls, v):
        return tuple(_positive(x, "a box size") for x in v)


class SphereShape(_Shape):
    type: Literal["sphere"]
    radius: float

    @field_validator("radius")
    @classmethod
    def _r(cls, v):
        return _positive(v, "a sphere radius")


class CylinderShape(_Shape):
    type: Literal["cylinder"]
    radius: float
    length: float = Field(description="Along the shape frame's z axis, centred on its origin (m).")

    @field_validator("radius", "length")
    @classmethod
    def _r(cls, v):
        return _positive(v, "a cylinder radius or length")


class CapsuleShape(_Shape):
    type: Literal["capsule"]
    radius: float
    length: float = Field(description="Length of the cylinder part along z, without the two caps (m).")

    @field_validator("radius", "length")
    @classmethod
    def _r(cls, v):
        return _positive(v, "a capsule radius or length")


class MeshShape(_Shape):
    type: Literal["mesh"]
    file: str = Field(description="Mesh file whose convex hull is the shape, in the shape's frame: a file name (or a "
                      "relative path) inside a trusted mesh folder, as a link's mesh; no absolute paths, no '..'.")

    @field_validator("file")
    @classmethod
    def _relative(cls, v: str) -> str:
        # Imported here: _meshes imports the catalog, which imports this module.
        from ._meshes import mesh_name_problem

        problem = mesh_name_problem(v)
        if problem:
            raise ValueError(problem)
        return v


Shape = Annotated[Union[BoxShape, SphereShape, CylinderShape, CapsuleShape], Field(discriminator="type")]
LinkShape = Annotated[Union[BoxShape, SphereShape, CylinderShape, CapsuleShape, MeshShape], Field(discriminator="type")]
Collision = Union[Literal["mesh"], tuple[LinkShape, ...]]

__all__ = ["BoxShape", "CapsuleShape", "Collision", "CylinderShape", "LinkShape", "MeshShape", "Shape", "SphereShape"]
