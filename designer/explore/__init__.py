"""Which robot? Same-robot canonical forms, module symmetries, the enumeration of every robot, the task search.

May import every package below the page (model, kinematics, physics, motion, graph, formats); Dask is imported
only when a search runs. ``designer search TASK.json`` (docs/exploration.md).
"""

from ._canonical import (
    CanonicalForm,
    SameResult,
    canonical_design,
    canonical_form,
    canonical_hash,
    same_robot,
)
from ._enumerate import EnumeratedRobot, count_robots, enumerate_robots
from ._evaluate import evaluate, rank_key, reach_bound
from ._search import SearchProgress, SearchResult, SearchStopped, candidates, search
from ._symmetry import Symmetry, symmetry_group
from ._task import TaskDocument, load_task, parse_task

__all__ = [
    "CanonicalForm", "EnumeratedRobot", "SameResult", "SearchProgress", "SearchResult", "SearchStopped", "Symmetry",
    "TaskDocument", "candidates", "canonical_design", "canonical_form", "canonical_hash", "count_robots",
    "enumerate_robots", "evaluate", "load_task", "parse_task", "rank_key", "reach_bound", "same_robot", "search",
    "symmetry_group",
]
