"""Moving a design: inverse dynamics (RNEA), inverse kinematics (within limits, loops closed, collision-free on request), workspaces.

May import designer.geometry, .kinematics, .model and .physics.
"""

from ._dynamics import inverse_dynamics, inverse_dynamics_batch
from ._ik import IKResult, solve_ik
from ._workspace import Workspace, sample_workspace, write_ply

__all__ = [
    "IKResult", "Workspace", "inverse_dynamics", "inverse_dynamics_batch", "sample_workspace", "solve_ik", "write_ply"
]
