"""Previews in the 3-D view: the attach ghost, which free ports can take a module, a search result.

* **Attach ghost** (issue 17, item 4): while a free port is selected in the
  Build tab, the module the Build controls describe (type, its port, twist)
  is drawn translucent at that port, posed as *Attach* would pose it: each
  of its links green where it fits, red where it would collide (the other
  link of the pair red too), the pair named in the panel. *Previous* /
  *Next* step through its ports and twists. It goes on Attach (the selection
  becomes the new module), on deselect, and when another tab's control is
  used (viser 1.1.1 never says which tab is open). The pose and the verdict
  are the session's own: ``Design.attach`` and ``physics.attach_checked``,
  the very check *Attach* runs; computed off the event worker a moment after
  the last choice (``GHOST_DELAY_S``), so an Attach pressed at once never
  waits for it.
* **Port fit** (item 3): for each free port, whether any module type, by any
  of its ports at any twist, can be attached there (the same check, first
  fit wins). Ports where nothing fits are drawn grey and say why when
  selected. Computed on a thread of its own a moment after the design (or
  its pose) stops changing, abandoned as soon as it changes again, cached
  per design state (an undo finds its answer again); not computed above
  ``FIT_MAX_MODULES`` modules.
* **Result preview** (item 13): a search result drawn translucent blue in
  this page's view before *Open result*.

Every node is this page's own (``client.scene``): another page's selection
shows nothing here.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
import viser.transforms as vtf

from ..model import Design, EditError, LinkRef, PortRef, model_of
from ..physics import CollisionError, attach_checked
from ._camera import page_canvas
from ._events import PageEvent
from ._markup import Md, add_markdown, esc, show

GHOST_ROOT = "/attach_ghost"
RESULT_ROOT = "/result_preview"
FIT_COLOR = (40, 200, 90)
CLASH_COLOR = (230, 30, 30)
RESULT_COLOR = (60, 120, 230)
GHOST_OPACITY = 0.45
GHOST_DELAY_S = 0.12
"""The ghost is computed this long after the last choice (a debounce: an Attach pressed at once cancels it)."""
FIT_DELAY_S = 1.0
"""Port fit is computed this long after the design or its pose last changed."""
QUIET_POLL_S = 0.02
FIT_MAX_MODULES = 32
"""Designs larger than this are not checked port by port (each check compiles the whole design)."""
FIT_CACHE = 8
STEP_OPTIONS = ("◀ Previous", "Next ▶")


# ------------------------------------------------------------ computing
@dataclass(frozen=True)
class Preview:
    """What attaching would do: the new module's links at their world poses, and the verdict."""

    type_name: str
    port: int
    to: PortRef
    twist: int
    links: tuple  # ((link index, mesh or None, T_world 4x4), ...) of the new module
    contacts: tuple  # physics Contacts that involve the new module
    message: str  # the refusal as Attach would word it, or "" when it fits
    posed: bool  # False: not even posed (connectors that do not mate, no such port)

    @property
    def fits(self) -> bool:
        return self.posed and not self.message


def compute_preview(design: Design, type_name: str, port: int, to: PortRef, twist: int, meshes=None) -> Preview:
    """Attach's pose and verdict for a module that is not attached: the
    design is not changed (a Design is an immutable value)."""
    to = PortRef.of(to)
    try:
        after = design.attach(type_name, port, to, twist=twist)
    except EditError as e:
        return Preview(type_name, port, to, twist, (), (), str(e), False)
    mid = after.modules[-1].id
    contacts: tuple = ()
    message = ""
    try:
        attach_checked(design, type_name, port, to, twist=twist, module_id=mid, meshes=meshes)
    except CollisionError as e:
        contacts, message = tuple(e.contacts), str(e)
    except EditError as e:
        message = str(e)
    model = model_of(after)
    P = model.fk(after.q_vector())
    links = tuple((k, spec.mesh, P[model.index[LinkRef(mid, k)]])
                  for k, spec in enumerate(after.type_of(mid).links))
    return Preview(type_name, port, to, twist, links, contacts, message, True)


def port_options(design: Design, type_name: str, to: PortRef) -> list[tuple[int, int]]:
    """(its port, twist) pairs of ``type_name`` the Build controls can step through at ``to``."""
    t = design.catalog[type_name]
    twists = [k for k in (0, 1, 2, 3) if k in t.twists and (not design.has_module(to.module)
                                                          or k in design.type_of(to.module).twists)]
    return [(p, k) for p in t.port_numbers for k in twists]


