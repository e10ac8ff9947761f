"""The designer's task search, behind the Explore tab: one search at a time, in the background.

The app owns one Explorer, shared by every page like the design itself: the
task (loaded from ``examples/tasks``, uploaded, or edited in the page), the
search running on it (a thread around ``designer.explore.search``: by
default it evaluates in this process, and a long task also on a local Dask
cluster of one worker per core, started for the search and stopped after
it; ``workers`` or ``scheduler`` put every candidate on Dask) and its ranked
results. Pages only show its state; opening a result is a
session edit like opening a file (undoable).

A search writes every record to a JSON-lines file in a folder of its own
(removed when the designer stops; one left by a designer that was killed is
removed when the next one starts: a lock file inside tells them apart); the best ``KEEP`` records are kept in
memory for the page. A task with more than ``MAX_CANDIDATES`` candidates is
refused: that is a job for ``designer search`` on a cluster.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..formats import parse_design_document
from ..formats._design_file import _load_json
from ..model import Design, DesignerError, FileFormatError
from ..model._files import regular_files

KEEP = 50
MAX_CANDIDATES = 20000
EDITED = "edited in the page"

_DEFAULT_TASK = {
    "format": "modular-designer/task", "version": 1,
    "title": "Reach a point",
    "notes": "A small task to start from: edit the modules and the targets, then start the search.",
    "floor": {"z": "auto"},
    "targets": [{"name": "a", "position": [0.15, 0.0, 0.2], "tolerance": 0.005}],
    "modules": {"robmat": 2}, "twists": 0,
}


@dataclass(frozen=True)
class ExploreState:
    """What the Explore tab shows (a snapshot)."""

    task: object | None  # designer.explore.TaskDocument
    source: str  # where the task came from (a file name, or EDITED)
    task_version: int  # bumps when the task changes (pages rewrite their fields then)
    running: bool
    phase: str  # "", "enumerating", "starting workers", "evaluating", "done"
    candidates: int
    todo: int
    evaluated: int
    reaching: int
    size: int | None
    rate: float
    results: tuple[dict, ...]  # best first, at most KEEP
    message: str  # what happened last
    error: bool
    output: str | None  # the JSON-lines file of the last search


def _num(x: float) -> str:
    """A number for a field: 12 significant digits, so a file's targets
    survive the round trip through the page (0.123456 stays 0.123456)."""
    return f"{x:.12g}"


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


# ------------------------------------------------------------ task fields
def modules_text(task) -> str:
    parts = []
    for t, v in task.modules.items():
        parts.append(f"{t}: {v}" if isinstance(v, int) else f"{t}: {v.min}-{v.max}")
    return ", ".join(parts)


def targets_text(task) -> str:
    """One line per target: name x y z tolerance (metres)."""
    lines = []
    for name, t in zip(task.target_names(), task.targets):
        x, y, z = (float(c) for c in t.point)
        lines.append(f"{name} {_num(x)} {_num(y)} {_num(z)} {_num(t.tolerance)}")
    return "\n".join(lines)


def has_pose_targets(task) -> bool:
    return any(t.pose is not None for t in task.targets)


def parse_modules_text(text: str) -> dict:
    """``"robmat: 3, tool: 0-1"`` -> ``{"robmat": 3, "tool": {"min": 0, "max": 1}}``."""
    out: dict = {}
    for n, part in enumerate((p.strip() for p in text.split(",")), 1):
        if not part:
            continue
        m = re.fullmatch(r"([A-Za-z0-9_.-]+)\s*:\s*(\d+)(?:\s*-\s*(\d+))?", part)
        if m is None:
            raise FileFormatError(f"Modules: item {n} ({part!r}): write 'type: most' or 'type: least-most', "
                                  "e.g. 'robmat: 3, tool: 0-1'")
        name, a, b = m.group(1), int(m.group(2)), m.group(3)
        if name in out:
            raise FileFormatError(f"Modules: {name!r} is listed twice")
        out[name] = a if b is None else {"min": a, "max": int(b)}
    if not out:
        raise FileFormatError("Modules: name at least one module type, e.g. 'robmat: 3'")
    return out


def parse_targets_text(text: str) -> list[dict]:
    """Lines ``[name] x y z [tolerance]`` -> position targets."""
    out = []
    for n, raw in enumerate(text.splitlines(), 1):
        words = raw.replace(",", " ").split()
        if not words:
            continue
        name = None
        if not _NUMBER.fullmatch(words[0]):
            name, words = words[0], words[1:]
        try:
            nums = [float(w) for w in words]
        except ValueError:
            raise FileFormatError(f"Targets: line {n} ({raw.strip()!r}): write '[name] x y z [tolerance]' "
                                  "in metres") from None
        if len(nums) not in (3, 4):
            raise FileFormatError(f"Targets: line {n} ({raw.strip()!r}): expected x y z and an optional "
                                  f"tolerance, got {len(nums)} numbers")
        t: dict = {"position": nums[:3]}
        if name:
            t["name"] = name
        if len(nums) == 4:
            t["tolerance"] = nums[3]
        out.append(t)
    if not out:
        raise FileFormatError("Targets: give at least one line 'name x y z [tolerance]'")
    return out


def task_fields(task) -> dict:
    """The page's fields for ``task`` (what ``edited_task`` reads back)."""
    return dict(modules=modules_text(task), max_modules=task.size, twists="0" if task.twists == 0 else "all",
                floor=task.floor is not None, targets=None if has_pose_targets(task) else targets_text(task))


