"""Benchmark of the exploration (issue 10): enumeration counts and time per robot, and the task search's
candidates per second with 1 and 2 local Dask workers.

    python bench/bench_explore.py                 # everything (a few minutes)
    python bench/bench_explore.py --enumerate     # only the counts
    python bench/bench_explore.py --search        # only the search
    python bench/bench_explore.py --max-n 4       # largest assembly with twist 0 (all twists: one less)

The search runs the candidates of examples/tasks/reach_three.json (1657 arms of up to three RobMAT
modules, every one evaluated) in this process, then on a local cluster of 1, then 2 worker processes;
each worker first evaluates a few candidates (numba's compiled kernels load once per process), then the
clock runs from the first submission to the last result. Aim (issue 19): 2 workers at least 1.8 times one
process. Last, `designer search` on the example, end to end, twice (aim: 5 s or less on an idle machine).

    python bench/bench_explore.py --page          # the page's search (aim: first ranked result 2 s, all 10 s)

``--page`` runs the same task through the Explorer the page's Explore tab drives (the search placed as
the page places it), and times the first ranked result, the first result reaching every target and the
whole task, from Start.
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


def _cpu_seconds(dask_worker=None) -> float:
    t = os.times()
    return t.user + t.system


def bench_search(workers_list=(1, 2)) -> list[dict]:
    """Candidates per second of reach_three (every candidate evaluated): in this process, then on a local
    cluster of 1 and 2 workers (warmed up first; the clock runs from the first batch sent to the last record,
    batches sized from the measured cost as the search does); then `designer search` end to end, as a user
    runs it (a new process, default placement)."""
    import subprocess
    import tempfile

    from designer.explore._evaluate import evaluate, evaluate_batch
    from designer.explore._search import _Cluster, _Evaluator, _wire, candidates
    from designer.explore._task import load_task, task_catalog

    task, source = load_task(ROOT / "examples" / "tasks" / "reach_three.json")
    task = task.model_copy(update={"exhaustive": True})
    cat = task_catalog(task, source)
    cands = candidates(task, cat)
    task_data = task.model_dump(mode="json")
    rows = []
    evaluate(cands[-1], task_data)  # compiled kernels loaded
    t0, c0 = time.perf_counter(), time.process_time()
    for c in cands:
        evaluate(c, task_data)
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    rows.append({"workers": "none (in this process, no Dask)", "candidates": len(cands), "seconds": round(dt, 2),
                 "candidates_per_s": round(len(cands) / dt, 1), "cpu_ms_per_candidate": round(1e3 * cpu / len(cands), 3)})
    print(json.dumps(rows[-1]), flush=True)
    payload = {"task": task_data, "catalog": cat}
    for n in workers_list:
        cluster = _Cluster(n, None)
        try:
            data = cluster.scattered(payload)
            warm = [cluster.client.submit(evaluate_batch, [_wire(c) for c in cands[37:40]], data, pure=False,
                                          workers=[w]) for w in cluster.client.scheduler_info()["workers"]]
            cluster.client.gather(warm)
            ev = _Evaluator(payload, n, None, len(cands), None, lambda _p: None)
            ev.cluster = cluster
            ev.cost = dt / len(cands)  # the cost measured in this process sizes the first batches
            out = []
            w0, d0 = cluster.client.run(_cpu_seconds), time.process_time()
            t0 = time.perf_counter()
            ev.run(cands, out.append)
            dtn = time.perf_counter() - t0
            w1, d1 = cluster.client.run(_cpu_seconds), time.process_time()
        finally:
            cluster.close()
        # CPU, which a busy machine inflates far less than wall time: the workers' processes, and this one
        # (the client and, on a local cluster, the scheduler).
        rows.append({"workers": n, "candidates": len(out), "seconds": round(dtn, 2),
                     "candidates_per_s": round(len(out) / dtn, 1),
                     "worker_cpu_ms_per_candidate": round(1e3 * sum(w1[k] - w0[k] for k in w0) / len(out), 3),
                     "driver_cpu_ms_per_candidate": round(1e3 * (d1 - d0) / len(out), 3)})
        print(json.dumps(rows[-1]), flush=True)
    if len(rows) == 3:
        print(json.dumps({"speedup_2_workers_over_1": round(rows[2]["candidates_per_s"] / rows[1]["candidates_per_s"], 2),
                          "speedup_2_workers_over_one_process": round(rows[2]["candidates_per_s"]
                                                                      / rows[0]["candidates_per_s"], 2),
                          "cores": os.cpu_count(), "load_average": [round(x, 2) for x in os.getloadavg()]}),
              flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for run in (1, 2):
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, "-m", "designer.cli", "search",
                                str(ROOT / "examples" / "tasks" / "reach_three.json"), "-o", f"{tmp}/r{run}.jsonl",
                                "--no-progress"], capture_output=True, text=True, cwd=tmp,
                               env=os.environ | {"PYTHONPATH": str(ROOT)})
            wall = time.perf_counter() - t0
            summary = json.loads(p.stdout) if p.returncode in (0, 1) else {"error": p.stderr[-500:]}
            rows.append({"command": "designer search examples/tasks/reach_three.json", "run": run,
                         "wall_s": round(wall, 2), "evaluated": summary.get("evaluated"),
                         "reach_every_target": summary.get("reach_every_target"),
                         "workers": summary.get("workers"), "top": [t["hash"] for t in summary.get("top", [])],
                         "load_average": [round(x, 2) for x in os.getloadavg()]})
            print(json.dumps(rows[-1]), flush=True)
    return rows


def bench_page(runs: int = 2) -> list[dict]:
    from designer.app._explorer import Explorer

    rows = []
    for run in range(1, runs + 1):
        ex = Explorer(builtin_catalog, ROOT / "examples" / "tasks")
        try:
            ex.load_example_task("reach_three")
            t0 = time.perf_counter()
            first = first_all = None
            ex.start()
            while True:
                st = ex.state()
                now = time.perf_counter() - t0
                if first is None and st.results:
                    first = now
                if first_all is None and st.reaching:
                    first_all = now
                if not st.running and st.phase == "done":
                    break
                time.sleep(0.005)
            rows.append({"page search": "reach_three", "run": run, "first_ranked_s": round(first or -1, 2),
                         "first_reaching_every_target_s": round(first_all or -1, 2),
                         "whole_task_s": round(time.perf_counter() - t0, 2), "evaluated": st.evaluated,
                         "reach_every_target": st.reaching, "message": st.message,
                         "load_average": [round(x, 2) for x in os.getloadavg()]})
            print(json.dumps(rows[-1]), flush=True)
        finally:
            ex.close()
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--enumerate", action="store_true")
    ap.add_argument("--search", action="store_true")
    ap.add_argument("--page", action="store_true")
    ap.add_argument("--max-n", type=int, default=4)
    a = ap.parse_args()
    both = not (a.enumerate or a.search or a.page)
    if a.enumerate or both:
        bench_enumerate(a.max_n)
    if a.search or both:
        bench_search()
    if a.page or both:
        bench_page()
