"""Benchmark of the enumeration (issue 19): time per robot of the fast path against the general
construction (the code as it was before issue 19, still used for symmetric types and unrooted counts),
the 5 253 120 robots of four RobMAT modules with every twist, and 1 and 2 Dask workers at 4 modules.

    python bench/bench_enumerate.py                # everything (several minutes on a loaded machine)
    python bench/bench_enumerate.py --per-robot    # fast against general, sizes that run in under a minute
    python bench/bench_enumerate.py --four         # the 4-module count, in this process
    python bench/bench_enumerate.py --workers      # 1 and 2 workers at 4 modules (counts; lines without metrics)

Every row prints wall and CPU seconds and the load average beside them (2 cores, shared).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from designer.core import builtin_catalog  # noqa: E402
from designer.explore._enumerate import enumerate_robots  # noqa: E402
from designer.explore._enumerate_run import EnumerationJob, run_enumeration  # noqa: E402

CAT = builtin_catalog()


def load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def timed(fn):
    l0 = load()
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0, l0


def count(types, n, **kw):
    c: dict[int, int] = {}
    for r in enumerate_robots(CAT, types, n, **kw):
        c[len(r.types)] = c.get(len(r.types), 0) + 1
    return c


def row(**kw):
    print(json.dumps(kw), flush=True)
    return kw


def bench_per_robot():
    for types, n, twists in ((["robmat"], 3, "all"), (["robmat", "tool"], 3, "all"), (["robmat"], 4, "0"),
                             (["robmat", "tool"], 4, "0")):
        for general in (False, True):
            if general and n == 4:
                continue  # about 100 us a robot: beyond a minute
            c, wall, cpu, l0 = timed(lambda: count(types, n, twists=twists, general=general))
            total = sum(c.values())
            row(types="+".join(types), max_modules=n, twists=twists, path="general" if general else "fast",
                robots=total, seconds=round(wall, 2), us_per_robot=round(1e6 * wall / total, 2),
                cpu_us_per_robot=round(1e6 * cpu / total, 2), load_before=l0, load_after=load())


def bench_four():
    c, wall, cpu, l0 = timed(lambda: count(["robmat"], 4))
    total = sum(c.values())
    row(types="robmat", max_modules=4, twists="all", path="fast", counts=c, robots=total, seconds=round(wall, 1),
        us_per_robot=round(1e6 * wall / total, 2), cpu_us_per_robot=round(1e6 * cpu / total, 2), load_before=l0,
        load_after=load())


def _worker_cpu(cluster) -> float:
    return sum(cluster.client.run(time.process_time).values())


def bench_workers():
    """In this process, then on 1 and 2 local workers. The cluster is started first (its start-up is
    printed apart) and each worker has listed a few robots (imports done) before the clock runs; CPU
    seconds are this process's plus the workers'."""
    from designer.explore._search import _Cluster

    jobs = [("counts, robmat all twists", EnumerationJob(("robmat",), 4, twists="all"), True),
            ("lines without metrics, robmat twist 0", EnumerationJob(("robmat",), 4, twists="0", metrics=False), False)]
    for workers in (None, 1, 2):
        cluster = None
        if workers:
            t0 = time.perf_counter()
            cluster = _Cluster(workers, None)
            start = time.perf_counter() - t0
            run_enumeration(CAT, EnumerationJob(("robmat",), 2, metrics=False), count_only=True, cluster=cluster,
                            progress=False)
            row(cluster_start_seconds=round(start, 1), workers=workers, load=load())
        try:
            for what, job, count_only in jobs:
                with tempfile.TemporaryDirectory() as d:
                    out = None if count_only else Path(d) / "out.jsonl"
                    w0 = _worker_cpu(cluster) if cluster else 0.0
                    res, wall, cpu, l0 = timed(lambda: run_enumeration(CAT, job, out, count_only=count_only,
                                                                       cluster=cluster, progress=False))
                    wcpu = (_worker_cpu(cluster) - w0) if cluster else 0.0
                    total = sum(res.counts.values())
                    row(job=what, max_modules=4, workers=workers or "none (this process)", robots=total,
                        parts=res.parts, seconds=round(wall, 1), us_per_robot=round(1e6 * wall / total, 2),
                        cpu_seconds_here=round(cpu, 1), cpu_seconds_workers=round(wcpu, 1), load_before=l0,
                        load_after=load())
        finally:
            if cluster is not None:
                cluster.close()


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-robot", action="store_true")
    ap.add_argument("--four", action="store_true")
    ap.add_argument("--workers", action="store_true")
    a = ap.parse_args()
    every = not (a.per_robot or a.four or a.workers)
    if a.per_robot or every:
        bench_per_robot()
    if a.four or every:
        bench_four()
    if a.workers or every:
        bench_workers()
