"""Linked views (issue 17, item 10) and links to the docs (item 9).

**Linked views.** Pointing at a link or joint in the panel highlights it in
the 3-D view: a joint's slider, an AIM row (a link) or column (a joint), a
node (link) or edge (joint) of the kinematic graph, a bar of the load chart
(an axis, so its joint), a collision line (its two links). Hovering shows
the highlight while the pointer is there; a click pins it (a second click on
the same thing, a click on empty space in the view, or any structural edit
clears it); dragging a slider highlights its joint while it moves. The other
way round, the module selected in the 3-D view is marked in the panel: its
AIM rows, its graph nodes, its sliders' labels, its chart bars and the
collision lines that name its links.

viser 1.1.1 reports no hover, and its markdown and HTML elements cannot call
back into Python. What it does offer: ``RunJavascriptMessage`` (the message
it loads plotly with), and its client's own ``sendMessage`` on
``window.__viserMutable`` (exposed for end-to-end tests). Each page is sent
one small script (``BRIDGE_JS``) that listens for pointer moves and clicks
on the panel's elements that carry ``data-link`` / ``data-joint`` /
``data-axis`` / ``data-links`` / ``data-select`` attributes (the views write
them), AIM table cells (through the row's and column's labels) and slider
labels and tracks (by their element ids, which are viser's uuids), and
writes a short line ("12 over link:L3", "13 out", "14 click joint:J5") into a
hidden text field of its own panel, as the field would itself. Nothing of
viser's client is changed. The server reads the line strictly (at most
``MAX_TOKENS`` tokens of a fixed form, each resolved against the design;
anything else is ignored) and draws the highlight in that page's own scene.
Hover lines are coalesced: at most one waits per page, the newest wins, so
sweeping the pointer over the AIM costs one redraw, not one per cell. The
same script reports the 3-D canvas's size in CSS pixels ("15 canvas
1600x1000") at load and whenever it changes, for framing and labels
(``_camera.page_canvas``).

The highlight is a translucent cyan hull around each link (the selection's
amber hull, in another colour: ``SceneView.hull``) and a cyan sphere at each
axis point of a joint (a connector: at its docking face), children of the
link frames, so they follow the joints. The reverse marks are CSS rules in
an HTML element at the top of the panel (``<style>``), keyed on the same
attributes and on the sliders' ids.

**Doc references.** ``docs/<name>.md`` in the page's text becomes a link that
opens the doc in a new tab. The designer serves those files itself at
``docs/<name>.md`` relative to the page (the docs of the version that runs,
offline, behind the same access check as the page): only names of the form
``[a-z0-9][a-z0-9_-]*.md``, only regular files directly in the docs folder
(``designer._resources.data_dir("docs")``; a symbolic link, folder or
device there is not served), read through ``model._files.read_regular``,
sent as ``text/plain``. Any other path under ``/docs/`` answers 404.
"""

from __future__ import annotations

import json
import os
import re
import stat
import threading
from dataclasses import dataclass
from typing import Any

from .._resources import data_dir
from ..model import Design, DesignerError, LinkRef
from ._events import PageEvent
from ._markup import Html, Md, show

LINKED_COLOR = (0, 185, 235)
"""The linked-views highlight: cyan, apart from the selection's amber and the collisions' red."""
LINKED_OPACITY = 0.5
JOINT_RADIUS = 0.012
BUS_LABEL = "linked views"
"""The hidden text field the page's script writes into."""
MAX_TOKENS = 8
MAX_LINE = 400
DRAG_HOLD_S = 1.2
"""A slider's joint stays highlighted this long after its last move."""
SELECTED_CSS = "rgba(255,190,0,0.35)"
PINNED_CSS = "rgba(0,185,235,0.28)"

_LINE = re.compile(r"\d{1,12} (over|out|click)((?: [a-z]+:[A-Za-z0-9_.:-]{1,64}){0,%d})" % MAX_TOKENS)
_CANVAS = re.compile(r"\d{1,12} canvas ([1-9]\d{0,4})x([1-9]\d{0,4})")
"""The page's 3-D canvas in CSS pixels (its script reports it at load and on each change: _camera.page_canvas)."""
_TOKEN = re.compile(r"(link|joint|axis|select|ui):([A-Za-z0-9_.:-]{1,64})")
_LABEL = re.compile(r"[LJ]\d{1,6}")
_UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")


