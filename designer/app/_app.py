"""The web designer: a viser server bound to a ``Session``.

``DesignerApp`` owns the server, the shared scene and one ``ClientPanel``
per connected browser. Browser events are recorded in arrival order and
applied by one worker (``designer.app._events``); the app subscribes to the
session and pushes every change to the pages inside ``server.atomic()``.
Each view is updated on its own: one failing (a scene node, a panel) is
reported and never leaves the others showing an older design.
"""

from __future__ import annotations

import warnings
from collections import Counter, defaultdict
from pathlib import Path
from typing import Sequence

import numpy as np
import viser

from .._resources import EXAMPLES_DIR
from ..examples import default_design
from ..model import Design, DesignerError, FileFormatError, MeshLibrary, model_of
from ..model._files import regular_files
from ..physics import collision_model_of
from ..session import Change, Session
from ._camera import opens_design
from ._events import EventWorker, PageEvent, merge_slider_runs
from ._explorer import Explorer
from ._graph_svg import graph_svg
from ._guard import AccessPolicy, guarded_server
from ._linking import docs_response, link_docs
from ._markup import Html, Md, add_markdown, code, esc, show
from ._panel import ClientPanel
from ._scene import SceneView
from ._views import (
    collisions_markdown,
    load_chart_svg,
    metrics_markdown,
    physics_markdown,
)

# A browser may close while its panel is being built or refreshed; viser says
# so for every message it then drops. That is normal for a server.
warnings.filterwarnings("ignore", message=r"Queued a \w+ on a closed connection", category=UserWarning)

DURABLE_WAIT_S = 10.0
"""How long a structural edit's acknowledgement waits for the autosave to write it (then it warns)."""
TOMBSTONE_S = 3.0
"""A taken port's marker stays (hidden) this long, so clicks already sent still get an answer."""

def _share_prop_hints() -> None:
    """viser 1.1.1 computes ``typing.get_type_hints`` of a handle's props class
    once per handle (a cached_property on the instance): about 0.35 ms for
    every scene node made, most of an attach's server time at 64 modules.
    The hints belong to the class: compute them once per class."""
    from functools import cached_property
    from typing import get_type_hints

    from viser import _assignable_props_api as api

    cache: dict[type, dict] = {}

    def hints(self):
        t = type(self._impl.props)
        h = cache.get(t)
        if h is None:
            h = cache[t] = get_type_hints(t)
        return h

    prop = cached_property(hints)
    prop.__set_name__(api.AssignablePropsBase, "_prop_hints")
    api.AssignablePropsBase._prop_hints = prop


_share_prop_hints()

ECHO_AFTER_S = 0.2
"""A page that has not moved a slider for this long is sent the design's value of it."""
PHYSICS_EVERY_S = 0.1
EXPLORE_EVERY_S = 0.2
"""A running search's progress reaches the pages at most this often."""
TARGET_COLOR = (240, 140, 20)
EXAMPLE_LABEL_CHARS = 56
"""An example's title longer than this is cut at a word in the Files tab's list (the text below says it whole)."""


