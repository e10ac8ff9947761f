"""The task search: candidates from the enumeration, evaluated on Dask.

- Candidates: every robot ``designer.core.enumerate_robots`` lists for the
  task's types, counts, root types and twists (rooted at the task's base
  pose, with the task's floor and obstacles as the design's environment),
  fewest modules first, then by hash.
- Evaluation (``_evaluate.evaluate``) runs on ``dask.distributed``: a local
  cluster of ``workers`` processes (default one per core, one thread each),
  started and stopped here, or the cluster at ``scheduler``. Candidates go
  out in small batches with a bounded number in flight; each record is
  written to the output as it arrives (one JSON line, flushed), so an
  interruption keeps everything finished so far.
- Resume: records already in the output (same task) are not evaluated again.
- Results do not depend on the workers: a record is a pure function of the
  candidate and the task, and the ranking is a total order on records.
- With an objective that starts with 'modules', sizes are evaluated in turn
  and the search stops after the first size at which K candidates reach
  every target (none larger can rank above them) unless ``exhaustive``.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..formats import design_document, dumps, load, parse_design_document
from ..model import DesignerError
from ..model._files import OutputFolder, open_append, open_regular
from ._enumerate import enumerate_robots
from ._evaluate import evaluate_batch, rank_key, task_key
from ._task import TaskDocument, task_catalog


@dataclass
class SearchResult:
    candidates: int
    evaluated: int
    resumed: int
    records: list[dict]
    top: list[dict]
    interrupted: bool = False
    stopped_after: int | None = None
    seconds: float = 0.0
    rate: float = 0.0  # candidates evaluated per second of evaluation (cluster start-up and enumeration excluded)
    eval_seconds: float = 0.0
    top_files: list[dict] = field(default_factory=list)


@dataclass(frozen=True)
class SearchProgress:
    """Where a running search is (handed to ``search(on_progress=...)``)."""

    phase: str  # "enumerating", "starting workers", "evaluating", "done"
    candidates: int = 0  # in the task
    todo: int = 0  # not in the output yet when the search started
    evaluated: int = 0  # by this run so far
    reaching: int = 0  # records so far that reach every target
    size: int | None = None  # modules of the candidates being evaluated
    rate: float = 0.0  # candidates per second of evaluation so far
    record: dict | None = None  # the record just written, if any


class SearchStopped(Exception):
    """Raised inside the search when ``should_stop()`` says so."""


def candidates(task: TaskDocument, catalog, *, max_candidates: int | None = None,
               should_stop: Callable[[], bool] | None = None) -> list[dict]:
    """The task's candidates, fewest modules first, then by hash. More than
    ``max_candidates`` is refused (DesignerError) before they are all listed."""
    limits = task.limits
    env = task.environment()
    out = []
    for n, r in enumerate(enumerate_robots(catalog, list(task.modules), task.size, twists=task.twists, rooted=True,
                                           root_types=task.root_types,
                                           max_counts={t: hi for t, (_, hi) in limits.items()})):
        if should_stop is not None and n % 256 == 255 and should_stop():
            raise SearchStopped
        counts = {t: r.types.count(t) for t in limits}
        if any(counts[t] < lo for t, (lo, _) in limits.items()):
            continue
        d = r.design(catalog, task.base)
        if env is not None:
            d = d.with_environment(env)
        out.append({"hash": r.hash, "modules": r.n_modules, "design": design_document(d)})
        if max_candidates is not None and len(out) > max_candidates:
            raise DesignerError(f"the task has more than {max_candidates} candidates; narrow it (fewer modules, "
                                "twists 0, fewer types) or run it with designer search")
    out.sort(key=lambda c: (c["modules"], c["hash"]))
    return out


def read_results(path: Path, key: str) -> dict[str, dict]:
    """Records already in ``path`` for the task ``key``. A last line cut short
    (by a kill during a write) is removed from the file and evaluated again."""
    done: dict[str, dict] = {}
    if not os.path.lexists(path):
        return done
    with open_regular(path, str(path), DesignerError) as f:  # a FIFO or device: refused, never opened to block
        data = f.read()
    good_end = 0
    pos = 0
    lines = data.split(b"\n")
    for n, raw in enumerate(lines, 1):
        end = pos + len(raw) + (1 if n < len(lines) else 0)
        line = raw.strip()
        if line:
            try:
                rec = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError):
                if any(x.strip() for x in lines[n:]):
                    raise DesignerError(f"{path}: line {n} is not JSON; use another output file") from None
                break  # a cut last line
            if not isinstance(rec, dict) or "hash" not in rec or "score" not in rec:
                raise DesignerError(f"{path}: line {n} is not a search result; use another output file")
            if rec.get("task") != key:
                raise DesignerError(f"{path}: holds results of another task (line {n}); use another output file "
                                    "or remove it")
            done[rec["hash"]] = rec
        good_end = end
        pos = end
    if good_end < len(data):
        with open(path, "r+b") as f:
            f.truncate(good_end)
    return done


class _Cluster:
    """A Dask client on a local cluster (started and stopped here) or a running scheduler."""

    def __init__(self, workers: int | None, scheduler: str | None):
        from dask.distributed import Client, LocalCluster
        from distributed.security import Security

        self.cluster = None
        if scheduler:
            try:
                self.client = Client(scheduler, timeout="5s")
            except (OSError, TimeoutError) as e:
                raise DesignerError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({e})") from None
        else:
            n = workers or os.cpu_count() or 1
            env = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}
            main = threading.current_thread() is threading.main_thread()
            old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None  # workers leave Ctrl-C to us
            try:
                # Loopback only, and mutual TLS with a certificate made for this cluster: a Dask
                # scheduler runs whatever a client sends it, so no other local user may connect.
                # The HTTP servers (dashboard, worker pages: plain HTTP, no authentication) serve
                # nothing; dashboard_address=None alone does not turn them off (dask/distributed#8136),
                # so they also get a random loopback port instead of 8787.
                import dask

                security = Security.temporary()
                with dask.config.set({"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}):
                    self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                                protocol="tls://", security=security, dashboard_address="127.0.0.1:0",
                                                scheduler_kwargs={"dashboard": False}, silence_logs=logging.ERROR,
                                                env=env)
                self.client = Client(self.cluster, security=security)
            finally:
                if main:
                    signal.signal(signal.SIGINT, old)
        self.n_workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self._data = None

    def scattered(self, data):
        """``data`` on every worker, once per search (its future is kept here: scattering the same value
        again would reuse its key while the old future's release is on its way)."""
        if self._data is None:
            [self._data] = self.client.scatter([data], broadcast=True, hash=False)
        return self._data

    def close(self):
        try:
            self.client.close(timeout=10)
        except Exception:
            pass
        if self.cluster is not None:
            try:
                self.cluster.close(timeout=10)
            except Exception:
                pass


def _evaluate_all(cluster: _Cluster, pending: list[dict], task_data: dict, write, bar,
                  should_stop: Callable[[], bool] | None = None) -> None:
    from dask.distributed import as_completed

    client = cluster.client
    task_future = cluster.scattered(task_data)
    per = max(1, min(8, len(pending) // (cluster.n_workers * 8) or 1))
    batches = [pending[i:i + per] for i in range(0, len(pending), per)]
    in_flight = cluster.n_workers * 3
    it = iter(batches)
    futures = [client.submit(evaluate_batch, b, task_future, pure=False) for b in _take(it, in_flight)]
    queue = as_completed(futures)
    try:
        for fut in queue:
            for rec in fut.result():
                write(rec)
                if bar is not None:
                    bar.update(1)
            if should_stop is not None and should_stop():
                raise SearchStopped
            nxt = next(it, None)
            if nxt is not None:
                futures.append(client.submit(evaluate_batch, nxt, task_future, pure=False))
                queue.add(futures[-1])
    except BaseException:
        for f in futures:
            f.cancel()
        raise


def _take(it, n):
    out = []
    for _ in range(n):
        x = next(it, None)
        if x is None:
            break
        out.append(x)
    return out


def search(task: TaskDocument, catalog, output: str | Path, *, top: int = 3, workers: int | None = None,
           scheduler: str | None = None, progress: bool | None = None, top_dir: str | Path | None = None,
           source: str = "task", on_progress: Callable[[SearchProgress], None] | None = None,
           should_stop: Callable[[], bool] | None = None, max_candidates: int | None = None) -> SearchResult:
    """Run the search (see the module doc); writes ``output`` (JSON lines) and
    the best ``top`` designs into ``top_dir``. Ctrl-C (or ``should_stop()``
    becoming true, checked after each batch) stops cleanly: the result says
    ``interrupted`` and everything evaluated is in ``output``.
    ``on_progress`` is called (in this thread) at each phase and record;
    ``max_candidates`` refuses a task with more candidates (DesignerError)."""
    catalog = task_catalog(task, source, catalog)
    task_data = task.model_dump(mode="json")
    key = task_key(task_data)
    output = Path(output)
    t0 = time.perf_counter()
    tell = on_progress or (lambda _p: None)
    tell(SearchProgress("enumerating"))
    try:
        cands = candidates(task, catalog, max_candidates=max_candidates, should_stop=should_stop)
    except SearchStopped:
        res = SearchResult(0, 0, 0, [], [], interrupted=True, seconds=time.perf_counter() - t0)
        tell(SearchProgress("done"))
        return res
    if not cands:
        raise DesignerError(f"{source}: no robot can be built from {', '.join(task.modules)} within the task's limits")
    done = read_results(output, key)
    resumed = sum(1 for c in cands if c["hash"] in done)
    by_size: dict[int, list[dict]] = {}
    for c in cands:
        by_size.setdefault(c["modules"], []).append(c)
    result = SearchResult(len(cands), 0, resumed, [], [])
    state = {"todo": 0, "size": None, "t_eval": None, "eval_before": 0.0}
    wanted = {c["hash"] for c in cands}
    reaching = [sum(1 for h, r in done.items() if r["score"]["feasible"] and h in wanted)]

    def snapshot(phase: str, rec: dict | None = None) -> SearchProgress:
        secs = state["eval_before"] + (time.perf_counter() - state["t_eval"] if state["t_eval"] else 0.0)
        return SearchProgress(phase, len(cands), state["todo"], result.evaluated, reaching[0], state["size"],
                              result.evaluated / secs if secs > 0 else 0.0, rec)

    cluster = None
    bar = None
    interrupted = False
    with open_append(output, str(output), DesignerError) as f:
        if output.stat().st_size and not _ends_with_newline(output):
            f.write("\n")

        def write(rec):
            f.write(json.dumps(rec, separators=(",", ":")) + "\n")
            f.flush()
            done[rec["hash"]] = rec
            result.evaluated += 1
            reaching[0] += bool(rec["score"]["feasible"])
            tell(snapshot("evaluating", rec))

        try:
            show = progress if progress is not None else sys.stderr.isatty()
            todo = [c for c in cands if c["hash"] not in done]
            state["todo"] = len(todo)
            if show and todo:
                from tqdm import tqdm

                bar = tqdm(total=len(todo), unit="cand", file=sys.stderr, desc="candidates")
            for size in sorted(by_size):
                if not task.exhaustive and task.objective[0] == "modules":
                    feasible = sum(1 for r in done.values() if r["score"]["feasible"] and r["modules"] < size)
                    if feasible >= top:
                        result.stopped_after = size - 1
                        break
                pending = [c for c in by_size[size] if c["hash"] not in done]
                if not pending:
                    continue
                if should_stop is not None and should_stop():
                    raise SearchStopped
                state["size"] = size
                if cluster is None:
                    tell(snapshot("starting workers"))
                    cluster = _Cluster(workers, scheduler)
                t_eval = state["t_eval"] = time.perf_counter()
                tell(snapshot("evaluating"))
                try:
                    _evaluate_all(cluster, pending, task_data, write, bar, should_stop)
                finally:
                    result.eval_seconds += time.perf_counter() - t_eval
                    state["eval_before"], state["t_eval"] = result.eval_seconds, None
        except (KeyboardInterrupt, SearchStopped):
            interrupted = True
        finally:
            if bar is not None:
                bar.close()
            if cluster is not None:
                cluster.close()
    result.interrupted = interrupted
    result.seconds = time.perf_counter() - t0
    result.rate = result.evaluated / result.eval_seconds if result.eval_seconds > 0 else 0.0
    result.records = sorted((r for h, r in done.items() if h in wanted), key=lambda r: rank_key(r, task.objective))
    result.top = result.records[:top]
    folder = Path(top_dir) if top_dir else output.with_name(output.stem + "_top")
    result.top_files = write_top(result.top, folder, catalog, task)
    tell(snapshot("done"))
    return result


def _ends_with_newline(path: Path) -> bool:
    with open(path, "rb") as f:
        f.seek(-1, os.SEEK_END)
        return f.read(1) == b"\n"


def write_top(records: list[dict], folder: Path, catalog, task: TaskDocument) -> list[dict]:
    """The best records as design files (joint values at the first target's
    solution) and, per target, a joint-values file for ``designer fk --q``."""
    target = OutputFolder(folder, DesignerError)  # new files only: no link followed, none written through
    names = [f"rank{rank}_{rec['hash']}" for rank, rec in enumerate(records, 1)]
    target.check([f"{n}.json" for n in names]
                 + [f"{n}_q_{t['target']}.json" for n, rec in zip(names, records) for t in rec["targets"]])
    if not records:
        target.root.mkdir(parents=True, exist_ok=True)
    out = []
    for rank, rec in enumerate(records, 1):
        d = parse_design_document(rec["design"], f"candidate {rec['hash']}", catalog)
        first = next((t for t in rec["targets"] if t["reached"]), None)
        if first is not None:
            d = d.set_joint_values(first["q"])
        name = f"rank{rank}_{rec['hash']}"
        path = target.write_text(f"{name}.json", dumps(design_document(
            d, title=f"rank {rank} for {task.title or 'the task'}", notes=json.dumps(rec["score"]))))
        qfiles = {}
        for t in rec["targets"]:
            if t["q"] is not None:
                qp = target.write_text(f"{name}_q_{t['target']}.json", json.dumps(t["q"], indent=2) + "\n")
                qfiles[t["target"]] = str(qp)
        load(path, catalog=catalog)  # it reads back with every editor check
        out.append({"rank": rank, "hash": rec["hash"], "modules": rec["modules"], "score": rec["score"],
                    "design_file": str(path), "q_files": qfiles,
                    "links": {t["target"]: t["link"] for t in rec["targets"] if t["reached"]},
                    "reached": [t["target"] for t in rec["targets"] if t["reached"]]})
    return out
