"""The task search: candidates from the enumeration, evaluated on Dask.

- Candidates: every robot ``designer.core.enumerate_robots`` lists for the
  task's types, counts, root types and twists (rooted at the task's base
  pose, with the task's floor and obstacles as the design's environment),
  fewest modules first, then by hash.
- Evaluation (``_evaluate.evaluate``): in this process, and for a long task on
  a local ``dask.distributed`` cluster too, started in the background (see
  ``search``); with ``workers`` or ``scheduler`` on Dask only. Batches are
  sized from the measured cost per candidate, a bounded number in flight;
  each record is written to the output as it arrives (one JSON line,
  flushed), so an interruption keeps everything finished so far.
- Resume: records already in the output (keyed by the task's fields that
  decide a record, ``_evaluate.RECORD_FIELDS``) are not evaluated again; the
  output is locked while a search writes it; rank files of an earlier run are
  removed from the top folder.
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
import re
import signal
import stat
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
from ._evaluate import evaluate_batch, rank_key, task_key, unpack_batch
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
    workers_used: int = 0  # Dask worker processes that evaluated candidates (0: all in this process)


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
    """The task's candidates, fewest modules first, then by hash: ``{"hash", "modules", "design"}`` (the
    design document), ``"_design"``, the same design as a ``Design``, and ``"types"``, ``"conns"``, the
    enumeration's labelled tree it is built from (what workers get). More than ``max_candidates`` is refused (DesignerError) before they are all listed."""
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
        out.append({"hash": r.hash, "modules": r.n_modules, "design": design_document(d), "_design": d,
                    "types": r.types, "conns": r.conns})
        if max_candidates is not None and len(out) > max_candidates:
            raise DesignerError(f"the task has more than {max_candidates} candidates; narrow it (fewer modules, "
                                "twists 0, fewer types) or run it with designer search")
    out.sort(key=lambda c: (c["modules"], c["hash"]))
    return out


RECORD_START = b'{"hash":"'
"""How every record line begins (``json.dumps(rec, separators=(",", ":"))`` with ``hash`` first)."""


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
                if not done and not line.startswith(RECORD_START):
                    # No record before it and not the start of one: not a file this search wrote.
                    raise DesignerError(f"{path}: line {n} is neither a search result nor one cut short by a kill; "
                                        "use another output file or remove it") from None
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


def cpu_count() -> int:
    """Cores this process may use: its affinity, fewer under a container's CPU quota
    (designer.usable_cpus: cgroup v2 cpu.max or v1 cfs quota), not the host's count."""
    from .. import usable_cpus

    return usable_cpus()


def spare_cores() -> float:
    """Cores beyond the one this search runs on that other work leaves free (cores minus the 1-minute load
    average; this process counts in the load). Worker processes on a busy machine only compete for the
    same cores (measured: 2 workers at load 10 on 2 cores ran at 0.4 times this process alone)."""
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = 0.0
    return cpu_count() - max(load, 1.0)


# Dask's background work in every process of the local cluster, cut to what the search needs (measured on
# reach_three with 2 workers: the scheduler and this process each spent about 0.3 s of CPU while the workers
# evaluated 1657 candidates in 2 tasks, some 20 % of the work itself). The workers' statistical profiler
# samples the running thread every 10 ms (taking the GIL from the evaluation); the event-loop health tick
# runs every 20 ms in each process; the system monitor every 0.5 s, reading disk counters too.
_QUIET = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "500ms",
          "distributed.admin.tick.cycle": "5s", "distributed.admin.system-monitor.interval": "2s",
          "distributed.admin.system-monitor.disk": False, "distributed.scheduler.work-stealing": False}


