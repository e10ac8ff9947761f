"""The design as the paper's graph: the Assembly Incidence Matrix, the kinematic graph, its metrics.

May import designer.geometry, .kinematics and .model.
"""

from ._aim import AIM, build_aim
from ._graph import kinematic_graph, metrics, module_graph, repeated_pattern

__all__ = [
    "AIM", "build_aim", "kinematic_graph", "metrics", "module_graph", "repeated_pattern"
]