_SAFE_ID = re.compile(r"[A-Za-z0-9_.:-]{1,64}")


def data_attr(name: str, value) -> str:
    """`` data-<name>="value"`` for the linked views, or nothing when ``value``
    (a module id or an axis name, which a file may name) is not of the form
    the page's script reads (so no file's text reaches an attribute)."""
    v = str(value)
    return f' data-{name}="{v}"' if _SAFE_ID.fullmatch(v) else ""


def parse_line(value: str) -> tuple[str, tuple[tuple[str, str], ...]] | None:
    """('over' | 'out' | 'click', ((kind, id), ...)) of a line the page's
    script wrote, or None for anything not of that form."""
    if not isinstance(value, str) or len(value) > MAX_LINE:
        return None
    m = _LINE.fullmatch(value)
    if m is None:
        return None
    tokens = tuple((t.group(1), t.group(2)) for t in map(_TOKEN.fullmatch, m.group(2).split()) if t is not None)
    return m.group(1), tokens


@dataclass(frozen=True)
class Target:
    """What to highlight: links (tinted) and joints (by label: a sphere at each axis point)."""

    links: tuple[LinkRef, ...] = ()
    joints: tuple[str, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.links or self.joints)


def _joint_by_label(design: Design) -> dict[str, Any]:
    return {lab: j for j, lab in design.layout.joint_labels.items()}


def joint_links(design: Design, label: str) -> tuple[LinkRef, ...]:
    """The links a joint's highlight tints: an internal joint's child (the
    link it moves: its AIM column's 1), a connector's two ends."""
    j = _joint_by_label(design).get(label)
    if j is None:
        return ()
    if j.kind == "internal":
        t = design.type_of(j.module)
        return (LinkRef(j.module, t.link_index(t.joints[j.index].child)),)
    c = design.connections[j.index]
    out = []
    for e in (c.a, c.b):
        t = design.type_of(e.module)
        ref = LinkRef(e.module, t.link_index(t.port(e.port).link))
        if ref not in out:
            out.append(ref)
    return tuple(out)


def resolve(design: Design, tokens, slider_axis=None) -> Target:
    """The target named by ``tokens`` ((kind, id) pairs) in ``design``;
    ``slider_axis(uuid)`` gives the axis name of one of the page's sliders.
    Names the design does not have are left out."""
    lay = design.layout
    by_label = {lab: ref for ref, lab in lay.link_labels.items()}
    joints = _joint_by_label(design)
    links: list[LinkRef] = []
    js: list[str] = []

    def add_joint(label: str) -> None:
        if label in joints and label not in js:
            js.append(label)
            for ref in joint_links(design, label):
                if ref not in links:
                    links.append(ref)

    for kind, ident in tokens:
        if kind == "link" and ident in by_label and by_label[ident] not in links:
            links.append(by_label[ident])
        elif kind == "joint":
            add_joint(ident)
        elif kind in ("axis", "ui"):
            axis = ident if kind == "axis" else (slider_axis(ident) if slider_axis and _UUID.fullmatch(ident) else None)
            if axis is not None and axis in lay.axis_names:
                add_joint(axis.rsplit("_q", 1)[0])
    return Target(tuple(links), tuple(js))


def axis_joint(axis: str) -> str:
    return axis.rsplit("_q", 1)[0]