def port_fit(design: Design, to: PortRef, meshes=None, cancelled=lambda: False,
             first: tuple = ()) -> tuple[str | None, tuple | None]:
    """(None, (type, its port, twist)) if some module type of the catalog, by
    some port at some twist, can be attached at free port ``to`` (Attach's
    own check; the choices in ``first`` are tried first), else (why not, None).
    Types without collision shapes (``robmat_seed``: the paper's literal
    matrices) are left out: Attach cannot check them, so they would make
    every port look usable."""
    options = []
    for name in design.catalog.names:
        if any(getattr(lk, "collision", None) is not None for lk in design.catalog[name].links):
            options += [(name, p, k) for p, k in port_options(design, name, to)]
    have = set(options)
    options = list(dict.fromkeys([o for o in first if o in have] + options))
    collision = None
    for name, p, k in options:
        if cancelled():
            return None, None
        try:
            attach_checked(design, name, p, to, twist=k, meshes=meshes)
            return None, (name, p, k)
        except CollisionError as e:
            collision = collision or e
        except EditError:
            continue
    if collision is not None:
        text = str(collision)  # Attach's own words: "... would make A and B interpenetrate by ..."
        pair = text.split(" would make ", 1)[-1].split(" interpenetrate", 1)[0]
        return f"every module type would collide, at each of its ports and twists (e.g. {pair})", None
    return "no module type's connector mates with this port", None


def _grown(a: Design, b: Design) -> bool:
    """Whether ``b`` is ``a`` with modules attached: the same modules, connections,
    joint values and surroundings, and more."""
    if b.modules[:len(a.modules)] != a.modules or b.connections[:len(a.connections)] != a.connections \
            or len(b.modules) < len(a.modules) or b.environment != a.environment or b.roots != a.roots:
        return False
    values = dict(b.joint_values)
    return all(values.get(m) == v for m, v in a.joint_values)


def _state(design: Design) -> tuple:
    return (design.modules, design.connections, design.q_vector().tobytes(), design.environment)


# ------------------------------------------------------------- drawing
def _pose_kw(T: np.ndarray) -> dict:
    return {"wxyz": vtf.SO3.from_matrix(T[:3, :3]).wxyz, "position": T[:3, 3]}


def _draw_links(cs, scene, root: str, parts, opacity: float) -> list:
    """Translucent hulls (the scene's highlight meshes) of ``parts`` ((name, mesh, T_world, colour), ...)."""
    out = []
    for name, mesh, T, color in parts:
        hull = scene.hull(mesh) if mesh else None
        if hull is None:
            continue
        out.append(cs.add_mesh_simple(f"{root}/{name}", *hull, color=color, opacity=opacity,
                                      cast_shadow=False, receive_shadow=False, **_pose_kw(np.asarray(T))))
    return out


