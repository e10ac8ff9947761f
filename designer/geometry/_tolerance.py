"""One tolerance object for the whole project (trimesh-style)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Tolerance:
    """Numerical tolerances, in SI units.

    Attributes:
        position: metres; two frames closer than this are at the same place.
        angle: radians; two frames rotated by less than this agree.
        zero: generic "is this a zero" threshold for unit-less comparisons.
        closure: residual (norm of the 6-vector [angle rad, distance m]) that a
            numerically solved loop closure must reach to count as closed.
        contact: metres; two links interpenetrating by at most this much
            touch, they do not collide (docked faces rest at 0; coal's
            penetration depth on touching boxes is 0 to about 1e-9).
    """

    position: float = 1e-6
    angle: float = 1e-6
    zero: float = 1e-9
    closure: float = 1e-7
    contact: float = 1e-4


tol = Tolerance()