# ------------------------------------------------------------------ the page
BRIDGE_JS = r"""
(function () {
  var w = window;
  w.__designerLinkBus = %(bus)s;
  if (w.__designerLinking) return;
  w.__designerLinking = true;
  var seq = 0, last = "";
  var UUID = /^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$/;
  var ID = /^[A-Za-z0-9_.:-]{1,64}$/;
  function add(out, kind, v) { if (v && ID.test(v) && out.length < %(max)d) out.push(kind + ":" + v); }
  function aimCell(t) {
    var cell = t.closest && t.closest("td,th");
    var table = cell && cell.closest("table");
    if (!table || !table.querySelector("th [data-joint]")) return null;
    var out = [], row = cell.parentElement, i = cell.cellIndex;
    var lab = row.cells[0] && row.cells[0].querySelector("[data-link]");
    var head = table.rows[0].cells[i];
    var jt = head && head.querySelector("[data-joint]");
    var text = (cell.textContent || "").trim();
    if (lab && (i === 0 || !jt || text !== "0")) add(out, "link", lab.getAttribute("data-link"));
    if (jt && (cell.tagName === "TH" || !lab || text !== "0")) add(out, "joint", jt.getAttribute("data-joint"));
    return out;
  }
  function tokens(t) {
    if (!(t instanceof Element)) return [];
    var aim = aimCell(t);
    if (aim) return aim;
    var out = [];
    var el = t.closest("[data-link],[data-joint],[data-axis],[data-links],[data-select]");
    if (el) {
      if (el.hasAttribute("data-select")) add(out, "select", el.getAttribute("data-select"));
      add(out, "link", el.getAttribute("data-link"));
      add(out, "joint", el.getAttribute("data-joint"));
      add(out, "axis", el.getAttribute("data-axis"));
      (el.getAttribute("data-links") || "").split(" ").forEach(function (v) { add(out, "link", v); });
      return out;
    }
    var lab = t.closest("label[for]");
    var id = lab ? lab.htmlFor : null;
    if (!id) { var e = t.closest("[id]"); id = e ? e.id : null; }
    if (id && UUID.test(id)) out.push("ui:" + id);
    return out;
  }
  function send(line) {
    var m = w.__viserMutable;
    if (!m || !w.__designerLinkBus) return;
    seq += 1;
    m.sendMessage({type: "GuiUpdateMessage", uuid: w.__designerLinkBus, updates: {value: seq + " " + line}});
  }
  document.addEventListener("mouseover", function (e) {
    var k = tokens(e.target).filter(function (s) { return s.indexOf("select:") !== 0; }).join(" ");
    if (k === last) return;
    last = k;
    send(k ? "over " + k : "out");
  }, true);
  document.addEventListener("click", function (e) {
    var k = tokens(e.target).join(" ");
    if (k && k.indexOf("ui:") !== 0) send("click " + k);
  }, true);
  // The canvas's size in CSS pixels (viser's camera message gives its drawing buffer: times the device
  // pixel ratio, which viser lowers while frames are slow), at load and whenever it changes.
  var size = "";
  function canvas() {
    var m = w.__viserMutable, c = m && m.canvas;
    if (!c || !c.clientWidth || !c.clientHeight) return;
    var s = Math.round(c.clientWidth) + "x" + Math.round(c.clientHeight);
    if (s !== size && w.__designerLinkBus) { size = s; send("canvas " + s); }
  }
  w.addEventListener("resize", canvas);
  w.setInterval(canvas, 500);
  canvas();
})();
"""