class AttachGhost:
    """One page's attach preview (made inside its Build tab)."""

    def __init__(self, panel, gui):
        self.panel = panel
        self.app = panel.app
        self._nodes: list = []
        self._away = False  # another tab's control was used: hidden until the Build tab is used again
        self._want: tuple | None = None  # the request being computed
        self._shown: tuple | None = None  # the request drawn
        self.preview: Preview | None = None
        self.md = add_markdown(gui, Md(""), visible=False)
        self.step = gui.add_button_group("Try", STEP_OPTIONS,
                                         hint="Step through the new module's ports and twists; the ghost follows")
        app, cid, step = self.app, panel.client.client_id, self.step

        async def clicked(event) -> None:  # records only; the button is read now, in arrival order
            if event.client is None:
                return
            forward = str(step.value) == STEP_OPTIONS[1]
            app.events.submit(PageEvent("action", cid, run=lambda: self.step_option(+1 if forward else -1)))

        step.on_click(clicked)

    # ---------------------------------------------------------- state
    def _request(self) -> tuple | None:
        sel = self.panel.sel
        if self._away or sel.module is not None or not sel.ports:
            return None
        p = self.panel
        try:
            return (self.app.session.design, p.type_dd.value, int(p.port_dd.value), sel.ports[-1],
                    int(p.twist_dd.value))
        except ValueError:
            return None

    def used(self) -> None:
        """A Build control was used: the ghost may show again."""
        self._away = False
        self.update()

    def left_tab(self) -> None:
        """Another tab's control was used: the ghost goes."""
        if not self._away:
            self._away = True
            self.update()

    def update(self) -> None:
        """Follow the selection and the Build controls (on the worker, session lock held)."""
        want = self._request()
        if want is None:
            self._want = None  # a computation under way is dropped when it ends
            if self._nodes or self._shown is not None:
                self.clear()
            return
        if want == self._want or (want == self._shown and self._want is None):
            return
        self._want = want
        self.app.events.schedule(("ghost", self.panel.client.client_id), GHOST_DELAY_S, lambda: self._start(want))

    def _start(self, want: tuple) -> None:
        with self.app.session.lock:
            if want != self._want or self._request() != want:
                return
        design, t, port, to, k = want
        meshes = self.app.meshes

        def compute():
            if want != self._want:
                return None
            return compute_preview(design, t, port, to, k, meshes)

        def then(result):
            if isinstance(result, Exception):
                self.app.session._warn(f"the attach preview failed ({type(result).__name__}: {result})")
                return
            if result is None or want != self._want or self._request() != want:
                return
            self._want = None
            self._draw(want, result)

        self.app.events.run_off_worker(compute, then)

    # -------------------------------------------------------- drawing
    def clear(self) -> None:
        _remove_all(self._nodes)
        self._nodes = []
        self._shown = None
        self.preview = None
        if self.md.visible:
            self.md.visible = False

    def _draw(self, want: tuple, pv: Preview) -> None:
        cs, scene = self.panel.client.scene, self.app.scene
        design = want[0]
        with self.panel.client.atomic():
            self.clear()
            self._shown, self.preview = want, pv
            clash = {r for c in pv.contacts for r in (c.a, c.b)}
            mid = next((r.module for c in pv.contacts for r in (c.a, c.b)
                        if isinstance(r, LinkRef) and not design.has_module(r.module)), None)
            parts = [(f"new_{k}", mesh, T, CLASH_COLOR if LinkRef(mid, k) in clash or not pv.fits and mid is None
                      else FIT_COLOR) for k, mesh, T in pv.links]
            if clash:  # the design's side of each pair, at its live pose
                model, poses = model_of(design), self.app.session.poses()
                for r in sorted((r for r in clash if isinstance(r, LinkRef) and design.has_module(r.module)), key=str):
                    spec = design.type_of(r.module).links[r.index]
                    parts.append((f"hit_{r.module}_{r.index}", spec.mesh, poses[model.index[r]], CLASH_COLOR))
            self._nodes = _draw_links(cs, scene, GHOST_ROOT, parts, GHOST_OPACITY)
            what = f"{esc(pv.type_name)} by its port {pv.port}, twist {pv.twist}, at **{esc(pv.to)}**"
            if pv.fits:
                text = f"**Preview** (green): {what} fits. *Attach* adds it."
            elif not pv.posed:
                text = f"**Preview**: {what} cannot be posed: {esc(pv.message)}"
            else:
                text = f"**Preview** (red): {what} would collide: {esc(pv.message)}"
            show(self.md, Md(text))
            self.md.visible = True

    def step_option(self, direction: int) -> None:
        """Next / previous (its port, twist) of the chosen type at the selected port."""
        self._away = False
        p = self.panel
        if not p.sel.ports or p.sel.module is not None:
            p.message("select a free port first (click a green port marker); the ghost shows what Attach would add",
                      error=True)
            return
        opts = port_options(self.app.session.design, p.type_dd.value, p.sel.ports[-1])
        if not opts:
            p.message(f"{p.type_dd.value} has no port and twist that can mate here", error=True)
            return
        cur = (int(p.port_dd.value), int(p.twist_dd.value))
        i = opts.index(cur) if cur in opts else -1
        port, twist = opts[(i + direction) % len(opts)]
        p.port_dd.value = str(port)  # the server's own write: our callbacks ignore it
        p.twist_dd.value = str(twist)
        self.update()


