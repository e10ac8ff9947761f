"""The values a design is made of: ports, modules, connections, link and joint references.

Small immutable values, shared by the design (``_design``) and its
kinematics (``_loops``), which is why they live apart from both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Matrix = tuple[tuple[float, float, float, float], ...]
IDENTITY: Matrix = tuple(tuple(float(x) for x in row) for row in np.eye(4))


def as_matrix_tuple(T) -> Matrix:
    T = np.asarray(T, dtype=float)
    assert T.shape == (4, 4), f"a pose is a 4x4 matrix, got {T.shape}"
    return tuple(tuple(float(x) for x in row) for row in T)


@dataclass(frozen=True, order=True)
class PortRef:
    """A port of a placed module: (module id, port number)."""

    module: str
    port: int

    def __str__(self) -> str:
        return f"{self.module}:{self.port}"

    @classmethod
    def of(cls, ref: "PortRef | tuple[str, int]") -> "PortRef":
        """A PortRef from a PortRef or a (module, port) pair."""
        return ref if isinstance(ref, PortRef) else cls(*ref)


@dataclass(frozen=True)
class Module:
    id: str
    type: str


@dataclass(frozen=True)
class Connection:
    """Port ``a`` docked to port ``b`` with connector twist ``twist`` (k * 90 deg)."""

    a: PortRef
    b: PortRef
    twist: int = 0

    def other(self, module: str) -> PortRef:
        return self.b if self.a.module == module else self.a

    def end(self, module: str) -> PortRef:
        return self.a if self.a.module == module else self.b

    def touches(self, module: str) -> bool:
        return self.a.module == module or self.b.module == module


@dataclass(frozen=True)
class LinkRef:
    """One link of the design: link ``index`` (in its type's order) of ``module``."""

    module: str
    index: int


@dataclass(frozen=True)
class JointRef:
    """A joint of the design: a module's internal joint or a connection."""

    kind: str  # "internal" or "connector"
    module: str | None = None  # internal: the module
    index: int = 0  # internal: joint index in the type; connector: index in design.connections
