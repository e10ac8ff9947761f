"""Which robot? Same-robot canonical forms, module symmetries, the enumeration of every robot, the task search.

May import every package below the page (model, kinematics, physics, motion, graph, formats); Dask is imported
only when a search runs. ``designer search TASK.json`` (docs/exploration.md).
"""

from typing import TYPE_CHECKING

from .. import _lazy_facade

if TYPE_CHECKING:  # the names below are imported on first use (designer._lazy_facade), so that a command
    # loads only what it uses (issue 19); these lines say where each comes from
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
__getattr__, __dir__ = _lazy_facade(__name__, {
    "._canonical": ("CanonicalForm", "SameResult", "canonical_design", "canonical_form", "canonical_hash", "same_robot",),
    "._enumerate": ("EnumeratedRobot", "count_robots", "enumerate_robots",),
    "._evaluate": ("evaluate", "rank_key", "reach_bound",),
    "._search": ("SearchProgress", "SearchResult", "SearchStopped", "candidates", "search",),
    "._symmetry": ("Symmetry", "symmetry_group",),
    "._task": ("TaskDocument", "load_task", "parse_task",),
})