class DesignerApp:
    def __init__(
        self,
        session: Session | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        examples_dir: Path | None = EXAMPLES_DIR,
        meshes: MeshLibrary | None = None,
        access: AccessPolicy | None = None,
        label: str = "Modular Designer",
        explore_workers: int | None = None,
        explore_scheduler: str | None = None,
    ):
        self.session = session or Session(default_design())
        self.examples_dir = Path(examples_dir) if examples_dir else None
        self.meshes = meshes or self.session.meshes
        self.access = access or AccessPolicy()
        self.access.routes = docs_response  # docs/<name>.md, which the page's doc references open
        with guarded_server(self.access):
            self.server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
        self.access.port = self.server.get_port
        self.access.bind_uploads(self.server, self._upload_refused)  # uploads stopped while arriving (_guard)
        self.server.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        # A hidden counter shared by every page, bumped after each handled
        # event: it travels on the shared stream after the scene changes the
        # event caused, so a harness that sees it knows those have arrived
        # (each page's own counter says which value to wait for).
        self._epoch = 0
        self._epoch_md = add_markdown(self.server.gui, Md("epoch 0"), visible=False)
        self._panels: dict[int, ClientPanel] = {}
        self._derived: tuple | None = None  # (design, (metrics, graph svg, canonical hash))
        self._example_hashes: dict[str, tuple[float, str | None]] = {}  # example -> (mtime, hash)
        self._example_titles: dict[str, tuple] = {}  # example -> (mtime, (label, title, notes))
        self.events = EventWorker(self._handle_events, on_overflow=self._too_many_actions)
        # The task's targets are drawn once a page has chosen a task (or started
        # a search): until then the scene shows only the design (issue 17).
        self.targets_shown = False
        self._target_nodes: list = []
        self._target_labels: list = []  # children of the target spheres
        self._statics: tuple = (None, None)  # (design, statics summary) the Physics view last showed
        self.explorer = Explorer(lambda: self.session.catalog, self.examples_dir / "tasks" if self.examples_dir else None,
                                 workers=explore_workers, scheduler=explore_scheduler, on_change=self._explore_changed)
        self._explore_task_version = -1
        self._explore_results: tuple = ()
        self.scene = SceneView(self.server, meshes=self.meshes, on_port_click=self._port_clicked,
                               on_module_click=self._module_clicked, on_warning=self.session._warn,
                               defer=self._defer)
        with self.session.lock:
            with self.server.atomic():  # one wake-up of viser's sender, not one per scene message
                self.scene.sync(self.session.design, self.session.poses())
            self._unsubscribe = self.session.subscribe(self._on_change)
            self._unwarn = self.session.on_warning(self._on_warning)
        self.events.schedule_once(("physics",), PHYSICS_EVERY_S, self._refresh_physics)  # joint loads in 3-D
        self.server.scene.on_click()(self._scene_clicked)
        self.server.on_client_connect(self._client_connected)
        self.server.on_client_disconnect(self._client_disconnected)
        self._show_explore()

    # ---------------------------------------------------------------
    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def host(self) -> str:
        return self.server.get_host()

    def session_model(self):
        return model_of(self.session.design)

    def example_names(self) -> list[str]:
        return [p.stem for p in regular_files(self.examples_dir)]  # no FIFO or device: nothing to block on

    def example_labels(self) -> dict[str, str]:
        """Example file name (stem) -> the label the Files tab lists it by: its
        title (shortened), else its name in words; read once per file version."""
        out: dict[str, str] = {}
        for name in self.example_names():
            label = self._example_info(name)[0]
            if label in out.values():
                label = f"{label} ({name})"
            out[name] = label
        return out

    def example_description(self, name: str | None) -> Md:
        """The chosen example's title and notes, as text."""
        if name is None:
            return Md("")
        _label, title, notes = self._example_info(name)
        return link_docs(Md(f"*{esc(title)}*" + (f" {esc(notes)}" if notes else "") + f" (file {code(name + '.json')})"))

    def _example_info(self, name: str) -> tuple[str, str, str]:
        """(label, title, notes) of example ``name``, cached by file time."""
        import json

        path = self.examples_dir / f"{name}.json"
        try:
            mtime = path.stat().st_mtime
        except OSError:
            mtime = None
        hit = self._example_titles.get(name)
        if hit is not None and hit[0] == mtime:
            return hit[1]
        title = notes = ""
        try:
            doc = json.loads(path.read_text())
            if isinstance(doc, dict):
                title = " ".join(str(doc.get("title") or doc.get("description") or "").split())
                notes = " ".join(str(doc.get("notes") or "").split())
        except Exception:  # noqa: BLE001 - a file that does not read is listed by its name
            pass
        words = name.replace("_", " ")
        title = title or words
        label = title if len(title) <= EXAMPLE_LABEL_CHARS else \
            title[:EXAMPLE_LABEL_CHARS].rsplit(" ", 1)[0].rstrip(" ,;:.") + "..."
        info = (label, title, notes if len(notes) <= 400 else notes[:400].rsplit(" ", 1)[0] + " ...")
        self._example_titles[name] = (mtime, info)
        return info

    def open_example(self, name: str) -> Design:
        if name not in self.example_names():
            raise FileFormatError(f"no example named {name!r} (examples: {', '.join(self.example_names()) or 'none'})")
        return self.session.load_path(self.examples_dir / f"{name}.json")

    def autosave_note(self) -> Md:
        p = self.session.autosave_path
        return Md(f"Autosave: {code(p)} (every edit)") if p else Md("Autosave is off.")

    def panel(self, client_id: int) -> ClientPanel | None:
        return self._panels.get(client_id)

    @property
    def panel_count(self) -> int:
        return len(self._panels)

    # ------------------------------------------------------- callbacks
    # All async: viser awaits them on its event loop in arrival order; they
    # only record the event for the worker.
    async def _client_connected(self, client: viser.ClientHandle) -> None:
        self.events.submit(PageEvent("connect", client.client_id, acknowledge=False, extra={"client": client}))

    async def _client_disconnected(self, client: viser.ClientHandle) -> None:
        self.events.submit(PageEvent("disconnect", client.client_id, acknowledge=False))

    def _too_many_actions(self, cid: int, bound: int) -> None:
        """A page sent actions faster than they are applied (more than
        ``bound`` waiting): tell it, once per burst, how many were ignored."""

        def tell() -> None:
            n = self.events.take_dropped(cid)
            with self.session.lock:
                panel = self._panels.get(cid)
                if panel is not None and n:
                    panel.message(f"too many actions at once: {bound} actions of this page were waiting, so the "
                                  f"designer ignored {n} more (at most {bound} wait per page, see docs/limits.md); "
                                  "wait for the page to catch up", warning=True)

        self.events.schedule(("overflow", cid), 0.5, tell)

    def _upload_refused(self, cid: int, why: str) -> None:
        """An upload was stopped while arriving (over the file limit, more than
        it announced, or past the page's bound on uploads in flight): say so."""

        def tell() -> None:
            with self.session.lock:
                panel = self._panels.get(cid)
                if panel is not None:
                    panel.message(why, error=True)

        self.events.schedule(("upload-refused", cid), 0.0, tell)

    def _port_clicked(self, event, module: str, port: int) -> None:
        if event.client is not None:
            self.events.submit(PageEvent("action", event.client.client_id,
                                         extra={"port_click": (module, port)}))

    def _module_clicked(self, event, module: str) -> None:
        if event.client is not None:
            ray = (tuple(event.ray_origin), tuple(event.ray_direction)) if getattr(event, "ray_origin", None) else None
            self.events.submit(PageEvent("action", event.client.client_id, extra={"module_click": module, "ray": ray}))

    async def _scene_clicked(self, event) -> None:
        """A click anywhere in the 3-D view (also on a node: then the node's own click decides)."""
        if event.client is not None and event.ray_origin is not None:
            self.events.submit(PageEvent("action", event.client.client_id,
                                         extra={"scene_click": (tuple(event.ray_origin), tuple(event.ray_direction))}))

    # ---------------------------------------------------------- worker
    def _handle_events(self, batch: Sequence[PageEvent]) -> None:
        for run in merge_slider_runs(batch):
            with self.session.lock:
                if run[0].kind == "slider":
                    self._apply_sliders(run)
                else:
                    self._apply_one(run[-1])  # a run of drags of one handle: the newest
            acks = Counter()
            for ev in run:  # a move counts with the later moves of its slider folded into it (EventWorker)
                if ev.acknowledge:
                    acks[ev.client_id] += 1 + ev.merged
            if acks and run[0].kind != "slider" and not self.session.durable():
                self._flush()  # the pages see the edit at once; its acknowledgement waits for the disk
                if not self.session.wait_durable(DURABLE_WAIT_S):
                    self.session._warn(f"the autosave has not written the last edit after {DURABLE_WAIT_S:.0f} s; "
                                       "it is kept in memory and written as soon as the disk allows")
            if acks:
                self._epoch += 1
                show(self._epoch_md, Md(f"epoch {self._epoch}"))
            for cid, n in acks.items():
                p = self._panels.get(cid)
                if p is not None:
                    p.acknowledge(n, epoch=self._epoch)
            self._flush()

    def _flush(self) -> None:
        """Send what is buffered now, rather than at the end of viser's 1/60 s
        window (a slider move would otherwise wait for it on every update)."""
        self.server.flush()
        for p in list(self._panels.values()):
            try:
                p.client.flush()
            except Exception:  # noqa: BLE001 - a browser that just went
                pass

    def _apply_one(self, ev: PageEvent) -> None:
        if ev.kind == "connect":
            client = ev.extra["client"]
            if ev.client_id not in self.server.get_clients():
                return  # closed before its panel could be built: build nothing
            panel = self._panels[ev.client_id] = ClientPanel(self, client)
            panel.frame(self.scene.frame_points(self.session.design, self.session.poses()), "Iso")
            return
        if ev.kind == "disconnect":
            self._panels.pop(ev.client_id, None)
            return
        if ev.kind == "task":
            ev.run()
            return
        panel = self._panels.get(ev.client_id)
        if panel is None:  # the browser has gone (or its panel is not built yet)
            return
        # One atomic block for the whole action: outside one, viser wakes its event loop for every message
        # (a write to its self-pipe, about 0.5 ms each), and an attach's selection marks on a 256-module
        # design alone were some 70 messages: 25 ms before the page saw anything (bench/bench_web.py).
        with self.server.atomic(), panel.client.atomic():
            if "port_click" in ev.extra:
                panel.on_port_click(*ev.extra["port_click"])
            elif "module_click" in ev.extra:
                panel.on_module_click(ev.extra["module_click"], ev.extra.get("ray"))
            elif "scene_click" in ev.extra:  # on empty space: the selection is cleared
                if not self.scene.ray_hits(self.session.design, self.session.poses(), *ev.extra["scene_click"]):
                    panel.select(None)
            elif ev.run is not None:
                ev.run() if ev.kind == "drag" else panel.run(ev.run)

    def _apply_sliders(self, run: list[PageEvent]) -> None:
        """Apply a run of slider moves as one edit: the newest value of each
        slider wins (they arrived in this order). Then every slider a browser
        moved is brought to the design's value, so no page keeps showing a
        value the design does not have."""
        s = self.session
        design = s.design
        latest: dict[str, tuple[float, int]] = {}  # axis -> (radians, client)
        by_client: dict[int, dict[str, float]] = defaultdict(dict)
        for ev in run:
            panel = self._panels.get(ev.client_id)
            if panel is None:
                continue
            name = panel.slider_axis(ev.key, design)
            if name is None:
                continue
            latest.pop(name, None)
            latest[name] = (float(np.radians(ev.value)), ev.client_id)
            by_client[ev.client_id][name] = latest[name][0]
        if latest:
            values = {n: v for n, (v, _c) in latest.items()}
            origin = next(iter({c for _v, c in latest.values()})) if len({c for _v, c in latest.values()}) == 1 else None
            try:
                s.set_joint_values(values, origin=origin)
            except DesignerError:
                # Merged moves refused: apply each browser's own, so the right page hears why.
                for cid in by_client:
                    mine = {n: v for n, (v, c) in latest.items() if c == cid}
                    if mine:
                        panel = self._panels.get(cid)
                        if panel is not None:
                            panel.run(lambda mine=mine, cid=cid: s.set_joint_values(mine, origin=cid))
        keys: dict[int, set] = defaultdict(set)
        for ev in run:
            keys[ev.client_id].add(ev.key)
        for cid, ks in keys.items():
            panel = self._panels.get(cid)
            if panel is not None:
                panel.show_slider_values(ks)
                for key in ks:  # once this page stops moving the slider: end it on the design's value
                    self.events.schedule(("echo", cid, key), ECHO_AFTER_S, lambda cid=cid, key=key: self._echo(cid, key))

    def _defer(self, key, fn) -> None:
        """Run ``fn`` with the session lock held, a moment from now (housekeeping)."""

        def locked() -> None:
            with self.session.lock:
                fn()

        self.events.schedule(key, TOMBSTONE_S, locked, background=True)

    def _echo(self, cid: int, key) -> None:
        with self.session.lock:
            panel = self._panels.get(cid)
            if panel is not None:
                panel.echo_slider(key)

    # ---------------------------------------------------------- session
    def _on_change(self, change: Change) -> None:
        """Show a change in every view (called with the session lock held, in
        the thread that made the edit). Each view is isolated: one failing is
        reported and the others still show the new design."""
        structure = change.kind == "structure"
        problems: list[str] = []
        # After a structural edit the collision model is rebuilt: that and its
        # first (full) query run off the edit path; a pose change is cheap.
        contacts = [] if structure else self._contacts(change.design, problems)
        with self.server.atomic():
            try:
                if structure:
                    self.scene.sync(change.design, self.session.poses())
                elif change.kind == "environment":
                    self.scene.sync_environment(change.design)
                else:
                    self.scene.set_poses(change.design, self.session.poses())
                if not structure:
                    self.scene.show_collisions({r for c in contacts for r in (c.a, c.b)})
            except Exception as e:  # noqa: BLE001 - a view's bug must not stale the others
                problems.append(f"the 3-D view failed to show the change ({type(e).__name__}: {e})")
            moved = change.moved_axes()
            only = None if moved is None else set(moved)
            text = None if structure else collisions_markdown(change.design, contacts, self._unchecked(change.design))
            for panel in list(self._panels.values()):
                try:
                    panel.refresh(structure=structure, only_axes=only)
                    if text is not None:
                        panel.show_collisions(text)
                    if change.kind != "pose":
                        panel.show_environment()
                except Exception as e:  # noqa: BLE001
                    problems.append(f"a page failed to show the change ({type(e).__name__}: {e})")
        if structure and opens_design(change.description):  # a design opened: framed on every page
            points = self.scene.frame_points(change.design, self.session.poses())
            for panel in list(self._panels.values()):
                try:
                    panel.frame(points, "Iso")
                except Exception:  # noqa: BLE001 - a gone browser
                    pass
        for p in problems:
            self.session._warn(p)
        # The Physics view follows a moment later (at most every PHYSICS_EVERY_S
        # while a slider is dragged): statics and the load chart stay off the edit path.
        self.events.schedule_once(("physics",), PHYSICS_EVERY_S, self._refresh_physics)
        if structure:
            self.refresh_derived()
            self.refresh_collisions()

    def refresh_collisions(self) -> None:
        """The design's collisions, computed off the edit path (a new collision
        model and its first query), then shown: red links and the list."""
        design = self.session.design
        poses = self.session.poses()
        meshes = self.meshes

        def compute():
            cm = collision_model_of(design, meshes)
            return cm.contacts(poses), cm.unchecked_types

        def then(result):
            if isinstance(result, Exception):
                self.session._warn(f"the collision check failed ({type(result).__name__}: {result})")
                return
            if self.session.design is not design:
                return  # another change came meanwhile and was (or will be) checked itself
            contacts, unchecked = result
            with self.session.lock:
                self.scene.show_collisions({r for c in contacts for r in (c.a, c.b)})
                text = collisions_markdown(design, contacts, unchecked)
                for panel in list(self._panels.values()):
                    try:
                        panel.show_collisions(text)
                    except Exception:  # noqa: BLE001 - a gone browser
                        pass
            self._flush()

        self.events.run_off_worker(compute, then)

    # The views that take a while (metrics, the graph picture) are computed
    # off the edit path, without the session lock, and shown when ready.
    def derived_views(self, design: Design) -> tuple[Md, Html] | None:
        """(metrics markdown, graph SVG) of ``design`` if already computed."""
        hit = self._derived
        if hit is None or hit[0] is not design:
            return None
        m, svg, h = hit[1]
        return metrics_markdown({**m, "robot_hash": h, "same_robot_as": self.same_robot_text(h)}), svg

    def same_robot_text(self, h: str | None) -> str:
        """Which example or listed search result is the same robot as the design of hash ``h``."""
        if h is None:
            return "-"
        same = [f"example {name}" for name, (_t, eh) in sorted(self._example_hashes.items()) if eh == h]
        res = self.explorer.known_hashes().get(h)
        if res:
            same.append(res)
        return ", ".join(same) or "none of the examples or search results"

    def _update_example_hashes(self) -> None:
        """Canonical hashes of the examples (each read once, again when its file changes)."""
        from ..explore import canonical_hash
        from ..formats import load

        if not self.examples_dir or not self.examples_dir.is_dir():
            return
        for path in regular_files(self.examples_dir):
            try:
                mtime = path.stat().st_mtime
            except OSError:
                continue
            old = self._example_hashes.get(path.stem)
            if old is not None and old[0] == mtime:
                continue
            try:
                h = canonical_hash(load(path, catalog=self.session.catalog))
            except Exception:  # noqa: BLE001 - an example that does not load is simply not compared
                h = None
            self._example_hashes[path.stem] = (mtime, h)

    def refresh_derived(self) -> None:
        design = self.session.design
        if self.derived_views(design) is not None:
            return
        session = self.session

        def compute():
            from ..explore import canonical_hash

            self._update_example_hashes()
            return session.metrics_of(design), graph_svg(design), canonical_hash(design) if design.modules else None

        def then(result):
            if isinstance(result, Exception):
                self.session._warn(f"the metrics could not be computed ({type(result).__name__}: {result})")
                return
            self._derived = (design, result)
            if self.session.design is not design:
                if self.session.design.modules == design.modules and \
                        self.session.design.connections == design.connections:
                    self._derived = (self.session.design, result)  # the same structure (a pose moved since)
                else:
                    return  # another edit came meanwhile: its own job follows
            self._reshow_derived()

        self.events.run_off_worker(compute, then)

    def _reshow_derived(self) -> None:
        """Send the current design's metrics and graph to every page (if computed)."""
        with self.session.lock:
            views = self.derived_views(self.session.design)
            if views is None:
                return
            for panel in list(self._panels.values()):
                try:
                    panel.show_derived(*views)
                except Exception:  # noqa: BLE001 - a gone browser
                    pass
        self._flush()

    # ------------------------------------------------------- explore
    def _explore_changed(self) -> None:
        """The explorer changed: after a page's action (on the event worker) the
        pages follow at once; a running search's progress, throttled."""
        events = getattr(self, "events", None)
        if events is None:
            return
        if events.on_worker():
            self._show_explore()
        else:
            events.schedule_once(("explore",), EXPLORE_EVERY_S, self._show_explore)

    def _show_explore(self) -> None:
        st = self.explorer.state()
        with self.session.lock:
            if st.task_version != self._explore_task_version:
                self._explore_task_version = st.task_version
                self._show_target_nodes(st.task)
            for panel in list(self._panels.values()):
                try:
                    panel.show_explore()
                except Exception:  # noqa: BLE001 - a gone browser
                    pass
        if st.results != self._explore_results:
            self._explore_results = st.results
            self._reshow_derived()  # 'same robot as' names the results
        self._flush()

    def show_targets(self, shown: bool) -> None:
        """Show or hide the task's targets in the 3-D view (every page)."""
        self.targets_shown = bool(shown)
        with self.session.lock:
            for h in self._target_nodes + self._target_labels:
                h.visible = self.targets_shown
            for panel in list(self._panels.values()):
                try:
                    panel.show_explore()
                except Exception:  # noqa: BLE001
                    pass

    def _show_target_nodes(self, task) -> None:
        """The task's targets as small spheres (radius: the tolerance, at least 4 mm), pose targets with a frame."""
        import viser.transforms as vtf

        for h in self._target_nodes:
            h.remove()  # its label goes with it
        self._target_nodes = []
        self._target_labels = []
        if task is None:
            return
        scene = self.server.scene
        for name, t in zip(task.target_names(), task.targets):
            p = tuple(float(x) for x in t.point)
            base = f"/explore_targets/{name}"
            r = max(t.tolerance, 0.004)
            self._target_nodes.append(scene.add_icosphere(base, radius=r, color=TARGET_COLOR,
                                                          position=p, opacity=0.8, visible=self.targets_shown,
                                                          cast_shadow=False))
            self._target_labels.append(scene.add_label(f"{base}/label", f"target {name}", position=(0.0, 0.0, r + 0.006),
                                                      font_screen_scale=0.8, visible=self.targets_shown))
            if t.pose is not None:
                R = np.asarray(t.pose, dtype=float)[:3, :3]
                self._target_nodes.append(scene.add_frame(f"{base}_frame", axes_length=0.04, axes_radius=0.002,
                                                          wxyz=vtf.SO3.from_matrix(R).wxyz, position=p,
                                                          visible=self.targets_shown))

    def _refresh_physics(self) -> None:
        with self.session.lock:
            views = self.physics_views()
            try:  # the joints over (or near) their torque limit, marked in the 3-D view
                d, summary = self._statics
                self.scene.show_loads(d, summary["load_ratio"] if summary else {})
            except Exception as e:  # noqa: BLE001 - a view's failure is reported, not fatal
                self.session._warn(f"the 3-D view failed to show the joint loads ({type(e).__name__}: {e})")
            for panel in list(self._panels.values()):
                try:
                    panel.show_physics(*views)
                except Exception:  # noqa: BLE001 - a gone browser
                    pass
        self._flush()

    def _contacts(self, design: Design, problems: list[str] | None = None) -> list:
        """The design's colliding pairs at its pose (one query per change)."""
        try:
            return collision_model_of(design, self.meshes).contacts(self.session.poses())
        except Exception as e:  # noqa: BLE001 - a failing check must not stop the views
            if problems is not None:
                problems.append(f"the collision check failed ({type(e).__name__}: {e})")
            return []

    def _unchecked(self, design: Design) -> tuple[str, ...]:
        try:
            return collision_model_of(design, self.meshes).unchecked_types
        except Exception:  # noqa: BLE001
            return ()

    def physics_views(self, design: Design | None = None, contacts: list | None = None) -> tuple[Md, Html]:
        """(Physics markdown, load chart SVG) of the design at its pose."""
        from ..physics import statics_summary

        design = design if design is not None else self.session.design
        contacts = contacts if contacts is not None else self._contacts(design)
        try:
            summary = statics_summary(design) if design.modules else None
        except Exception as e:  # noqa: BLE001 - a failing view is reported, not fatal
            self._statics = (design, None)
            return physics_markdown(design, None, len(contacts), f"{type(e).__name__}: {e}"), Html("")
        self._statics = (design, summary)
        return physics_markdown(design, summary, len(contacts)), load_chart_svg(summary)

    def collisions_text(self) -> Md:
        d = self.session.design
        return collisions_markdown(d, self._contacts(d), self._unchecked(d))

    def _on_warning(self, message: str) -> None:
        for panel in list(self._panels.values()):
            try:
                panel.message(message, warning=True)
            except Exception:  # noqa: BLE001 - a gone browser
                pass

    def wait_idle(self, timeout: float = 10.0, *, timers: bool = True) -> bool:
        """Block until every browser event received so far has been applied,
        with the views computed off the edit path (and, with ``timers``, the
        throttled ones and the end-of-drag echoes)."""
        return self.events.wait_idle(timeout, timers=timers)

    def mark_streams(self) -> tuple[int, dict[int, int]]:
        """Send a marker down the shared stream and each page's own stream, after
        everything sent so far: (shared counter, {client id: page counter}).
        A page that has received both markers has received all of it."""
        with self.session.lock:
            self._epoch += 1
            show(self._epoch_md, Md(f"epoch {self._epoch}"))
            return self._epoch, {cid: p.mark() for cid, p in list(self._panels.items())}

    def stop(self) -> None:
        self.explorer.close()
        self._unsubscribe()
        self._unwarn()
        self.events.stop()
        self.session.flush()
        self.server.stop()
