"""The Pose tab of a page: drag the tool, see the workspace.

**Drag the tool.** Choose an end-effector and show its handle: a per-page
transform handle at the link's pose in the 3-D view. Each drag step solves
damped-least-squares IK (``designer.motion._ik.solve_ik``) from the current
joint values (a warm start: one attempt, so the robot follows the handle
continuously instead of jumping between solutions), within the joint limits
and keeping loops through joints closed, over the axes that move the link
(``moving_axes``). Position-only when those give fewer than 6 degrees of
freedom (or when the user ticks it). Collision-free: a result at which links
(or a link and the floor or an obstacle) interpenetrate that did not before
is not entered; the link stops at the last collision-free pose on the way
there (bisection along the step). The solver's own ``collision_free=True``
tries random restarts, which for a target out of reach costs 8 attempts
(0.1-0.25 s a step) and jumps between configurations: right for one query,
wrong under a moving handle. When the target is out of reach the link stays
at the closest pose found and the tab says how far: "out of reach by X mm,
Y deg". The sliders follow (the panel shows every pose change). A drag is
one undo step: its first step starts one, the others join it (all moving
axes are passed every time, and a pause while holding the handle does not
split it). At the end of a drag the handle goes back to the link's actual
pose, and it follows the link when anything else moves it.

**See the workspace.** "Sample the workspace" samples the chosen
end-effector's reachable positions (``sample_workspace``: within limits,
loop axes held, collision-free when the design has collision shapes) off
the edit path (``events.run_off_worker``), showing progress after every
batch, then draws them as a per-page point cloud coloured by the
manipulability of the tool's position at each sample, with the hull volume
and the counts. A structural edit, or choosing another end-effector, clears
it; a change of the surroundings marks it as sampled before.

Like the rest of the panel, callbacks only record events; the app's worker
runs these methods with the session lock held.
"""

from __future__ import annotations

import re

import numpy as np
import viser
import viser.transforms as vtf

from ..geometry import _se3, tol
from ..kinematics import solve_closure
from ..model import DesignerError, LinkRef, model_of
from ..motion import solve_ik
from ..motion._ik import _closure_rows, moving_axes
from ._events import PageEvent
from ._markup import Html, Md, add_html, add_markdown, esc, html_esc, show
from ._page import Page

HANDLE = "/posing/tool_handle"
CLOUD = "/posing/workspace"
HULL = "/posing/workspace_hull"
HULL_COLOR = (90, 140, 220)
HULL_OPACITY = 0.25
DRAG_KEY = ("tool",)
NO_TOOL = "(none)"
DEFAULT_SAMPLES = 3000
MAX_SAMPLES = 50000
STEP_ITERATIONS = 50  # per drag step (a warm start converges in a few)
END_ITERATIONS = 200  # at the end of a drag
BISECTIONS = 8
REACHED_MM = 0.0101  # the solver's 1e-5 m, as the page shows it
REACHED_DEG = 0.0058  # the solver's 1e-4 rad
POINT_SIZE = 0.004
STALE_NOTE = Md("\n\n*Sampled before the surroundings changed: sample again.*")
# viridis, low to high
_STOPS = np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], dtype=float)


class _Cancelled(Exception):
    pass


def end_effectors(design) -> list[LinkRef]:
    """The design's end-effector links, as the metrics list them (leaf links
    other than a root link, plus tool links), in label order; without the
    metrics' cost (no graph, no pattern search: this runs on the edit path).
    Kept on the (immutable) design: every page asks after each edit."""
    cached = design.__dict__.get("_end_effectors")
    if cached is not None:
        return list(cached)
    if not design.modules:
        return []
    model = model_of(design)
    n = model.n_links
    parent = np.asarray(model.parent)
    has = parent >= 0
    deg = np.bincount(np.flatnonzero(has), minlength=n) + np.bincount(parent[has], minlength=n)
    for c in model.chords:
        deg[c.link_a] += 1
        deg[c.link_b] += 1
    roots = {model.index[LinkRef(r, 0)] for r, _ in design.roots}
    types = {m.id: design.catalog[m.type] for m in design.modules}
    out = []
    for i, ref in enumerate(model.links):
        if (deg[i] <= 1 and i not in roots) or types[ref.module].links[ref.index].end_effector:
            out.append(ref)
    labels = design.layout.link_labels
    out.sort(key=lambda r: int(labels[r][1:]))
    design.__dict__["_end_effectors"] = tuple(out)
    return out


