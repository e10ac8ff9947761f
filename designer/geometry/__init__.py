"""Rigid-body maths: SE(3) exponentials and logarithms, the docking transform, the one tolerance object.

May import nothing of the designer.
"""

from . import _se3  # noqa: F401 - the module, as designer.geometry._se3
from ._tolerance import Tolerance, tol

__all__ = [
    "Tolerance", "tol"
]
