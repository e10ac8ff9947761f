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
from typing import TYPE_CHECKING

import numpy as np
import viser

from ..core import Design, DesignerError, EditError, PortRef
from ..core._environment import new_design_environment
from ._environment_tab import EnvironmentTab
from ._events import PageEvent
from ._explore_tab import ExploreTab

if TYPE_CHECKING:
    from ._app import DesignerApp

AIM_TABLE_MAX_LINKS = 64
TWIST_OPTIONS = ("0", "1", "2", "3")


@dataclass
class Selection:
    ports: list[PortRef] = field(default_factory=list)  # newest last, at most two
    module: str | None = None


def metrics_markdown(m: dict) -> str:
    rows = ["| metric | value |", "|---|---|"]
    for k, v in m.items():
        if k == "repeated_pattern":
            v = "none" if v is None else f"{v['copies']} copies of a {v['unit_modules']}-module unit ({', '.join(v['unit_types'])})"
        elif isinstance(v, dict):
            v = ", ".join(f"{a}: {b}" for a, b in v.items()) or "none"
        elif isinstance(v, list):
            v = ", ".join(map(str, v)) or "none"
        rows.append(f"| {k} | {v} |")
    return "\n".join(rows)


COLLISIONS_SHOWN = 6
WORST_SAMPLES = 2000
CHART_AXES = 36


def physics_markdown(design: Design, summary: dict | None, n_contacts: int, error: str | None = None) -> str:
    if error:
        return f"**Physics**: could not be computed ({error})"
    if not design.modules or summary is None:
        return "**Physics**: the design is empty."
    lines = [f"**Mass**: {summary['mass_kg']:.3f} kg"]
    worst, ratio = summary["worst_axis"], summary["max_load_ratio"]
    if worst is None:
        lines.append("**Load**: no joint axis gives a torque limit.")
    else:
        over = [a for a, r in summary["load_ratio"].items() if r is not None and r > 1]
        verdict = "it cannot hold this pose" if over else "it holds this pose"
        lines.append(f"**Worst axis**: {worst}, {ratio * 100:.0f} % of its torque limit "
                     f"({summary['gravity_torques'][worst]:+.3f} N m); {verdict}"
                     + (f" ({len(over)} axes over their limit)" if over else ""))
    lines.append(f"**Collisions**: {n_contacts or 'none'}")
    return "\n\n".join(lines)


def _ratio_color(r: float) -> str:
    if r >= 1.0:
        return "#d62728"
    if r >= 0.8:
        return "#ff7f0e"
    if r >= 0.5:
        return "#e6c229"
    return "#2ca02c"


def load_chart_svg(summary: dict | None) -> str:
    """Bars of |tau| / tau_max per axis (the largest first when there are
    many), coloured by how close each is to its limit; a line at 100 %."""
    if not summary:
        return ""
    items = [(a, r) for a, r in summary["load_ratio"].items() if r is not None]
    if not items:
        return ""
    note = ""
    if len(items) > CHART_AXES:
        note = f"the {CHART_AXES} most loaded of {len(items)} axes"
        items = sorted(items, key=lambda x: -x[1])[:CHART_AXES]
    top = max(1.2, max(r for _, r in items) * 1.05)
    bar, gap, left, h = 14, 4, 70, 18 * len(items) + 30
    width = 320
    scale = (width - left - 10) / top
    rows = []
    for k, (a, r) in enumerate(items):
        y = 10 + k * (bar + gap)
        w = max(1.0, min(r, top) * scale)
        rows.append(f'<text x="{left - 4}" y="{y + bar - 3}" text-anchor="end" font-size="11">{a}</text>'
                    f'<rect x="{left}" y="{y}" width="{w:.1f}" height="{bar}" fill="{_ratio_color(r)}"/>'
                    f'<text x="{left + w + 3:.1f}" y="{y + bar - 3}" font-size="10">{r * 100:.0f}%</text>')
    x1 = left + scale
    rows.append(f'<line x1="{x1:.1f}" y1="4" x2="{x1:.1f}" y2="{h - 14}" stroke="#444" stroke-dasharray="3,2"/>'
                f'<text x="{x1:.1f}" y="{h - 2}" text-anchor="middle" font-size="10">100% of the limit</text>')
    head = f'<div style="font-size:11px">Load ratio |tau| / tau_max{" (" + note + ")" if note else ""}</div>'
    return (f'{head}<svg class="load-chart" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{h}" '
            f'viewBox="0 0 {width} {h}">{"".join(rows)}</svg>')


