"""An enumeration run: split into subtrees, on Dask or in this process, written in hash order, resumable.

- ``_enumerate.plan`` cuts the augmentation tree at a depth that depends on
  the enumeration only: the robots above the cut are part 0, each tree at the
  cut roots part 1, 2, ... (its subtree, ``subtree_robots``). No robot is in
  two parts and every robot is in one, so the union is the serial output.
- Parts run in this process (no ``workers`` and no ``scheduler``), on a
  local ``dask.distributed`` cluster of ``workers`` processes (the search's
  ``_Cluster``: loopback, mutual TLS), or on the cluster at ``scheduler``.
  A part's lines come back sorted by hash.
- With an output file, each finished part is stored in ``OUT.parts/``
  (written to a temporary name, then renamed; a ``.done`` file with its
  counts follows), so an interrupted run resumes where it stopped: the same
  command skips the parts that are done, whatever the worker count. When
  every part is done they are merged, by hash, into ``OUT`` and the folder
  is removed. A second run on the same output is refused while one holds it.
- The output is ordered by canonical hash: the same bytes whatever the
  worker count or the interruptions.
"""

from __future__ import annotations

import hashlib
import heapq
import json
import math
import os
import random
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, TextIO

from ..model import DesignerError
from ._enumerate import make_run, plan, subtree_robots

__all__ = ["EnumerationJob", "EnumerationResult", "run_enumeration", "robot_line"]

MANIFEST = "manifest.json"
LOCK = "lock"


@dataclass(frozen=True)
class EnumerationJob:
    """What is enumerated (``enumerate_robots``'s arguments) and what each line holds."""

    types: tuple[str, ...]
    max_modules: int
    twists: str = "all"
    collision_free: bool = False
    rooted: bool = True
    root_types: tuple[str, ...] | None = None
    max_counts: tuple[tuple[str, int], ...] | None = None
    metrics: bool = True

    def run(self, catalog):
        return make_run(catalog, self.types, self.max_modules, twists=self.twists, collision_free=self.collision_free,
                        rooted=self.rooted, root_types=self.root_types,
                        max_counts=dict(self.max_counts) if self.max_counts else None)


@dataclass
class EnumerationResult:
    counts: dict[int, int]
    written: int = 0  # robots in the output (or in its parts when interrupted)
    parts: int = 0
    parts_done: int = 0
    parts_resumed: int = 0
    interrupted: bool = False
    merged: bool = False
    seconds: float = 0.0
    parts_dir: str | None = None
    computed: list[int] = field(default_factory=list)  # parts this run computed


def robot_line(r, catalog, with_metrics: bool = True) -> str:
    """One robot's JSON line (``hash`` first, so lines sort as hashes do)."""
    rec = {"hash": r.hash, "modules": r.n_modules, "design": robot_document(r, catalog)}
    if with_metrics:
        from ..graph import metrics

        rec["metrics"] = metrics(r.design(catalog))
    return json.dumps(rec)


_IDENTITY_ROWS = [[float(i == j) for j in range(4)] for i in range(4)]
_TYPE_INFO: dict = {}


def robot_document(r, catalog) -> dict:
    """``design_document(r.design(catalog))`` written straight from the
    labelled tree (no Design built: a fifth of the cost;
    ``tests/test_enumerate_run.py`` compares the two)."""
    info = _TYPE_INFO.get(id(catalog))
    if info is None or info[0] is not catalog:
        from ..model import builtin_catalog
        from ..model._catalog import BUILTIN_TYPES

        base = builtin_catalog()
        info = (catalog, {}, {})
        for t in catalog.names:
            mt = catalog[t]
            info[1][t] = mt.n_axes
            if t not in BUILTIN_TYPES or mt != base[t]:
                info[2][t] = mt.model_dump(mode="json")
        _TYPE_INFO.clear()
        _TYPE_INFO[id(catalog)] = info
    _, axes, custom = info
    ids = [f"m{i + 1}" for i in range(len(r.types))]
    doc = {"format": "modular-designer/design", "version": 1,
           "modules": [{"id": i, "type": t} for i, t in zip(ids, r.types)],
           "connections": [{"a": {"module": ids[a], "port": p}, "b": {"module": ids[b], "port": q}, "twist": k}
                           for a, p, b, q, k in r.conns],
           "roots": [{"module": ids[0], "T_world_root": [list(row) for row in _IDENTITY_ROWS]}],
           "joint_values": {i: [0.0] * axes[t] for i, t in zip(ids, r.types) if axes[t]}}
    own = [custom[t] for t in sorted(set(r.types)) if t in custom]
    if own:
        doc["catalog"] = own
    return doc