def tool_label(design, ref: LinkRef) -> str:
    """'L8 (m4 end)': the link's label, its module and its name in the type."""
    return f"{design.layout.link_labels[ref]} ({ref.module} {design.type_of(ref.module).links[ref.index].name})"


def tool_dof(model, link: int, q: np.ndarray, samples: int = 3) -> int:
    """Degrees of freedom of a link's pose: the generic rank of its geometric
    Jacobian over the axes that move it, less the loop-closure constraints
    among them (at q and at a few seeded random joint values, the largest).
    Not the number of axes: two RobMAT modules docked end to end have 6 axes
    but only 5 degrees of freedom (two of the axes line up)."""
    from ..kinematics import geometric_jacobian

    free, chords = moving_axes(model, link)
    if not free.size:
        return 0
    rng = np.random.default_rng(0)
    qs = [np.asarray(q, dtype=float)] + [rng.uniform(model.limits[:, 0], model.limits[:, 1]) for _ in range(samples)]
    best = 0
    for qq in qs:
        poses = model.fk(qq)
        G = geometric_jacobian(model, qq, link, poses)[:, free]
        if chords:
            _, Jc = _closure_rows(model, qq, poses, chords)
            Jc = Jc[:, free]
            r = np.linalg.matrix_rank(np.concatenate([G, Jc]), tol=1e-9) - np.linalg.matrix_rank(Jc, tol=1e-9)
        else:
            r = np.linalg.matrix_rank(G, tol=1e-9)
        best = max(best, int(r))
    return best


def position_manipulability(model, link: int, Q: np.ndarray, axes, chunk: int = 512) -> np.ndarray:
    """(n,) manipulability of the link origin's position at each row of Q
    over the given axes: the product of the non-zero singular values of its
    (3 x axes) position Jacobian (Yoshikawa's sqrt(det J J^T) at full rank)."""
    from ..kinematics import point_jacobian

    axes = np.asarray(axes, dtype=int)
    out = np.zeros(Q.shape[0])
    if not axes.size:
        return out
    for s in range(0, Q.shape[0], chunk):
        J = point_jacobian(model, Q[s:s + chunk], link)[:, :, axes]
        sv = np.linalg.svd(J, compute_uv=False)  # (m, min(3, k)), largest first
        cut = max(J.shape[-2:]) * np.finfo(float).eps * sv[:, :1]
        out[s:s + chunk] = np.where(sv[:, 0] > 0, np.prod(np.where(sv > cut, sv, 1.0), axis=1), 0.0)
    return out