class _Cluster:
    """A Dask client on a local cluster (started and stopped here) or a running scheduler.

    SIGINT is never ignored here (that lost a Ctrl-C during the start): the cluster starts in a thread of
    its own (``_ClusterStarter``) while the search's thread stays free to take Ctrl-C, and each worker
    process ignores SIGINT from its start (``_worker``, a Dask preload), so a terminal's Ctrl-C, which
    reaches the whole process group, is acted on by this process alone."""

    def __init__(self, workers: int | None, scheduler: str | None):
        self.cluster = None
        self.client = None
        if scheduler:
            from dask.distributed import Client

            try:
                self.client = Client(scheduler, timeout="5s")
            except (OSError, TimeoutError) as e:
                raise DesignerError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({e})") from None
        else:
            self._start_local(workers or cpu_count())
        self.n_workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self._data = None

    def _start_local(self, n: int) -> None:
        from dask.distributed import Client, LocalCluster
        from distributed.security import Security

        env = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}
        try:
            # Loopback only, and mutual TLS with a certificate made for this cluster: a Dask
            # scheduler runs whatever a client sends it, so no other local user may connect.
            # The HTTP servers (dashboard, worker pages: plain HTTP, no authentication) cannot be
            # left out (dask/distributed#8136): they start with no routes on a random loopback
            # port and are closed as soon as the cluster is up (_close_http).
            import dask

            security = Security.temporary()
            with dask.config.set({"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": [],
                                  "distributed.admin.system-monitor.gil.enabled": False, **_QUIET}):
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                            protocol="tls://", security=security, dashboard_address="127.0.0.1:0",
                                            scheduler_kwargs={"dashboard": False}, silence_logs=logging.CRITICAL,
                                            env=env, preload=["designer.explore._worker"])
            self.client = Client(self.cluster, security=security)
            self._close_http()
        except BaseException:
            self.close(fast=True)
            raise

    def _close_http(self) -> None:
        """Stop the plain-HTTP servers of the scheduler and the workers (they listen even with no routes)."""
        def stop(dask_worker=None, dask_scheduler=None):
            server = getattr(dask_worker or dask_scheduler, "http_server", None)
            if server is not None:
                server.stop()
            return True

        self.client.run(stop)
        self.client.run_on_scheduler(stop)

    def scattered(self, data):
        """``data`` on every worker, once per search (its future is kept here: scattering the same value
        again would reuse its key while the old future's release is on its way)."""
        if self._data is None:
            [self._data] = self.client.scatter([data], broadcast=True, hash=False)
        return self._data

    def close(self, fast: bool = False):
        """Stop the client and the local cluster. ``fast`` (after Ctrl-C or Stop): do not wait for the
        workers to finish what they run; they are stopped in the background (a worker process also ends
        when this process does)."""
        def shut():
            for obj in (self.client, self.cluster):
                if obj is None:
                    continue
                try:
                    obj.close(timeout=10)
                except BaseException:  # noqa: BLE001 - closing must not raise over what stopped us
                    pass

        if not fast:
            shut()
            return
        pids = self._worker_pids()
        t = threading.Thread(target=shut, name="designer-search-cluster-close", daemon=True)
        t.start()
        t.join(0.3)
        if t.is_alive():  # the workers are busy: the cluster is closing (no restart), so end them now
            for pid in pids:
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
            t.join(5)

    def _worker_pids(self) -> list[int]:
        """Process ids of the local cluster's live workers (our children)."""
        out = []
        for nanny in list(getattr(self.cluster, "workers", {}).values()) if self.cluster is not None else []:
            try:
                pid = nanny.pid
            except Exception:  # noqa: BLE001 - a worker already gone
                pid = None
            if pid:
                out.append(int(pid))
        return out