# ------------------------------------------------------------- port fit
class PortFit:
    """Which free ports of the session's design can take a module (shared by every page)."""

    def __init__(self, app):
        self.app = app
        self._cache: list[tuple[tuple, dict]] = []  # (design state, {PortRef: why not}) newest last
        self._wanted: Design | None = None  # the newest design asked about
        self._go: Design | None = None  # the one the debounce released
        self._cond = threading.Condition()
        self._thread: threading.Thread | None = None
        self.applied: tuple | None = None  # the state whose answer the scene shows
        self.checks = 0  # ports checked (for tests and benchmarks)
        self._last: tuple | None = None  # (design, answer) last computed
        self._witness: dict[PortRef, tuple] = {}  # free port -> the (type, port, twist) that last fitted there

    def lookup(self, design: Design) -> dict | None:
        """{free port: why nothing fits} of ``design`` if computed (empty: every port takes one)."""
        key = _state(design)
        return next((r for k, r in reversed(self._cache) if k == key), None)

    def why(self, design: Design, ref: PortRef) -> str | None:
        r = self.lookup(design)
        return None if r is None else r.get(ref)

    def request(self, design: Design) -> None:
        """The design (or its pose) changed: show its answer, or compute it a moment from now."""
        if len(design.modules) > FIT_MAX_MODULES:
            self._wanted = None
            if self.applied != "big":  # not checked: every marker green, as before
                self._apply(design, {})
                self.applied = "big"
            return
        hit = self.lookup(design)
        if hit is not None:
            self._wanted = None
            self._apply(design, hit)
            return
        if self._wanted is design:
            return
        self._wanted = design
        self.app.events.schedule(("port_fit",), FIT_DELAY_S, lambda: self._kick(design), background=True)

    def _kick(self, design: Design) -> None:
        with self._cond:
            if self._wanted is not design:
                return
            self._go = design
            self._cond.notify()
            if self._thread is None:
                self._thread = threading.Thread(target=self._loop, name="designer-port-fit", daemon=True)
                self._thread.start()

    def _loop(self) -> None:
        while True:
            with self._cond:
                while self._go is None or self._go is not self._wanted:
                    self._cond.wait(5.0)
                    if getattr(self.app.events, "_stopped", False):
                        return
                design, self._go = self._go, None
            try:
                result = self.compute(design)
            except Exception as e:  # noqa: BLE001 - a failed check leaves the markers green, and says so
                result = {}
                self.app.events.submit(PageEvent("task", -1, acknowledge=False, run=lambda e=e: self.app.session._warn(
                    f"checking which ports can take a module failed ({type(e).__name__}: {e})")))
            if result is None:
                continue  # abandoned: another design is wanted now
            with self._cond:
                self._cache.append((_state(design), result))
                del self._cache[:-FIT_CACHE]
            self.app.events.submit(PageEvent("task", -1, acknowledge=False,
                                             run=lambda d=design, r=result: self._apply_current(d, r)))

    def compute(self, design: Design) -> dict | None:
        """{free port: why not} for the ports where nothing fits; None if abandoned."""
        out: dict = {}
        meshes = self.app.meshes

        def cancelled() -> bool:  # asked before each check: waits while the worker has work
            self._wait_for_quiet(lambda: self._wanted is not design)
            return self._wanted is not design

        recent: list[tuple] = []  # what fitted at the last ports: tried first at the next
        last = self._last
        # An attach adds shapes and moves nothing: where nothing fitted, nothing fits now.
        kept = last[1] if last is not None and _grown(last[0], design) else {}
        for m in design.modules:
            for p in design.free_ports(m.id):
                ref = PortRef(m.id, p)
                if ref in kept:
                    out[ref] = kept[ref]
                    continue
                why, fit = port_fit(design, ref, meshes, cancelled, (self._witness.get(ref), *recent))
                self.checks += 1
                if cancelled():
                    return None
                if why is not None:
                    out[ref] = why
                else:
                    self._witness[ref] = fit  # after an edit it most likely fits there still: one check
                    recent = [fit] + [r for r in recent if r != fit][:2]
                time.sleep(0)  # let the edits' threads run between ports
        self._last = (design, out)
        return out

    def _wait_for_quiet(self, cancelled) -> None:
        """Wait while the event worker has work (an edit, a click): this thread
        would slow it through the GIL (each check is some milliseconds of Python)."""
        ev = self.app.events
        while not cancelled() and (getattr(ev, "_busy", False) or getattr(ev, "_queue", None) or getattr(ev, "_jobs", 0)):
            time.sleep(QUIET_POLL_S)

    def _apply_current(self, design: Design, result: dict) -> None:
        if self.app.session.design is design or _state(self.app.session.design) == _state(design):
            self._apply(self.app.session.design, result)

    def _apply(self, design: Design, result: dict) -> None:
        a = self.applied
        if isinstance(a, tuple) and a[0] is design and a[1] is result:
            return
        self.applied = (design, result)
        self.app.scene.show_port_fit(result)
        for panel in list(self.app._panels.values()):
            try:
                panel.show_port_fit()
            except Exception:  # noqa: BLE001 - a gone browser
                pass


