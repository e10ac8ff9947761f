"""Benchmark of the exploration (issue 10): enumeration counts and time per robot, and the task search's
candidates per second with 1 and 2 local Dask workers.

    python bench/bench_explore.py                 # everything (a few minutes)
    python bench/bench_explore.py --enumerate     # only the counts
    python bench/bench_explore.py --search        # only the search
    python bench/bench_explore.py --max-n 4       # largest assembly with twist 0 (all twists: one less)

The search runs the candidates of examples/tasks/reach_three.json (1657 arms of up to three RobMAT
modules, every one evaluated) on a local cluster of 1, then 2 worker processes; each worker first
evaluates a few candidates (numba's compiled kernels load once per process), then the clock runs from
the first submission to the last result. Aim: 2 workers at least 1.8 times one.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from designer.core import builtin_catalog, enumerate_robots  # noqa: E402


def bench_enumerate(max_n: int) -> list[dict]:
    cat = builtin_catalog()
    rows = []
    for types in (["robmat"], ["robmat", "tool"]):
        for twists, top in (("all", max_n - 1), ("0", max_n)):
            for rooted in (True, False):
                counts = {n: 0 for n in range(1, top + 1)}
                t0 = time.perf_counter()
                for r in enumerate_robots(cat, types, top, twists=twists, rooted=rooted):
                    counts[r.n_modules] += 1
                dt = time.perf_counter() - t0
                total = sum(counts.values())
                rows.append({"types": "+".join(types), "twists": twists, "rooted": rooted, "counts": counts,
                             "seconds": round(dt, 2), "us_per_robot": round(1e6 * dt / total, 1)})
                print(json.dumps(rows[-1]), flush=True)
    return rows


def bench_search(workers_list=(1, 2)) -> list[dict]:
    from designer.explore._evaluate import evaluate_batch
    from designer.explore._search import _Cluster, _evaluate_all, candidates
    from designer.explore._task import load_task, task_catalog

    task, source = load_task(ROOT / "examples" / "tasks" / "reach_three.json")
    task = task.model_copy(update={"exhaustive": True})
    cat = task_catalog(task, source)
    cands = candidates(task, cat)
    task_data = task.model_dump(mode="json")
    from designer.explore._evaluate import evaluate

    rows = []
    evaluate(cands[40], task_data)  # compiled kernels loaded
    t0 = time.perf_counter()
    for c in cands:
        evaluate(c, task_data)
    dt = time.perf_counter() - t0
    rows.append({"workers": "none (in this process, no Dask)", "candidates": len(cands), "seconds": round(dt, 2),
                 "candidates_per_s": round(len(cands) / dt, 1)})
    print(json.dumps(rows[-1]), flush=True)
    for n in workers_list:
        cluster = _Cluster(n, None)
        try:
            warm = [cluster.client.submit(evaluate_batch, cands[37:40], task_data, pure=False, workers=[w])
                    for w in cluster.client.scheduler_info()["workers"]]
            cluster.client.gather(warm)
            out = []
            t0 = time.perf_counter()
            _evaluate_all(cluster, cands, task_data, out.append, None)
            dt = time.perf_counter() - t0
        finally:
            cluster.close()
        rows.append({"workers": n, "candidates": len(out), "seconds": round(dt, 2),
                     "candidates_per_s": round(len(out) / dt, 1)})
        print(json.dumps(rows[-1]), flush=True)
    if len(rows) == 3:
        print(json.dumps({"speedup_2_over_1": round(rows[2]["candidates_per_s"] / rows[1]["candidates_per_s"], 2),
                          "cores": os.cpu_count(), "load_average": [round(x, 2) for x in os.getloadavg()]}),
              flush=True)
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--enumerate", action="store_true")
    ap.add_argument("--search", action="store_true")
    ap.add_argument("--max-n", type=int, default=4)
    a = ap.parse_args()
    both = not (a.enumerate or a.search)
    if a.enumerate or both:
        bench_enumerate(a.max_n)
    if a.search or both:
        bench_search()
