"""Moving a design: inverse dynamics (RNEA), inverse kinematics (within limits, loops closed, collision-free on request), workspaces.

May import designer.geometry, .kinematics, .model and .physics.
"""

from typing import TYPE_CHECKING

from .. import _lazy_facade

if TYPE_CHECKING:  # the names below are imported on first use (designer._lazy_facade), so that a command
    # loads only what it uses (issue 19); these lines say where each comes from
    from ._dynamics import inverse_dynamics, inverse_dynamics_batch
    from ._ik import IKResult, solve_ik
    from ._workspace import Workspace, sample_workspace, write_ply

__all__ = [
    "IKResult", "Workspace", "inverse_dynamics", "inverse_dynamics_batch", "sample_workspace", "solve_ik", "write_ply"
]
__getattr__, __dir__ = _lazy_facade(__name__, {
    "._dynamics": ("inverse_dynamics", "inverse_dynamics_batch",),
    "._ik": ("IKResult", "solve_ik",),
    "._workspace": ("Workspace", "sample_workspace", "write_ply",),
})