_RUNS: dict = {}


def _run_of(catalog, job: EnumerationJob):
    key = (id(catalog), job)
    run = _RUNS.get(key)
    if run is None:
        _RUNS.clear()
        run = _RUNS[key] = job.run(catalog)
    return run


def run_part(data, keys, count_only: bool) -> tuple[dict[int, int], bytes]:
    """The robots below the trees ``keys``: their counts and (unless
    ``count_only``) their lines sorted by hash, as one UTF-8 text (one value
    for Dask to send, not a list of a hundred thousand). ``data`` is (catalog, job)."""
    catalog, job = data
    run = _run_of(catalog, job)
    counts: dict[int, int] = {}
    lines: list[str] = []
    for key in keys:
        for r in subtree_robots(run, key):
            n = len(r.types)
            counts[n] = counts.get(n, 0) + 1
            if not count_only:
                lines.append(robot_line(r, catalog, job.metrics))
    return counts, _text(lines)


def _text(lines: list[str]) -> bytes:
    lines.sort()
    return "".join(x + "\n" for x in lines).encode()


def _catalog_digest(catalog, types) -> str:
    h = hashlib.sha256()
    for t in sorted(types):
        h.update(catalog[t].model_dump_json().encode())
    h.update(repr(sorted(sorted(m) for m in catalog.mates)).encode())
    return h.hexdigest()[:16]


class _Parts:
    """The parts folder of one output: a manifest naming the job, part files and their ``.done`` counts."""

    def __init__(self, folder: Path, identity: dict, n_parts: int, keep: bool):
        self.folder = folder
        self.keep = keep
        self.lock = None
        folder.mkdir(parents=True, exist_ok=True)
        self._lock()
        mf = folder / MANIFEST
        want = {"format": "modular-designer/enumeration-parts", "version": 1, "job": identity, "parts": n_parts}
        if mf.exists():
            try:
                have = json.loads(mf.read_text())
            except (OSError, ValueError):
                have = None
            if have != want:
                self.release()
                raise DesignerError(f"{folder}: holds the parts of another enumeration; remove it or use another "
                                    "output file")
        else:
            _write_atomic(mf, json.dumps(want, indent=2) + "\n")

    def _lock(self):
        import fcntl

        f = open(self.folder / LOCK, "a+")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            who = f.read().strip()
            f.close()
            raise DesignerError(f"{self.folder}: another enumeration is writing this output ({who or 'a running process'}); "
                                "wait for it or use another output file") from None
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()}\n")
        f.flush()
        self.lock = f

    def release(self):
        if self.lock is not None:
            self.lock.close()
            self.lock = None

    def path(self, i: int) -> Path:
        return self.folder / f"part-{i:05d}.jsonl"

    def done(self, i: int) -> dict[int, int] | None:
        try:
            return {int(k): v for k, v in json.loads((self.folder / f"part-{i:05d}.done").read_text()).items()}
        except (OSError, ValueError):
            return None

    def store(self, i: int, counts: dict[int, int], text: bytes):
        _write_atomic(self.path(i), text)
        _write_atomic(self.folder / f"part-{i:05d}.done", json.dumps({str(k): v for k, v in sorted(counts.items())}))

    def merge(self, out: TextIO, n_parts: int):
        files = [open(self.path(i)) for i in range(n_parts)]
        try:
            out.writelines(heapq.merge(*files))
        finally:
            for f in files:
                f.close()

    def remove(self, n_parts: int):
        for i in range(n_parts):
            for p in (self.path(i), self.folder / f"part-{i:05d}.done"):
                p.unlink(missing_ok=True)
        (self.folder / MANIFEST).unlink(missing_ok=True)
        self.release()
        (self.folder / LOCK).unlink(missing_ok=True)
        for p in self.folder.glob(".*.tmp"):
            p.unlink(missing_ok=True)
        try:
            self.folder.rmdir()
        except OSError:
            pass  # something else was put there: left alone


