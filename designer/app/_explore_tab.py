"""The Explore tab of a page: a task, its search in the background, the ranked results.

The task comes from ``examples/tasks`` (the Task dropdown), from a task file
(Open task file), or from the fields below them: modules and how many of
each, the most modules, the twists, a floor, and position targets as lines
``name x y z tolerance``. Start search applies the fields and starts the
search (the page stays usable; every page shows its progress); the results
table ranks what it found with scores and metrics; Open result makes one the
current design (undoable), posed at a target it reaches. Like the rest of
the panel, callbacks only record events; the app's worker runs these
methods. The state lives in the app's Explorer (``_explorer.py``).
"""

from __future__ import annotations

import re
from pathlib import Path

from ..model import DesignerError
from ._events import PageEvent
from ._explorer import (
    EDITED,
    TIE_RULE,
    describe_types,
    distinct_digits,
    has_pose_targets,
    score_text,
    targets_text,
    task_fields,
)
from ._ghost import DesignPreview
from ._markup import Md, add_markdown, cell, code, esc, show
from ._page import Page

RESULTS_SHOWN = 10
NO_RESULT = "(no results yet)"
NO_CHOICE = "(choose a result: yours is no longer listed)"
FIRST_REACHED = "(the first it reaches)"
PREVIEW_3D = "Preview in 3-D"
HIDE_PREVIEW = "Hide the 3-D preview"
HEAD = "**Explore**"


def progress_markdown(st) -> Md:
    """The progress line of the tab."""
    task = st.task
    title = esc((task.title or "untitled task") if task is not None else "no task")
    source = esc(st.source)
    lines = [f"{HEAD}: {title}, {source}" if st.source == EDITED else f"{HEAD}: {title} ({source})"]
    if task is not None and task.notes and task.notes.strip():
        lines.append(f"*{esc(' '.join(task.notes.split()))}*")
    if st.running:
        if st.phase == "enumerating":
            lines.append("Listing the candidates (every robot the task's modules make)...")
        elif st.phase == "starting workers":
            lines.append(f"Starting the search's workers; {st.candidates:,} candidates to evaluate...")
        else:
            lines.append(f"Evaluating {st.size or '?'}-module candidates: {st.evaluated:,} of {st.todo:,} "
                         f"({st.rate:.1f} per s{eta_text(st)}); {st.reaching:,} reach every target so far.")
    if st.message:
        lines.append(Md("⚠ " if st.error else "") + esc(st.message))
    elif not st.running and not st.results:
        lines.append("Edit the task below or pick another, then Start search.")
    return Md("\n\n".join(lines))


def eta_text(st) -> str:
    """', about 2 min left' for the candidates being evaluated, from the rate so far ('' before there is one)."""
    left = max(0, st.todo - st.evaluated)
    if not st.rate or st.rate <= 0 or not st.todo:
        return ""
    s = left / st.rate
    if s < 1:
        return ", under a second left"
    if s < 90:
        return f", about {s:.0f} s left"
    if s < 5400:
        return f", about {s / 60:.0f} min left"
    return f", about {s / 3600:.1f} h left"


HASH_SHOWN = 8
"""Characters of a result's canonical hash the table shows (its label and Open use the same)."""


def results_markdown(explorer, st) -> Md:
    """The ranked results as a table (the best RESULTS_SHOWN)."""
    if not st.results:
        return Md("*No results yet.*")
    n_targets = len(st.task.targets) if st.task is not None else 0
    # Narrow enough for the panel: short headers and the hash's first characters.
    rows = ["| # | robot | reaches | manip. | margin | dof | hash |",
            "|---|---|---|---|---|---|---|"]
    shown = st.results[:RESULTS_SHOWN]
    dm = distinct_digits([r["score"]["min_manipulability"] for r in shown], 3)
    dt = distinct_digits([r["score"]["torque_margin"] for r in shown], 2)
    for k, rec in enumerate(shown, 1):
        s = rec["score"]
        try:
            dof = explorer.result_metrics(rec)["dof"]
        except Exception:  # noqa: BLE001 - a row without metrics is still a row
            dof = "?"
        rows.append(f"| {k} | {cell(describe_types(rec))} | {cell(s['reached'])}/{n_targets} | "
                    f"{cell(score_text(s['min_manipulability'], dm))} | {cell(score_text(s['torque_margin'], dt))} | "
                    f"{cell(dof)} | {cell(rec['hash'][:HASH_SHOWN])} |")
    rows.append(f"\n{TIE_RULE}")
    more = len(st.results) - RESULTS_SHOWN
    if more > 0:
        rows.append(f"\n... and {more} more in the Result list below.")
    if st.output:
        rows.append(f"\nEvery record of this search is in {code(st.output)} on the server (Download results "
                    f"below{' once it ends' if st.running else ''}); the next search replaces this list.")
    return Md("\n".join(rows))


