"""``designer search``: the command around ``designer.explore.search``."""

from __future__ import annotations

import json
import sys


def run_search(a) -> int:
    from ..cli import _catalog
    from ._search import search
    from ._task import load_task

    task, source = load_task(a.task)
    progress = True if a.progress else (False if a.no_progress else None)
    res = search(task, _catalog(a.catalog), a.output, top=a.top, workers=a.workers, scheduler=a.scheduler,
                 progress=progress, top_dir=a.top_dir, source=source)
    feasible = sum(1 for r in res.records if r["score"]["feasible"])
    summary = {
        "task": task.title or a.task,
        "candidates": res.candidates,
        "evaluated": res.evaluated,
        "resumed": res.resumed,
        "reach_every_target": feasible,
        "seconds": round(res.seconds, 2),
        "candidates_per_s": round(res.rate, 2),
        "output": a.output,
        "top": res.top_files,
    }
    if res.stopped_after is not None:
        summary["stopped"] = (f"after {res.stopped_after} modules: {a.top} candidates of that size or fewer reach "
                              "every target, so no larger one can rank above them (set \"exhaustive\" to go on)")
    if res.interrupted:
        summary["interrupted"] = "stopped by Ctrl-C; everything evaluated is in the output: rerun to resume"
    print(json.dumps(summary, indent=2))
    if res.interrupted:
        return 130
    if not feasible:
        print("no candidate reaches every target", file=sys.stderr)
        return 1
    return 0