class LinkedViews:
    """One page's linked views: the hidden field its script writes into, the
    highlight in its scene, the reverse marks in its panel. Its methods run
    on the event worker with the session lock held (as the panel's)."""

    def __init__(self, panel, gui):
        self.panel = panel
        self.app = panel.app
        self.bus = gui.add_text(BUS_LABEL, initial_value="", visible=False)
        from ._markup import add_html

        self.style = add_html(gui, Html(""))  # reverse marks (CSS); at the top, so it applies in every tab
        self.pin: Target = Target()
        self.hover: Target = Target()
        self.drag: Target = Target()
        self._drawn: tuple = ()
        self._nodes: list = []
        self._hover_line: tuple | None = None
        self._hover_queued = False
        self._q = threading.Lock()
        self._drag_cache: tuple | None = None
        app, cid, bus = self.app, panel.client.client_id, self.bus

        async def record(event) -> None:
            if event.client is None:
                return
            size = _CANVAS.fullmatch(str(bus.value))
            if size is not None:
                w, h = int(size.group(1)), int(size.group(2))
                app.events.submit(PageEvent("action", cid, run=lambda: panel.canvas_reported(w, h),
                                            acknowledge=False))
                return
            parsed = parse_line(str(bus.value))
            if parsed is None:
                return
            verb, tokens = parsed
            if verb == "click":
                app.events.submit(PageEvent("action", cid, run=lambda: self.clicked(tokens)))
                return
            with self._q:
                self._hover_line = tokens if verb == "over" else ()
                if self._hover_queued:
                    return
                self._hover_queued = True
            app.events.submit(PageEvent("action", cid, run=self._take_hover, acknowledge=False))

        bus.on_update(record)
        from viser._messages import RunJavascriptMessage

        panel.client._websock_connection.queue_message(
            RunJavascriptMessage(BRIDGE_JS % {"bus": json.dumps(self.bus._impl.uuid), "max": MAX_TOKENS}))

    # ------------------------------------------------------------ inputs
    def _slider_axis(self, uuid: str) -> str | None:
        d = self.app.session.design
        for key, h in self.panel._sliders.items():
            if h._impl.uuid == uuid:
                return self.panel.slider_axis(key, d)
        return None

    def _take_hover(self) -> None:
        with self._q:
            tokens, self._hover_line, self._hover_queued = self._hover_line, None, False
        if tokens is None:
            return
        self.hover = resolve(self.app.session.design, tokens, self._slider_axis)
        self.redraw()

    def clicked(self, tokens) -> None:
        """A click on a linked element: pin its highlight (again: unpin); a
        graph node's click selects its module."""
        d = self.app.session.design
        for kind, ident in tokens:
            if kind == "select":
                if not d.has_module(ident):
                    raise DesignerError(f"module {ident} is no longer in the design")
                self.pin = Target()
                self.panel.on_module_click(ident)  # the selection highlight is the highlight
                return
        target = resolve(d, tokens, self._slider_axis)
        self.pin = Target() if target == self.pin else target
        self.redraw()
        self.show_marks()

    def dragging(self, keys) -> None:
        """Sliders of this page just moved: highlight their joints a moment
        (on every move of a drag: a look-up and a timer, no message)."""
        d = self.app.session.design
        keys = frozenset(keys)
        hit = self._drag_cache
        if hit is not None and hit[0] == keys and hit[1] is d.modules and hit[2] is d.connections:
            target = hit[3]
        else:
            axes = [self.panel.slider_axis(k, d) for k in keys]
            target = resolve(d, [("axis", a) for a in axes if a is not None])
            self._drag_cache = (keys, d.modules, d.connections, target)
        if target != self.drag:
            self.drag = target
            self.redraw()

        def end() -> None:
            with self.app.session.lock:
                if self.drag:
                    self.drag = Target()
                    self.redraw()
                    self.app._flush()

        # A debounce: each move postpones the end.
        self.app.events.schedule(("linked-drag", self.panel.client.client_id), DRAG_HOLD_S, end, background=True)

    def unpin(self) -> None:
        """The selection was cleared (a click on empty space, Clear selection): so is the pin."""
        self.pin = Target()

    def structure_changed(self) -> None:
        """Labels may now name other links: every highlight goes."""
        self.pin = self.hover = self.drag = Target()
        self._forget()

    # ------------------------------------------------------------ drawing
    def shown(self) -> Target:
        return self.drag or self.hover or self.pin

    def _forget(self) -> None:
        for h in self._nodes:
            try:
                h.remove()
            except Exception:  # noqa: BLE001 - gone with the page's anchors (the selection's redraw)
                pass
        self._nodes = []
        self._drawn = ()

    def after_selection_marks(self, anchors_removed: bool = True) -> None:
        """The panel redrew its selection marks, removing this page's scene
        anchors with them if ``anchors_removed`` (and so this highlight): draw
        it again then (else only if what it shows changed, an unpin say); mark the selection in the panel."""
        if anchors_removed:
            self._nodes = []
            self._drawn = ()
        self.redraw()
        self.show_marks()

    def redraw(self) -> None:
        t = self.shown()
        d = self.app.session.design
        key = (t, id(d.modules), id(d.connections))
        if key == self._drawn:
            return
        self._forget()
        self._drawn = key
        if not t:
            return
        scene, cs = self.app.scene, self.panel.client.scene
        with self.panel.client.atomic():
            for ref in t.links:
                if not d.has_module(ref.module):
                    continue
                spec = d.type_of(ref.module).links[ref.index]
                frame = scene.link_frame(ref.module, spec.name)
                hull = scene.hull(spec.mesh) if spec.mesh and frame else None
                if hull is not None:
                    self._nodes.append(cs.add_mesh_simple(f"{frame}/linked_highlight", *hull, color=LINKED_COLOR,
                                                          opacity=LINKED_OPACITY, cast_shadow=False,
                                                          receive_shadow=False))
                    # Meshes have no depth_test in viser 1.1.1: a label drawn over everything says
                    # where a link hidden behind others is (beside its module's name, not on it).
                    centre = hull[0].mean(axis=0)
                    self._nodes.append(cs.add_label(f"{frame}/linked_label", f"{d.layout.link_labels[ref]} "
                                                    f"({ref.module}.{spec.name})", position=centre,
                                                    font_screen_scale=1.0, anchor="bottom-left", depth_test=False))
            for label in t.joints:
                marks = self._joint_marks(d, label)
                if marks is None:
                    continue
                frame, pts, segs = marks
                for k, at in enumerate(pts):
                    self._nodes.append(cs.add_icosphere(f"{frame}/linked_joint{k}", radius=JOINT_RADIUS,
                                                        color=LINKED_COLOR, position=at, opacity=0.85,
                                                        subdivisions=2, cast_shadow=False))
                if pts:
                    self._nodes.append(cs.add_label(f"{frame}/linked_joint_label", label, position=pts[-1],
                                                    font_screen_scale=1.0, anchor="top-right", depth_test=False))
                if len(segs):
                    self._nodes.append(cs.add_line_segments(f"{frame}/linked_axes", segs, LINKED_COLOR,
                                                            thickness=3.0, thickness_units="screen"))

    def _joint_marks(self, d: Design, label: str):
        """(link frame, points, axis segments (n, 2, 3)) of a joint's marks, in
        that frame: an internal joint's distinct axis points and a segment
        along each axis, longer than its parent link (so it shows outside the
        body), in its parent link's frame; a connector's docking face, in its
        first link's frame."""
        import numpy as np

        j = _joint_by_label(d).get(label)
        if j is None:
            return None
        scene = self.app.scene
        if j.kind == "internal":
            t = d.type_of(j.module)
            js = t.joints[j.index]
            frame = scene.link_frame(j.module, js.parent)
            if frame is None:
                return None
            mesh = t.links[t.link_index(js.parent)].mesh
            box = scene._mesh_box(mesh) if mesh else None
            half = 0.05 if box is None else 0.7 * float(np.ptp(box, axis=0).max())
            pts: list[tuple[float, float, float]] = []
            segs = []
            for a in js.axes:
                q = np.array(a.q if a.q is not None else (0.0, 0.0, 0.0), dtype=float)
                u = np.array(a.w if a.q is not None else a.v, dtype=float)
                u = u / (np.linalg.norm(u) or 1.0)
                segs.append([q - half * u, q + half * u])
                p = tuple(round(float(x), 9) for x in q)
                if p not in pts:
                    pts.append(p)
            return frame, pts, np.array(segs, dtype=np.float32).reshape(-1, 2, 3)
        c = d.connections[j.index]
        t = d.type_of(c.a.module)
        port = t.port(c.a.port)
        frame = scene.link_frame(c.a.module, port.link)
        if frame is None:
            return None
        return frame, [tuple(float(x) for x in port.matrix[:3, 3])], np.zeros((0, 2, 3), dtype=np.float32)

    # ------------------------------------------------------- reverse marks
    def show_marks(self) -> None:
        """CSS marking, in the panel, the selected module (amber) and the
        pinned target (cyan): AIM rows and columns, graph nodes and edges,
        slider labels, chart bars, collision lines."""
        d = self.app.session.design
        rules = []
        sel = self.panel.sel.module
        for target, color in ((self._module_target(d, sel), SELECTED_CSS), (self.pin, PINNED_CSS)):
            if not target:
                continue
            lay = d.layout
            labels = [lay.link_labels[r] for r in target.links if r in lay.link_labels]
            joints = list(target.joints)
            sel_ = []
            for lab in filter(_LABEL.fullmatch, labels):
                sel_ += [f'table:has(th [data-joint]) tr:has(> td:first-child [data-link="{lab}"]) > td',
                         f'svg.kinematic-graph [data-link="{lab}"] circle',
                         f'[data-links~="{lab}"]']
            for jl in filter(_LABEL.fullmatch, joints):
                sel_ += [f'svg.kinematic-graph [data-joint="{jl}"] .joint-hit',
                         f'table:has(th [data-joint]) th:has([data-joint="{jl}"])']
                for ax in (a for a in lay.axis_names if axis_joint(a) == jl):
                    sel_.append(f'svg.load-chart [data-axis="{ax}"] .bar-hit')
            for key, h in self.panel._sliders.items():
                ax = self.panel.slider_axis(key, d)
                if ax is not None and axis_joint(ax) in joints:
                    sel_.append(f'label[for="{h._impl.uuid}"]')
            if sel_:
                rules.append(",\n".join(sel_) + f" {{ background: {color}; fill: {color}; "
                             f"stroke: {color.replace('0.35', '0.9').replace('0.28', '0.9')}; }}")
        show(self.style, Html("<style>" + "\n".join(rules) + "</style>") if rules else Html(""))

    def _module_target(self, d: Design, module: str | None) -> Target:
        if not module or not d.has_module(module):
            return Target()
        t = d.type_of(module)
        links = tuple(LinkRef(module, i) for i in range(len(t.links)))
        joints = tuple(d.layout.joint_labels[j] for j in d.layout.joints
                       if j.kind == "internal" and j.module == module)
        return Target(links, joints)


