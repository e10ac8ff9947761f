"""Kinematics of a compiled model: its flat arrays, the FK kernels, loop closure, Jacobians.

May import designer.geometry only; knows nothing of modules (designer.model compiles a design into it).
"""

from ._jacobian import (
    body_jacobian,
    geometric_jacobian,
    link_manipulability,
    manipulability,
    path_axes,
    point_jacobian,
    space_jacobian,
    tree_path,
)
from ._model import KinematicModel, ShapeError, solve_closure

__all__ = [
    "KinematicModel", "ShapeError", "body_jacobian", "geometric_jacobian", "link_manipulability",
    "manipulability", "path_axes", "point_jacobian", "solve_closure", "space_jacobian", "tree_path"
]