class _ClusterStarter:
    """A cluster started in a background thread (the search's thread stays free: see _Cluster) and warmed up:
    each worker evaluates one candidate (imports, compiled kernels), so it is ready when ``ready()``."""

    def __init__(self, workers: int | None, scheduler: str | None, payload: dict, warm: dict | None):
        self.cluster: _Cluster | None = None
        self.error: BaseException | None = None
        self._done = threading.Event()
        self._abandon = threading.Event()
        self._thread = threading.Thread(target=self._start, args=(workers, scheduler, payload, warm),
                                        name="designer-search-cluster", daemon=True)
        self._thread.start()

    def _start(self, workers, scheduler, payload, warm):
        cluster = None
        try:
            cluster = _Cluster(workers, scheduler)
            if warm is not None and not self._abandon.is_set():
                from ._evaluate import evaluate_batch

                data = cluster.scattered(payload)
                futs = [cluster.client.submit(evaluate_batch, [_wire(warm)], data, pure=False, workers=[w],
                                              allow_other_workers=False)
                        for w in cluster.client.scheduler_info()["workers"]]
                for f in futs:
                    f.result()
        except BaseException as e:  # noqa: BLE001 - handed to the search thread
            self.error = e
        finally:
            if self._abandon.is_set() and cluster is not None:
                cluster.close(fast=True)
                cluster = None
            self.cluster = cluster
            self._done.set()

    def ready(self) -> bool:
        return self._done.is_set()

    def wait(self, should_stop: Callable[[], bool] | None) -> _Cluster:
        """The started cluster; waits in short steps (Ctrl-C and ``should_stop`` are seen at once)."""
        while not self._done.wait(0.1):
            if should_stop is not None and should_stop():
                raise SearchStopped
        if self.error is not None:
            raise self.error
        return self.cluster

    def abandon(self) -> None:
        """The search ends: a cluster still starting is closed when it is up."""
        self._abandon.set()
        if self._done.is_set() and self.cluster is not None:
            self.cluster.close(fast=True)
            self.cluster = None


def _wire(candidate: dict) -> dict:
    """What a worker gets of a candidate: the labelled tree it builds the design from (see evaluate)."""
    return {k: candidate[k] for k in ("hash", "modules", "types", "conns")}


# A task whose candidates would take longer than this in this process gets a local cluster too (started in
# the background while this process evaluates; the workers take over once they are up), if a core is spare
# (spare_cores). Below it, starting worker processes (about 2 s of two cores) costs more than it saves.
LOCAL_LIMIT_S = 6.0
BATCH_S = 0.25  # aim of one batch's evaluation time on a worker
MIN_BATCH_S = 0.05  # the smallest batch, in work: the tail's batches shrink to it, not to one candidate
TAIL_SPLIT = 3  # a batch is at most 1/TAIL_SPLIT of what is left per worker (the last ones end together)
SPARE_EVERY_S = 0.5  # how often a search in this process asks whether a core is spare
PILOT = 4  # candidates evaluated here before the cost per candidate is trusted