def port_fit_of(app) -> PortFit:
    """The app's one PortFit (made on first use)."""
    fit = getattr(app, "_port_fit", None)
    if fit is None:
        fit = app._port_fit = PortFit(app)
    return fit


# --------------------------------------------------------------- labels
NAMES_MAX_MODULES = FIT_MAX_MODULES
"""Above this many modules only the selected modules are named (every page re-sends its labels on each change)."""
LABEL_CHAR_PX = 7.5
LABEL_HEIGHT_PX = 17.0
LABEL_SETTLE_S = 0.35
"""Labels are sorted out again this long after the page's camera (or the pose) stopped moving."""


@dataclass(frozen=True)
class LabelSpec:
    name: str  # scene name (under its link frame)
    text: str
    local: tuple  # position in the link frame
    world: np.ndarray  # position in the world (for the overlap test)
    scale: float
    depth_test: bool


def declutter(specs: list, camera, *, width: float, height: float) -> list:
    """The labels to show, in priority order: each one whose box on this
    page's canvas overlaps a label already kept, or that is behind the
    camera, is dropped (the first of two labels on one spot wins). Without
    a camera every label is kept."""
    if camera is None or not specs:
        return list(specs)
    from ._camera import CameraPose, project

    pose, fov = CameraPose(*camera[:3]), camera[3]
    pts = np.array([s.world for s in specs], dtype=float)
    fwd = pose.look_at - pose.position
    fwd = fwd / max(np.linalg.norm(fwd), 1e-12)
    ahead = (pts - pose.position) @ fwd > 1e-3
    px = project(pts, pose, fov, width, height)
    kept, boxes = [], []
    for s, (x, y), ok in zip(specs, px, ahead):
        if not ok:
            continue
        hw = 0.5 * (LABEL_CHAR_PX * len(s.text) * s.scale + 6.0)
        hh = 0.5 * LABEL_HEIGHT_PX * s.scale
        box = (x - hw, x + hw, y - hh, y + hh)
        if any(box[0] < b[1] and b[0] < box[1] and box[2] < b[3] and b[2] < box[3] for b in boxes):
            continue
        kept.append(s)
        boxes.append(box)
    return kept


def page_camera(client, css=None):
    """(position, look_at, up, fov) and the canvas (width, height) in CSS pixels this page last reported
    (``_camera.page_canvas``; ``css``: its script's report), or None."""
    cam = client.camera
    size = page_canvas(client, css)
    try:
        out = (np.asarray(cam.position, float), np.asarray(cam.look_at, float), np.asarray(cam.up_direction, float),
               float(cam.fov))
    except (AssertionError, AttributeError):
        return None, 0.0, 0.0
    if size is None or not all(np.all(np.isfinite(v)) for v in out[:3]):
        return None, 0.0, 0.0
    return out, size[0], size[1]


