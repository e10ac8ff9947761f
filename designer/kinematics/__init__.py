"""Kinematics of a compiled model: its flat arrays, the FK kernels, loop closure, Jacobians.

May import designer.geometry only; knows nothing of modules (designer.model compiles a design into it).
"""

from typing import TYPE_CHECKING

from .. import _lazy_facade

if TYPE_CHECKING:  # the names below are imported on first use (designer._lazy_facade), so that a command
    # loads only what it uses (issue 19); these lines say where each comes from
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
__getattr__, __dir__ = _lazy_facade(__name__, {
    "._jacobian": ("body_jacobian", "geometric_jacobian", "link_manipulability", "manipulability", "path_axes", "point_jacobian", "space_jacobian", "tree_path",),
    "._model": ("KinematicModel", "ShapeError", "solve_closure",),
})
