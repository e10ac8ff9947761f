"""The design as the paper's graph: the Assembly Incidence Matrix, the kinematic graph, its metrics.

May import designer.geometry, .kinematics and .model.
"""

from typing import TYPE_CHECKING

from .. import _lazy_facade

if TYPE_CHECKING:  # the names below are imported on first use (designer._lazy_facade), so that a command
    # loads only what it uses (issue 19); these lines say where each comes from
    from ._aim import AIM, build_aim
    from ._counts import graph_counts
    from ._graph import kinematic_graph, metrics, module_graph, repeated_pattern

__all__ = [
    "AIM", "build_aim", "graph_counts", "kinematic_graph", "metrics", "module_graph", "repeated_pattern"
]
__getattr__, __dir__ = _lazy_facade(__name__, {
    "._aim": ("AIM", "build_aim",),
    "._counts": ("graph_counts",),
    "._graph": ("kinematic_graph", "metrics", "module_graph", "repeated_pattern",),
})
