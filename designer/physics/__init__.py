"""Collisions (links, floor, obstacles), statics (gravity torques, load ratios), the edits checked with them.

May import designer.geometry, .kinematics and .model.
"""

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