class PageLabels:
    """One page's labels (issue 17, item 3): every module's name (up to
    NAMES_MAX_MODULES; else the selected ones), the port numbers of the
    selected modules only, none drawn over another on this page's canvas
    (sorted out again when its camera or the pose stops moving)."""

    def __init__(self, panel, gui):
        self.panel = panel
        self.names_cb = gui.add_checkbox("Name every module", True,
                                         hint="Off: only the selected module is named. Port numbers show on the "
                                              "selected module; labels that would overlap are left out")
        app, cid = panel.app, panel.client.client_id
        self.shown: list[LabelSpec] = []

        def settle() -> None:
            app.events.schedule(("labels", cid), LABEL_SETTLE_S, self._settled, background=True)

        async def moved(_cam) -> None:  # on viser's event loop: only (re)schedules
            settle()

        panel.client.camera.on_update(moved)
        self.pose_changed = settle
        panel.on(self.names_cb, panel.relabel, "on_update")

    def _settled(self) -> None:
        with self.panel.app.session.lock:
            self.panel.relabel()

    def specs(self, design: Design, modules: list[str], ports=()) -> list[LabelSpec]:
        """What could be shown, most important first: the selected modules'
        names and port numbers, then the other modules' names."""
        from ._scene import NAME_LABEL_SCALE, PORT_LABEL_SCALE, PORT_RADIUS

        app = self.panel.app
        scene, poses = app.scene, app.session.poses()
        model = model_of(design)
        out: list[LabelSpec] = []

        def frame_of(m, link_index):
            spec = design.type_of(m).links[link_index]
            return scene.link_frame(m, spec.name), poses[model.index[LinkRef(m, link_index)]]

        def name_spec(m):
            frame, T = frame_of(m, 0)
            if frame is None:
                return None
            spec = design.type_of(m).links[0]
            box = scene._mesh_box(spec.mesh) if spec.mesh else None
            c = np.zeros(3) if box is None else box.mean(axis=0)
            return LabelSpec(f"{frame}/name", m, tuple(c), T[:3, :3] @ c + T[:3, 3], NAME_LABEL_SCALE, False)

        def port_spec(m, p):
            t = design.type_of(m)
            port = t.port(p)
            frame, T = frame_of(m, [lk.name for lk in t.links].index(port.link))
            if frame is None:
                return None
            P = port.matrix
            at = P[:3, 3] + P[:3, 2] * PORT_RADIUS * 2.6  # just outside its marker, along the port's axis
            return LabelSpec(f"{frame}/port{p}/label", str(p), tuple(at - (P[:3, 3] + P[:3, 2] * PORT_RADIUS)),
                             T[:3, :3] @ at + T[:3, 3], PORT_LABEL_SCALE, True)

        # The selected ports' numbers first, then the selected modules' names, then their other ports.
        first = [port_spec(r.module, r.port) for r in reversed(ports) if r.port in design.free_ports(r.module)]
        out += first + [name_spec(m) for m in modules]
        out += [port_spec(m, p) for m in modules for p in design.free_ports(m)
                if PortRef(m, p) not in ports]
        out = [x for x in out if x is not None]
        if self.names_cb.value and len(design.modules) <= NAMES_MAX_MODULES:
            for mod in design.modules:
                if mod.id not in modules:
                    s = name_spec(mod.id)
                    if s is not None:
                        out.append(s)
        return out

    def make(self, design: Design, modules: list[str], ports=()) -> list:
        """This page's label nodes for ``design`` (after its selection marks were cleared)."""
        cam, w, h = page_camera(self.panel.client, self.panel.canvas_css)
        self.shown = declutter(self.specs(design, modules, list(ports)), cam, width=w, height=h)
        cs = self.panel.client.scene
        return [cs.add_label(s.name, s.text, position=s.local, font_screen_scale=s.scale, depth_test=s.depth_test,
                             anchor="center-center") for s in self.shown]


# --------------------------------------------------------- result preview
class DesignPreview:
    """A design drawn translucent in one page's view (a search result before Open)."""

    def __init__(self, page):
        self.page = page
        self._nodes: list = []
        self.shown: str | None = None  # what is shown (the result's short hash)

    def show(self, key: str, design: Design) -> list:
        """Draw ``design`` at its own pose; returns its links' world corner points (for framing)."""
        scene, cs = self.page.app.scene, self.page.client.scene
        model = model_of(design)
        P = model.fk(design.q_vector())
        parts = []
        for i, l in enumerate(model.links):
            spec = design.type_of(l.module).links[l.index]
            parts.append((f"{l.module}_{l.index}", spec.mesh, P[i], RESULT_COLOR))
        with self.page.client.atomic():
            self.clear()
            self._nodes = _draw_links(cs, scene, RESULT_ROOT, parts, GHOST_OPACITY)
            self._nodes.append(cs.add_label(f"{RESULT_ROOT}/label", f"preview of result {key}",
                                            position=tuple(P[0][:3, 3] + np.array([0.0, 0.0, 0.05])) if len(P) else
                                            (0.0, 0.0, 0.05), font_screen_scale=1.1))
        self.shown = key
        return scene.frame_points(design, P)

    def clear(self) -> None:
        _remove_all(self._nodes)
        self._nodes = []
        self.shown = None


def _remove_all(handles) -> None:
    """Remove scene nodes of a page, whether or not the page is still there."""
    for h in handles:
        try:
            h.remove()
        except Exception:  # noqa: BLE001 - a page that just went
            pass


__all__ = ["AttachGhost", "DesignPreview", "FIT_MAX_MODULES", "PageLabels", "PortFit", "declutter", "Preview", "compute_preview",
           "port_fit", "port_fit_of", "port_options"]