class _Evaluator:
    """Evaluates candidates here, on a local cluster, or both (see ``search``'s doc), measuring the cost
    per candidate as it goes; sizes the batches sent to workers from it."""

    def __init__(self, payload: dict, workers: int | None, scheduler: str | None, todo: int,
                 should_stop: Callable[[], bool] | None, on_phase: Callable[[str], None]):
        self.payload = payload  # {"task": task_data, "catalog": the search's catalog}: what workers get once
        self.workers, self.scheduler = workers, scheduler
        self.dask_only = bool(workers or scheduler)
        self.left = todo  # candidates not evaluated yet, all sizes
        self.should_stop = should_stop
        self.on_phase = on_phase
        self.starter: _ClusterStarter | None = None
        self.cluster: _Cluster | None = None
        self.cost = 0.0  # seconds per candidate (here, then on the workers)
        self.local_only = False  # the background start failed
        self.cluster_workers = 0  # worker processes that evaluated (0: none, all here)
        self._n = 0
        self._t = 0.0
        self._spare_next = 0.0  # when spare_cores may be asked again

    def _measure(self, n: int, seconds: float) -> None:
        self._n += n
        self._t += seconds
        self.cost = self._t / self._n

    def _core_spare(self) -> bool:
        """spare_cores() >= 1, asked at most every SPARE_EVERY_S: it reads the cgroup's files (measured: asked
        after every candidate, it cost 1.4 of the 10 s of a profiled reach_three search on a busy machine)."""
        now = time.monotonic()
        if now < self._spare_next:
            return False
        self._spare_next = now + SPARE_EVERY_S
        return spare_cores() >= 1.0

    def _start(self, warm: dict | None) -> None:
        if self.starter is None:
            self.on_phase("starting workers")
            self.starter = _ClusterStarter(self.workers, self.scheduler, self.payload, warm)

    def run(self, pending: list[dict], write) -> None:
        from ._evaluate import Stopped, evaluate

        i = 0
        if self.dask_only and self.cluster is None:
            self._start(None)
            self.cluster = self.starter.wait(self.should_stop)
        if self.cluster is not None:
            self.cluster_workers = self.cluster.n_workers
        while i < len(pending) and self.cluster is None:
            if self.starter is not None and not self.local_only and self.starter.ready():
                try:
                    self.cluster = self.starter.wait(self.should_stop)
                except Exception as e:  # noqa: BLE001 - the workers were a speed-up: go on here
                    logging.getLogger(__name__).warning("the local workers did not start (%s); the search goes "
                                                        "on in this process", e)
                    self.local_only = True
                if self.cluster is not None:
                    break
            t0 = time.thread_time()  # the work, not the wait for a busy machine's cores
            try:
                rec = evaluate(pending[i], self.payload["task"], should_stop=self.should_stop,
                               catalog=self.payload["catalog"])
            except Stopped:
                raise SearchStopped from None
            self._measure(1, time.thread_time() - t0)
            write(rec)
            i += 1
            self.left -= 1
            if (self.starter is None and self._n >= PILOT and not self.local_only
                    and self.cost * self.left > LOCAL_LIMIT_S and self._core_spare()):
                self._start(pending[i] if i < len(pending) else pending[0])
            if self.should_stop is not None and self.should_stop():
                raise SearchStopped
        if i < len(pending):
            self.cluster_workers = self.cluster.n_workers
            self._dask(pending[i:], write)

    def _dask(self, pending: list[dict], write) -> None:
        import queue

        from ._evaluate import with_design

        cluster = self.cluster
        client = cluster.client
        data = cluster.scattered(self.payload)
        by_hash = {c["hash"]: c for c in pending}
        done: queue.SimpleQueue = queue.SimpleQueue()
        futures = []
        pos = 0
        flying = 0

        def submit():
            nonlocal pos, flying
            left = len(pending) - pos
            if self.cost > 0:
                per = int(BATCH_S / self.cost)
            else:  # nothing measured yet: small batches until something is
                per = 2
            tail = -(-left // (cluster.n_workers * TAIL_SPLIT))
            if self.cost > 0:  # but not below MIN_BATCH_S of work: each batch costs the driver and a worker too
                tail = max(tail, int(MIN_BATCH_S / self.cost))
            per = max(1, min(per, 1000, tail))
            batch = [_wire(c) for c in pending[pos:pos + per]]
            pos += len(batch)
            f = client.submit(evaluate_batch, batch, data, pure=False)
            f.add_done_callback(lambda fut, n=len(batch): done.put((fut, n)))
            futures.append(f)
            flying += 1

        try:
            while pos < len(pending) and flying < cluster.n_workers * 2:
                submit()
            while flying:
                try:
                    fut, n = done.get(timeout=0.1)
                except queue.Empty:
                    if self.should_stop is not None and self.should_stop():
                        raise SearchStopped from None
                    continue
                flying -= 1
                recs, seconds = unpack_batch(fut.result())
                self._measure(n, seconds)  # the worker's CPU time: what the next batches are sized from
                for rec in recs:
                    write(with_design(rec, by_hash[rec["hash"]]))
                    self.left -= 1
                if self.should_stop is not None and self.should_stop():
                    raise SearchStopped
                if pos < len(pending):
                    submit()
        except BaseException:
            for f in futures:
                f.cancel()
            raise

    def close(self, fast: bool) -> None:
        if self.starter is not None:
            self.starter.abandon()
        if self.cluster is not None:
            self.cluster.close(fast=fast)
            self.cluster = None


class _OutputLock:
    """The output file, open for appending and locked (flock) for this search: a second search on the same
    file is refused, naming the first (its process id and command, kept beside the file in OUTPUT.lock
    while it runs). The lock goes with the process, so a killed search leaves no lock behind."""

    def __init__(self, output: Path):
        import fcntl

        self.output = output
        self.info = output.with_name(output.name + ".lock")
        self.file = open_append(output, str(output), DesignerError)
        try:
            fcntl.flock(self.file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.file.close()
            raise DesignerError(f"{output}: another search is writing to it ({self._holder()}); wait for it to "
                                "end, or give another output file") from None
        except BaseException:
            self.file.close()
            raise
        try:
            fd = os.open(self.info, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_NONBLOCK
                         | getattr(os, "O_CLOEXEC", 0), 0o644)
            with os.fdopen(fd, "w") as f:
                f.write(json.dumps({"pid": os.getpid(), "command": " ".join(sys.argv),
                                    "started": time.strftime("%Y-%m-%d %H:%M:%S")}) + "\n")
        except OSError:  # the lock holds without its note
            pass

    def _holder(self) -> str:
        try:
            with open_regular(self.info, str(self.info), DesignerError) as f:
                info = json.loads(f.read(4096).decode("utf-8", "replace"))
            return f"process {int(info['pid'])}, started {info['started']}: {str(info['command'])[:200]}"
        except (DesignerError, OSError, ValueError, KeyError, TypeError):
            return "its process id is not known"

    def close(self) -> None:
        try:
            st = os.lstat(self.info)
            if stat.S_ISREG(st.st_mode):
                os.unlink(self.info)
        except OSError:
            pass
        self.file.close()  # releases the lock


def search(task: TaskDocument, catalog, output: str | Path, *, top: int = 3, workers: int | None = None,
           scheduler: str | None = None, progress: bool | None = None, top_dir: str | Path | None = None,
           source: str = "task", on_progress: Callable[[SearchProgress], None] | None = None,
           should_stop: Callable[[], bool] | None = None, max_candidates: int | None = None) -> SearchResult:
    """Run the search (see the module doc); writes ``output`` (JSON lines) and
    the best ``top`` designs into ``top_dir``. Ctrl-C (or ``should_stop()``
    becoming true, checked between IK starts here and every 0.1 s while workers
    run) stops cleanly: the result says ``interrupted`` and everything
    evaluated is in ``output``.

    Where candidates are evaluated: with ``workers`` or ``scheduler`` given, on
    Dask (a local cluster of that many processes, or the running one). Without
    either, in this process, measuring the cost per candidate; when the rest
    would take more than ``LOCAL_LIMIT_S`` here and a core is spare
    (``spare_cores``), a local cluster of one worker per core starts in the
    background and takes over once its workers are up. Batches sent to workers are sized from the
    measured cost (about ``BATCH_S`` of work each).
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
    except (SearchStopped, KeyboardInterrupt):
        res = SearchResult(0, 0, 0, [], [], interrupted=True, seconds=time.perf_counter() - t0)
        tell(SearchProgress("done"))
        return res
    if not cands:
        raise DesignerError(f"{source}: no robot can be built from {', '.join(task.modules)} within the task's limits")
    try:
        lock = _OutputLock(output)
    except KeyboardInterrupt:
        return SearchResult(len(cands), 0, 0, [], [], interrupted=True, seconds=time.perf_counter() - t0)
    try:
        return _search_locked(task, catalog, output, lock.file, cands, key, task_data, t0, tell, top=top,
                              workers=workers, scheduler=scheduler, progress=progress, top_dir=top_dir,
                              should_stop=should_stop)
    finally:
        lock.close()


def _search_locked(task, catalog, output, f, cands, key, task_data, t0, tell, *, top, workers, scheduler, progress,
                   top_dir, should_stop) -> SearchResult:
    try:
        done = read_results(output, key)
    except KeyboardInterrupt:  # before anything was evaluated: nothing to rank or write
        return SearchResult(len(cands), 0, 0, [], [], interrupted=True, seconds=time.perf_counter() - t0)
    result = SearchResult(len(cands), 0, 0, [], [])
    state = {"todo": 0, "size": None, "t_eval": None, "eval_before": 0.0}
    wanted = {c["hash"] for c in cands}
    reaching = [0]
    by_size: dict[int, list[dict]] = {}

    def snapshot(phase: str, rec: dict | None = None) -> SearchProgress:
        secs = state["eval_before"] + (time.perf_counter() - state["t_eval"] if state["t_eval"] else 0.0)
        return SearchProgress(phase, len(cands), state["todo"], result.evaluated, reaching[0], state["size"],
                              result.evaluated / secs if secs > 0 else 0.0, rec)

    bar = None
    evaluator = None
    interrupted = False

    def write(rec):
        f.write(json.dumps(rec, separators=(",", ":")) + "\n")
        f.flush()
        done[rec["hash"]] = rec
        result.evaluated += 1
        reaching[0] += bool(rec["score"]["feasible"])
        if bar is not None:
            bar.update(1)
        tell(snapshot("evaluating", rec))

    # Everything from here to the ranking is inside one try: a Ctrl-C at any moment (even between two
    # statements of the set-up) ends in the same interrupted result, with the records so far kept.
    try:
        result.resumed = sum(1 for c in cands if c["hash"] in done)
        for c in cands:
            by_size.setdefault(c["modules"], []).append(c)
        reaching[0] = sum(1 for h, r in done.items() if r["score"]["feasible"] and h in wanted)
        if output.stat().st_size and not _ends_with_newline(output):
            f.write("\n")
        todo = [c for c in cands if c["hash"] not in done]
        state["todo"] = len(todo)
        evaluator = _Evaluator({"task": task_data, "catalog": catalog}, workers, scheduler, len(todo), should_stop,
                               lambda phase: tell(snapshot(phase)))
        show = progress if progress is not None else sys.stderr.isatty()
        if show and todo:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), unit="cand", file=sys.stderr, desc="candidates")
        for size in sorted(by_size):
            if not task.exhaustive and task.objective[0] == "modules":
                feasible = sum(1 for h, r in done.items() if r["score"]["feasible"] and r["modules"] < size
                               and h in wanted)
                if feasible >= top:
                    result.stopped_after = size - 1
                    break
            pending = [c for c in by_size[size] if c["hash"] not in done]
            if not pending:
                continue
            if should_stop is not None and should_stop():
                raise SearchStopped
            state["size"] = size
            t_eval = state["t_eval"] = time.perf_counter()
            tell(snapshot("evaluating"))
            try:
                evaluator.run(pending, write)
            finally:
                result.eval_seconds += time.perf_counter() - t_eval
                state["eval_before"], state["t_eval"] = result.eval_seconds, None
    except (KeyboardInterrupt, SearchStopped):
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
        if evaluator is not None:
            evaluator.close(fast=interrupted)
    result.interrupted = interrupted
    result.workers_used = evaluator.cluster_workers if evaluator is not None else 0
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


_TOP_FILE = re.compile(r"rank[0-9]+_[0-9a-f]{16}(_q_[A-Za-z_][A-Za-z0-9_.-]{0,63})?\.json")


def _remove_stale(folder: Path, keep: set[str]) -> None:
    """Remove the rank files of an earlier search from ``folder`` (regular files named like this search's
    own, rankK_<hash>[_q_<target>].json, that this one does not write; links and anything else are left),
    so that after a resume the folder holds what an uninterrupted search leaves."""
    try:
        names = os.listdir(folder)
    except OSError:
        return
    for name in names:
        if name in keep or not _TOP_FILE.fullmatch(name):
            continue
        try:
            if stat.S_ISREG(os.lstat(folder / name).st_mode):
                os.unlink(folder / name)
        except OSError:
            pass


def write_top(records: list[dict], folder: Path, catalog, task: TaskDocument) -> list[dict]:
    """The best records as design files (joint values at the first target's
    solution) and, per target, a joint-values file for ``designer fk --q``."""
    target = OutputFolder(folder, DesignerError)  # new files only: no link followed, none written through
    names = [f"rank{rank}_{rec['hash']}" for rank, rec in enumerate(records, 1)]
    files = ([f"{n}.json" for n in names]
             + [f"{n}_q_{t['target']}.json" for n, rec in zip(names, records) for t in rec["targets"]])
    target.check(files)
    target.root.mkdir(parents=True, exist_ok=True)
    _remove_stale(target.root, set(files))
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
