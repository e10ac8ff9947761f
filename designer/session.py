"""A design session: the design, undo/redo, autosave. No viser here.

The ``Session`` owns the one canonical state (a ``Design`` value) and
everything a user needs around it: every edit goes through ``apply``, which
either installs the new design (pushing the old one on the undo stack,
saving, and telling listeners) or raises the ``DesignerError`` with the
design unchanged. It is safe to call from many threads at once (browser
events arrive on a thread pool): edits are serialised by one lock.

Joint-value edits from a dragged slider are coalesced: consecutive moves of
the same axis, each less than ``drag_gap`` seconds after the last, form one
undo step, so undo after a drag returns to the pose before the drag, not
one slider tick back.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from ._autosave import AutosaveFile
from .formats import aim_document, design_document, dumps, load
from .graph import build_aim, metrics
from .model import (
    Catalog,
    CatalogError,
    Design,
    DesignerError,
    EditError,
    FileFormatError,
    MeshLibrary,
    PortRef,
    builtin_catalog,
    default_mesh_library,
    model_of,
)
from .motion._workspace import RandomPose
from .physics import attach_checked, connect_checked

DEFAULT_AUTOSAVE = Path(os.environ.get("XDG_STATE_HOME", Path.home() / ".local" / "state")) / "modular-designer" / "autosave.json"


@dataclass(frozen=True)
class Change:
    """What a listener is told after every change."""

    design: Design
    kind: str  # "structure" (modules/connections changed) or "pose" (only joint values / base poses)
    description: str
    origin: object = None  # who asked (a browser's client id), if anyone said
    axes: tuple[str, ...] = ()  # for a pose change: the axes that were set (the rest may have followed)
    before: Design | None = None

    def moved_axes(self) -> tuple[str, ...] | None:
        """For a pose change, the axes whose values changed (None: anything may have)."""
        if self.kind != "pose" or self.before is None or self.before.layout.axis_names != self.design.layout.axis_names:
            return None
        a, b = self.before.q_vector(), self.design.q_vector()
        return tuple(n for n, x, y in zip(self.design.layout.axis_names, a, b) if x != y)


Listener = Callable[[Change], None]


class _Saver:
    """A thread that writes the newest design handed to it to the autosave
    file (serialised and written without the session lock: a design is an
    immutable value). A failed write warns; the design stays in memory."""

    def __init__(self, session: "Session"):
        self._session = session
        self._cond = threading.Condition()
        self._latest: tuple | None = None  # (design, title, due, generation)
        self._writing = False
        self._done = 0  # the newest generation written (or failed: said in a warning)
        threading.Thread(target=self._loop, name="designer-autosave", daemon=True).start()

    def submit(self, design, title, delay: float, generation: int = 0) -> None:
        with self._cond:
            due = time.monotonic() + delay
            if self._latest is not None:
                due = min(due, self._latest[2])  # a pending write keeps its time (a throttle)
            self._latest = (design, title, due, generation)
            self._cond.notify_all()

    def wait(self, timeout: float) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: self._latest is None and not self._writing, timeout)

    def wait_written(self, generation: int, timeout: float) -> bool:
        """Wait until the design of ``generation`` (or a newer one) has been written."""
        with self._cond:
            return self._cond.wait_for(lambda: self._done >= generation, timeout)

    def _loop(self) -> None:
        while True:
            with self._cond:
                while self._latest is None or self._latest[2] > time.monotonic():
                    wait = None if self._latest is None else max(0.0, self._latest[2] - time.monotonic())
                    self._cond.wait(wait)
                design, title, _, generation = self._latest
                self._latest = None
                self._writing = True
            try:
                self._session._autosave.write(dumps(design_document(design, title=title), compact=True))
            except OSError as e:
                s = self._session
                s._warn(f"autosave to {s.autosave_path} failed: {e.strerror or e}; the design is kept in memory")
            except Exception as e:  # noqa: BLE001 - a saver must never die silently
                self._session._warn(f"autosave failed ({type(e).__name__}: {e}); the design is kept in memory")
            finally:
                with self._cond:
                    self._writing = False
                    self._done = max(self._done, generation)
                    self._cond.notify_all()


class Session:
    def __init__(
        self,
        design: Design | None = None,
        *,
        catalog: Catalog | None = None,
        autosave: str | Path | None = None,
        history_limit: int = 500,
        pose_save_interval: float = 0.5,
        meshes: MeshLibrary | None = None,
    ):
        self.catalog = catalog or (design.catalog if design is not None else builtin_catalog())
        # Mesh files may only be opened inside these folders (a design file's
        # own module types name meshes too: they are checked on opening).
        self.meshes = meshes or default_mesh_library()
        self._design = design if design is not None else Design(catalog=self.catalog)
        self._undo: list[tuple[Design, str]] = []
        self._redo: list[tuple[Design, str]] = []
        self._lock = threading.RLock()
        self._listeners: list[Listener] = []
        self._history_limit = history_limit
        self._coalesce_pose = False
        self._last_pose: tuple[tuple[str, ...], float] | None = None
        self.drag_gap = 1.0  # seconds: joint moves further apart are separate undo steps
        self._autosave = autosave if isinstance(autosave, AutosaveFile) else (AutosaveFile(autosave) if autosave else None)
        self.autosave_path = self._autosave.path if self._autosave else None
        self._pose_save_interval = pose_save_interval
        self._saver: _Saver | None = None
        self._save_generation = 0  # designs handed to the saver
        self._durable_generation = 0  # the last one after a structural edit (wait_durable)
        self._derived: dict[str, object] = {}
        self._metrics_cache: dict[tuple, dict] = {}
        self._metrics_lock = threading.Lock()
        self._prepared: dict = {}  # (id(content), name) -> (content, catalog, Design or error): read_upload
        self._prepared_lock = threading.Lock()
        self.warnings: list[str] = []
        self._warning_listeners: list[Callable[[str], None]] = []
        self.title: str | None = None

    # ------------------------------------------------------------ state
    @property
    def design(self) -> Design:
        return self._design

    @property
    def lock(self) -> threading.RLock:
        return self._lock

    def can_undo(self) -> bool:
        return bool(self._undo)

    def can_redo(self) -> bool:
        return bool(self._redo)

    def subscribe(self, listener: Listener) -> Callable[[], None]:
        self._listeners.append(listener)
        return lambda: self._listeners.remove(listener)

    # ---------------------------------------------------------- derived
    def derived(self, key: str, fn):
        """``fn(design)`` for the current design, computed once per design
        (views shared by every browser call it instead of recomputing)."""
        d = self._design
        hit = self._derived.get(key)
        if hit is not None and hit[0] is d:
            return hit[1]
        val = fn(d)
        self._derived[key] = (d, val)
        return val

    def aim(self):
        return self.derived("aim", build_aim)

    def metrics(self) -> dict:
        """Metrics of the current design (see :meth:`metrics_of`)."""
        return self.metrics_of(self._design)

    def metrics_of(self, d: Design) -> dict:
        """Metrics of ``d``. They depend on structure only, so they are kept
        per structure (pose changes, undo and redo reuse them). Safe to call
        without the session lock (a design is immutable; views compute them
        off the edit path)."""
        key = (id(d.catalog), d.modules, d.connections, tuple(r for r, _ in d.roots))
        with self._metrics_lock:
            cache = self._metrics_cache
            if key in cache:
                cache[key] = cache.pop(key)  # most recently used last
                return cache[key]
        val = metrics(d)
        with self._metrics_lock:
            cache[key] = val
            while len(cache) > 64:
                cache.pop(next(iter(cache)))
        return val

    def poses(self) -> np.ndarray:
        return self.derived("poses", lambda d: model_of(d).fk(d.q_vector()))

    # ------------------------------------------------------------ edits
    def apply(self, edit: Callable[[Design], Design], description: str, *, kind: str = "structure",
              origin: object = None, axes: tuple[str, ...] = (), coalesce: bool = True) -> Design:
        """Run ``edit`` on the current design; install its result or raise.

        ``coalesce=False`` makes a pose change its own undo step (reset,
        random pose) instead of joining a drag in progress."""
        with self._lock:
            before = self._design
            after = edit(before)  # raises DesignerError: nothing changed
            if after == before and after.catalog is before.catalog:
                return before
            now = time.monotonic()
            # A drag: moves of the same axes (or the same obstacle), each within
            # a second of the last, are one undo step.
            draggable = kind in ("pose", "environment") and bool(axes)
            coalesce = (coalesce and draggable and self._coalesce_pose and bool(self._undo)
                        and self._last_pose is not None and self._last_pose[0] == (kind, axes)
                        and now - self._last_pose[1] < self.drag_gap)
            if not coalesce:
                self._undo.append((before, description))
                del self._undo[: max(0, len(self._undo) - self._history_limit)]
            self._redo.clear()
            self._coalesce_pose = draggable
            self._last_pose = ((kind, axes), now) if draggable else None
            self._design = after
            self._changed(Change(after, kind, description, origin, axes, before))
            return after

    def _changed(self, change: Change) -> None:
        """Autosave (handed to the saver first), then tell every listener (one
        failing listener does not stop the others or undo the edit)."""
        # A structural edit, or a change of the surroundings that is not a drag, is written at
        # once (and its acknowledgement waits for it: wait_durable); joint moves and drags are throttled.
        self._schedule_save(immediate=change.kind == "structure" or (change.kind == "environment" and not change.axes))
        for fn in list(self._listeners):
            try:
                fn(change)
            except Exception as e:  # a view's bug must not lose or half-apply the edit
                self._warn(f"a view failed to show the change ({type(e).__name__}: {e})")

    def _warn(self, message: str) -> None:
        self.warnings.append(message)
        print(f"warning: {message}", file=sys.stderr)
        for fn in list(self._warning_listeners):
            try:
                fn(message)
            except Exception:
                pass

    def on_warning(self, fn: Callable[[str], None]) -> Callable[[], None]:
        self._warning_listeners.append(fn)
        return lambda: self._warning_listeners.remove(fn)

    def place(self, type_name: str, **kw) -> Design:
        return self.apply(lambda d: d.place(type_name, **kw), f"place {type_name}")

    def attach(self, type_name: str, port: int, to, *, twist: int = 0, module_id: str | None = None) -> Design:
        """Attach a new module; the new module is ``design.modules[-1]``.
        Refused (CollisionError) if it would interpenetrate anything."""
        to = PortRef.of(to)
        return self.apply(lambda d: attach_checked(d, type_name, port, to, twist=twist, module_id=module_id,
                                                   meshes=self.meshes),
                          f"attach {type_name} port {port} to {to}")

    def connect(self, a, b, *, twist: int = 0) -> Design:
        """Connect two free ports (refused if closing it makes links interpenetrate)."""
        a, b = PortRef.of(a), PortRef.of(b)
        return self.apply(lambda d: connect_checked(d, a, b, twist=twist, meshes=self.meshes), f"connect {a} to {b}")

    def removal_plan(self, module_id: str) -> list[str]:
        return self._design.removal_plan(module_id)

    def remove(self, module_id: str) -> Design:
        return self.apply(lambda d: d.remove(module_id), f"remove {module_id}")

    def set_joint_values(self, values: Mapping[str, float], *, origin: object = None) -> Design:
        values = dict(values)
        return self.apply(lambda d: d.set_joint_values(values), "move joints", kind="pose", origin=origin,
                          axes=tuple(values))

    def reset_pose(self) -> Design:
        return self.apply(lambda d: d.set_joint_values({n: 0.0 for n in d.layout.axis_names}), "reset pose",
                          kind="pose", coalesce=False)

    def random_pose(self, rng: np.random.Generator | None = None, *, collision_free: bool = True,
                    max_draws: int | None = None) -> RandomPose:
        """A random pose within the limits, the axes on loops through joints
        held (core._workspace.random_pose). By default collision-free: draws
        at which links interpenetrate are refused, and after ``max_draws``
        (MAX_DRAWS) the edit is refused with NoFreePoseError. The result says
        how many draws it took (``.describe()``: the page's message)."""
        from .motion._workspace import MAX_DRAWS, random_pose

        rng = rng or np.random.default_rng()
        drawn: list[RandomPose] = []

        def edit(d: Design) -> Design:
            drawn.append(random_pose(d, rng, collision_free=collision_free, max_draws=max_draws or MAX_DRAWS,
                                     meshes=self.meshes))
            return drawn[-1].design

        self.apply(edit, "random pose", kind="pose", coalesce=False)
        return drawn[-1]

    # ------------------------------------------------------ environment
    def set_floor(self, z) -> Design:
        """A floor at height ``z`` (m), ``"auto"`` (under the root module) or None (no floor)."""
        what = "remove the floor" if z is None else ("floor under the root module" if z == "auto" else f"floor at {z} m")
        return self.apply(lambda d: d.set_floor(z), what, kind="environment")

    def _check_obstacle_shape(self, name: str, shape) -> None:
        if getattr(shape, "type", None) == "mesh":
            try:
                self.meshes.load(shape.file)
            except CatalogError as e:
                raise EditError(f"obstacle {name!r}: {e}") from None

    def add_obstacle(self, obstacle) -> Design:
        self._check_obstacle_shape(obstacle.name, obstacle.shape)
        return self.apply(lambda d: d.add_obstacle(obstacle), f"add obstacle {obstacle.name}", kind="environment")

    def move_obstacle(self, name: str, T_world, *, origin: object = None) -> Design:
        """Move an obstacle (moves of one obstacle in quick succession are one undo step)."""
        T = np.asarray(T_world, dtype=float)
        return self.apply(lambda d: d.replace_obstacle(name, T_world=T), f"move obstacle {name}", kind="environment",
                          origin=origin, axes=(f"obstacle:{name}",))

    def reshape_obstacle(self, name: str, shape) -> Design:
        self._check_obstacle_shape(name, shape)
        return self.apply(lambda d: d.replace_obstacle(name, shape=shape), f"resize obstacle {name}", kind="environment",
                          axes=(f"obstacle-shape:{name}",))

    def remove_obstacle(self, name: str) -> Design:
        return self.apply(lambda d: d.remove_obstacle(name), f"remove obstacle {name}", kind="environment")

    def replace(self, design: Design, description: str) -> Design:
        """Install a whole new design (open a file or an example); undoable."""
        return self.apply(lambda _d: design, description)

    def check_meshes(self, design: Design, source: str) -> None:
        """Refuse a design whose own module types (from its file) name meshes
        that are not readable meshes inside the trusted folders."""
        own = [t for t in design.catalog.types() if self.catalog.get(t.name) is not t]
        try:
            self.meshes.check_types(own)
            self.meshes.check_environment(design.environment)
        except CatalogError as e:
            raise FileFormatError(f"{source}: {e}; nothing was opened") from None

    def open_design(self, design: Design, source: str, description: str | None = None) -> Design:
        """Install a design read from a file, after checking its meshes; undoable."""
        self.check_meshes(design, source)
        return self.replace(design, description or f"open {source}")

    def read_upload(self, content: bytes, name: str) -> None:
        """Read and check an upload ahead of :meth:`load_bytes` (no lock
        held: the app does it off its event worker, so a large file does not
        hold the other pages up); ``load_bytes`` of the same bytes then uses
        the result, or raises the same error."""
        try:
            result: Design | Exception = load(content, name, catalog=self.catalog)
        except DesignerError as e:
            result = e
        with self._prepared_lock:
            self._prepared[(id(content), name)] = (content, self.catalog, result)
            while len(self._prepared) > 4:  # uploads whose action never ran (a page gone): forget the oldest
                self._prepared.pop(next(iter(self._prepared)))

    def load_bytes(self, content: bytes, name: str) -> Design:
        """Open an uploaded design or AIM JSON file; a bad one changes nothing."""
        with self._prepared_lock:
            hit = self._prepared.pop((id(content), name), None)
        if hit is not None and hit[0] is content and hit[1] is self.catalog:
            if isinstance(hit[2], Exception):
                raise hit[2]
            d = hit[2]
        else:
            d = load(content, name, catalog=self.catalog)
        return self.open_design(d, name)

    def load_path(self, path: str | Path) -> Design:
        d = load(Path(path), catalog=self.catalog)
        return self.open_design(d, Path(path).name)

    def design_before(self, n: int) -> Design:
        """The design as it was ``n`` edits ago (n >= 1; the undo history), without undoing anything."""
        if n < 1 or n > len(self._undo):
            raise EditError(f"there are {len(self._undo)} edits to go back through, not {n}")
        return self._undo[-n][0]

    def undo(self) -> Design:
        return self._step(self._undo, self._redo, "undo")

    def redo(self) -> Design:
        return self._step(self._redo, self._undo, "redo")

    def _step(self, source: list, target: list, verb: str) -> Design:
        with self._lock:
            if not source:
                raise EditError(f"nothing to {verb}")
            design, desc = source.pop()
            target.append((self._design, desc))
            before, self._design = self._design, design
            self._coalesce_pose = False
            self._changed(Change(design, "structure", f"{verb} {desc}", before=before))
            return design

    # -------------------------------------------------------- files out
    def design_json(self) -> str:
        return dumps(design_document(self._design, title=self.title))

    def aim_json(self) -> str:
        return dumps(aim_document(self._design, title=self.title))

    def urdf(self) -> str:
        from .formats import export_urdf

        return export_urdf(self._design).xml

    def mjcf(self) -> str:
        from .formats import export_mjcf

        return export_mjcf(self._design).xml

    # --------------------------------------------------------- autosave
    def _schedule_save(self, immediate: bool) -> None:
        """Hand the design to the saver thread: at once after a structural edit,
        at most every ``pose_save_interval`` seconds while joints move. The
        file is written off the edit path (serialising a few hundred modules
        and fsync take tens of milliseconds), always the newest design."""
        if self._autosave is None:
            return
        if self._saver is None:
            self._saver = _Saver(self)
        self._save_generation += 1
        if immediate:
            self._durable_generation = self._save_generation
        self._saver.submit(self._design, self.title, 0.0 if immediate else self._pose_save_interval,
                           self._save_generation)

    def durable(self) -> bool:
        """Whether the last structural edit is on disk already (see wait_durable)."""
        return self.wait_durable(0.0)

    def wait_durable(self, timeout: float = 10.0) -> bool:
        """Wait until the last structural edit is on disk (written, flushed and
        renamed into place by the autosave); True once it is, or when there
        is no autosave. A pose change is saved at most every
        ``pose_save_interval`` seconds and is not waited for (README: a drag's
        last moments may be lost to a killed designer, never an edit)."""
        if self._autosave is None or self._saver is None:
            return True
        return self._saver.wait_written(self._durable_generation, timeout)

    def save_now(self) -> None:
        """Write the design to the autosave file now, atomically (temp file + rename)."""
        if self._autosave is None:
            return
        with self._lock:
            self._autosave.write(self.design_json())

    def flush(self, timeout: float = 30.0) -> None:
        """Write any pending autosave now and wait until it is on disk."""
        if self._autosave is None:
            return
        if self._saver is None:
            self.save_now()
            return
        with self._lock:
            self._save_generation += 1
            self._saver.submit(self._design, self.title, 0.0, self._save_generation)
        self._saver.wait(timeout)

    @classmethod
    def restore_or(cls, fallback: Callable[[], Design], *, autosave: str | Path | AutosaveFile | None,
                   catalog: Catalog | None = None, log=print, **kw) -> "Session":
        """A session on the autosaved design if there is a readable one, else on ``fallback()``.

        An autosave the designer wrote that cannot be read now (say its
        module types came from a catalog file not given this time) is
        copied into the autosave history first, never lost. A file at the
        autosave path that the designer did not write is refused
        (DesignerError), not touched.
        """
        file = autosave if isinstance(autosave, AutosaveFile) or autosave is None else AutosaveFile(autosave)
        design = None
        if file is not None:
            file.check_usable()
            if file.path.exists():
                try:
                    design = load(file.path, catalog=catalog)
                    log(f"restored the autosaved design from {file.path}")
                except DesignerError as e:
                    kept = file.keep_in_history()
                    log(f"the autosave file could not be read ({e}); kept a copy as {kept}")
        s = cls(design if design is not None else fallback(), catalog=catalog, autosave=file, **kw)
        if design is not None:
            try:
                s.check_meshes(design, str(file.path))
            except DesignerError as e:
                kept = file.keep_in_history()
                log(f"the autosaved design cannot be shown ({e}); kept a copy as {kept}")
                s = cls(fallback(), catalog=catalog, autosave=file, **kw)
        s.save_now()
        return s