def edited_task(task, *, modules: str, max_modules: int, twists: str, floor: bool, targets: str | None):
    """``task`` with the page's fields applied (``targets`` None: keep the
    task's own, e.g. pose targets the fields cannot show). Only the fields
    that differ from what ``task`` shows are applied, so an untouched task
    is returned as it is (same targets to the last digit, same source).
    Raises FileFormatError naming the field."""
    from ..explore import parse_task

    shown = task_fields(task)
    data = task.model_dump(mode="json", exclude_none=True)
    changed = False
    if modules.strip() != shown["modules"]:
        data["modules"] = parse_modules_text(modules)
        changed = True
    if int(max_modules) != shown["max_modules"]:
        data["max_modules"] = int(max_modules)
        changed = True
    if twists != shown["twists"]:
        data["twists"] = 0 if twists == "0" else "all"
        changed = True
    if bool(floor) != shown["floor"]:
        if floor:
            data["floor"] = {"z": "auto"}
        else:
            data.pop("floor", None)
        changed = True
    if targets is not None and targets.strip() != (shown["targets"] or ""):
        data["targets"] = parse_targets_text(targets)
        changed = True
    if not changed:
        return task
    if data.get("max_modules") is None:  # the size the field shows was derived: it is the limit now
        data["max_modules"] = int(max_modules)
    if data.get("root_types"):
        data["root_types"] = [t for t in data["root_types"] if t in data["modules"]] or None
        if data["root_types"] is None:
            data.pop("root_types")
    return parse_task(data, "the Explore tab")


# ------------------------------------------------------------ search folders
FOLDER_PREFIX = "modular-designer-search-"
_LOCK_NAME = ".in-use"
STALE_UNLOCKED_S = 3600.0  # a folder of an older designer (no lock file inside) untouched this long is left over


