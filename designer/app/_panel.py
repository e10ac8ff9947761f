"""One browser's control panel: its own selection, the shared design's views.

Every connected browser gets its own panel (``client.gui``) so each has its
own selection; all panels show the same design and are refreshed on every
change. The panel only translates: clicks become ``Session`` edits, a
refused edit becomes a message in the page, and the design stays as it was.

Callbacks only record what the browser did (``DesignerApp.events``); the
app's event worker runs the panel's methods, one event at a time, in the
order the server received them, with the session lock held.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import viser

from ..model import Design, DesignerError, EditError, PortRef, new_design_environment
from ._camera import ViewControls, frame_client
from ._environment_tab import EnvironmentTab
from ._events import PageEvent
from ._explore_tab import ExploreTab
from ._ghost import AttachGhost, PageLabels, port_fit_of
from ._linking import LinkedViews, link_docs
from ._markup import Html, Md, add_html, add_markdown, esc, html_esc, show
from ._views import WORST_SAMPLES, aim_markdown, slider_range, worst_case_markdown

AIM_TABLE_MAX_LINKS = 64
TWIST_OPTIONS = ("0", "1", "2", "3")
NO_MODULE = "(choose a module)"
SLIDER_STEP = 0.5  # degrees
TOAST_SECONDS = {"Done": 4.0, "Refused": 10.0, "Warning": 12.0}
"""How long a notification stays (the status line keeps the message until the design changes)."""
GETTING_STARTED = Md(
    "1. **Look around**: drag in the 3-D view to turn it, scroll to zoom. Green dots are free ports "
    "(grey: nothing fits there).\n"
    "2. **Add a module**: click a green port; in *Build* choose *Module type*, *Its port* and *Twist*, "
    "a ghost shows where it would go (red: it would collide), press **Attach**. (An empty design starts with **Place as new molecule**.)\n"
    "3. **Move it**: drag the sliders in *Joints*, or the tool's handle in *Pose*.\n"
    "4. **Understand it**: *Analysis* shows the AIM, the kinematic graph, the metrics and the torques.\n"
    "5. **Keep it**: *Files* downloads it (design, URDF, MJCF) and opens examples. Every edit can be "
    "undone (**Undo**, Ctrl+Z; Ctrl+K lists the commands).")
SELECTED_COLOR = (255, 190, 0)


@dataclass
class Selection:
    ports: list[PortRef] = field(default_factory=list)  # newest last, at most two
    module: str | None = None


def _write_value(h, value: float, *, force: bool = False) -> None:
    """Set a slider's value from the server and send it to its page, as
    ``h.value = value`` does in viser 1.1.1 but without calling the handle's
    update callbacks: ours are coroutines that ignore the server's own writes,
    and viser schedules each on its event loop (a thread hop per slider per
    page per move, which under load cost more than the move itself).
    ``force`` sends the value even when the server believes the page shows it."""
    from viser._messages import GuiUpdateMessage

    impl = h._impl
    if impl.removed:  # as viser's setter: no message for an element the page no longer has
        return
    value = type(impl.value)(value)
    if impl.value == value and not force:
        return
    impl.gui_api._websock_interface.queue_message(GuiUpdateMessage(impl.uuid, {"value": value}))
    impl.value = value
    impl.update_timestamp = time.time()


class ClientPanel:
    def __init__(self, app: Any, client: viser.ClientHandle):
        """``app``: the DesignerApp that makes the panels (app/_app.py)."""
        self.app = app
        self.client = client
        self.sel = Selection()
        self._lock = threading.RLock()
        self._sliders: dict[tuple[str, int], viser.GuiSliderHandle] = {}
        self._key_of_axis: dict[int, tuple[str, int]] = {}  # axis index -> slider key
        self._slider_sig: dict[str, tuple] = {}  # module -> (type, axis names) its sliders show
        self._folders: dict[str, viser.GuiFolderHandle] = {}
        self._folder_types: dict[str, str] = {}
        self._sel_nodes: list = []
        self._modal = None
        self._acks = 0
        self._mark = 0
        self._worst_running = False
        self._epoch = app._epoch
        self._status: tuple | None = None  # (text, is a problem, design, environment) while it is true
        self._toasts: dict[str, Any] = {}  # "done" / "problem" -> the notification shown
        self.canvas_css: tuple[int, int] | None = None  # the 3-D canvas in CSS px, as the page's script reports it
        self._auto_framed: tuple | None = None  # (points, view, camera pose or None) of the last framing
        self._anchors_at = -1  # SceneView.removals when this page's scene anchors were last removed
        with client.atomic():  # the page gets the panel whole, its callbacks in place
            self._build()

    # ------------------------------------------------------------ layout
    def _build(self) -> None:
        gui = self.client.gui
        app = self.app
        # A hidden counter of handled events: test harnesses wait on it to know
        # that the server has finished with what they sent (designer.testing).
        # It reads "building" until the whole panel has been sent.
        self.ack = add_markdown(gui, Md("building"), visible=False)
        # The status line: a box of fixed height, so a message appearing moves
        # nothing below it (the title is viser's own, above the panel).
        self.status = add_html(gui, self._status_html(None))
        self.linking = LinkedViews(self, gui)  # linked views: a hidden field, its script, the panel's marks
        self.undo_btn = gui.add_button("Undo", icon=viser.Icon.ARROW_BACK_UP, color="gray",
                                       hint="Undo the last edit (Ctrl+Z)")
        self.redo_btn = gui.add_button("Redo", icon=viser.Icon.ARROW_FORWARD_UP, color="gray",
                                       hint="Redo (Ctrl+Shift+Z)")
        with gui.add_folder("Getting started", expand_by_default=not app.session.design.modules):
            self.start_md = add_markdown(gui, GETTING_STARTED)
        # Seven tabs (two rows at most in the panel); the four views of the
        # design's structure and physics share one, as tabs of their own.
        tabs = gui.add_tab_group()
        with tabs.add_tab("Build", icon=viser.Icon.PUZZLE):
            self.selection_md = add_markdown(gui)
            names = tuple(self._types().names)
            first = self._type_for(app.session.design, names[0])  # the open design's own kind (issue 25)
            self._types_shown = frozenset(m.type for m in app.session.design.modules)
            self.type_dd = gui.add_dropdown("Module type", names, initial_value=first)
            self.port_dd = gui.add_dropdown("Its port", self._port_options(first))
            self.twist_dd = gui.add_dropdown("Twist (quarter turns)", self._twist_options(first), initial_value="0")
            self.ghost = AttachGhost(self, gui)  # the attach preview (app/_ghost.py)
            self.attach_btn = gui.add_button("Attach", hint="Attach a new module by 'Its port' to the selected free port")
            self.connect_btn = gui.add_button("Connect selected ports", hint="Join the two selected free ports (closes a loop)")
            self.place_btn = gui.add_button("Place as new molecule", hint="Place a module of this type as the root of a new molecule")
            self.clear_btn = gui.add_button("Clear selection", color="gray")
            self.remove_btn = gui.add_button("Remove selected module", color="red",
                                             hint="Asks first, naming what would float away with it")
            self.view_controls = ViewControls(self, gui)
            self.labels = PageLabels(self, gui)
        self._build_handles = {id(h) for h in (self.type_dd, self.port_dd, self.twist_dd, self.attach_btn,
                                                self.connect_btn, self.place_btn, self.clear_btn, self.remove_btn,
                                                self.labels.names_cb)}
        self._joints_tab = tabs.add_tab("Joints", icon=viser.Icon.ADJUSTMENTS)
        with self._joints_tab:
            self.reset_btn = gui.add_button("Reset pose", color="gray")
            self.random_btn = gui.add_button("Random pose", color="gray")
            self.collisions_md = add_markdown(gui, app.collisions_text())
            self.joints_md = add_markdown(gui)
        with tabs.add_tab("Pose", icon=viser.Icon.HAND_MOVE):
            from ._posing_tab import PosingTab

            self._building_pose = True
            self.posing_tab = PosingTab(self, gui)
            from ._motion_tab import MotionTab

            self.motion_tab = MotionTab(self, gui, self.posing_tab)  # its own folder below the tool's
            self._building_pose = False
        with tabs.add_tab("Analysis", icon=viser.Icon.CHART_BAR):
            views = gui.add_tab_group()
            with views.add_tab("AIM", icon=viser.Icon.TABLE):
                self.aim_md = add_markdown(gui)
            with views.add_tab("Graph", icon=viser.Icon.CHART_DOTS_3):
                self.graph_html = add_html(gui)
                self.graph_dd = gui.add_dropdown("Select module", (NO_MODULE,), initial_value=NO_MODULE,
                                                 hint="Selects the module in the 3-D view and the Build tab")
            with views.add_tab("Metrics", icon=viser.Icon.LIST_NUMBERS):
                self.metrics_md = add_markdown(gui)
            with views.add_tab("Physics", icon=viser.Icon.WEIGHT):
                self.physics_md = add_markdown(gui)
                self.load_chart = add_html(gui)
                self.worst_btn = gui.add_button("Worst case over the workspace", color="gray",
                                                hint=f"Sample {WORST_SAMPLES} collision-free poses for the largest load ratio")
                self.worst_md = add_markdown(gui)
                self.worst_pose_btn = gui.add_button("Show this pose", visible=False,
                                                     hint="Set the design to the worst pose found (one undo step)")
            with views.add_tab("Plan", icon=viser.Icon.LIST_CHECK):
                from ._plan_tab import PlanTab

                self.plan_tab = PlanTab(self, gui)  # a sub-tab: the top row holds seven tabs at most
        with tabs.add_tab("Surroundings", icon=viser.Icon.BOX):
            self.env_tab = EnvironmentTab(self, gui)
        with tabs.add_tab("Explore", icon=viser.Icon.SEARCH):
            self.explore_tab = ExploreTab(self, gui)
        self._explore_handles = {id(h) for h in vars(self.explore_tab).values() if hasattr(h, "_impl")}
        with tabs.add_tab("Files", icon=viser.Icon.FILES):
            labels = app.example_labels()
            names = list(labels.values()) or ["(none)"]
            self.example_dd = gui.add_dropdown("Example", names, initial_value=names[0])
            self.example_md = add_markdown(gui, app.example_description(self._example_name()))
            self.example_btn = gui.add_button("Open example")
            self.upload = gui.add_upload_button("Open file (design or AIM JSON)", mime_type="application/json")
            self.dl_design = gui.add_button("Download design JSON", color="gray", icon=viser.Icon.DOWNLOAD)
            self.dl_aim = gui.add_button("Download AIM JSON", color="gray", icon=viser.Icon.DOWNLOAD)
            self.dl_urdf = gui.add_button("Download URDF", color="gray", icon=viser.Icon.DOWNLOAD,
                                          hint="For ROS and other URDF tools (one file; meshes named by path)")
            self.dl_mjcf = gui.add_button("Download MJCF", color="gray", icon=viser.Icon.DOWNLOAD,
                                          hint="For MuJoCo (one XML file; meshes named by path)")
            self.new_btn = gui.add_button("New empty design", color="orange",
                                          hint="Start from nothing (Undo brings the old design back)")
            self.files_md = add_markdown(gui, app.autosave_note())
        self._commands()

        on = self.on
        on(self.undo_btn, lambda: self.run(lambda: app.session.undo()))
        on(self.redo_btn, lambda: self.run(lambda: app.session.redo()))
        on(self.type_dd, self._on_type_change, "on_update")
        for dd in (self.port_dd, self.twist_dd):
            on(dd, lambda: None, "on_update")  # acknowledged, so a harness knows the choice arrived
        on(self.example_dd, lambda: show(self.example_md, app.example_description(self._example_name())),
           "on_update")
        on(self.graph_dd, self._on_graph_choice, "on_update")
        on(self.attach_btn, self._attach)
        on(self.connect_btn, self._connect)
        on(self.place_btn, self._place)
        on(self.new_btn, lambda: self.run(lambda: app.session.replace(
            Design(catalog=app.session.catalog, environment=new_design_environment()), "new design"),
                                           "new empty design (Undo brings the old one back). First: in the Build "
                                           "tab pick a module type and press 'Place as new molecule'"))
        on(self.remove_btn, self._ask_remove)
        on(self.clear_btn, lambda: self.select(None))
        on(self.reset_btn, lambda: self.run(app.session.reset_pose))
        on(self.random_btn, lambda: self.run(lambda: self.message(app.session.random_pose().describe())))
        on(self.dl_aim, lambda: self.download("design.aim.json", app.session.aim_json))
        on(self.dl_design, lambda: self.download("design.json", app.session.design_json))
        on(self.dl_urdf, lambda: self.download("design.urdf", app.session.urdf))
        on(self.dl_mjcf, lambda: self.download("design.mjcf.xml", app.session.mjcf))
        upload, cid = self.upload, self.client.client_id

        async def record_upload(event) -> None:
            if event.client is not None:
                f = upload.value  # this upload's file, read as it arrives
                app.events.submit(PageEvent("action", cid, run=lambda: self._on_upload(f),
                                            prepare=lambda: app.session.read_upload(f.content, f.name)))

        upload.on_upload(record_upload)
        on(self.example_btn, self._open_example)
        on(self.worst_btn, self._start_worst_case)
        on(self.worst_pose_btn, self._show_worst_pose)
        self.refresh(structure=True)
        self.show_physics(*app.physics_views())
        self.acknowledge(0)  # the panel is complete (messages to a page arrive in order)

    def _port_options(self, type_name: str) -> tuple[str, ...]:
        return tuple(str(p) for p in self._types()[type_name].port_numbers)

    def _types(self):
        """The module types the Build tab offers: the open design's catalog (the session's, plus a
        module set the design brought, such as IMPROV's)."""
        d = self.app.session.design
        return d.catalog if d.catalog is not None else self.app.session.catalog

    def _twist_options(self, type_name: str) -> tuple[str, ...]:
        """The twists the type allows (IMPROV's: only 0), not always 0-3."""
        return tuple(str(k) for k in self._types()[type_name].twists if str(k) in TWIST_OPTIONS)

    def _type_for(self, d, current: str) -> str:
        """The Module type to offer for design ``d``: ``current`` when the design has a module of it
        (or none at all), else its most common module type (an IMPROV arm offers IMPROV, not robmat)."""
        from collections import Counter

        counts = Counter(m.type for m in d.modules if m.type in d.catalog)
        if not counts or current in counts:
            return current
        return sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))[0][0]

    def _on_type_change(self) -> None:
        opts = self._port_options(self.type_dd.value)
        self.port_dd.options = opts
        if self.port_dd.value not in opts:
            self.port_dd.value = opts[0]
        twists = self._twist_options(self.type_dd.value)
        if tuple(self.twist_dd.options) != twists:
            self.twist_dd.options = twists
        if self.twist_dd.value not in twists:
            self.twist_dd.value = twists[0]

    def _commands(self) -> None:
        """Keyboard shortcuts, through viser's command palette (Ctrl+K lists
        them; a key pressed in a text field stays the field's)."""
        gui, app, cid = self.client.gui, self.app, self.client.client_id
        for label, key, mod, fn in (
                ("Undo", "Z", "cmd/ctrl", lambda: app.session.undo()),
                ("Redo", "Z", "cmd/ctrl+shift", lambda: app.session.redo()),
                ("Redo", "Y", "cmd/ctrl", lambda: app.session.redo()),
                ("Clear selection", None, None, lambda: self.select(None))):
            cmd = gui.add_command(label, hotkey=key, modifier=mod)

            async def record(event, fn=fn) -> None:
                app.events.submit(PageEvent("action", cid, run=fn))

            cmd.on_trigger(record)

    def _example_name(self) -> str | None:
        """The file name (stem) of the example the dropdown shows."""
        labels, value = self.app.example_labels(), self.example_dd.value
        return next((n for n, lab in labels.items() if lab == value), value if value in labels else None)

    def _on_graph_choice(self) -> None:
        m = self.graph_dd.value
        if m == NO_MODULE:
            return
        self.graph_dd.value = NO_MODULE  # a command, not a state: choosing the same module again selects it again
        if not self.app.session.design.has_module(m):
            self.message(f"module {m} is no longer in the design", error=True)
            return
        self.on_module_click(m)

    # ----------------------------------------------------------- actions
    def on(self, handle, fn, method: str = "on_click") -> None:
        """Register ``fn()`` to run on the event worker when the browser uses ``handle``.

        The callback is ``async`` so viser runs it on its event loop in the
        order messages arrive; it only records the event."""
        app, cid = self.app, self.client.client_id
        if handle not in (self.undo_btn, self.redo_btn):
            inner, pose = fn, getattr(self, "_building_pose", False)

            def fn():  # a control of another tab than Pose: the tool handle hides (PosingTab.left_tab)
                if not pose:
                    self.posing_tab.left_tab()
                build = id(handle) in self._build_handles
                if not build:  # another tab than Build: the attach ghost goes
                    self.ghost.left_tab()
                if id(handle) not in self._explore_handles:  # another tab than Explore: its 3-D preview goes
                    self.explore_tab.hide_preview()
                inner()
                if build:
                    self.ghost.used()

        async def record(event) -> None:
            if getattr(event, "client", None) is None:  # our own write from Python
                return
            app.events.submit(PageEvent("action", cid, run=fn))

        getattr(handle, method)(record)

    def acknowledge(self, n: int = 1, epoch: int | None = None) -> None:
        """Count ``n`` handled browser events in the page's hidden counter
        (with the shared counter's value that follows their scene changes)."""
        with self._lock:
            self._acks += n
            if epoch is not None:
                self._epoch = epoch
            self._write_counter()

    def _write_counter(self) -> None:
        show(self.ack, Md(f"ack {self._acks} epoch {self._epoch} mark {self._mark} client {self.client.client_id}"))

    def mark(self) -> int:
        """Bump the page's marker (see DesignerApp.mark_streams); returns it."""
        with self._lock:
            self._mark += 1
            self._write_counter()
            return self._mark

    def message(self, text: str, *, error: bool = False, warning: bool = False) -> None:
        """Show a message in this browser: a notification and the status line.
        ``error``: an edit was refused; ``warning``: something went wrong
        around an edit that was made (a view, the autosave).

        Notifications close themselves (TOAST_SECONDS) and do not pile up: a
        new one replaces the last of its kind (done / refused or warning). The
        status line says the message until the design changes again."""
        self._status = (text, error or warning, self.app.session.design, self.app.session.design.environment)
        show(self.status, self._status_html(text, error or warning))
        title, color = ("Refused", "red") if error else ("Warning", "yellow") if warning else ("Done", "green")
        kind = "done" if title == "Done" else "problem"
        old = self._toasts.pop(kind, None)
        if old is not None:
            try:
                old.remove()
            except Exception:  # noqa: BLE001 - closed by the user or already gone
                pass
        self._toasts[kind] = self.client.add_notification(title, text, color=color, with_close_button=True,
                                                          auto_close_seconds=TOAST_SECONDS[title])

    def _expire_status(self) -> None:
        """After the design (or its surroundings) changed: a message about an
        earlier state gives way to a line about this one."""
        if self._status is None:
            return
        d = self.app.session.design
        if self._status[2] is d and self._status[3] is d.environment:
            return
        self._status = None
        show(self.status, self._status_html(None))

    def _status_html(self, text: str | None, error: bool = False) -> Html:
        """The status line: the message as text (messages quote what the user
        typed or a file held: never markup), or a line on what to do now."""
        if text is None:
            d = self.app.session.design
            text = ("The design is empty: in Build, pick a module type and press 'Place as new molecule'."
                    if not d.modules else "Ready: click a green port to attach there, or a module to select it.")
        style = ("height:3.9em;overflow-y:auto;font-size:0.85em;line-height:1.3em;padding:0.2em 0.4em;"
                 "border-radius:4px;" + ("background:#fdecea;color:#8a1c12" if error else "background:#f1f3f5"))
        return (Html(f'<div class="designer-status" style="{style}">{"⚠ " if error else ""}') + link_docs(html_esc(text))
                + Html("</div>"))

    def run(self, fn, done: str | None = None) -> bool:
        try:
            fn()
        except DesignerError as e:
            self.message(str(e), error=True)
            return False
        except Exception as e:  # never fail silently in a browser event
            import traceback

            traceback.print_exc()
            self.message(f"internal error ({type(e).__name__}: {e}); the design is unchanged", error=True)
            return False
        if done:
            self.message(done)
        return True

    def _attach(self) -> None:
        if not self.sel.ports:
            self.message("select a free port first (click a green port marker)", error=True)
            return
        to = self.sel.ports[-1]
        t, port, k = self.type_dd.value, int(self.port_dd.value), int(self.twist_dd.value)
        result = []

        def edit():
            result.append(self.app.session.attach(t, port, to, twist=k).modules[-1].id)

        if self.run(edit):
            new = result[0]
            self.sel = Selection(module=new)
            self._show_selection()
            self.message(f"attached {new} ({t}) by port {port} to {to}, twist {k}")

    def _place(self) -> None:
        t = self.type_dd.value
        result = []
        if self.run(lambda: result.append(self.app.session.place(t).modules[-1].id)):
            self.sel = Selection(module=result[0])
            self._show_selection()
            self.message(f"placed {result[0]} ({t}) as the root of a new molecule")

    def _connect(self) -> None:
        if len(self.sel.ports) < 2:
            self.message("select two free ports to connect (click two green port markers)", error=True)
            return
        a, b = self.sel.ports[-2:]
        k = int(self.twist_dd.value)
        if self.run(lambda: self.app.session.connect(a, b, twist=k)):
            self.sel = Selection()
            self._show_selection()
            self.message(f"connected {a} to {b}, twist {k}")

    def _ask_remove(self) -> None:
        m = self.sel.module
        if m is None:
            self.message("select a module first (click it in the 3-D view)", error=True)
            return
        try:
            plan = self.app.session.removal_plan(m)
        except DesignerError as e:
            self.message(str(e), error=True)
            return
        if self._modal is not None:
            self._modal.close()
        gui = self.client.gui
        with gui.add_modal("Remove module") as modal:
            extra = [x for x in plan if x != m]
            text = Md(f"Remove **{esc(m)}**" + (f" and what would float away with it: **{esc(', '.join(extra))}**?"
                                                if extra else "?"))
            add_markdown(gui, text)
            ok = gui.add_button("Remove", color="red")
            cancel = gui.add_button("Cancel")
        self._modal = modal

        def confirm():
            modal.close()
            self._modal = None
            session = self.app.session

            def edit():
                with session.lock:  # someone else may have edited since the question
                    now = session.removal_plan(m)
                    if now != plan:
                        raise EditError(f"the design changed meanwhile: removing {m} would now take "
                                        f"{', '.join(now)}; nothing was removed, ask again")
                    session.remove(m)

            if self.run(edit):
                self.sel = Selection()
                self._show_selection()
                self.message(f"removed {', '.join(plan)}")

        def dismiss():
            modal.close()
            self._modal = None

        self.on(ok, confirm)
        self.on(cancel, dismiss)

    def download(self, name: str, producer) -> None:
        try:
            content = producer()
        except DesignerError as e:
            self.message(str(e), error=True)
            return
        self.client.send_file_download(name, content.encode())

    def _on_upload(self, f) -> None:
        if self.run(lambda: self.app.session.load_bytes(f.content, f.name)):
            self.select(None)
            self.message(self._opened(f.name))

    def _open_example(self) -> None:
        name = self._example_name()
        if name is None:
            self.message(f"no example {self.example_dd.value!r}", error=True)
            return
        if self.run(lambda: self.app.open_example(name)):
            self.select(None)
            self.message(self._opened(f"example {name}"))

    def _opened(self, what: str) -> str:
        """'opened X', and a word when the design stands on no floor (a file
        from before surroundings existed loads as it was: the user chooses)."""
        d = self.app.session.design
        env = d.environment
        if d.modules and (env is None or env.floor is None):
            return f"opened {what}; it stands on no floor: the Surroundings tab adds one"
        if not d.modules:
            return f"opened {what}: it is empty; in Build, pick a module type and press 'Place as new molecule'"
        return f"opened {what}"

    def slider_axis(self, key: tuple[str, int], design: Design) -> str | None:
        """The design's axis name for slider ``key`` (module id, axis index), if it still exists."""
        if not design.has_module(key[0]) or key not in self._sliders:
            return None
        s = design.layout.axis_slices[key[0]]
        if key[1] >= s.stop - s.start:
            return None
        return design.layout.axis_names[s.start + key[1]]

    # --------------------------------------------------------- selection
    def on_port_click(self, module: str, port: int) -> None:
        ref = PortRef(module, port)
        d = self.app.session.design
        if not d.has_module(module) or d.connection_at(ref) is not None:
            # Clicked just as another edit took the port (its marker was still on the page).
            self.message(f"port {ref} is no longer free (another edit just used it)", error=True)
            return
        with self._lock:
            ports = [p for p in self.sel.ports if p != ref] + [ref]
            self.sel = Selection(ports=ports[-2:], module=None)
            self._show_selection()
            self.ghost.used()  # a port chosen: its ghost shows, whichever tab was used last

    def on_module_click(self, module: str, ray=None) -> None:
        """A click on a module's mesh; one whose ray passes a free port's marker
        (sunk in its face or partly behind a neighbour) selects the port."""
        if ray is not None:
            s = self.app.session
            hit = self.app.scene.port_on_ray(s.design, s.poses(), *ray)
            if hit is not None:
                self.on_port_click(*hit)
                return
        with self._lock:
            self.sel = Selection(module=module)
            self._show_selection()

    def select(self, sel: Selection | None) -> None:
        with self._lock:
            if sel is None:
                self.linking.unpin()
            self.sel = sel or Selection()
            self._show_selection()

    def _show_selection(self) -> None:
        d = self.app.session.design
        # Drop selections that no longer exist or are no longer free.
        self.sel.ports = [p for p in self.sel.ports if d.has_module(p.module) and d.connection_at(p) is None
                          and p.port in d.type_of(p.module).port_numbers]
        if self.sel.module and not d.has_module(self.sel.module):
            self.sel.module = None
        lines = []
        if self.sel.ports:
            lines.append("Selected port" + ("s: " if len(self.sel.ports) > 1 else ": ") +
                         ", ".join(f"**{esc(p)}**" for p in self.sel.ports))
            why = port_fit_of(self.app).why(d, self.sel.ports[-1])
            if why:
                lines.append(f"Nothing can be attached at {esc(self.sel.ports[-1])} (its marker is grey): {esc(why)}.")
        if self.sel.module:
            lines.append(f"Selected module: **{esc(self.sel.module)}** ({esc(d.module(self.sel.module).type)})")
        if not lines:
            lines.append("Nothing selected: click a green port marker to attach there, or a module to select it."
                         if d.modules else "The design is empty: pick a module type and press *Place as new molecule*.")
        show(self.selection_md, Md("\n\n".join(lines)))
        for h in self._sel_nodes:
            h.remove()
        self._sel_nodes = []
        scene, cs = self.app.scene, self.client.scene
        # viser 1.1.1 gave this page's marks virtual anchors for their link frames
        # (/design, /design/m1:base, ...): a removed link's frame would stay on this
        # page as an empty anchor, so they are removed once a link frame has gone.
        # Only then: made again, a mark's anchors are one message per level of the
        # tree above it, most of a selection's cost on a large design (bench_web).
        anchors_removed = scene.removals != self._anchors_at
        if anchors_removed:
            anchor = getattr(cs, "_handle_from_node_name", {}).get("/design")
            if anchor is not None:
                anchor.remove()
            self._anchors_at = scene.removals
        for p in self.sel.ports:  # under the port's link frame, so it follows the link at its live pose
            t = d.type_of(p.module)
            frame = scene.link_frame(p.module, t.port(p.port).link)
            if frame is None:
                continue
            T = t.port(p.port).matrix
            self._sel_nodes.append(cs.add_icosphere(
                f"{frame}/port{p.port}_selected", radius=0.011, color=SELECTED_COLOR,
                position=T[:3, 3] + T[:3, 2] * 0.007, opacity=0.6, subdivisions=1))
        if self.sel.module:  # a tinted hull around each of its links: this page's own highlight
            for spec in d.type_of(self.sel.module).links:
                frame = scene.link_frame(self.sel.module, spec.name)
                hull = scene.hull(spec.mesh) if spec.mesh and frame else None
                if hull is not None:
                    self._sel_nodes.append(cs.add_mesh_simple(f"{frame}/selected_highlight", *hull,
                                                              color=SELECTED_COLOR, opacity=0.45,
                                                              cast_shadow=False, receive_shadow=False))
        named = list(dict.fromkeys(([self.sel.module] if self.sel.module else []) + [p.module for p in self.sel.ports]))
        self._sel_nodes += self.labels.make(d, named, self.sel.ports)  # names and port numbers, none over another
        self.ghost.update()
        self.linking.after_selection_marks(anchors_removed)  # drawn again if the anchors went; marked in the panel

    # ------------------------------------------------------------ refresh
    def refresh(self, *, structure: bool, only_axes: set[str] | None = None) -> None:
        """Show the session's current design in this panel (its messages
        grouped: one wake-up of viser's sender per page, not one per value)."""
        with self._lock, self.client.atomic():
            s = self.app.session
            d = s.design
            self.undo_btn.disabled = not s.can_undo()
            self.redo_btn.disabled = not s.can_redo()
            if structure:
                lay = d.layout  # its sizes: the matrix itself is built only to be shown (or downloaded)
                n_links, n_joints = len(lay.links), len(lay.joints)
                if n_links == 0:
                    show(self.aim_md, Md("*empty design*"))
                elif n_links <= AIM_TABLE_MAX_LINKS:
                    show(self.aim_md, Md(f"**AIM** ({n_links} links x {n_joints} joints)\n\n") + aim_markdown(s.aim()))
                else:
                    show(self.aim_md, Md(f"**AIM**: {n_links} x {n_joints}, too large to show "
                                         "as a table here; download it as AIM JSON from the Files tab."))
                views = self.app.derived_views(d)
                if views is not None:
                    self.show_derived(*views)
                else:  # computed off the edit path; shown when ready (DesignerApp.refresh_derived)
                    self.app.refresh_derived()
                self._sync_sliders(d)
                self.linking.structure_changed()
                self._show_selection()
                self._expire_status()
                types = frozenset(m.type for m in d.modules)
                names = tuple(self._types().names)
                if tuple(self.type_dd.options) != names:  # a design that brought its own module set
                    self.type_dd.options = names
                    if self.type_dd.value not in names:
                        self.type_dd.value = names[0]
                        self._on_type_change()
                if types and not types & self._types_shown:  # another kind of design was opened
                    chosen = self._type_for(d, self.type_dd.value)
                    if chosen != self.type_dd.value:
                        self.type_dd.value = chosen
                        self._on_type_change()
                self._types_shown = types
                opts = (NO_MODULE, *(m.id for m in d.modules))
                if tuple(self.graph_dd.options) != opts:
                    self.graph_dd.options = opts
            self._set_slider_values(d, None if structure else only_axes)
            self.posing_tab.show(structure=structure)
            port_fit_of(self.app).request(d)
            if not structure:
                self.ghost.update()  # it follows the pose
                self.labels.pose_changed()
            self.motion_tab.show(structure=structure)

    def _sync_sliders(self, d) -> None:
        """One folder of sliders per module with joint axes; only modules whose
        type or axis names changed are touched (an edit elsewhere costs a
        look at each module, not at each slider)."""
        gui = self.client.gui
        lay = d.layout
        names = lay.axis_names
        for mid in list(self._folders):
            if not d.has_module(mid) or self._folder_types.get(mid) != d.module(mid).type:
                for key in [k for k in self._sliders if k[0] == mid]:
                    self._sliders.pop(key).remove()
                self._folders.pop(mid).remove()
                self._folder_types.pop(mid, None)
                self._slider_sig.pop(mid, None)
        q = None
        for m in d.modules:
            s = lay.axis_slices[m.id]
            if s.stop == s.start:
                continue
            sig = (m.type, names[s])
            if self._slider_sig.get(m.id) == sig:
                continue
            if q is None:
                q = d.q_vector()
            if m.id not in self._folders:
                with self._joints_tab:
                    self._folders[m.id] = gui.add_folder(f"{m.id} ({m.type})", expand_by_default=len(d.modules) <= 8)
                self._folder_types[m.id] = m.type
            lim = d.catalog[m.type].axis_limits
            for k in range(s.stop - s.start):
                key = (m.id, k)
                label = names[s.start + k]
                h = self._sliders.get(key)
                if h is None:
                    lo, hi, v0 = slider_range(np.degrees(lim[k]), float(np.degrees(q[s.start + k])), SLIDER_STEP)
                    with self._folders[m.id]:
                        h = gui.add_slider(label, min=lo, max=hi, step=SLIDER_STEP, initial_value=v0)
                    self._bind_slider(h, key)
                    self._sliders[key] = h
                elif h.label != label:
                    h.label = label
            self._slider_sig[m.id] = sig
        self._key_of_axis = {lay.axis_slices[mid].start + k: (mid, k) for (mid, k) in self._sliders}
        text = f"{len(self._sliders)} joint axes, in degrees." if self._sliders else "No joint axes."
        loops = [c for c in self.app.session_model().chords if not c.rigid]
        if loops:
            text += (" This design has a closed chain: moving a slider holds that axis and the "
                     "other loop axes follow so the loop stays closed.")
        show(self.joints_md, Md(text))

    def _bind_slider(self, h, key: tuple[str, int]) -> None:
        app, cid = self.app, self.client.client_id

        async def record(event) -> None:
            if event.client is None:  # our own write from Python
                return
            # The value this message carried, read now, in arrival order.
            app.events.submit(PageEvent("slider", cid, key=key, value=float(h.value)))

        h.on_update(record)

    def _set_slider_values(self, d, only_axes: set[str] | None = None, keys=None) -> None:
        """Make the page's sliders show ``d``'s values (only ``only_axes`` /
        ``keys`` if given). A slider this browser has just moved, whose move
        is still queued, is left alone: its own move is applied next."""
        q = np.degrees(d.q_vector())
        lay = d.layout
        pending = self.app.events.pending
        cid = self.client.client_id
        if keys is None and only_axes is not None:  # only the sliders of the axes that moved
            index = {n: i for i, n in enumerate(lay.axis_names)} if len(only_axes) > 8 else None
            keys = []
            for a in only_axes:
                i = index.get(a) if index is not None else (lay.axis_names.index(a) if a in lay.axis_names else None)
                if i is None:
                    continue
                keys.append(self._key_of_axis.get(i))
            keys = [k for k in keys if k is not None]
        for key in (self._sliders if keys is None else keys):
            h = self._sliders.get(key)
            mid, k = key
            if h is None or not d.has_module(mid):
                continue
            s = lay.axis_slices[mid]
            if k >= s.stop - s.start:
                continue
            i = s.start + k
            if only_axes is not None and lay.axis_names[i] not in only_axes:
                continue
            v = float(q[i])
            if abs(h.value - v) > 1e-6 and not pending(cid, key):
                _write_value(h, v)

    def show_port_fit(self) -> None:
        """Which free ports take a module changed (app/_ghost.py): say why at a selected port."""
        with self._lock:
            if self.sel.ports:
                self._show_selection()

    def frame(self, points, view: str | None = None):
        """Frame ``points`` in this page's free view (``_camera.frame_client``, at the canvas size the page
        reported); remembered, so that a canvas report arriving later frames them again."""
        pose = frame_client(self.client, points, view, self.canvas_css)
        self._auto_framed = (points, view, pose)
        return pose

    def canvas_reported(self, width: int, height: int) -> None:
        """The page's script says its canvas's CSS size (at load and when it changes): a framing made
        before (at the drawing buffer's size, or none yet) is made again if the camera is still where it
        put it; the labels are sorted out again for the new size."""
        if self.canvas_css == (width, height):
            return
        self.canvas_css = (width, height)
        last = self._auto_framed
        if last is not None:
            points, view, pose = last
            cam = self.client.camera
            try:
                here = np.asarray(cam.position, float), np.asarray(cam.look_at, float)
            except AssertionError:
                here = None
            still = pose is None or (here is not None and np.allclose(here[0], pose.position, atol=1e-4)
                                     and np.allclose(here[1], pose.look_at, atol=1e-4))
            if still:
                self.frame(points, view)
        self.relabel()

    def relabel(self) -> None:
        """The page's camera (or the pose) stopped moving: sort its labels out again."""
        with self._lock, self.client.atomic():
            self._show_selection()

    def show_derived(self, metrics_text: Md, graph: Html) -> None:
        with self._lock:
            show(self.metrics_md, metrics_text)
            show(self.graph_html, graph)

    def show_physics(self, text: Md, chart: Html) -> None:
        with self._lock:
            show(self.physics_md, text)
            show(self.load_chart, chart)

    def _start_worst_case(self) -> None:
        """Sample the workspace for the worst load in the background; the page
        stays usable and shows the result when it is there."""
        if self._worst_running:
            self.message("the worst case is being sampled already", error=True)
            return
        from ..physics import worst_load

        design = self.app.session.design
        self._worst_running = True
        show(self.worst_md, Md(f"Sampling {WORST_SAMPLES} collision-free poses..."))
        app, cid = self.app, self.client.client_id

        def work():
            try:
                result, err = worst_load(design, WORST_SAMPLES, rng=0, collision_free=True), None
            except Exception as e:  # noqa: BLE001 - shown in the page
                result, err = None, f"{type(e).__name__}: {e}"
            app.events.submit(PageEvent("action", cid, run=lambda: self._show_worst_case(design, result, err),
                                        acknowledge=False))

        threading.Thread(target=work, name="worst-case", daemon=True).start()

    def _show_worst_case(self, design, result, err) -> None:
        self._worst_running = False
        now = self.app.session.design
        show(self.worst_md, worst_case_markdown(design, result, err, now))
        ok = not err and result is not None and result.get("pose") is not None and \
            (now.modules, now.connections) == (design.modules, design.connections)
        self._worst = (design, result) if ok else None
        self.worst_pose_btn.visible = ok

    def _show_worst_pose(self) -> None:
        """Set the design to the worst pose the sampling found (undoable)."""
        worst = getattr(self, "_worst", None)
        d = self.app.session.design
        if worst is None or (d.modules, d.connections) != (worst[0].modules, worst[0].connections):
            self.worst_pose_btn.visible = False
            self.message("the design has changed since the worst case was sampled: sample it again", error=True)
            return
        pose = {a: float(v) for a, v in worst[1]["pose"].items()}
        s = self.app.session
        if self.run(lambda: s.apply(lambda dd: dd.set_joint_values(pose), "show the worst pose", kind="pose",
                                    origin=self.client.client_id, axes=tuple(pose), coalesce=False)):
            self.message(f"the design is at the worst pose found ({worst[1]['axis']} at "
                         f"{worst[1]['max_load_ratio'] * 100:.0f} % of its limit); Undo goes back")

    def show_environment(self) -> None:
        with self._lock:
            self.env_tab.show()
            self._expire_status()

    def show_explore(self) -> None:
        with self._lock:
            self.explore_tab.show()

    def show_collisions(self, text: Md) -> None:
        with self._lock:
            show(self.collisions_md, text)

    def echo_slider(self, key: tuple[str, int]) -> None:
        """Send the design's value of slider ``key`` to this page even if the
        server believes the page already shows it: a value the server wrote
        while the page's own move was on its way may have arrived after that
        move, and the server cannot tell. Run once a page has stopped moving
        the slider, so every drag ends on the design's value."""
        with self._lock:
            h = self._sliders.get(key)
            d = self.app.session.design
            name = self.slider_axis(key, d)
            if h is None or name is None or self.app.events.pending(self.client.client_id, key):
                return
            v = float(np.degrees(d.q_vector()[d.layout.axis_names.index(name)]))
            _write_value(h, v, force=True)  # sent even when the server believes the page shows it

    def show_slider_values(self, keys) -> None:
        """Bring the given sliders to the design's values (after a merged move)."""
        with self._lock, self.client.atomic():
            self.posing_tab.left_tab()  # the Joints tab was used
            self.ghost.left_tab()
            self._set_slider_values(self.app.session.design, keys=list(keys))
            self.linking.dragging(keys)