# ------------------------------------------------------------------ docs
DOCS_DIR = data_dir("docs")
DOC_NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,63}\.md")
DOC_MAX_BYTES = 1 << 20
DOC_ROUTE = "/docs/"
# A doc named in the page's text: not inside a word, a path, an attribute or a code span.
_DOC_REF = re.compile(r"(?<![\w/\"'`>.-])docs/([a-z0-9][a-z0-9_-]{0,63}\.md)(?![\w/])")


def doc_path(name: str):
    """The doc file ``name`` if it may be served: the name's form, a regular
    file (not a link) directly in the docs folder; else None."""
    if not DOC_NAME.fullmatch(name):
        return None
    p = DOCS_DIR / name
    try:
        st = os.lstat(p)
    except OSError:
        return None
    return p if stat.S_ISREG(st.st_mode) else None


def _doc_anchor(m: re.Match) -> str:
    name = m.group(1)
    if doc_path(name) is None:
        return m.group(0)
    return (f'<a href="docs/{name}" target="_blank" rel="noopener noreferrer" class="doc-link" '
            f'title="Opens the designer\'s doc in a new tab">docs/{name}</a>')


def link_docs(text):
    """``text`` (``Md`` or ``Html``) with each ``docs/<name>.md`` the designer
    serves made a link opening it in a new tab."""
    if not isinstance(text, (Md, Html)):
        raise TypeError("link_docs takes markup (Md or Html), never plain text")
    return type(text)(_DOC_REF.sub(_doc_anchor, str.__str__(text)))


def docs_response(request):
    """The HTTP answer for a request under ``/docs/`` (None for other paths)."""
    import urllib.parse

    from websockets.datastructures import Headers
    from websockets.http11 import Response

    if request.headers.get("Upgrade", "").lower() == "websocket":
        return None
    path = urllib.parse.urlsplit(request.path).path
    if not path.startswith(DOC_ROUTE):
        return None
    name = path[len(DOC_ROUTE):]
    p = doc_path(name)
    body, status = None, 200
    if p is not None:
        from ..model._files import read_regular

        try:
            body = read_regular(p, f"docs/{name}", DesignerError, DOC_MAX_BYTES)
        except DesignerError:
            body = None
    if body is None:
        status, body = 404, f"no doc {name!r} here (the designer serves docs/<name>.md of its own docs folder)\n".encode()
    return Response(status, "OK" if status == 200 else "Not Found",
                    Headers({"Content-Type": "text/plain; charset=utf-8", "Content-Length": str(len(body)),
                             "Cache-Control": "no-cache"}), body)


__all__ = ["BRIDGE_JS", "LINKED_COLOR", "LinkedViews", "Target", "data_attr", "doc_path", "docs_response", "joint_links",
           "link_docs", "parse_line", "resolve"]