def _new_folder():
    """A new folder for this designer's searches in the temp folder, and its lock: a file inside held
    with flock while the designer runs, so the next designer to start can tell a left-over folder (its
    designer was killed) from one in use. Left-over folders are removed first."""
    import fcntl

    remove_stale_folders()
    folder = Path(tempfile.mkdtemp(prefix=FOLDER_PREFIX))
    fd = os.open(folder / _LOCK_NAME, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
    lock = os.fdopen(fd, "w")
    fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    return folder, lock


def remove_stale_folders(tmp: str | None = None, now: float | None = None) -> list[Path]:
    """Remove the search folders (``modular-designer-search-*`` in the temp folder, ours, real folders)
    that no running designer holds: their lock file can be locked, or, without one (an older designer),
    nothing in them changed for STALE_UNLOCKED_S. Returns what was removed."""
    import fcntl
    import stat

    base = Path(tmp or tempfile.gettempdir())
    now = time.time() if now is None else now
    removed = []
    try:
        names = [n for n in os.listdir(base) if n.startswith(FOLDER_PREFIX)]
    except OSError:
        return removed
    for name in names:
        path = base / name
        try:
            st = os.lstat(path)
            if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
                continue
            try:
                fd = os.open(path / _LOCK_NAME, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK)
            except FileNotFoundError:
                newest = max([st.st_mtime] + [e.stat(follow_symlinks=False).st_mtime for e in os.scandir(path)])
                if now - newest < STALE_UNLOCKED_S:
                    continue
            else:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    continue  # a running designer's
                finally:
                    os.close(fd)
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
        except OSError:
            continue
    return removed


# ------------------------------------------------------------ the explorer
class Explorer:
    def __init__(self, catalog: Callable[[], object], tasks_dir: Path | None, *, workers: int | None = None,
                 scheduler: str | None = None, on_change: Callable[[], None] = lambda: None):
        try:
            remove_stale_folders()  # left by a designer that was killed
        except Exception:  # noqa: BLE001 - tidying must not stop the designer
            pass
        self._catalog = catalog
        self.tasks_dir = Path(tasks_dir) if tasks_dir else None
        # None: the search decides (here first, then on one local worker per core for a long task).
        self.workers = workers or None
        self.scheduler = scheduler
        self._on_change = on_change
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._folder: Path | None = None
        self._folder_lock = None  # an open file inside the folder, flock'ed while this designer runs
        self._runs = 0
        self._metrics: dict[str, dict] = {}
        self._task = None
        self._source = ""
        self._task_version = 0
        self._state = dict(running=False, phase="", candidates=0, todo=0, evaluated=0, reaching=0, size=None,
                           rate=0.0, results=(), message="", error=False, output=None)
        names = self.task_names()
        try:
            if names:
                self.load_example_task(names[0])
            else:
                self._set_task(self._parse(_DEFAULT_TASK, "a small starting task"), "a small starting task")
        except DesignerError as e:  # a broken example must not stop the designer
            self._set_task(self._parse(_DEFAULT_TASK, "a small starting task"), "a small starting task")
            self._state["message"], self._state["error"] = str(e), True

    # ---------------------------------------------------------- tasks
    def task_names(self) -> list[str]:
        return [p.stem for p in regular_files(self.tasks_dir)]  # no FIFO or device: nothing to block on

    def _parse(self, data, source: str):
        from ..explore import parse_task
        from ..explore._task import task_catalog

        task = parse_task(data, source)
        task_catalog(task, source, self._catalog())  # unknown types are refused now, not at the start
        return task

    def _set_task(self, task, source: str) -> None:
        with self._lock:
            if self._state["running"]:
                raise DesignerError("a search is running: stop it before changing the task")
            self._task, self._source = task, source
            self._task_version += 1
            self._state.update(phase="", candidates=0, todo=0, evaluated=0, reaching=0, size=None, rate=0.0,
                               results=(), message="", error=False, output=None)
        self._on_change()

    def load_example_task(self, name: str):
        if name not in self.task_names():
            raise FileFormatError(f"no task named {name!r} (tasks: {', '.join(self.task_names()) or 'none'})")
        data, source = _load_json(self.tasks_dir / f"{name}.json")
        task = self._parse(data, Path(source).name)
        self._set_task(task, f"{name}.json")
        return task

    def load_task_bytes(self, content: bytes, name: str):
        data, source = _load_json(content, name)
        task = self._parse(data, source)
        self._set_task(task, name)
        return task

    def apply_edits(self, **fields):
        """The current task with the page's fields (see ``edited_task``); it
        becomes the current task if it differs."""
        with self._lock:
            task = self._task
        new = edited_task(task, **fields)
        self._parse(new.model_dump(mode="json", exclude_none=True), "the Explore tab")
        if new != task:
            self._set_task(new, EDITED)
        return new

    # ---------------------------------------------------------- search
    def start(self) -> None:
        with self._lock:
            if self._state["running"]:
                raise DesignerError("a search is running already")
            if self._folder is None:
                self._folder, self._folder_lock = _new_folder()
            self._runs += 1
            out = self._folder / f"search-{self._runs}.jsonl"
            self._stop.clear()
            task, source = self._task, self._source
            self._state.update(running=True, phase="enumerating", candidates=0, todo=0, evaluated=0, reaching=0,
                               size=None, rate=0.0, results=(), message="", error=False, output=str(out))
            self._thread = threading.Thread(target=self._run, args=(task, source, out), name="designer-search",
                                            daemon=True)
            self._thread.start()
        self._on_change()

    def stop(self) -> bool:
        """Ask the running search to stop (it stops at once: between two IK starts here, within 0.1 s
        while workers run, which are then stopped); False when none runs."""
        with self._lock:
            if not self._state["running"]:
                return False
            self._stop.set()
            self._state["message"] = "stopping..."
        self._on_change()
        return True

    def wait(self, timeout: float | None = None) -> bool:
        t = self._thread
        if t is not None:
            t.join(timeout)
            return not t.is_alive()
        return True

    CLOSE_WAIT_S = 30.0

    def close(self) -> None:
        self._stop.set()
        if not self.wait(self.CLOSE_WAIT_S):  # the search thread still writes there: leave the folder rather than race it
            import logging

            logging.getLogger(__name__).warning("the search did not stop in %.0f s; its folder %s is left",
                                                self.CLOSE_WAIT_S, self._folder)
            return
        if self._folder is not None:
            shutil.rmtree(self._folder, ignore_errors=True)
        if self._folder_lock is not None:
            self._folder_lock.close()
            self._folder_lock = None

    def _progress(self, p) -> None:
        from ..explore import rank_key

        with self._lock:
            st = self._state
            st.update(phase=p.phase, candidates=p.candidates, todo=p.todo, evaluated=p.evaluated,
                      reaching=p.reaching, size=p.size, rate=p.rate)
            if p.record is not None:
                objective = self._task.objective
                res = sorted(st["results"] + (p.record,), key=lambda r: rank_key(r, objective))
                st["results"] = tuple(res[:KEEP])
        self._on_change()

    def _run(self, task, source: str, out: Path) -> None:
        from ..explore import search

        t0 = time.perf_counter()
        try:
            res = search(task, self._catalog(), out, top=3, workers=self.workers, scheduler=self.scheduler,
                         progress=False, top_dir=out.with_name(out.stem + "_top"), source=source,
                         on_progress=self._progress, should_stop=self._stop.is_set, max_candidates=MAX_CANDIDATES)
            feasible = sum(1 for r in res.records if r["score"]["feasible"])
            if res.interrupted and not res.candidates:
                msg = "Stopped while listing the candidates; nothing was evaluated."
            elif res.interrupted and not res.evaluated:
                msg = f"Stopped before any of the {res.candidates:,} candidates was evaluated."
            elif res.interrupted:
                msg = (f"Stopped after {res.evaluated:,} of {res.candidates:,} candidates; the results so far "
                       "are listed.")
            else:
                msg = (f"Done: {res.evaluated:,} candidates evaluated in {res.seconds:.1f} s "
                       f"({res.rate:.1f} per s of evaluation); {feasible:,} reach every target.")
                if res.stopped_after is not None:
                    msg += (f" Designs of more than {res.stopped_after} modules were not evaluated: enough with "
                            f"{res.stopped_after} or fewer reach every target, and the objective puts fewer "
                            "modules first.")
                if not feasible:
                    msg += " No candidate reaches every target: the closest are listed."
            with self._lock:
                self._state.update(results=tuple(res.records[:KEEP]), message=msg, error=False)
        except DesignerError as e:
            with self._lock:
                self._state.update(message=f"The search could not run: {e}", error=True)
        except Exception as e:  # noqa: BLE001 - shown in the page, not lost in a thread
            import traceback

            traceback.print_exc()
            with self._lock:
                self._state.update(message=f"The search failed ({type(e).__name__}: {e}) after "
                                           f"{time.perf_counter() - t0:.1f} s", error=True)
        finally:
            with self._lock:
                self._state.update(running=False, phase="done")
            self._on_change()

    # ---------------------------------------------------------- reading
    def state(self) -> ExploreState:
        with self._lock:
            return ExploreState(task=self._task, source=self._source, task_version=self._task_version,
                                **self._state)

    def result(self, hash_: str) -> tuple[dict, int]:
        """The listed result whose canonical hash is (or starts with)
        ``hash_``, and its rank, from one snapshot; refused when it is no
        longer listed."""
        results = self.state().results
        found = [(r, k) for k, r in enumerate(results, 1) if r["hash"].startswith(hash_)] if hash_ else []
        if len(found) != 1:
            if not found:
                raise DesignerError(f"result {hash_} is no longer listed (it fell out of the best {KEEP}, a new "
                                    "search started, or the task changed): choose one of the results shown")
            raise DesignerError(f"{len(found)} results have a hash starting {hash_}: give more of it")
        return found[0]

    def result_design(self, rec: dict, target: str | None = None) -> tuple[Design, str]:
        """The design of the result ``rec`` at the joint values that reach
        ``target`` (default: the first target it reaches), and a note."""
        d = parse_design_document(rec["design"], f"search result {rec['hash']}", self._catalog())
        reached = [t for t in rec["targets"] if t["reached"]]
        pick = next((t for t in reached if t["target"] == target), None) if target else None
        note = ""
        if pick is None and reached:
            if target:
                note = f"; it does not reach {target}, so it is shown at {reached[0]['target']}"
            pick = reached[0]
        if pick is None:
            note = "; it reaches no target, so it is shown at home"
        else:
            d = d.set_joint_values(pick["q"])
            note = f" at target {pick['target']}{note}"
        return d, note

    def result_metrics(self, rec: dict) -> dict:
        """A result's metrics (cached by hash)."""
        from ..graph import metrics

        m = self._metrics.get(rec["hash"])
        if m is None:
            d = parse_design_document(rec["design"], f"search result {rec['hash']}", self._catalog())
            m = self._metrics[rec["hash"]] = metrics(d)
        return m

    def known_hashes(self) -> dict[str, str]:
        """Canonical hash -> 'search result rank k' for the results listed."""
        return {r["hash"]: f"search result rank {k}" for k, r in reversed(list(enumerate(self.state().results, 1)))}


def describe_types(rec: dict) -> str:
    return ", ".join(f"{n} {t}" for t, n in rec.get("types", {}).items())


TIE_RULE = ("Ranked by: reaching every target, then more targets, then the objective in order (fewest modules, "
            "largest least manipulability, best torque margin: compared at full precision), then the smaller "
            "residual, then the hash.")


def distinct_digits(values, least: int = 3, most: int = 12) -> int:
    """Significant digits (from ``least``, at most ``most``) that show neighbouring values that differ as
    different numbers, so two ranks never look tied when their scores are not."""
    vals = [v for v in values if v is not None]
    for d in range(least, most + 1):
        if all(f"{a:.{d}g}" != f"{b:.{d}g}" for a, b in zip(vals, vals[1:]) if a != b):
            return d
    return most


def score_text(x: float | None, digits: int = 4) -> str:
    return "-" if x is None else f"{x:.{digits}g}"