def _write_atomic(path: Path, text: str | bytes):
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb" if isinstance(text, bytes) else "w") as f:
        f.write(text)
    os.replace(tmp, path)


class _Bar:
    """Progress on the parts, with the robots so far and an estimate of the whole (the robots above the cut,
    plus the subtrees done so far scaled to all of them)."""

    def __init__(self, total: int, done: dict[int, int], show: bool):
        self.bar = None
        self.total = total
        self.done = dict(done)  # part -> robots
        if show:
            import shutil

            from tqdm import tqdm

            # A terminal that reports a size of 0 x 0 (a fresh pty) gets 80 x 24 instead of no bar at all.
            size = shutil.get_terminal_size()
            self.bar = tqdm(total=total, initial=len(done), unit="part", file=sys.stderr, desc="enumerating",
                            ncols=size.columns, nrows=size.lines)
            self._post()

    def estimate(self) -> int | None:
        subs = [v for i, v in self.done.items() if i]
        if 0 not in self.done or not subs or len(self.done) == self.total:
            return None
        return self.done[0] + round(sum(subs) * (self.total - 1) / len(subs))

    def _post(self):
        est = self.estimate()
        tail = f", about {est:,} in all" if est is not None else ""
        self.bar.set_postfix_str(f"{sum(self.done.values()):,} robots{tail}", refresh=True)

    def update(self, part: int, robots: int):
        self.done[part] = robots
        if self.bar is not None:
            self.bar.update(1)
            self._post()

    def close(self):
        if self.bar is not None:
            self.bar.close()