def result_label(k: int, rec: dict) -> str:
    s = rec["score"]
    mark = "reaches all" if s["feasible"] else f"reaches {s['reached']}"
    return f"{k}: {rec['modules']} modules, {mark} ({rec['hash'][:8]})"


_LABEL_HASH = re.compile(r"\(([0-9a-f]{8})\)$")


def label_hash(label: str) -> str | None:
    """The (short) canonical hash a result label ends with: results are
    identified by it, not by their rank, which moves while a search runs."""
    m = _LABEL_HASH.search(label)
    return m.group(1) if m else None


class ExploreTab:
    def __init__(self, panel: Page, gui):
        self.panel = panel
        self.app = panel.app
        ex = self.app.explorer
        self._task_version = -1
        self._acting = False  # this page changed the task (its fields are not someone else's to warn about)
        self._shown_task = None  # the task the fields were last written from
        self._results: tuple = ()
        self._chosen: str | None = None  # the short hash of the result this page's user chose (None: rank 1)
        self.status_md = add_markdown(gui, Md(HEAD))
        names = ex.task_names()
        self.task_dd = gui.add_dropdown("Task", tuple(names) or ("(none)",), initial_value=(names or ["(none)"])[0])
        self.upload = gui.add_upload_button("Open task file", mime_type="application/json",
                                            hint="A task file (format modular-designer/task; docs/exploration.md)")
        self.modules_txt = gui.add_text("Modules", "", hint="type: most, or type: least-most; e.g. robmat: 3, tool: 0-1")
        self.max_n = gui.add_number("Most modules", 3, min=1, max=8, step=1)
        self.twists_dd = gui.add_dropdown("Twists", ("0", "all"), initial_value="0",
                                          hint="0: connectors at twist 0 only (far fewer candidates); all: every twist")
        self.floor_cb = gui.add_checkbox("Floor under the root", True)
        self.targets_txt = gui.add_text("Targets", "", multiline=True,
                                        hint="One per line: name x y z tolerance (metres, in the world frame)")
        self.start_btn = gui.add_button("Start search", hint="Apply the fields above and search in the background")
        self.stop_btn = gui.add_button("Stop search", color="red", visible=False)
        self.progress = gui.add_progress_bar(0.0, visible=False, animated=True)
        self.results_md = add_markdown(gui)
        self.result_dd = gui.add_dropdown("Result", (NO_RESULT,), initial_value=NO_RESULT)
        self.preview_md = add_markdown(gui, Md(""), visible=False)
        self.pose_dd = gui.add_dropdown("Pose at target", (FIRST_REACHED,), initial_value=FIRST_REACHED)
        self.open_btn = gui.add_button("Open result", hint="Make it the current design (Undo brings yours back)")
        self.preview_btn = gui.add_button(PREVIEW_3D, color="gray",
                                          hint="Show the chosen result translucent in your 3-D view, before Open")
        self.preview3d = DesignPreview(panel)
        self.download_btn = gui.add_button("Download results (JSON lines)", visible=False,
                                           hint="Every record of the last search: hash, design, scores, joint values")
        self.targets_cb = gui.add_checkbox("Show targets in the 3-D view", self.app.targets_shown)
        on = panel.on
        on(self.task_dd, self._choose_task, "on_update")
        on(self.result_dd, self._choose_result, "on_update")
        for h in (self.modules_txt, self.max_n, self.twists_dd, self.floor_cb, self.targets_txt, self.pose_dd):
            on(h, lambda: None, "on_update")  # read at Start / Open; acknowledged for harnesses
        on(self.start_btn, self._start)
        on(self.stop_btn, self._stop)
        on(self.open_btn, self._open)
        on(self.preview_btn, self._toggle_preview)
        on(self.download_btn, self._download)
        on(self.targets_cb, lambda: self.app.show_targets(self.targets_cb.value), "on_update")
        upload, app, cid = self.upload, self.app, panel.client.client_id

        async def record_upload(event) -> None:
            if event.client is not None:
                f = upload.value
                app.events.submit(PageEvent("action", cid, run=lambda: self._upload(f)))

        upload.on_upload(record_upload)
        self.show()

    # ----------------------------------------------------------- showing
    def show(self) -> None:
        """Bring the tab to the explorer's state (after any change)."""
        ex = self.app.explorer
        st = ex.state()
        if st.task_version != self._task_version:
            if self._task_version >= 0 and not self._acting and self._fields_edited():
                self.panel.message("the task was changed on another page: the fields show it now (your edits "
                                   "to them were replaced)", warning=True)
            self._task_version = st.task_version
            self._show_task(st)
        self._acting = False
        running = st.running
        self.start_btn.disabled = running
        self.stop_btn.visible = running
        self.progress.visible = running
        if running:
            frac = st.evaluated / st.todo if st.todo else 0.0
            v = round(100.0 * frac, 1)
            if abs(self.progress.value - v) > 1e-9:
                self.progress.value = v
        show(self.status_md, progress_markdown(st))
        show(self.results_md, results_markdown(ex, st))
        if st.results != self._results:
            self._results = st.results
            opts = tuple(result_label(k, r) for k, r in enumerate(st.results, 1)) or (NO_RESULT,)
            cur = self.result_dd.value
            # Keep the robot the user chose as its rank moves; without a choice, rank 1.
            chosen = self._chosen if cur != NO_CHOICE else None
            keep = next((o for o in opts if chosen is not None and label_hash(o) == chosen), None)
            if st.results and keep is None and (chosen is not None or cur == NO_CHOICE):
                # It fell out of the list: never put another robot in its place without a word.
                opts, keep = (NO_CHOICE,) + opts, NO_CHOICE
            keep = keep or opts[0]
            self.result_dd.options = opts
            if self.result_dd.value != keep:
                self.result_dd.value = keep
            if not st.results:
                self._chosen = None
            self._show_preview(st)
            if self.preview3d.shown is not None and not any(r["hash"].startswith(self.preview3d.shown)
                                                            for r in st.results):
                self.hide_preview()  # it is no longer listed
        has_file = bool(st.output) and not st.running and bool(st.results)
        if self.download_btn.visible != has_file:
            self.download_btn.visible = has_file
        if self.targets_cb.value != self.app.targets_shown:
            self.targets_cb.value = self.app.targets_shown

    def _choose_result(self) -> None:
        """The user chose a result: it stays chosen as ranks move, and is previewed."""
        value = self.result_dd.value
        self._chosen = label_hash(value)
        self._show_preview(self.app.explorer.state())
        if self.preview3d.shown is not None:  # the 3-D preview follows the choice
            self.panel.run(self._preview_chosen)

    def _show_preview(self, st) -> None:
        """What the chosen result is, before Open: its robot, scores and metrics."""
        h = label_hash(self.result_dd.value)
        found = [(k, r) for k, r in enumerate(st.results, 1) if h is not None and r["hash"].startswith(h)]
        if not found:
            if self.preview_md.visible:
                self.preview_md.visible = False
            return
        k, rec = found[0]
        s = rec["score"]
        n = len(st.task.targets) if st.task is not None else 0
        try:
            m = self.app.explorer.result_metrics(rec)
            extra = f", {m['dof']} degrees of freedom, {m.get('joints', '?')} joints"
        except Exception:  # noqa: BLE001 - a preview without metrics is still a preview
            extra = ""
        reached = [t["target"] for t in rec.get("targets", ()) if t.get("reached")]
        show(self.preview_md, Md(f"**Preview** of rank {k} ({cell(rec['hash'][:HASH_SHOWN])}): "
                                 f"{esc(describe_types(rec))}{esc(extra)}; reaches {s['reached']} of {n} targets"
                                 + (f" ({esc(', '.join(reached))})" if reached else "")
                                 + f", least manipulability {esc(score_text(s['min_manipulability'], 3))}, "
                                 f"torque margin {esc(score_text(s['torque_margin'], 2))}. *Open result* makes it "
                                 "your design."))
        if not self.preview_md.visible:
            self.preview_md.visible = True

    def _show_task(self, st) -> None:
        task = st.task
        names = self.app.explorer.task_names()
        stem = st.source[:-5] if st.source.endswith(".json") else st.source
        opts = tuple(names) if stem in names else tuple(names) + (f"({st.source})",)
        if tuple(self.task_dd.options) != opts:
            self.task_dd.options = opts
        want = stem if stem in names else f"({st.source})"
        if self.task_dd.value != want:
            self.task_dd.value = want
        f = task_fields(task)
        self.modules_txt.value = f["modules"]
        self.max_n.value = f["max_modules"]
        self.twists_dd.value = f["twists"]
        self.floor_cb.value = f["floor"]
        pose = has_pose_targets(task)
        self.targets_txt.value = targets_text(task)  # a pose task's positions too (the field is locked)
        self.targets_txt.disabled = pose
        self.targets_txt.hint = ("This task has pose targets: the positions are shown; edit orientations in its file"
                                 if pose else "One per line: name x y z tolerance (metres, in the world frame)")
        opts = (FIRST_REACHED,) + tuple(task.target_names())
        self.pose_dd.options = opts
        self.pose_dd.value = FIRST_REACHED
        self._shown_task = task

    def _read_fields(self, task) -> dict:
        return dict(modules=self.modules_txt.value, max_modules=int(self.max_n.value), twists=self.twists_dd.value,
                    floor=bool(self.floor_cb.value), targets=None if has_pose_targets(task) else self.targets_txt.value)

    def _fields_edited(self) -> bool:
        """Whether the user typed into the fields since they were last shown
        (read as they were shown: for the task shown then)."""
        task = self._shown_task
        return task is not None and self._read_fields(task) != task_fields(task)

    # ----------------------------------------------------------- actions
    def _choose_task(self) -> None:
        name = self.task_dd.value
        st = self.app.explorer.state()
        if name in (f"({st.source})", st.source[:-5] if st.source.endswith(".json") else None):
            return
        self._acting = True
        if self.panel.run(lambda: self.app.explorer.load_example_task(name), f"task {name} loaded"):
            self.app.show_targets(True)  # a task chosen: its targets in the 3-D view
            return
        self._acting = False
        self._task_version = -1  # refused: show the current task again
        self.show()

    def _upload(self, f) -> None:
        if f is None:
            self.panel.message("the upload arrived empty", error=True)
            return
        self._acting = True
        if not self.panel.run(lambda: self.app.explorer.load_task_bytes(f.content, f.name), f"task {f.name} loaded"):
            self._acting = False  # refused: nothing changed, and a later change by another page is news
        else:
            self.app.show_targets(True)

    def _start(self) -> None:
        ex = self.app.explorer
        replaced: list[bool] = []

        def start():
            st = ex.state()
            if st.running:
                raise DesignerError("a search is running already (Stop search first)")
            replaced.append(bool(st.results))  # before the edits: a changed task clears them too
            self._acting = True
            ex.apply_edits(**self._read_fields(st.task))
            ex.start()

        if not self.panel.run(start):
            self._acting = False
        else:
            self.app.show_targets(True)
            self.panel.message("search started; it runs in the background (the page stays usable)"
                               + ("; the previous results were replaced" if replaced and replaced[0] else ""))

    def _stop(self) -> None:
        if not self.app.explorer.stop():
            self.panel.message("no search is running", error=True)

    def _open(self) -> None:
        value = self.result_dd.value
        if value == NO_RESULT:
            self.panel.message("no result to open yet: start a search first", error=True)
            return
        if value == NO_CHOICE:
            self.panel.message("the result you chose is no longer listed (better ones came): choose one of "
                               "those shown", error=True)
            return
        short = label_hash(value)
        target = None if self.pose_dd.value == FIRST_REACHED else self.pose_dd.value
        ex = self.app.explorer

        def open_it():
            if short is None:
                raise DesignerError(f"{value!r} is not one of the results listed")
            rec, rank = ex.result(short)  # by hash, from one snapshot: the ranks move while a search runs
            design, note = ex.result_design(rec, target)
            self.app.session.open_design(design, f"search result {rec['hash'][:8]}",
                                         f"open search result {rec['hash'][:8]} (rank {rank})")
            return f"opened search result {rec['hash'][:8]} (rank {rank}){note} (Undo brings the old design back)"

        done: list[str] = []
        if self.panel.run(lambda: done.append(open_it())):
            self.hide_preview()
            self.panel.message(done[0])

    # ------------------------------------------------------ 3-D preview
    def _toggle_preview(self) -> None:
        if self.preview3d.shown is not None:
            self.hide_preview()
            return
        self.panel.run(self._preview_chosen)

    def _preview_chosen(self) -> None:
        """Draw the chosen result (at the pose Open would give it) in this page's view and frame both designs."""
        import numpy as np

        value = self.result_dd.value
        short = label_hash(value)
        if short is None:
            raise DesignerError("no result to preview: start a search, then choose one in Result"
                                if value == NO_RESULT else f"{value!r} is not one of the results listed")
        ex = self.app.explorer
        rec, _rank = ex.result(short)
        target = None if self.pose_dd.value == FIRST_REACHED else self.pose_dd.value
        design, _note = ex.result_design(rec, target)
        pts = self.preview3d.show(rec["hash"][:HASH_SHOWN], design)
        s = self.app.session
        self.panel.frame(np.concatenate([pts, self.app.scene.frame_points(s.design, s.poses())]))
        self.preview_btn.label = HIDE_PREVIEW

    def hide_preview(self) -> None:
        if self.preview3d.shown is not None:
            self.preview3d.clear()
        if self.preview_btn.label != PREVIEW_3D:
            self.preview_btn.label = PREVIEW_3D

    def _download(self) -> None:
        st = self.app.explorer.state()

        def content() -> str:
            if not st.output or not Path(st.output).is_file():
                raise DesignerError("no search results to download yet: start a search first")
            return Path(st.output).read_text(encoding="utf-8")

        self.panel.download(Path(st.output or "results.jsonl").name, content)