def worst_case_markdown(design: Design, result: dict | None, error: str | None, now: Design) -> str:
    if error:
        return f"Worst case: could not be sampled ({error})"
    if result is None or result.get("max_load_ratio") is None:
        return "Worst case: no joint axis gives a torque limit (or no collision-free sample)."
    stale = "" if (now.modules, now.connections) == (design.modules, design.connections) else \
        " (for the design as it was when you pressed the button)"
    skipped = result.get("n_colliding")
    pose = ", ".join(f"{a} {np.degrees(v):.0f} deg" for a, v in list(result["pose"].items())[:12])
    return (f"**Worst case{stale}**: {result['axis']} at {result['max_load_ratio'] * 100:.0f} % of its limit "
            f"({result['torque_nm']:+.3f} N m) over {result['n_evaluated']} poses"
            + (f" ({skipped} colliding ones skipped)" if skipped else "") + f".\n\nPose: {pose}"
            + (" ..." if len(result["pose"]) > 12 else ""))


def collisions_markdown(design: Design, contacts, unchecked: tuple[str, ...] = ()) -> str:
    """The page's collision line: none, or the pairs (deepest first) with depths."""
    note = f" (not checked: {', '.join(unchecked)}, which give no collision shapes)" if unchecked else ""
    if not contacts:
        return f"**Collisions**: none{note}"
    lines = [f"**Collisions**: {len(contacts)} pair{'s' if len(contacts) > 1 else ''} interpenetrate{note}"]
    for c in contacts[:COLLISIONS_SHOWN]:
        lines.append(f"- {c.describe(design)}")
    if len(contacts) > COLLISIONS_SHOWN:
        lines.append(f"- ... and {len(contacts) - COLLISIONS_SHOWN} more")
    return "\n".join(lines)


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
    def __init__(self, app: "DesignerApp", client: viser.ClientHandle):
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
        self._build()

    # ------------------------------------------------------------ layout
    def _build(self) -> None:
        gui = self.client.gui
        app = self.app
        cat = app.session.catalog
        # A hidden counter of handled events: test harnesses wait on it to know
        # that the server has finished with what they sent (designer.testing).
        # It reads "building" until the whole panel has been sent.
        self.ack = gui.add_markdown("building", visible=False)
        self.status = gui.add_markdown(self._status_text(None))
        with gui.add_folder("Edit", expand_by_default=True):
            self.undo_btn = gui.add_button("Undo", icon=viser.Icon.ARROW_BACK_UP)
            self.redo_btn = gui.add_button("Redo", icon=viser.Icon.ARROW_FORWARD_UP)
        tabs = gui.add_tab_group()
        with tabs.add_tab("Build", icon=viser.Icon.PUZZLE):
            self.selection_md = gui.add_markdown("")
            self.type_dd = gui.add_dropdown("Module type", cat.names, initial_value=cat.names[0])
            self.port_dd = gui.add_dropdown("Its port", self._port_options(cat.names[0]))
            self.twist_dd = gui.add_dropdown("Twist (quarter turns)", TWIST_OPTIONS, initial_value="0")
            self.attach_btn = gui.add_button("Attach", hint="Attach a new module by 'Its port' to the selected free port")
            self.connect_btn = gui.add_button("Connect selected ports", hint="Join the two selected free ports (closes a loop)")
            self.place_btn = gui.add_button("Place as new molecule", hint="Place a module of this type as the root of a new molecule")
            self.new_btn = gui.add_button("New empty design", hint="Start from nothing (Undo brings the old design back)")
            self.remove_btn = gui.add_button("Remove selected module", color="red")
            self.clear_btn = gui.add_button("Clear selection")
        self._joints_tab = tabs.add_tab("Joints", icon=viser.Icon.ADJUSTMENTS)
        with self._joints_tab:
            self.reset_btn = gui.add_button("Reset pose")
            self.random_btn = gui.add_button("Random pose")
            self.collisions_md = gui.add_markdown(app.collisions_text())
            self.joints_md = gui.add_markdown("")
        with tabs.add_tab("AIM", icon=viser.Icon.TABLE):
            self.aim_md = gui.add_markdown("")
        with tabs.add_tab("Graph", icon=viser.Icon.CHART_DOTS_3):
            self.graph_html = gui.add_html("")
        with tabs.add_tab("Metrics", icon=viser.Icon.CHART_BAR):
            self.metrics_md = gui.add_markdown("")
        with tabs.add_tab("Physics", icon=viser.Icon.WEIGHT):
            self.physics_md = gui.add_markdown("")
            self.load_chart = gui.add_html("")
            self.worst_btn = gui.add_button("Worst case over the workspace",
                                            hint=f"Sample {WORST_SAMPLES} collision-free poses for the largest load ratio")
            self.worst_md = gui.add_markdown("")
        with tabs.add_tab("Surroundings", icon=viser.Icon.BOX):
            self.env_tab = EnvironmentTab(self, gui)
        with tabs.add_tab("Pose", icon=viser.Icon.HAND_MOVE):
            from ._posing_tab import PosingTab

            self.posing_tab = PosingTab(self, gui)
        with tabs.add_tab("Explore", icon=viser.Icon.SEARCH):
            self.explore_tab = ExploreTab(self, gui)
        with tabs.add_tab("Files", icon=viser.Icon.FILES):
            self.dl_aim = gui.add_button("Download AIM JSON")
            self.dl_design = gui.add_button("Download design JSON")
            self.dl_urdf = gui.add_button("Download URDF")
            self.upload = gui.add_upload_button("Open file (design or AIM JSON)", mime_type="application/json")
            names = app.example_names() or ["(none)"]
            self.example_dd = gui.add_dropdown("Example", names, initial_value=names[0])
            self.example_btn = gui.add_button("Open example")
            self.files_md = gui.add_markdown(app.autosave_note())

        on = self._on
        on(self.undo_btn, lambda: self._run(lambda: app.session.undo()))
        on(self.redo_btn, lambda: self._run(lambda: app.session.redo()))
        on(self.type_dd, self._on_type_change, "on_update")
        for dd in (self.port_dd, self.twist_dd, self.example_dd):
            on(dd, lambda: None, "on_update")  # acknowledged, so a harness knows the choice arrived
        on(self.attach_btn, self._attach)
        on(self.connect_btn, self._connect)
        on(self.place_btn, self._place)
        on(self.new_btn, lambda: self._run(lambda: app.session.replace(
            Design(catalog=app.session.catalog, environment=new_design_environment()), "new design"),
                                           "new empty design (undo brings the old one back)"))
        on(self.remove_btn, self._ask_remove)
        on(self.clear_btn, lambda: self.select(None))
        on(self.reset_btn, lambda: self._run(app.session.reset_pose))
        on(self.random_btn, lambda: self._run(lambda: self.message(app.session.random_pose().describe())))
        on(self.dl_aim, lambda: self._download("design.aim.json", app.session.aim_json))
        on(self.dl_design, lambda: self._download("design.json", app.session.design_json))
        on(self.dl_urdf, lambda: self._download("design.urdf", app.session.urdf))
        upload, cid = self.upload, self.client.client_id

        async def record_upload(event) -> None:
            if event.client is not None:
                f = upload.value  # this upload's file, read as it arrives
                app.events.submit(PageEvent("action", cid, run=lambda: self._on_upload(f)))

        upload.on_upload(record_upload)
        on(self.example_btn, self._open_example)
        on(self.worst_btn, self._start_worst_case)
        self.refresh(structure=True)
        self.show_physics(*app.physics_views())
        self.acknowledge(0)  # the panel is complete (messages to a page arrive in order)

    def _port_options(self, type_name: str) -> tuple[str, ...]:
        return tuple(str(p) for p in self.app.session.catalog[type_name].port_numbers)

    def _on_type_change(self) -> None:
        opts = self._port_options(self.type_dd.value)
        self.port_dd.options = opts
        if self.port_dd.value not in opts:
            self.port_dd.value = opts[0]

    # ----------------------------------------------------------- actions
    def _on(self, handle, fn, method: str = "on_click") -> None:
        """Register ``fn()`` to run on the event worker when the browser uses ``handle``.

        The callback is ``async`` so viser runs it on its event loop in the
        order messages arrive; it only records the event."""
        app, cid = self.app, self.client.client_id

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
        self.ack.content = f"ack {self._acks} epoch {self._epoch} mark {self._mark} client {self.client.client_id}"

    def mark(self) -> int:
        """Bump the page's marker (see DesignerApp.mark_streams); returns it."""
        with self._lock:
            self._mark += 1
            self._write_counter()
            return self._mark

    def message(self, text: str, *, error: bool = False, warning: bool = False) -> None:
        """Show a message in this browser: a notification and the status line.
        ``error``: an edit was refused; ``warning``: something went wrong
        around an edit that was made (a view, the autosave)."""
        self.status.content = self._status_text(text, error or warning)
        title, color = ("Refused", "red") if error else ("Warning", "yellow") if warning else ("Done", "green")
        self.client.add_notification(title, text, color=color, auto_close_seconds=4.0 if title == "Done" else None,
                                     with_close_button=True)

    def _status_text(self, text: str | None, error: bool = False) -> str:
        head = "**Modular Designer**"
        if not text:
            return head
        return f"{head}\n\n{'⚠ ' if error else ''}{text}"

    def _run(self, fn, done: str | None = None) -> bool:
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

        if self._run(edit):
            new = result[0]
            self.sel = Selection(module=new)
            self._show_selection()
            self.message(f"attached {new} ({t}) by port {port} to {to}, twist {k}")

    def _place(self) -> None:
        t = self.type_dd.value
        result = []
        if self._run(lambda: result.append(self.app.session.place(t).modules[-1].id)):
            self.sel = Selection(module=result[0])
            self._show_selection()
            self.message(f"placed {result[0]} ({t}) as the root of a new molecule")

    def _connect(self) -> None:
        if len(self.sel.ports) < 2:
            self.message("select two free ports to connect (click two green port markers)", error=True)
            return
        a, b = self.sel.ports[-2:]
        k = int(self.twist_dd.value)
        if self._run(lambda: self.app.session.connect(a, b, twist=k)):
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
            text = f"Remove **{m}**" + (f" and what would float away with it: **{', '.join(extra)}**?" if extra else "?")
            gui.add_markdown(text)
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

            if self._run(edit):
                self.sel = Selection()
                self._show_selection()
                self.message(f"removed {', '.join(plan)}")

        def dismiss():
            modal.close()
            self._modal = None

        self._on(ok, confirm)
        self._on(cancel, dismiss)

    def _download(self, name: str, producer) -> None:
        try:
            content = producer()
        except DesignerError as e:
            self.message(str(e), error=True)
            return
        self.client.send_file_download(name, content.encode())

    def _on_upload(self, f) -> None:
        if self._run(lambda: self.app.session.load_bytes(f.content, f.name)):
            self.select(None)
            self.message(self._opened(f.name))

    def _open_example(self) -> None:
        name = self.example_dd.value
        if self._run(lambda: self.app.open_example(name)):
            self.select(None)
            self.message(self._opened(f"example {name}"))

    def _opened(self, what: str) -> str:
        """'opened X', and a word when the design stands on no floor (a file
        from before surroundings existed loads as it was: the user chooses)."""
        d = self.app.session.design
        env = d.environment
        if d.modules and (env is None or env.floor is None):
            return f"opened {what}; it stands on no floor: the Surroundings tab adds one"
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

    def on_module_click(self, module: str) -> None:
        with self._lock:
            self.sel = Selection(module=module)
            self._show_selection()

    def select(self, sel: Selection | None) -> None:
        with self._lock:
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
                         ", ".join(f"**{p}**" for p in self.sel.ports))
        if self.sel.module:
            lines.append(f"Selected module: **{self.sel.module}** ({d.module(self.sel.module).type})")
        if not lines:
            lines.append("Nothing selected: click a green port marker to attach there, or a module to select it."
                         if d.modules else "The design is empty: pick a module type and press *Place as new molecule*.")
        self.selection_md.content = "\n\n".join(lines)
        for h in self._sel_nodes:
            h.remove()
        self._sel_nodes = []
        for p in self.sel.ports:
            t = d.type_of(p.module)
            link = t.port(p.port).link
            T = t.port(p.port).matrix
            self._sel_nodes.append(self.client.scene.add_icosphere(
                f"/design/{p.module}/{link}/port{p.port}_selected", radius=0.011, color=(255, 200, 0),
                position=T[:3, 3] + T[:3, 2] * 0.007, opacity=0.6, subdivisions=1))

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
                aim = s.aim()
                if len(aim.link_labels) == 0:
                    self.aim_md.content = "*empty design*"
                elif len(aim.link_labels) <= AIM_TABLE_MAX_LINKS:
                    self.aim_md.content = f"**AIM** ({len(aim.link_labels)} links x {len(aim.joint_labels)} joints)\n\n" + aim.to_markdown()
                else:
                    self.aim_md.content = (f"**AIM**: {len(aim.link_labels)} x {len(aim.joint_labels)}, too large to show "
                                           "as a table here; download it as AIM JSON from the Files tab.")
                views = self.app.derived_views(d)
                if views is not None:
                    self.show_derived(*views)
                else:  # computed off the edit path; shown when ready (DesignerApp.refresh_derived)
                    self.app.refresh_derived()
                self._sync_sliders(d)
                self._show_selection()
            self._set_slider_values(d, None if structure else only_axes)
            self.posing_tab.show(structure=structure)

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
                    with self._folders[m.id]:
                        h = gui.add_slider(label, min=float(np.degrees(lim[k, 0])), max=float(np.degrees(lim[k, 1])),
                                           step=0.5, initial_value=float(np.degrees(q[s.start + k])))
                    self._bind_slider(h, key)
                    self._sliders[key] = h
                elif h.label != label:
                    h.label = label
            self._slider_sig[m.id] = sig
        self._key_of_axis = {lay.axis_slices[mid].start + k: (mid, k) for (mid, k) in self._sliders}
        self.joints_md.content = (f"{len(self._sliders)} joint axes, in degrees." if self._sliders else "No joint axes.")
        loops = [c for c in self.app.session_model().chords if not c.rigid]
        if loops:
            self.joints_md.content += (" This design has a closed chain: moving a slider holds that axis and the "
                                       "other loop axes follow so the loop stays closed.")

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

    def show_derived(self, metrics_text: str, graph: str) -> None:
        with self._lock:
            if self.metrics_md.content != metrics_text:
                self.metrics_md.content = metrics_text
            if self.graph_html.content != graph:
                self.graph_html.content = graph

    def show_physics(self, text: str, chart: str) -> None:
        with self._lock:
            if self.physics_md.content != text:
                self.physics_md.content = text
            if self.load_chart.content != chart:
                self.load_chart.content = chart

    def _start_worst_case(self) -> None:
        """Sample the workspace for the worst load in the background; the page
        stays usable and shows the result when it is there."""
        if self._worst_running:
            self.message("the worst case is being sampled already", error=True)
            return
        from ..core._statics import worst_load

        design = self.app.session.design
        self._worst_running = True
        self.worst_md.content = f"Sampling {WORST_SAMPLES} collision-free poses..."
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
        self.worst_md.content = worst_case_markdown(design, result, err, self.app.session.design)

    def show_environment(self) -> None:
        with self._lock:
            self.env_tab.show()

    def show_explore(self) -> None:
        with self._lock:
            self.explore_tab.show()

    def show_collisions(self, text: str) -> None:
        with self._lock:
            if self.collisions_md.content != text:
                self.collisions_md.content = text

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
            self._set_slider_values(self.app.session.design, keys=list(keys))
