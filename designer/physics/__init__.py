"""Collisions (links, floor, obstacles), statics (gravity torques, load ratios), the edits checked with them.

May import designer.geometry, .kinematics and .model.
"""

from typing import TYPE_CHECKING

from .. import _lazy_facade

if TYPE_CHECKING:  # the names below are imported on first use (designer._lazy_facade), so that a command
    # loads only what it uses (issue 19); these lines say where each comes from
    from ._collision import (
        CollisionModel,
        Contact,
        collision_model_of,
        collisions,
        floor_height,
    )
    from ._edits import CollisionError, attach_checked, connect_checked
    from ._statics import (
        gravity_torques,
        load_ratios,
        statics_summary,
        total_mass,
        worst_load,
    )

__all__ = [
    "CollisionError", "CollisionModel", "Contact", "attach_checked", "collision_model_of", "collisions",
    "connect_checked", "floor_height", "gravity_torques", "load_ratios", "statics_summary", "total_mass",
    "worst_load"
]
__getattr__, __dir__ = _lazy_facade(__name__, {
    "._collision": ("CollisionModel", "Contact", "collision_model_of", "collisions", "floor_height",),
    "._edits": ("CollisionError", "attach_checked", "connect_checked",),
    "._statics": ("gravity_torques", "load_ratios", "statics_summary", "total_mass", "worst_load",),
})