def run_enumeration(catalog, job: EnumerationJob, output: str | Path | None = None, *, count_only: bool = False,
                    workers: int | None = None, scheduler: str | None = None, progress: bool | None = None,
                    stream: TextIO | None = None, on_part: Callable[[int, int], None] | None = None,
                    cluster=None) -> EnumerationResult:
    """Run ``job`` (see the module doc): counts only, or every robot's line
    into ``output`` (or ``stream``, default standard output), ordered by
    hash. Ctrl-C stops it: the result says ``interrupted`` and how many
    robots the finished parts hold; with an output file the same call
    resumes. ``on_part(done, total)`` is called after each part; ``cluster``
    (the search's ``_Cluster``, left running) stands for workers/scheduler."""
    t0 = time.perf_counter()
    run = job.run(catalog)
    above, keys = plan(run)
    # Part 0: the robots above the cut; then one tree per part, or a few when the cut is wide.
    per = max(1, math.ceil(len(keys) / 256))
    groups = [keys[i:i + per] for i in range(0, len(keys), per)]
    n_parts = 1 + len(groups)
    res = EnumerationResult({n: 0 for n in range(1, job.max_modules + 1)}, parts=n_parts)
    show = progress if progress is not None else sys.stderr.isatty()
    parts = None
    tmp = None
    fresh = False
    if not count_only:
        if output is not None:
            output = Path(output)
            folder = output.with_name(output.name + ".parts")
            identity = {**asdict(job), "catalog": _catalog_digest(catalog, job.types)}
            identity = json.loads(json.dumps(identity))
            fresh = not folder.exists()
            parts = _Parts(folder, identity, n_parts, keep=True)
        else:
            tmp = tempfile.TemporaryDirectory(prefix="designer-enumerate-")
            parts = _Parts(Path(tmp.name), {}, n_parts, keep=False)
        res.parts_dir = str(parts.folder)
    todo, before = [], {}
    for i in range(n_parts):
        c = parts.done(i) if parts is not None else None
        if c is None:
            todo.append(i)
        else:
            before[i] = sum(c.values())
            for n, v in c.items():
                res.counts[n] = res.counts.get(n, 0) + v
    res.parts_done = res.parts_resumed = len(before)
    bar = _Bar(n_parts, before, show)

    def finished(i: int, counts: dict[int, int], text: bytes):
        if parts is not None:
            parts.store(i, counts, text)
        for n, v in counts.items():
            res.counts[n] = res.counts.get(n, 0) + v
        res.parts_done += 1
        res.computed.append(i)
        bar.update(i, sum(counts.values()))
        if on_part is not None:
            on_part(res.parts_done, n_parts)

    own = None
    try:
        try:
            rest = [i for i in todo if i]
            if cluster is None and rest and (workers is not None or scheduler is not None):
                from ._search import _Cluster

                own = cluster = _Cluster(workers, scheduler)  # first: a scheduler out of reach is refused at once
            if 0 in todo:
                counts: dict[int, int] = {}
                for r in above:
                    counts[len(r.types)] = counts.get(len(r.types), 0) + 1
                finished(0, counts, b"" if count_only else _text([robot_line(r, catalog, job.metrics) for r in above]))
            # In a shuffled (fixed) order: subtrees differ in size along the cut, and a random sample of them
            # makes the running estimate fair. The output is merged by hash, so the order changes nothing.
            random.Random(0).shuffle(rest)
            if cluster is None:
                for i in rest:
                    finished(i, *run_part((catalog, job), groups[i - 1], count_only))
            elif rest:
                _on_dask(cluster, catalog, job, groups, rest, count_only, finished)
        except KeyboardInterrupt:
            res.interrupted = True
        finally:
            bar.close()
            if own is not None:
                own.close()
        if res.interrupted and parts is not None:  # what is on disk, whenever the interruption came
            done = {i: c for i in range(n_parts) if (c := parts.done(i)) is not None}
            res.parts_done = len(done)
            res.counts = {n: sum(c.get(n, 0) for c in done.values()) for n in range(1, job.max_modules + 1)}
        res.written = 0 if count_only else sum(res.counts.values())
        if not res.interrupted and parts is not None:
            try:
                if output is not None:
                    staged = output.with_name(f".{output.name}.{os.getpid()}.tmp")
                    with open(staged, "w") as f:
                        parts.merge(f, n_parts)
                    os.replace(staged, output)
                    parts.remove(n_parts)
                else:
                    parts.merge(stream or sys.stdout, n_parts)
                res.merged = True
            except KeyboardInterrupt:
                res.interrupted = True
                if output is not None:
                    staged.unlink(missing_ok=True)
        if output is None and not res.merged:
            res.written = 0
    except Exception:
        if fresh and parts is not None and not res.computed:
            parts.remove(n_parts)  # a run refused before any part (a scheduler out of reach): nothing left behind
        raise
    finally:
        if parts is not None:
            parts.release()
        if tmp is not None:
            tmp.cleanup()
    res.seconds = time.perf_counter() - t0
    return res


def _on_dask(cluster, catalog, job, groups, todo, count_only, finished):
    """The parts ``todo`` on the cluster. Ctrl-C only sets a flag that this loop reads every 50 ms: raised
    inside a Dask call it can leave a traceback from Dask's event loop behind."""
    import signal
    import threading

    from dask.distributed import as_completed

    stop = threading.Event()
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, lambda *_: stop.set()) if main else None
    futures = []
    try:
        client = cluster.client
        [data] = client.scatter([(catalog, job)], broadcast=True, hash=False)
        it = iter(todo)
        index = {}

        def submit(i):
            f = client.submit(run_part, data, groups[i - 1], count_only, pure=False)
            index[f.key] = i
            futures.append(f)
            return f

        queue = as_completed([submit(i) for _, i in zip(range(cluster.n_workers * 2), it)])
        while not queue.is_empty():
            if stop.is_set():
                raise KeyboardInterrupt
            ready = queue.next_batch(block=False)
            if not ready:
                time.sleep(0.05)
                continue
            for fut in ready:
                counts, text = fut.result()
                finished(index[fut.key], counts, text)
                fut.release()
                nxt = next(it, None)
                if nxt is not None:
                    queue.add(submit(nxt))
                if stop.is_set():
                    raise KeyboardInterrupt
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        if main:
            signal.signal(signal.SIGINT, old)
