"""The Motion section of the Pose tab: plan a move from the current pose, play it, see every joint's torque.

**Goal.** A stored pose (*Store this pose as a goal* keeps the current
joint values under a name, for this page, across edits), or the Pose tab's
end-effector at a target of the Explore tab's task (its position), or at a
point typed as ``x, y, z`` (m; filled with where it is now): collision-free
position IK (``designer.motion._plan.goal_for_targets``). The task's
targets are read when the design changes and when a pose is stored.
The start is always the design's current pose.

**Plan.** ``designer.motion._plan.plan_move`` (the ``designer move`` of the
command line: OMPL's RRT-Connect, shortcut, toppra within each servo's
velocity and acceleration limits times *Speed* (0.05-2), RNEA torques, clearance)
runs off the edit path (``events.run_off_worker(long=True)``), its stage
shown as it goes. The result: feasible or not (which joint, when, by how
much), the duration, per joint the peak torque against the servo's effort,
and a chart (viser's uPlot) of every joint's |torque| / effort over time
against the limit 1.

**Play.** The move is shown as a per-page figure (lines between the link
frames, the joints as points; red where the joint's torque exceeds its
effort at that moment, and a red figure at the first moment any does) that
never edits the design. *Time* scrubs; *Play* runs it in real time (a timer
on the worker, ``PLAY_FPS`` frames a second), *Loop* starts it again at the
end.

**Stale plans.** Any change of the design (a joint, the structure, the
surroundings) clears the plan, the chart and the figure: the plan was made
for the design as it was.

Like the other tabs: callbacks only record events (``Page.on``); these
methods run on the app's worker with the session lock held.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..model import DesignerError, model_of
from ._events import PageEvent
from ._markup import Md, add_markdown, esc, show
from ._page import Page

FIGURE = "/motion/figure"
JOINTS = "/motion/joints"
OVER = "/motion/over"
FIRST = "/motion/first_over"
PLAY_FPS = 15.0
TIME_STEP = 0.1  # s: the scrub slider's step (the panel's sliders keep one decimal and half-unit ends)
NO_GOAL = "(choose a goal)"
TOOL_POINT = "the end-effector at the point below"
TASK_PREFIX = "the end-effector at task target "
FIGURE_COLOR = (40, 110, 220)
OVER_COLOR = (230, 30, 30)
_SERIES_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                  "#bcbd22", "#17becf")


class MotionTab:
    """The Motion controls (given a Page and the Pose tab, for its end-effector)."""

    def __init__(self, panel: Page, gui, posing=None):
        self.panel = panel
        self.app = panel.app
        self.posing = posing
        self.stored: dict[str, np.ndarray] = {}
        self.motion = None  # the plan shown
        self._plan_for = None  # the Design it was made for
        self._gen = 0
        self._planning = False
        self._playing_since: tuple[float, float] | None = None  # (wall clock, motion time) at play start
        self._chart = None
        self._nodes: dict[str, object] = {}
        with gui.add_folder("Motion", expand_by_default=True):
            self.intro_md = add_markdown(gui, Md("**Motion**: from the current pose to a goal: store a pose as a "
                                                 "goal (or type a point for the end-effector), then *Plan*."))
            self.goal_dd = gui.add_dropdown("Goal", self._options(), initial_value=NO_GOAL)
            self.store_btn = gui.add_button("Store this pose as a goal", color="gray",
                                            hint="Keep the current joint values as a goal (this page, across edits)")
            self.point_txt = gui.add_text("Point (x, y, z m)", "",
                                          hint="Where the Pose tab's end-effector should go (world, metres)")
            self.speed_n = gui.add_number("Speed", 1.0, min=0.05, max=2.0, step=0.05,
                                          hint="Times every servo's velocity and acceleration limit (1: at them)")
            self.plan_btn = gui.add_button("Plan", hint="Plan a collision-free move, time it to the servos and "
                                                        "check every joint's torque (off the edit path)")
            self.status_md = add_markdown(gui, Md("**Plan**: none."))
            self.time_sl = gui.add_slider("Time (s)", min=0.0, max=1.0, step=TIME_STEP, initial_value=0.0,
                                         disabled=True)
            self.play_cb = gui.add_checkbox("Play", False, disabled=True, hint="Play the move in real time")
            self.loop_cb = gui.add_checkbox("Loop", False, hint="Start again at the end")
            self.chart_md = add_markdown(gui, Md(""))
            self._gui = gui
            self._chart_folder = gui.add_folder("Torque / effort over time", expand_by_default=True, visible=False)
        on = panel.on
        on(self.goal_dd, self._goal_chosen, "on_update")
        on(self.store_btn, self._store)
        on(self.point_txt, lambda: None, "on_update")
        on(self.speed_n, lambda: None, "on_update")
        on(self.plan_btn, self._start_planning)
        on(self.time_sl, self._scrubbed, "on_update")
        on(self.play_cb, self._play_toggled, "on_update")
        on(self.loop_cb, lambda: None, "on_update")

    # ------------------------------------------------------------ goals
    def _task_targets(self) -> dict[str, np.ndarray]:
        """The Explore tab's task targets as points (a pose target's position), by option label."""
        try:
            task = self.app.explorer.state().task
            names = task.target_names()
            return {f"{TASK_PREFIX}{n}": t.point for n, t in zip(names, task.targets)}
        except Exception:  # noqa: BLE001 - no explorer or no task: no such goals
            return {}

    def _options(self) -> tuple[str, ...]:
        return (NO_GOAL, *self.stored, *self._task_targets(), TOOL_POINT)

    def _store(self) -> None:
        d = self.app.session.design
        name = f"pose {len(self.stored) + 1}"
        self.stored[name] = d.q_vector().copy()
        self.goal_dd.options = self._options()
        self.goal_dd.value = name
        self.panel.message(f"stored the current pose as {name!r}: move to a start pose, then Plan")

    def _tool(self, d):
        ref = getattr(self.posing, "ref", None) if self.posing is not None else None
        if ref is None or not d.has_module(ref.module):
            return None
        return ref

    def _goal_chosen(self) -> None:
        if self.goal_dd.value == TOOL_POINT and not self.point_txt.value.strip():
            d = self.app.session.design
            ref = self._tool(d)
            if ref is not None:
                p = self.app.session.poses()[model_of(d).index[ref]][:3, 3]
                self.point_txt.value = ", ".join(f"{v:.4f}" for v in p)

    def _goal(self, d) -> np.ndarray | dict:
        """Joint values, or {link label: point} for the IK; raises DesignerError."""
        g = self.goal_dd.value
        if g in self.stored:
            q = self.stored[g]
            if q.shape != (model_of(d).n_axes,):
                raise DesignerError(f"{g!r} was stored for another structure: store a new goal")
            return q
        targets = self._task_targets()
        if g == TOOL_POINT or g in targets:
            ref = self._tool(d)
            if ref is None:
                raise DesignerError("choose an end-effector in the Pose tab above first")
            if g in targets:
                return {d.layout.link_labels[ref]: tuple(float(v) for v in targets[g])}
            try:
                p = [float(v) for v in self.point_txt.value.replace(";", ",").split(",")]
            except ValueError:
                p = []
            if len(p) != 3 or not all(np.isfinite(p)):
                raise DesignerError(f"Point: expected x, y, z in metres, got {self.point_txt.value[:40]!r}")
            return {d.layout.link_labels[ref]: tuple(p)}
        raise DesignerError("choose a goal first: store a pose, or the end-effector at a point")

    # ---------------------------------------------------------- planning
    def _start_planning(self) -> None:
        if self._planning:
            self.panel.message("a move is being planned already", error=True)
            return
        d = self.app.session.design
        if not d.modules or model_of(d).n_axes == 0:
            self.panel.message("the design has no joint to move", error=True)
            return
        try:
            goal = self._goal(d)
        except DesignerError as e:
            self.panel.message(str(e), error=True)
            return
        self.clear("planning ...")
        self._gen += 1
        gen = self._gen
        self._planning = True
        speed = float(min(2.0, max(0.05, self.speed_n.value)))
        meshes = self.app.meshes
        events = self.app.events
        q0 = d.q_vector()

        def progress(stage: str, fraction: float) -> None:
            events.submit(PageEvent("task", -1, acknowledge=False,
                                    run=lambda: self._show_stage(gen, stage)))

        def compute():
            from ..motion._plan import goal_for_targets, plan_move

            q1 = goal if isinstance(goal, np.ndarray) else goal_for_targets(d, goal, q0, meshes=meshes)
            return plan_move(d, q0, q1, speed=speed, meshes=meshes, progress=progress)

        self.app.events.run_off_worker(compute, lambda result: self._show_plan(gen, d, result), long=True)

    def _alive(self, gen: int) -> bool:
        return gen == self._gen and self.app.panel(self.panel.client.client_id) is self.panel

    def _show_stage(self, gen: int, stage: str) -> None:
        if self._alive(gen) and self._planning:
            show(self.status_md, Md(f"**Plan**: {esc(stage)} ..."))

    def _show_plan(self, gen: int, d, result) -> None:
        if not self._alive(gen):
            return
        self._planning = False
        if isinstance(result, Exception):
            why = str(result) if isinstance(result, DesignerError) else f"{type(result).__name__}: {result}"
            show(self.status_md, Md("**Plan**: failed: ") + esc(why))
            self.panel.message(f"no move: {why}", warning=True)
            return
        if d is not self.app.session.design:
            show(self.status_md, Md("**Plan**: none (the design changed while planning)."))
            return
        self.motion, self._plan_for = result, d
        rep = result.report()
        head = Md("**Plan**: ") + (Md("feasible") if rep["feasible"] else Md("**not feasible**: ") + esc(rep["message"]))
        lines = [head + Md(f", {rep['duration_s']:.3f} s ({esc(rep['planner'])}, planned in "
                           f"{rep['planning_s']:.2f} s)")]
        if rep["min_clearance_mm"] is not None:
            lines.append(Md(f"Minimum clearance {rep['min_clearance_mm']:.1f} mm."))
        rows = [Md("| joint | peak torque | effort | peak / effort |"), Md("| --- | --- | --- | --- |")]
        for n, j in rep["joints"].items():
            frac = "" if j["peak_fraction"] is None else f"{j['peak_fraction']:.2f}"
            eff = "" if j["effort_nm"] is None else f"{j['effort_nm']:.3g} N m"
            rows.append(Md("| ") + esc(n) + Md(f" | {j['peak_torque_nm']:.3g} N m | {eff} | {frac} |"))
        notes = [esc(x) for x in rep["notes"]]
        show(self.status_md, Md("\n\n").join(lines + [Md("\n").join(rows)] + notes))
        self._precompute(result)
        self.time_sl.max = max(0.5, math.ceil(result.duration * 2.0) / 2.0)  # half-unit ends, as every slider
        self.time_sl.value = 0.0
        self.time_sl.disabled = False
        self.play_cb.disabled = False
        self._show_chart(result)
        self._show_first_over(result)
        self._show_at(0.0)

    def _show_chart(self, motion) -> None:
        names = model_of(motion.design).axis_names
        eff = [motion.limits[n]["effort"] for n in names]
        cols = [i for i, e in enumerate(eff) if e is not None]
        if not cols:
            show(self.chart_md, Md("*No joint gives an effort: no torque chart.*"))
            return
        frac = [np.abs(motion.tau[:, i]) / eff[i] for i in cols]
        data = (np.asarray(motion.t, dtype=float), *frac, np.ones(len(motion.t)))
        series = ({"label": "t (s)"},
                  *({"label": names[i], "stroke": _SERIES_COLORS[k % len(_SERIES_COLORS)], "width": 1.5}
                    for k, i in enumerate(cols)),
                  {"label": "limit", "stroke": "#e01e1e", "width": 2, "dash": [6, 4]})
        if self._chart is not None:
            self._chart.remove()
        with self._chart_folder:
            self._chart = self._gui.add_uplot(data, series, title="|torque| / effort", aspect=1.6,
                                              scales={"x": {"time": False}})
        self._chart_folder.visible = True
        show(self.chart_md, Md("Every joint's |torque| over its servo's effort; above the dashed line at 1 the "
                               "servo cannot give it."))

    # ------------------------------------------------------------- play
    def _precompute(self, motion) -> None:
        """The figure at every sample, once per plan: link-to-link segments and a point on each
        axis near the link that owns it (from the world screws: one batched walk)."""
        from ..physics._statics import _mass_model, _world_screws

        model = model_of(motion.design)
        Q = np.ascontiguousarray(motion.q)
        P = model.fk(Q)
        kids = np.array([i for i, p in enumerate(model.parent) if p >= 0], dtype=np.int64)
        pos = P[..., :3, 3]  # (B, n_links, 3)
        self._segs = np.stack([pos[:, model.parent[kids]], pos[:, kids]], axis=2).astype(np.float32)
        mm = _mass_model(motion.design)
        S = _world_screws(model, Q, P, mm.screw_links)  # (B, 6, n_axes)
        w, v = np.transpose(S[:, :3], (0, 2, 1)), np.transpose(S[:, 3:], (0, 2, 1))
        o = pos[:, mm.axis_link]  # the owning link's origin (B, n_axes, 3)
        rev = np.linalg.norm(w, axis=2, keepdims=True) > 0.5
        p0 = np.cross(w, v)
        on_axis = p0 + w * np.einsum("bij,bij->bi", w, o - p0)[..., None]
        self._pts = np.where(rev, on_axis, o).astype(np.float32)

    def _show_at(self, t: float) -> None:
        mo = self.motion
        if mo is None:
            return
        k = int(np.clip(np.searchsorted(mo.t, t), 0, len(mo.t) - 1))
        scene = self.panel.client.scene
        if self._segs.shape[1]:
            self._nodes["figure"] = scene.add_line_segments(FIGURE, self._segs[k], FIGURE_COLOR, thickness=0.006)
        pts = self._pts[k]
        over = self._over_at(k)
        colors = np.tile(np.array(FIGURE_COLOR, dtype=np.uint8), (len(pts), 1))
        colors[over] = OVER_COLOR
        if len(pts):
            self._nodes["joints"] = scene.add_point_cloud(JOINTS, pts, colors, point_size=0.02,
                                                          point_shape="circle")

    def _over_at(self, k: int) -> np.ndarray:
        mo = self.motion
        names = model_of(mo.design).axis_names
        eff = np.array([np.nan if mo.limits[n]["effort"] is None else mo.limits[n]["effort"] for n in names])
        with np.errstate(invalid="ignore"):
            return np.abs(mo.tau[k]) > eff

    def _show_first_over(self, mo) -> None:
        v = [x for x in mo.violations() if x["kind"] == "torque"]
        if not v:
            return
        first = min(v, key=lambda x: x["first_t"])
        k = int(np.searchsorted(mo.t, first["first_t"]))
        if self._segs.shape[1]:
            self._nodes["first"] = self.panel.client.scene.add_line_segments(FIRST, self._segs[k], OVER_COLOR,
                                                                             thickness=0.004)

    def _scrubbed(self) -> None:
        if self.motion is not None:
            self._show_at(float(self.time_sl.value))

    def _play_toggled(self) -> None:
        if self.play_cb.value and self.motion is not None:
            t0 = float(self.time_sl.value)
            if t0 >= self.motion.duration - 1e-9:
                t0 = 0.0
            self._playing_since = (time.monotonic(), t0)
            self._tick(self._gen)
        else:
            self._playing_since = None

    def _tick(self, gen: int) -> None:
        if gen != self._gen or self._playing_since is None or self.motion is None or not self._alive(gen):
            return
        wall0, t0 = self._playing_since
        T = self.motion.duration
        t = t0 + (time.monotonic() - wall0)
        if t >= T:
            if self.loop_cb.value:
                self._playing_since = (time.monotonic(), 0.0)
                t = 0.0
            else:
                t = T
                self._playing_since = None
                self.play_cb.value = False
        self.time_sl.value = round(min(t, T), 1)
        self._show_at(t)
        if self._playing_since is not None:
            self.app.events.schedule(("motion-play", self.panel.client.client_id), 1.0 / PLAY_FPS,
                                     lambda: self._tick(gen), background=True)

    # ------------------------------------------------------------- clear
    def clear(self, why: str = "none.") -> None:
        self._gen += 1
        self._planning = False
        self.motion, self._plan_for, self._playing_since = None, None, None
        for h in self._nodes.values():
            h.remove()
        self._nodes.clear()
        if self._chart is not None:
            self._chart.remove()
            self._chart = None
        self._chart_folder.visible = False
        show(self.chart_md, Md(""))
        show(self.status_md, Md("**Plan**: ") + esc(why))
        self.play_cb.value = False
        self.play_cb.disabled = True
        self.time_sl.disabled = True

    def show(self, *, structure: bool = False) -> None:
        """After any change of the design: a plan made for another design goes."""
        d = self.app.session.design
        if (self.motion is not None or self._planning) and d is not self._plan_for:
            if self._planning and self._plan_for is None:
                return  # planning: _show_plan sees the design changed
            self.clear("cleared: the design changed (plan again).")
        if structure:
            n = model_of(d).n_axes if d.modules else 0
            for name in [k for k, q in self.stored.items() if q.shape != (n,)]:
                del self.stored[name]
        opts = self._options()
        if tuple(self.goal_dd.options) != opts:
            if self.goal_dd.value not in opts:
                self.goal_dd.value = NO_GOAL
            self.goal_dd.options = opts


__all__ = ["MotionTab"]