def colormap(values: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 colours: 0 dark blue .. max yellow (viridis)."""
    v = np.asarray(values, dtype=float)
    top = float(v.max()) if v.size else 0.0
    x = np.clip(v / top, 0.0, 1.0) if top > 0 else np.zeros_like(v)
    t = x * (len(_STOPS) - 1)
    k = np.minimum(t.astype(int), len(_STOPS) - 2)
    f = (t - k)[:, None]
    return np.round(_STOPS[k] * (1 - f) + _STOPS[k + 1] * f).astype(np.uint8)


def volume_text(m3: float) -> str:
    """A volume to 3 significant figures, in litres below a cubic metre, else in m^3."""
    def sig3(x: float) -> str:
        t = f"{x:#.3g}"
        return t.rstrip(".") if "e" not in t else f"{x:.3g}"
    return f"{sig3(m3)} m^3" if m3 >= 1.0 else f"{sig3(m3 * 1000.0)} L"


def colorbar_html(top: float, label: str = "manipulability") -> Html:
    """The cloud's colour scale (viridis, 0 .. ``top``) as a bar with its end values."""
    stops = ", ".join(f"rgb({r:.0f},{g:.0f},{b:.0f}) {100 * k / (len(_STOPS) - 1):.0f}%"
                      for k, (r, g, b) in enumerate(_STOPS))
    return Html(f'<div class="workspace-colorbar" style="font-size:11px">'
                f'<div style="height:10px;border-radius:2px;background:linear-gradient(to right, {stops})"></div>'
                f'<div style="display:flex;justify-content:space-between"><span>0</span>'
                f'<span>{html_esc(label)}</span><span>{html_esc(f"{top:.3g}")}</span></div></div>')


def _path_signature(d, model, link: int) -> tuple:
    """What the tool's degrees of freedom depend on: the modules (and types)
    and connections from the root to it, and the loops through joints its
    axes share (then the whole structure)."""
    from ..kinematics import tree_path

    path = tree_path(model, link)
    mods = tuple((model.links[i].module, d.module(model.links[i].module).type, model.links[i].index) for i in path)
    conns = tuple(d.connections[int(model.via[i])] for i in path if model.via[i] >= 0)
    loops = _structure(d) if moving_axes(model, link)[1] else None
    return id(d.catalog), mods, conns, loops


def _structure(d) -> tuple:
    return (id(d.catalog), d.modules, d.connections, tuple(r for r, _ in d.roots))


class PosingTab:
    def __init__(self, panel: Page, gui):
        self.panel = panel
        self.app = panel.app
        self.ref: LinkRef | None = None  # the chosen end-effector
        self._options: dict[str, LinkRef] = {}
        self._handle: viser.TransformControlsHandle | None = None
        self._gesture = 0  # drag gestures begun on this page (counted as the browser sends them)
        self._applied_gesture = -1
        self._stepped = False  # the gesture being applied has changed the design (its undo step exists)
        self._dragging = False
        self._auto = None  # (ref, its chain): what "Position only" was last set automatically for
        self._ws_gen = 0
        self._ws_running = False
        self._ws_job = None  # the structure being sampled
        self._ws_cloud = None
        self._ws_for = None  # (structure, ref, env) the cloud shows
        self._ws_text = Md("")
        self._ws_hull = None  # (vertices, faces) of the cloud's convex hull
        self._hull_node = None
        self.tool_md = add_markdown(gui, Md("**Tool**: choose an end-effector and show its handle, then drag it "
                                            "in the 3-D view."))
        self.tool_dd = gui.add_dropdown("End-effector", (NO_TOOL,), initial_value=NO_TOOL)
        self.handle_cb = gui.add_checkbox("Show the tool handle", False,
                                          hint="A handle at the end-effector: drag it and the joints follow (IK)")
        self.position_cb = gui.add_checkbox("Position only", False,
                                            hint="Match only the tool's position (set when the axes that move it "
                                                 "give fewer than 6 degrees of freedom)")
        self.ws_md = add_markdown(gui, Md("**Workspace**: not sampled."))
        self.ws_bar = add_html(gui, Html(""), visible=False)
        self.hull_cb = gui.add_checkbox("Show the hull", False,
                                        hint="The convex hull of the sampled positions (its volume is the one given)")
        self.samples_n = gui.add_number("Workspace samples", DEFAULT_SAMPLES, min=100, max=MAX_SAMPLES, step=100)
        self.sample_btn = gui.add_button("Sample the workspace",
                                         hint="Sample the end-effector's reachable positions (collision-free)")
        self.clear_btn = gui.add_button("Clear the workspace")
        on = panel.on
        on(self.tool_dd, self._choose, "on_update")
        on(self.handle_cb, lambda: self._place_handle(self.app.session.design), "on_update")
        on(self.position_cb, lambda: None, "on_update")
        on(self.samples_n, lambda: None, "on_update")
        on(self.hull_cb, self._show_hull, "on_update")
        on(self.sample_btn, self._start_sampling)
        on(self.clear_btn, lambda: self.clear_workspace("cleared."))

    # ----------------------------------------------------------- showing
    def show(self, *, structure: bool = False) -> None:
        """Bring the tab to the session's design (after any change)."""
        d = self.app.session.design
        if structure:
            self._sync_tools(d)
        if self._ws_running and self._ws_job != _structure(d):
            self.clear_workspace("cleared: the design changed.")  # the sampling stops at its next batch
        if self._ws_for is not None:
            if self._ws_for[0] != _structure(d):
                self.clear_workspace("cleared: the design changed.")
            elif self._ws_for[2] != d.env and not self.ws_md.content.endswith(STALE_NOTE):
                show(self.ws_md, self._ws_text + STALE_NOTE)
        self._place_handle(d)

    def _sync_tools(self, d) -> None:
        refs = end_effectors(d)
        self._options = {tool_label(d, r): r for r in refs}
        options = tuple(self._options) or (NO_TOOL,)
        if self.ref not in refs:
            self.ref = refs[-1] if refs else None
        if tuple(self.tool_dd.options) != options:
            self.tool_dd.options = options
        want = tool_label(d, self.ref) if self.ref is not None else NO_TOOL
        if self.tool_dd.value != want:
            self.tool_dd.value = want
        self._auto_position_only(d)

    def _auto_position_only(self, d) -> None:
        if self.ref is None:
            return
        model = model_of(d)
        link = model.index[self.ref]
        key = (self.ref, _path_signature(d, model, link))
        if self._auto == key:
            return  # the same tool on the same chain (an edit elsewhere)
        self._auto = key
        # Each page's tab asks after an edit: computed once per design and tool (the ranks of 4 Jacobians).
        dofs = d.__dict__.setdefault("_tool_dof", {})
        dof = dofs.get(self.ref)
        if dof is None:
            dof = dofs[self.ref] = tool_dof(model, link, d.q_vector())
        po = dof < 6
        if self.position_cb.value != po:
            self.position_cb.value = po
        n = moving_axes(model, link)[0].size
        show(self.tool_md, Md(f"**Tool** {esc(tool_label(d, self.ref))}: {dof} degree{'s' if dof != 1 else ''} of "
                              f"freedom from {n} ax{'es' if n != 1 else 'is'}" + ("; its position only" if po else "")
                              + ". Show its handle and drag it in the 3-D view."))

    def left_tab(self) -> None:
        """The page used a control of another tab: the handle goes (viser 1.1.1
        keeps the open tab in the browser and never tells the server, so the
        first use of another tab's control is the nearest sign that the Pose
        tab was left)."""
        if not self.handle_cb.value:
            return
        self.handle_cb.value = False
        self._place_handle(self.app.session.design)
        show(self.tool_md, Md("**Tool**: handle hidden (another tab was used); tick *Show the tool handle* to "
                              "show it again."))

    def _choose(self) -> None:
        ref = self._options.get(self.tool_dd.value)
        if ref == self.ref:
            return
        self.ref = ref
        d = self.app.session.design
        if self._ws_for is not None or self._ws_running:
            self.clear_workspace("cleared: another end-effector was chosen.")
        self._auto_position_only(d)
        self._place_handle(d)

    def _link_pose(self, d) -> np.ndarray | None:
        if self.ref is None or not d.has_module(self.ref.module):
            return None
        model = model_of(d)
        i = model.index.get(self.ref)
        return None if i is None else self.app.session.poses()[i]

    def _place_handle(self, d, *, force: bool = False) -> None:
        """The handle at the chosen link's pose (made, moved or removed);
        left alone while this page drags it."""
        T = self._link_pose(d) if self.handle_cb.value else None
        if T is None:
            if self._handle is not None:
                self._handle.remove()
                self._handle = None
            return
        wxyz = vtf.SO3.from_matrix(T[:3, :3]).wxyz
        if self._handle is None:
            self._handle = self.panel.client.scene.add_transform_controls(
                HANDLE, scale=0.08, line_width=2.0, wxyz=wxyz, position=T[:3, 3])
            self._bind_handle(self._handle)
            return
        if not force and (self._dragging or self.app.events.pending(self.panel.client.client_id, DRAG_KEY)):
            return
        if force:
            # The end of this page's drag: its gizmo sits where the hand let go,
            # which viser takes for the handle's pose; send the link's pose
            # even if it is (numerically) that one.
            from viser import _messages

            self._handle.position, self._handle.wxyz = T[:3, 3], wxyz
            api = self._handle._impl.api
            api._queue_scene_message(_messages.SetPositionMessage(HANDLE, tuple(float(x) for x in T[:3, 3])))
            api._queue_scene_message(_messages.SetOrientationMessage(HANDLE, tuple(float(x) for x in wxyz)))
            return
        if not np.allclose(self._handle.position, T[:3, 3], atol=1e-9):
            self._handle.position = T[:3, 3]
        if not np.allclose(self._handle.wxyz, wxyz, atol=1e-9) and not np.allclose(self._handle.wxyz, -wxyz, atol=1e-9):
            self._handle.wxyz = wxyz

    def _bind_handle(self, handle: viser.TransformControlsHandle) -> None:
        app, cid = self.app, self.panel.client.client_id

        async def moved(event) -> None:
            if getattr(event, "client", None) is None:
                return
            phase = getattr(event, "phase", "update")
            if phase == "start":
                self._gesture += 1
            T = vtf.SE3.from_rotation_and_translation(vtf.SO3(np.asarray(handle.wxyz)), np.asarray(handle.position))
            app.events.submit(PageEvent("drag", cid, key=DRAG_KEY, value=None,
                                        run=lambda M=T.as_matrix(), p=phase, g=self._gesture: self._drag(M, p, g)))

        handle.on_update(moved)

    # -------------------------------------------------------------- drag
    def _drag(self, target: np.ndarray, phase: str, gesture: int) -> None:
        """One drag step (the newest of a run of them): IK to ``target``, applied."""
        if gesture != self._applied_gesture:
            self._applied_gesture = gesture
            self._stepped = False
        self._dragging = phase != "end"
        s = self.app.session
        d = s.design
        try:
            if self.ref is None or self._link_pose(d) is None:
                return
            step = self.solve_step(d, self.ref, target, position_only=bool(self.position_cb.value),
                                   max_iter=END_ITERATIONS if phase == "end" else STEP_ITERATIONS)
            q, free = step["q"], step["free"]
            q0 = d.q_vector()
            error = None
            if free.size and np.any(q[free] != q0[free]):
                names = d.layout.axis_names
                values = {names[i]: float(q[i]) for i in free}
                try:
                    self._apply(values, tuple(names[i] for i in free), first=not self._stepped)
                    self._stepped = True
                except DesignerError as e:
                    error = str(e)
            show(self.tool_md, self._status(d, step, error))
        finally:
            if phase == "end":
                self._place_handle(s.design, force=True)

    def _apply(self, values: dict, axes: tuple, *, first: bool) -> None:
        """Set the joints: the gesture's first change starts an undo step, the
        others join it (however long the hand rests between two moves)."""
        s = self.app.session
        gap = s.drag_gap
        if not first:
            s.drag_gap = float("inf")  # under the session lock: nothing else reads it meanwhile
        try:
            s.apply(lambda d: d.set_joint_values(values), f"drag the tool {self.ref.module}", kind="pose",
                    origin=self.panel.client.client_id, axes=axes, coalesce=not first)
        finally:
            s.drag_gap = gap

    def solve_step(self, d, ref: LinkRef, target: np.ndarray, *, position_only: bool,
                   max_iter: int = STEP_ITERATIONS) -> dict:
        """IK for one drag step from the design's joint values: the joint
        values to apply (within limits, loops closed, entering no new
        collision), the distance (m) and angle (rad) left, and why it stopped.
        Pure apart from the collision model's cache."""
        from ..physics import collision_model_of

        model = model_of(d)
        link = model.index[ref]
        q0 = d.q_vector()
        free, chords = moving_axes(model, link)
        loop_axes = sorted({a for c in chords for a in c.axes})
        held = [int(a) for a in free if a not in loop_axes]
        r = solve_ik(model, q0, link, target, position_only=position_only, max_iter=max_iter)

        def closed(q):
            if not chords:
                return q
            q, err = solve_closure(model, q, held)
            return q if err <= 10 * tol.closure else None

        q = closed(r.q)
        blocked = None
        cm = collision_model_of(d, self.app.meshes)
        if cm.checked.any():
            before = {(c.a, c.b) for c in cm.contacts(self.app.session.poses() if d is self.app.session.design
                                                       else model.fk(q0))}

            def new_contacts(qq):
                return [c for c in cm.contacts(model.fk(qq)) if (c.a, c.b) not in before]

            hit = new_contacts(q) if q is not None else []
            if q is None or hit:
                # The last collision-free (and closed) pose on the way from q0.
                lo_t, hi_t, best = 0.0, 1.0, q0
                for _ in range(BISECTIONS):
                    t = 0.5 * (lo_t + hi_t)
                    cand = closed(q0 + t * (r.q - q0))
                    bad = cand is None or new_contacts(cand)
                    if bad:
                        hi_t = t
                        if cand is not None and bad:
                            hit = bad
                    else:
                        lo_t, best = t, cand
                q = best
                blocked = hit[0].describe(d) if hit else "the loop(s) would not stay closed"
        elif q is None:
            q, blocked = q0, "the loop(s) would not stay closed"
        T = model.fk(q)[link]
        dist = float(np.linalg.norm(target[:3, 3] - T[:3, 3]))
        ang = float(np.linalg.norm(_se3.log_rotation(target[:3, :3] @ T[:3, :3].T)))
        return {"q": q, "free": free, "distance_m": dist, "angle_rad": ang, "position_only": position_only,
                "blocked": blocked, "ik": r}

    def _status(self, d, step: dict, error: str | None) -> Md:
        head = f"**Tool** {esc(tool_label(d, self.ref))}"
        mm, deg = step["distance_m"] * 1000.0, float(np.degrees(step["angle_rad"]))
        po = step["position_only"]
        if mm <= REACHED_MM and (po or deg <= REACHED_DEG):
            text = f"{head}: reached" + (" (position only)" if po else "")
        else:
            text = f"{head}: out of reach by {mm:.2f} mm" + (" (position only)" if po else f", {deg:.2f} deg")
            if step["blocked"]:
                text += f"; stopped before a collision ({esc(step['blocked'])})"
        if error:
            text += f"\n\n⚠ {esc(error)}"
        return Md(text)

    # --------------------------------------------------------- workspace
    def clear_workspace(self, why: str | Md = "not sampled.") -> None:
        self._ws_gen += 1  # a sampling under way stops at its next batch, and is not shown
        self._ws_running = False
        self._ws_for = None
        if self._ws_cloud is not None:
            self._ws_cloud.remove()
            self._ws_cloud = None
        self._ws_hull = None
        self._show_hull()
        if self.ws_bar.visible:
            self.ws_bar.visible = False
        show(self.ws_md, Md("**Workspace**: ") + why)

    def _show_hull(self) -> None:
        """The hull drawn while 'Show the hull' is ticked and the cloud has one."""
        want = bool(self.hull_cb.value) and self._ws_hull is not None
        if want and self._hull_node is None:
            v, f = self._ws_hull
            self._hull_node = self.panel.client.scene.add_mesh_simple(
                HULL, v, f, color=HULL_COLOR, opacity=HULL_OPACITY, flat_shading=True, cast_shadow=False,
                receive_shadow=False)
        elif not want and self._hull_node is not None:
            self._hull_node.remove()
            self._hull_node = None

    def _start_sampling(self) -> None:
        if self._ws_running:
            self.panel.message("the workspace is being sampled already", error=True)
            return
        d = self.app.session.design
        ref = self.ref
        if ref is None or self._link_pose(d) is None:
            self.panel.message("choose an end-effector first (the design has none)", error=True)
            return
        n = int(min(MAX_SAMPLES, max(1, round(float(self.samples_n.value)))))
        self.clear_workspace(Md(f"of {esc(tool_label(d, ref))}: sampling 0 / {n} ..."))
        gen = self._ws_gen
        self._ws_running = True
        self._ws_job = _structure(d)
        label = tool_label(d, ref)
        q_base = d.q_vector()
        meshes = self.app.meshes
        events = self.app.events

        def progress(done: int, total: int) -> None:
            if self._ws_gen != gen:
                raise _Cancelled()
            events.submit(PageEvent("task", -1, acknowledge=False,
                                    run=lambda: self._show_progress(gen, label, done, total)))

        def compute():
            from ..motion import sample_workspace
            from ..physics import CollisionModel

            model = model_of(d)
            link = model.index[ref]
            # Its own collision model: the edit path's keeps its incremental cache.
            cm = CollisionModel(d, meshes)
            if not cm.checked.any():
                cm = None
            ws = sample_workspace(model, link, n, rng=np.random.default_rng(), q_base=q_base,
                                  batch=max(100, n // 10), progress=progress, keep_q=True, collision_model=cm)
            axes = [model.axis_names.index(a) for a in ws.sampled_axes]
            manip = position_manipulability(model, link, ws.q_samples, axes)
            hull = None
            if ws.n_points >= 4 and ws.hull_volume:
                try:
                    from scipy.spatial import ConvexHull

                    h = ConvexHull(ws.points)
                    used = np.unique(h.simplices)
                    remap = np.full(ws.points.shape[0], -1, dtype=np.int64)
                    remap[used] = np.arange(used.size)
                    hull = (ws.points[used].astype(np.float32), remap[h.simplices].astype(np.uint32))
                except Exception:  # noqa: BLE001 - no hull to draw (degenerate, or scipy missing)
                    hull = None
            return ws, manip, hull

        self.app.events.run_off_worker(compute, lambda result: self._show_workspace(gen, d, ref, result), long=True)

    def _show_progress(self, gen: int, label: str, done: int, total: int) -> None:
        if gen == self._ws_gen and self._ws_running and self.app.panel(self.panel.client.client_id) is self.panel:
            show(self.ws_md, Md(f"**Workspace** of {esc(label)}: sampling {done} / {total} ..."))

    def _show_workspace(self, gen: int, d, ref: LinkRef, result) -> None:
        if gen != self._ws_gen or self.app.panel(self.panel.client.client_id) is not self.panel:
            return  # cleared meanwhile (or the page has gone)
        self._ws_running = False
        if isinstance(result, _Cancelled):
            return
        if isinstance(result, Exception):
            show(self.ws_md, Md(f"**Workspace**: could not be sampled ({esc(type(result).__name__)}: {esc(result)})"))
            return
        now = self.app.session.design
        if _structure(now) != _structure(d) or ref != self.ref:
            show(self.ws_md, Md("**Workspace**: cleared: the design changed."))
            return
        ws, manip, self._ws_hull = result
        colors = colormap(manip) if ws.n_points else np.zeros((0, 3), dtype=np.uint8)
        if ws.n_points:
            self._ws_cloud = self.panel.client.scene.add_point_cloud(
                CLOUD, ws.points.astype(np.float32), colors, point_size=POINT_SIZE, precision="float32",
                point_shape="circle", point_shading="flat")
        self._ws_for = (_structure(d), ref, d.env)
        vol = ws.hull_volume
        vol_text = "unknown (no convex hull: scipy is missing)" if vol is None else volume_text(vol)
        dropped = f" ({ws.n_colliding} colliding dropped)" if ws.n_colliding is not None else \
            " (not checked for collisions: the design has no collision shapes)"
        lines = [f"**Workspace** of {esc(tool_label(d, ref))}: {ws.n_points} points from {ws.n_samples} samples{dropped}, "
                 f"hull volume {vol_text}."]
        if ws.n_points:
            lines.append(f"Colour: manipulability of the tool's position over {len(ws.sampled_axes)} sampled axes, "
                         f"dark blue (low) to yellow (high, {float(manip.max()):.3g}): the bar below."
                         + (" Loop axes held at their current values." if ws.loops == "hold" else ""))
        self._ws_text = Md("\n\n".join(lines))
        if ws.n_points:
            show(self.ws_bar, colorbar_html(float(manip.max())))
            self.ws_bar.visible = True
        self._show_hull()
        show(self.ws_md, self._ws_text + (STALE_NOTE if d.env != now.env else Md("")))


def parse_tool_status(text: str) -> dict:
    """What the tool line says: reached, distance (mm) and angle (deg, None
    in position-only mode or when reached)."""
    m = re.search(r"out of reach by ([\d.]+) mm(?:, ([\d.]+) deg)?", text)
    po = "(position only)" in text
    return {"reached": ": reached" in text, "distance_mm": float(m.group(1)) if m else 0.0,
            "angle_deg": None if po else (float(m.group(2)) if m else 0.0), "position_only": po, "text": text}


def parse_workspace_summary(text: str) -> dict:
    out: dict = {"text": text}
    m = re.search(r"(\d+) points from (\d+) samples", text)
    if m:
        out["points"], out["samples"] = int(m.group(1)), int(m.group(2))
    m = re.search(r"\((\d+) colliding dropped\)", text)
    out["colliding"] = int(m.group(1)) if m else None
    m = re.search(r"hull volume ([\d.]+(?:e[-+]?\d+)?) (L|m\^3)", text)
    out["volume_cm3"] = float(m.group(1)) * (1000.0 if m.group(2) == "L" else 1e6) if m else None
    return out


__all__ = ["PosingTab", "colorbar_html", "end_effectors", "parse_tool_status", "parse_workspace_summary", "tool_label",
           "volume_text"]
