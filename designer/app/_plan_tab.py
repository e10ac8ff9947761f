"""The Plan tab of a page: the fewest steps from the design to a target, applied one undo step at a time.

The target is an example (the Target dropdown), a design or AIM file
(Target file), a result of the Explore tab's search (by rank), or the design as it was a number of edits ago (the session's
undo history); "From empty" plans the
assembly of the target instead. Plan the steps shows the number of steps and the
list; Apply next step makes the next one the current design (one undo step
each, so Undo walks back), with the step's module marked in the 3-D view
(a red box and a label, this page only); Step back undoes the last applied
step. Download instructions sends the target's build instructions (one
offline HTML file, designer/formats/_instructions.py). A tab uses only its
Page (``_page.py``); the plan itself is ``designer.explore._plan``.
"""

from __future__ import annotations

import numpy as np
import viser

from ..model import DesignerError, LinkRef, model_of
from ._events import PageEvent
from ._markup import Md, add_markdown, esc, show
from ._page import Page

BEFORE_EDITS = "(the design some edits ago)"
FROM_FILE = "(the file opened below)"
FROM_EXPLORE = "(an Explore result, by rank)"
MARK = "/plan_step"
STEPS_SHOWN = 40


class PlanTab:
    def __init__(self, page: Page, gui):
        self.page = page
        app = page.app
        labels = list(app.example_labels().values())
        self.target_dd = gui.add_dropdown("Target", [BEFORE_EDITS, FROM_FILE, FROM_EXPLORE] + labels, initial_value=BEFORE_EDITS)
        self.back_num = gui.add_number("Edits back", initial_value=1, min=1, step=1,
                                       hint="With the first target: the design as it was this many edits ago")
        self.rank_num = gui.add_number("Result rank", initial_value=1, min=1, step=1,
                                       hint="With an Explore result: its rank in the Explore tab's table")
        self.empty_cb = gui.add_checkbox("From empty", initial_value=False,
                                         hint="Plan the assembly of the target from nothing")
        self.upload = gui.add_upload_button("Target file (design or AIM JSON)", mime_type="application/json")
        self.file_target = None  # (design, file name) of the last target file opened
        self.plan_btn = gui.add_button("Plan the steps", hint="The fewest steps from the current design to the target")
        self.summary_md = add_markdown(gui, Md("Pick a target and press **Plan the steps**."))
        self.next_btn = gui.add_button("Apply next step", hint="Make the next step (one undo step)")
        self.back_btn = gui.add_button("Step back", color="gray", hint="Undo the last step applied")
        self.dl_btn = gui.add_button("Download instructions", color="gray", icon=viser.Icon.DOWNLOAD,
                                     hint="The target's build instructions: one HTML file, pictures inside")
        self.steps_md = add_markdown(gui)
        self.plan = None
        self.target = None
        self.applied = 0  # steps of the plan applied
        self.states: list = []  # design before step 1, after step 1, ... (what the session holds at each)
        self._marks: list = []  # this page's scene handles marking the step's module
        for h in (self.target_dd, self.back_num, self.rank_num, self.empty_cb):
            page.on(h, lambda: None, "on_update")
        page.on(self.plan_btn, lambda: page.run(self._plan))
        page.on(self.next_btn, lambda: page.run(self._next))
        page.on(self.back_btn, lambda: page.run(self._back))
        page.on(self.dl_btn, lambda: page.download("build.html", self._instructions))
        upload, cid = self.upload, page.client.client_id

        async def record_upload(event) -> None:
            if event.client is not None:
                f = upload.value  # this upload's file, read as it arrives
                app.events.submit(PageEvent("action", cid, run=lambda: page.run(lambda: self._open_target(f))))

        upload.on_upload(record_upload)

    def _open_target(self, f) -> None:
        """Read an uploaded file as the target (the design is not changed)."""
        from ..formats import load

        if f is None:
            raise DesignerError("the upload arrived empty")
        session = self.page.app.session
        d = load(f.content, source=f.name, catalog=session.catalog)
        session.check_meshes(d, f.name)
        self.file_target = (d, f.name)
        self.target_dd.value = FROM_FILE
        self.page.message(f"target {f.name}: {len(d.modules)} modules; press Plan the steps")

    # ------------------------------------------------------------ target
    def _target(self):
        app = self.page.app
        choice = self.target_dd.value
        if choice == BEFORE_EDITS:
            n = int(self.back_num.value or 1)
            return app.session.design_before(n), f"the design {n} edit{'s' if n != 1 else ''} ago"
        if choice == FROM_EXPLORE:
            k = int(self.rank_num.value or 1)
            results = app.explorer.state().results
            if not 1 <= k <= len(results):
                raise DesignerError(f"the Explore tab lists {len(results)} results, not a rank {k}"
                                    + ("" if results else ": start a search there first"))
            rec = results[k - 1]
            d, _note = app.explorer.result_design(rec)
            return d, f"search result {rec['hash'][:8]} (rank {k})"
        if choice == FROM_FILE:
            if self.file_target is None:
                raise DesignerError("open a target file first (Target file, below the dropdown)")
            d, name = self.file_target
            return d, f"file {name}"
        name = next((k for k, v in app.example_labels().items() if v == choice), None)
        if name is None:
            raise DesignerError(f"no example {choice!r}")
        from ..formats import load

        return load(app.examples_dir / f"{name}.json", catalog=app.session.catalog), f"example {name}"

    def _plan(self) -> None:
        from ..explore._plan import plan

        app = self.page.app
        target, what = self._target()
        if not target.modules:
            raise DesignerError(f"{what} has no modules: nothing to plan towards")
        start = None if self.empty_cb.value else app.session.design
        p = plan(start, target, meshes=app.session.meshes)
        self.plan, self.target, self.applied = p, target, 0
        self.states = [app.session.design if start is not None else None] + [s.design for s in p.steps]
        self._clear_mark()
        self._show(what)
        if not p.feasible:
            f = p.failure or {}
            self.page.message(f"no feasible plan to {what}: step {f.get('step')}: {f.get('reason')}", warning=True)
        else:
            self.page.message(f"plan to {what}: {p.length} step{'s' if p.length != 1 else ''}")

    def _show(self, what: str = "") -> None:
        p = self.plan
        if p is None:
            return
        if not p.feasible:
            f = p.failure or {}
            show(self.summary_md, Md(f"**No feasible plan** to {esc(what)}: step {esc(f.get('step'))} "
                                     f"({esc(f.get('action', '?'))}): {esc(f.get('reason'))}"))
            show(self.steps_md, Md(""))
            return
        counts = ", ".join(f"{n} {k}" for k, n in p.counts().items() if n) or "nothing to do"
        head = Md(f"**{p.length} step{'s' if p.length != 1 else ''}** ({esc(counts)}), "
                  f"{p.kept_connectors} connectors kept; applied {self.applied} of {p.length}.")
        if what:
            head = Md(f"To {esc(what)}: ") + head
        show(self.summary_md, head)
        lines = []
        for i, s in enumerate(p.steps[:STEPS_SHOWN], 1):
            mark = "**→** " if i == self.applied + 1 else ("✓ " if i <= self.applied else "")
            lines.append(Md(f"{i}. {mark}") + esc(s.describe()) + (Md(f" *({esc(s.note)})*") if s.note else Md("")))
        if len(p.steps) > STEPS_SHOWN:
            lines.append(Md(f"... and {len(p.steps) - STEPS_SHOWN} more"))
        show(self.steps_md, Md("\n".join(lines)))

    # ------------------------------------------------------------ stepping
    def _next(self) -> None:
        p = self.plan
        if p is None or not p.feasible:
            raise DesignerError("press Plan the steps first (and find a feasible plan)")
        if self.applied >= p.length:
            raise DesignerError("every step of the plan is applied")
        session = self.page.app.session
        expected = self.states[self.applied]
        if expected is not None and session.design is not expected:
            raise DesignerError("the design changed since the plan was made: press Plan the steps again")
        s = p.steps[self.applied]
        session.replace(s.design, f"plan step {self.applied + 1}: {s.describe()}")
        self.states[self.applied + 1] = session.design
        self.applied += 1
        self._mark(s)
        self._show()
        self.page.message(f"step {self.applied} of {p.length}: {s.describe()}")

    def _back(self) -> None:
        p = self.plan
        if p is None or self.applied == 0:
            raise DesignerError("no step of the plan is applied")
        session = self.page.app.session
        if session.design is not self.states[self.applied]:
            raise DesignerError("the design changed since the last step: Undo walks back instead")
        session.undo()
        self.applied -= 1
        if self.applied:
            self._mark(p.steps[self.applied - 1])
        else:
            self._clear_mark()
        self._show()

    def _mark(self, step) -> None:
        """A red box around the step's module (or where it was) and a label, on this page."""
        d = step.design
        scene = self.page.client.scene
        pos = None
        if d.has_module(step.module):
            model = model_of(d)
            poses = model.fk(d.q_vector())
            pos = poses[model.index[LinkRef(step.module, 0)]][:3, 3]
        elif step.to is not None and d.has_module(step.to.module):
            model = model_of(d)
            pos = model.fk(d.q_vector())[model.index[LinkRef(step.to.module, 0)]][:3, 3]
        if pos is None:
            self._clear_mark()
            return
        self._clear_mark()
        at = tuple(float(x) for x in np.asarray(pos))
        self._marks = [
            scene.add_box(f"{MARK}/box", color=(230, 40, 40), dimensions=(0.07, 0.07, 0.07), wireframe=True,
                          position=at),
            scene.add_label(f"{MARK}/label", f"step {self.applied}: {step.action} {step.module}",
                            position=(at[0], at[1], at[2] + 0.06)),
        ]

    def _clear_mark(self) -> None:
        for h in self._marks:
            h.remove()
        self._marks = []

    # ------------------------------------------------------------ instructions
    def _instructions(self) -> str:
        from ..explore._plan import plan
        from ..formats._instructions import instructions_html, render_states

        target, what = self._target()
        if not target.modules:
            raise DesignerError(f"{what} has no modules")
        meshes = self.page.app.session.meshes
        p = plan(None, target, meshes=meshes)
        if not p.feasible:
            f = p.failure or {}
            raise DesignerError(f"no feasible assembly order for {what}: step {f.get('step')}: {f.get('reason')}")
        steps = [s.as_dict() for s in p.steps]
        pictures = render_states([s.design for s in p.steps], steps, meshes=meshes)
        return instructions_html(target, steps, pictures, title=what)
