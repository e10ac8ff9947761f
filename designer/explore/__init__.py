"""Task search on Dask: which robot, from the enumeration, best reaches a task's targets.

``designer search TASK.json`` (docs/exploration.md). Dask is imported only
when a search runs; designer.core never imports this package.
"""

from ._evaluate import evaluate, rank_key, reach_bound
from ._search import SearchProgress, SearchResult, SearchStopped, candidates, search
from ._task import TaskDocument, load_task, parse_task

__all__ = ["SearchProgress", "SearchResult", "SearchStopped", "TaskDocument", "candidates", "evaluate", "load_task",
           "parse_task", "rank_key", "reach_bound", "search"]
