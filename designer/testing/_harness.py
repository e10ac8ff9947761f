"""A test harness for the web designer, for our tests and for users' own.

``DesignerHarness`` starts a designer in-process on a free port (with its
autosave in a temporary folder unless told otherwise) and opens browser-like
connections to it over viser's own websocket protocol. ``DesignerPage``
wraps one connection with the designer's vocabulary: click a port, attach a
module, move a slider, press a button, upload and download files, and read
back what the page shows: scene nodes and their poses, the AIM table, the
metrics, messages. Example::

    from designer.testing import DesignerHarness

    with DesignerHarness() as h:          # starts on the embedded default design
        page = h.page()
        page.open_example("fig4_two_chain")
        page.click_port("m2", 5)           # (the example stands on a floor: m2:1 points into it)
        page.attach("robmat", port=1, twist=0)
        assert page.aim().matrix.shape == (6, 5)
        assert page.metrics()["modules"] == 3

Your own module set: ``DesignerHarness("my_design.json",
catalog_file="my_types.json", mesh_dirs=["meshes/"])`` (the catalog's
meshes are found beside it and in the extra folders). ``token=True`` makes
the designer require a (random) access token, as ``designer serve`` does;
the harness's pages present it. A designer that already runs::

    h = DesignerHarness.attach("http://127.0.0.1:8080/?token=...")   # as serve printed it
    page = h.page()

viser's start banner and "(viser) Server stopped" are not printed.
"""

from __future__ import annotations

import html as _html
import json
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..app._markup import shown_text
from ..model import Design
from ._client import ViserTestClient

_LINK_COMPONENT = re.compile(r"([A-Za-z0-9_.-]+):([^/]+)")
_PORT_NODE = re.compile(r"/([A-Za-z0-9_.-]+):([^/]+)/port(\d+)$")


def _wxyz_matrix(q) -> np.ndarray:
    w, x, y, z = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class PageRefused(AssertionError):
    """The page refused an action (its message is the reason the page shows)."""

    def __init__(self, action: str, message: str):
        super().__init__(f"the page refused {action}: {message}")
        self.action = action
        self.message = message


def _some(names, limit: int = 12) -> str:
    """At most ``limit`` names, and how many there are in all."""
    names = list(names)
    shown = ", ".join(map(str, names[:limit]))
    return shown + (f", ... ({len(names)} in all)" if len(names) > limit else "") if names else "none"


@dataclass(frozen=True)
class PageAim:
    """The AIM as the page's table shows it."""

    joint_labels: tuple[str, ...]
    link_labels: tuple[str, ...]
    link_types: tuple[str, ...]
    joint_types: tuple[str, ...]
    matrix: np.ndarray


def parse_aim_markdown(md: str) -> PageAim:
    rows = [l for l in md.splitlines() if l.startswith("|")]
    if len(rows) < 3:
        raise LookupError("no AIM table on the page")
    # Labels are wrapped in <span data-link / data-joint> (the linked views): read their text.
    cells = [[shown_text(_TAG.sub("", c).strip()) for c in _CELL_SPLIT.split(r.strip()[1:-1])] for r in rows]
    head = cells[0][1:-1]
    body = [r for r in cells[2:] if r[0] != "**type**"]
    types_row = next(r for r in cells[2:] if r[0] == "**type**")
    return PageAim(
        joint_labels=tuple(head),
        link_labels=tuple(r[0].strip("*") for r in body),
        link_types=tuple(r[-1] for r in body),
        joint_types=tuple(types_row[1:-1]),
        matrix=np.array([[int(x.strip("*")) for x in r[1:-1]] for r in body], dtype=int).reshape(len(body), len(head)),
    )


def parse_metrics_markdown(md: str) -> dict[str, str]:
    """The metrics table's rows, by metric key (``mobility_gruebler``...): the
    page shows readable names (``app._views.METRICS``), read back to keys."""
    from ..app._views import metric_key

    out = {}
    for line in md.splitlines():
        cells = [shown_text(_TAG.sub("", c).strip()) for c in _CELL_SPLIT.split(line.strip()[1:-1])] \
            if line.startswith("|") else []
        if len(cells) != 2 or cells[0] in ("Metric", "metric") or set(cells[0]) <= set("-"):
            continue
        out[metric_key(cells[0])] = cells[1]
    return out


# A table row's cells: split at '|' but not at an escaped '\|'.
_CELL_SPLIT = re.compile(r"(?<!\\)\|")
_TAG = re.compile(r"<[^>]*>")


class DesignerPage:
    """One browser tab on the designer, driven over the websocket."""

    def __init__(self, harness: "DesignerHarness", client: ViserTestClient):
        self.harness = harness
        self.client = client
        self.timeout = harness.timeout
        # Wait until our whole panel has arrived (the server builds it on
        # connect and marks the end by starting its event counter).
        self.client.wait_for(lambda: self._acks() >= 0, timeout=self.timeout, message="the page's panel")
        self.harness.settle(self)

    # --------------------------------------------------------- reading
    def _md_starting(self, prefix: str) -> str | None:
        for md in self.client.markdown_contents():
            if md.startswith(prefix):
                return md
        return None

    def _text_starting(self, prefix: str) -> str | None:
        """What a reader sees of the markdown starting with ``prefix`` (values
        the page escaped read as they were; its own ``**`` marks stay)."""
        md = self._md_starting(prefix)
        return None if md is None else shown_text(md)

    def _aim_md(self) -> str | None:
        return self._md_starting("**AIM**") or self._md_starting("*empty design*")

    def aim(self) -> PageAim:
        """The AIM table the page shows."""
        md = self._aim_md()
        if md is None:
            raise LookupError("no AIM on the page")
        return parse_aim_markdown(md)

    def metrics(self) -> dict[str, Any]:
        """The metrics panel, numbers as ints where they are numbers. (The
        designer computes the metrics off the edit path; this waits until the
        page has what the designer sent.)"""
        self.harness.settle(self)
        from ..app._views import METRICS_HEAD

        md = self._md_starting(METRICS_HEAD)
        if md is None:
            raise LookupError("no metrics panel on the page")
        out: dict[str, Any] = {}
        for k, v in parse_metrics_markdown(md).items():
            out[k] = int(v) if re.fullmatch(r"-?\d+", v) else v
        return out

    def graph_svg(self) -> str:
        """The kinematic graph picture (SVG) the page shows (once it has arrived)."""
        self.harness.settle(self)

        def find():
            for el in self.client.gui_elements():
                if el.kind == "html" and "kinematic-graph" in (el.content or ""):
                    return el.content
            raise LookupError("no graph picture on the page")

        return self.client.wait_for(find, timeout=self.timeout)

    def status(self) -> str:
        """The status line's text (the latest message while it is true, else
        what to do now)."""
        for el in self.client.gui_elements("html"):
            c = el.content or ""
            if 'class="designer-status"' in c:
                return _html.unescape(re.sub(r"<[^>]*>", "", c))
        return ""

    def selection_text(self) -> str:
        for md in self.client.markdown_contents():
            if md.startswith("Selected") or md.startswith("Nothing selected") or md.startswith("The design is empty"):
                return shown_text(md)
        return ""

    def messages(self) -> list[str]:
        """Bodies of the notifications the page shows (newest last)."""
        return [n.body for n in self.client.notifications]

    def errors(self) -> list[str]:
        return [n.body for n in self.client.notifications if n.title == "Refused"]

    # The scene mirrors the kinematic tree: a link's frame is under its parent
    # link's, named by its last component ``<module>:<link>``
    # (``/design/m1:base/m1:end/m2:end``); link meshes are batched per mesh
    # and colour under ``/design_meshes``, one instance per link.
    def link_frames(self) -> dict[tuple[str, str], str]:
        """(module, link name) -> scene name of its frame."""
        out = {}
        for n in self.client.scene_names("/design"):
            m = _LINK_COMPONENT.fullmatch(n.rsplit("/", 1)[-1])
            if m and not n.startswith("/design_meshes"):
                out[(m.group(1), m.group(2))] = n
        return out

    def link_nodes(self) -> list[str]:
        """Scene names of the link frames."""
        return sorted(self.link_frames().values())

    def link_node(self, module: str, link: str) -> str:
        name = self.link_frames().get((module, link))
        if name is None:
            raise LookupError(f"no link {module}:{link} on the page (links: "
                              f"{_some(f'{m}:{l}' for m, l in sorted(self.link_frames()))})")
        return name

    def link_pose(self, module: str, link: str) -> np.ndarray:
        """T_world_link of a link as the page shows it."""
        return self.client.world_transform(self.link_node(module, link))

    def mesh_instances(self) -> dict[tuple[str, str], tuple[str, int, tuple[int, int, int]]]:
        """(module, link) -> (batched mesh node, instance index, colour) of every
        link mesh the page draws. Which instance is which link is the
        designer's bookkeeping (the page has no names for instances: links may
        even share a pose); the node, and the instance's pose and colour, are
        read from what the page received."""
        out = {}
        design = self.harness.session.design
        for ref, (g, k) in self.harness.app.scene.mesh_instances().items():
            if not self.client.has_scene_node(g) or not design.has_module(ref.module):
                continue
            props = self.client.scene_node(g).props
            colors = np.asarray(props.get("batched_colors"), dtype=int).reshape(-1, 3)
            if k >= len(colors):
                continue
            link = design.type_of(ref.module).links[ref.index].name
            out[(ref.module, link)] = (g, k, tuple(int(c) for c in colors[k]))
        return out

    def mesh_pose(self, module: str, link: str) -> np.ndarray:
        """The world pose of a link's mesh instance as the page draws it."""
        g, k, _c = self.mesh_instances()[(module, link)]
        props = self.client.scene_node(g).props
        pos = np.asarray(props["batched_positions"], dtype=float).reshape(-1, 3)[k]
        wxyz = np.asarray(props["batched_wxyzs"], dtype=float).reshape(-1, 4)[k]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = _wxyz_matrix(wxyz), pos
        return self.client.world_transform(g) @ T

    def link_color(self, module: str, link: str) -> tuple[int, int, int]:
        """The colour the page draws a link's mesh in (red while it collides)."""
        inst = self.mesh_instances().get((module, link))
        if inst is None:
            raise LookupError(f"no mesh drawn for {module}:{link}")
        return inst[2]

    def free_port_markers(self) -> list[tuple[str, int]]:
        """(module, port) of every free-port marker the page shows."""
        out = []
        for n in self.client.scene_names("/design"):
            m = _PORT_NODE.search(n)
            if m and self.client.scene_node(n).owner == "" and self.client.is_visible(n):
                out.append((m.group(1), int(m.group(3))))
        return sorted(out)

    def port_marker(self, module: str, port: int) -> str | None:
        """Scene name of a free port's (visible) marker, or None."""
        for n in self.client.scene_names("/design"):
            m = _PORT_NODE.search(n)
            if m and m.group(1) == module and int(m.group(3)) == port and self.client.is_visible(n):
                return n
        return None

    # ------------------------------------------------------------ camera
    def camera(self) -> dict[str, Any] | None:
        """The camera the server last set on this page (``position``,
        ``look_at``, ``up`` as arrays; None: it set none), from the messages
        the page received."""
        out: dict[str, Any] = {}
        for m in self.client.messages:
            t = m.get("type")
            if t == "SetCameraPositionMessage":
                out["position"] = np.asarray(m["position"], dtype=float)
            elif t == "SetCameraLookAtMessage":
                out["look_at"] = np.asarray(m["look_at"], dtype=float)
            elif t == "SetCameraUpDirectionMessage":
                out["up"] = np.asarray(m["position"] if "position" in m else m["up_direction"], dtype=float)
        if "position" not in out or "look_at" not in out:
            return None
        out.setdefault("up", np.array([0.0, 0.0, 1.0]))
        return out

    def link_positions(self) -> dict[tuple[str, str], np.ndarray]:
        """World position of every link frame as the page shows it."""
        return {k: self.client.world_transform(n)[:3, 3] for k, n in self.link_frames().items()}

    def in_free_view(self, points, width: int | None = None, height: int | None = None) -> np.ndarray:
        """Pixel positions of world ``points`` through the page's camera, on a
        canvas of this page's size (or ``width`` x ``height``)."""
        from ..app._camera import CameraPose, project

        cam = self.camera()
        if cam is None:
            raise LookupError("the server set no camera on this page")
        sent = self.client.camera
        w = width or sent["image_width"]
        h = height or sent["image_height"]
        return project(points, CameraPose(cam["position"], cam["look_at"], cam["up"]), sent["fov"], w, h)

    def set_view(self, view: str) -> None:
        """Press one of the *View* buttons: "Fit", "Front", "Side", "Top", "Iso"."""
        el = self.client.gui_by_label("View")
        self._do(lambda: self.client.send_message({"type": "GuiUpdateMessage", "uuid": el.uuid,
                                                   "updates": {"value": view}}), f"the view {view!r}")

    def slider_degrees(self, axis: str) -> float:
        return float(self.client.gui_by_label(axis, type="slider").value)

    # --------------------------------------------------------- actions
    def _counters(self) -> tuple[int, int, int]:
        """(events this page's server has handled, shared counter value to
        wait for, this page's stream marker)."""
        for el in self.client.gui_elements("markdown"):
            c = el.content or ""
            if c.startswith("ack "):
                parts = c.split()
                return int(parts[1]), int(parts[3]), int(parts[5])
        raise LookupError("the page has no event counter")

    def _acks(self) -> int:
        return self._counters()[0]

    def client_id(self) -> int | None:
        """The server's id for this page's connection (its panel says it)."""
        for el in self.client.gui_elements("markdown"):
            c = el.content or ""
            if c.startswith("ack "):
                return int(c.split()[7])
        return None

    def _shared_epoch(self) -> int:
        for el in self.client.gui_elements("markdown"):
            c = el.content or ""
            if c.startswith("epoch "):
                return int(c[6:])
        raise LookupError("the page has no shared counter")

    def _refusals(self) -> list[str]:
        return [n.body for n in self.client.all_notifications if n.title == "Refused"]

    def _do(self, action, what: str = "the action", expect_refusal: bool = False) -> str | None:
        """Send an action and wait until the server has handled it (its event
        counter moves), so that what the page shows afterwards reflects it.

        If the page refuses it (a "Refused" message), raise PageRefused, or,
        with ``expect_refusal=True``, return the message (and raise if the
        page did not refuse)."""
        n = self._acks()
        seen = len(self._refusals())
        action()
        self.client.wait_for(lambda: self._acks() > n, timeout=self.timeout,
                             message=f"the server to acknowledge {what}")
        # viser sends shared-scene and per-browser messages in two streams:
        # the shared counter the acknowledgement names follows the shared
        # changes the action caused.
        epoch = self._counters()[1]
        self.client.wait_for(lambda: self._shared_epoch() >= epoch, timeout=self.timeout,
                             message=f"the shared changes of {what}")
        # The views the designer computes off the edit path (metrics, the
        # graph, collisions after a structural edit) follow: wait for them too.
        self.harness.settle(self, timers=False)
        new = self._refusals()[seen:]
        if new and not expect_refusal:
            raise PageRefused(what, new[-1])
        if expect_refusal:
            if not new:
                raise AssertionError(f"expected the page to refuse {what}, but it did not")
            return new[-1]
        return None

    def press(self, label: str, *, expect_refusal: bool = False) -> str | None:
        """Press a button. Raises PageRefused if the page refuses what it does;
        ``expect_refusal=True`` returns the refusal message instead."""
        return self._do(lambda: self.client.click_button(label), f"pressing {label!r}", expect_refusal)

    def choose(self, label: str, value: Any) -> None:
        el = self.client.gui_by_label(label)
        if el.value == str(value):
            return
        self._do(lambda: self.client.set_gui_value(label, str(value)), f"choosing {label!r} = {value!r}")

    def click_port(self, module: str, port: int) -> None:
        name = self.port_marker(module, port)
        if name is None:
            raise LookupError(f"no free port marker {module}:{port} on the page "
                              f"(free ports: {_some(f'{m}:{p}' for m, p in self.free_port_markers())})")
        self._do(lambda: self.client.click_scene_node(name), f"clicking port {module}:{port}")

    def click_module(self, module: str, *, ray=None) -> None:
        """Click one of the module's link meshes (an instance of a batched mesh).
        ``ray`` (origin, direction) is the click's ray as a browser sends it;
        by default one that meets the module's first link and passes no free
        port's marker (a click on the body, not on a port)."""
        inst = next(((l, v) for (m, l), v in sorted(self.mesh_instances().items()) if m == module), None)
        if inst is None:
            mods = sorted({m for m, _l in self.link_frames()})
            raise LookupError(f"no module {module!r} with a mesh on the page (modules: {_some(mods)})")
        link, (group, k, _color) = inst
        if ray is None:
            ray = self._body_ray(module, link)
        origin, direction = (np.asarray(v, dtype=float) for v in ray)
        self._do(lambda: self.client.click_scene_node(group, instance_index=k, ray_origin=origin,
                                                      ray_direction=direction), f"clicking module {module}")

    def _body_ray(self, module: str, link: str):
        scene, s = self.harness.app.scene, self.harness.session
        c = self.link_pose(module, link)[:3, 3]
        for u in np.random.default_rng(0).normal(size=(200, 3)):
            u = u / np.linalg.norm(u)
            origin = c + 2.0 * u
            if scene.port_on_ray(s.design, s.poses(), origin, -u) is None:
                return origin, -u
        return c + np.array([0.0, 0.0, 2.0]), np.array([0.0, 0.0, -1.0])

    def click_view(self, origin, direction) -> None:
        """Click the 3-D view where the ray (origin, direction) points, as the
        browser reports any click in the view (``ScenePointerMessage``)."""
        msg = {"type": "ScenePointerMessage", "event_type": "click",
               "ray_origin": [float(v) for v in origin], "ray_direction": [float(v) for v in direction],
               "screen_pos": [[0.5, 0.5]], "modifier": None}
        self._do(lambda: self.client.send_message(msg), "a click in the view")

    def selection_nodes(self) -> list[str]:
        """Scene names of this page's own selection marks (selected ports, highlighted links)."""
        return sorted(n for n in self.client.scene_names("/design")
                      if n.endswith("_selected") or n.endswith("/selected_highlight"))

    def attach(self, type_name: str, port: int, twist: int = 0, *, expect_refusal: bool = False) -> str | None:
        """Attach a new module of ``type_name`` by ``port`` at the selected free port."""
        self.choose("Module type", type_name)
        try:
            self.client.wait_for(lambda: str(port) in self.client.gui_by_label("Its port").props.get("options", ()),
                                 timeout=min(self.timeout, 3.0))
        except TimeoutError:
            offered = self.client.gui_by_label("Its port").props.get("options", ())
            raise LookupError(f"the page offers no port {port} for {type_name} (offered: {', '.join(offered)})") from None
        self.choose("Its port", port)
        self.choose("Twist (quarter turns)", twist)
        return self.press("Attach", expect_refusal=expect_refusal)

    def connect_selected(self, twist: int = 0, *, expect_refusal: bool = False) -> str | None:
        self.choose("Twist (quarter turns)", twist)
        return self.press("Connect selected ports", expect_refusal=expect_refusal)

    def remove_selected(self, confirm: bool = True) -> str:
        """Press remove; returns the confirmation text, then confirms or cancels."""
        self.press("Remove selected module")
        self.client.wait_for(lambda: any(m.startswith("Remove **") for m in self.client.markdown_contents()),
                             timeout=self.timeout)
        text = next(m for m in self.client.markdown_contents() if m.startswith("Remove **"))
        self.press("Remove" if confirm else "Cancel")
        return text

    def move_slider(self, axis: str, degrees: float) -> None:
        el = self.client.gui_by_label(axis, type="slider")
        if float(el.value) == float(degrees):
            return
        self._do(lambda: self.client.set_gui_value(el, float(degrees)), f"moving {axis} to {degrees} deg")

    def upload(self, filename: str, content: bytes, *, expect_refusal: bool = False) -> str | None:
        """Open a file as the page's upload button does. A refused file raises
        PageRefused (or, with ``expect_refusal=True``, returns why)."""
        return self._do(lambda: self.client.upload_file("Open file (design or AIM JSON)", filename, content),
                        f"opening {filename}", expect_refusal)

    def download(self, button: str) -> bytes:
        n = len(self.client.downloads)
        self.press(button)
        self.client.wait_for(lambda: len(self.client.downloads) > n, timeout=self.timeout)
        return self.client.downloads[-1].content

    # ------------------------------------------------------ surroundings
    def set_floor(self, where: str, z: float | None = None) -> None:
        """``where`` is "none", "under the root module" or "at a height" (then ``z`` in metres)."""
        if z is not None:
            el = self.client.gui_by_label("Floor height (m)", type="number")
            if float(el.value) != float(z):
                self._do(lambda: self.client.set_gui_value(el, float(z), force=True), f"floor height {z}")
        self.choose("Floor", where)

    def add_obstacle(self, shape: str = "box", mesh_file: str | None = None) -> str:
        """Add an obstacle of ``shape`` ("box", "cylinder", "sphere", or "mesh" with
        ``mesh_file`` from the trusted folders) beside the robot; returns its
        name (the one the page selects)."""
        self.choose("New obstacle's shape", shape)
        if mesh_file is not None:
            self.choose("Mesh file", mesh_file)
        self.press("Add obstacle")
        return str(self.client.gui_by_label("Obstacle", type="dropdown").value)

    def select_obstacle(self, name: str) -> None:
        self.choose("Obstacle", name)

    def drag_obstacle(self, name: str, T_world_targets) -> None:
        """Drag obstacle ``name``'s handle through the given 4x4 world poses (one drag)."""
        from viser import transforms as vtf

        self.select_obstacle(name)
        handle = f"/environment_handles/{name}"
        self.client.wait_for(lambda: self.client.has_scene_node(handle), timeout=self.timeout)
        targets = [(vtf.SO3.from_matrix(np.asarray(T)[:3, :3]).wxyz, np.asarray(T)[:3, 3]) for T in T_world_targets]
        self._do(lambda: self.client.drag_transform_controls(handle, targets), f"dragging obstacle {name}")
        self.harness.settle(self)

    def obstacle_pose(self, name: str) -> np.ndarray:
        """The obstacle's drawn pose (its shape's frame) in the world, as the page shows it."""
        return self.client.world_transform(f"/environment/obstacle/{name}")

    def load_marks(self) -> dict[str, tuple[int, int, int]]:
        """The joints the 3-D view marks as using much of their torque limit: joint ("J1") -> colour."""
        self.harness.settle(self)  # the Physics view follows a change a moment later
        out = {}
        for n in self.client.scene_names("/design"):
            last = n.rsplit("/", 1)[1]
            if last.startswith("load_") and self.client.is_visible(n):
                out[last[5:]] = tuple(int(c) for c in self.client.scene_node(n).props["color"])
        return out

    def worst_case(self, *, timeout: float = 120.0) -> str:
        """Press 'Worst case over the workspace' and wait for its result; returns its text."""
        self.press("Worst case over the workspace")
        self.client.wait_for(lambda: (self._text_starting("**Worst case") or self._text_starting("Worst case:")),
                             timeout=timeout, message="the worst case to be sampled")
        self.harness.settle(self)
        return self._text_starting("**Worst case") or self._text_starting("Worst case:") or ""

    def floor_grid_z(self) -> float | None:
        """The height the page draws its grid (and shadows) at, or None when it draws none."""
        name = "/grid"
        if not self.client.has_scene_node(name) or not self.client.is_visible(name):
            return None
        return float(self.client.world_position(name)[2])

    def open_example(self, name: str, *, expect_refusal: bool = False) -> str | None:
        """Open example ``name`` (its file name; the page lists it by its title)."""
        offered = self.client.gui_by_label("Example").props.get("options", ())
        if not self.harness.remote:
            label = self.harness.app.example_labels().get(name, name)
        elif name in offered:
            label = name
        else:  # a designer elsewhere: its examples listed by title, read from the packaged file of that name
            import types

            from ..app._app import DesignerApp
            from ..examples import EXAMPLES_DIR

            label = DesignerApp._example_info(types.SimpleNamespace(examples_dir=EXAMPLES_DIR, _example_titles={}),
                                              name)[0]
            label = next((o for o in offered if o == f"{label} ({name})"), label)
        if label not in offered:
            raise LookupError(f"the page offers no example {name!r} (offered: {_some(offered)})")
        self.choose("Example", label)
        return self.press("Open example", expect_refusal=expect_refusal)

    # ---------------------------------------------------------- explore
    def explore_status(self) -> str:
        """The Explore tab's status (task, progress, what happened last)."""
        return self._text_starting("**Explore**") or ""

    def explore_task(self, name: str) -> None:
        """Load one of the offered example tasks."""
        offered = self.client.gui_by_label("Task", type="dropdown").props.get("options", ())
        if name not in offered:
            raise LookupError(f"the page offers no task {name!r} (offered: {_some(offered)})")
        self.choose("Task", name)

    def upload_task(self, filename: str, content: bytes, *, expect_refusal: bool = False) -> str | None:
        return self._do(lambda: self.client.upload_file("Open task file", filename, content),
                        f"opening task {filename}", expect_refusal)

    def edit_task(self, *, modules: str | None = None, max_modules: int | None = None, twists: str | None = None,
                  floor: bool | None = None, targets: str | None = None) -> None:
        """Type into the Explore tab's task fields (applied at Start search)."""
        for label, value in (("Modules", modules), ("Most modules", max_modules), ("Twists", twists),
                             ("Floor under the root", floor), ("Targets", targets)):
            if value is None:
                continue
            el = self.client.gui_by_label(label)
            if el.value == value:
                continue
            self._do(lambda el=el, value=value: self.client.set_gui_value(el, value), f"setting {label!r}")

    def task_fields(self) -> dict[str, Any]:
        return {k: self.client.gui_value(label) for k, label in (
            ("modules", "Modules"), ("max_modules", "Most modules"), ("twists", "Twists"),
            ("floor", "Floor under the root"), ("targets", "Targets"))}

    def start_search(self, *, wait: bool = True, timeout: float = 300.0, expect_refusal: bool = False) -> str | None:
        """Press Start search; with ``wait``, return once the page says the search
        ended (done, stopped or failed) and its results have arrived."""
        refused = self.press("Start search", expect_refusal=expect_refusal)
        if refused is not None or not wait:
            return refused
        self.wait_search(timeout)
        return None

    def wait_search(self, timeout: float = 300.0) -> str:
        """Wait until the page says the search ended; returns the status."""
        ended = re.compile(r"^(⚠ )?(Done:|Stopped |The search could not run|The search failed)", re.M)
        self.client.wait_for(lambda: ended.search(self.explore_status()) is not None, timeout=timeout,
                             message="the search to end")
        self.harness.settle(self)
        return self.explore_status()

    def show_task_targets(self, shown: bool) -> None:
        """Tick or untick 'Show targets in the 3-D view'."""
        el = self.client.gui_by_label("Show targets in the 3-D view", type="checkbox")
        if bool(el.value) != bool(shown):
            self._do(lambda: self.client.set_gui_value(el, bool(shown)), f"showing the targets: {shown}")

    def stop_search(self) -> None:
        self.press("Stop search")

    def download_results(self) -> list[dict]:
        """Press 'Download results (JSON lines)'; the records, one per line."""
        return [json.loads(line) for line in self.download("Download results (JSON lines)").decode().splitlines()
                if line.strip()]

    def search_results(self) -> list[dict[str, str]]:
        """The ranked results table as rows (rank, modules, types, reached, ...)."""
        md = self._md_starting("| # |") or self._md_starting("| rank |")
        if md is None:
            return []
        lines = [ln for ln in md.splitlines() if ln.startswith("|")]
        head = [shown_text(h.strip()) for h in _CELL_SPLIT.split(lines[0].strip()[1:-1])]
        # The page's short headers (issue 17), read under the names this method has always given.
        head = [{"#": "rank", "robot": "types", "reaches": "reached", "manip.": "min manipulability",
                 "margin": "torque margin"}.get(x, x) for x in head]
        rows = [dict(zip(head, (shown_text(c.strip()) for c in _CELL_SPLIT.split(ln.strip()[1:-1]))))
                for ln in lines[2:]]
        for r in rows:  # the robot column ("2 robmat, 1 tool") gives the number of modules
            if "modules" not in r and "types" in r:
                r["modules"] = str(sum(int(n) for n in re.findall(r"(?:^|, )(\d+) ", r["types"])))
        return rows

    def open_result(self, rank: int, target: str | None = None, *, expect_refusal: bool = False) -> str | None:
        """Open search result ``rank`` as the design (posed at ``target``, default the first it reaches)."""
        offered = self.client.gui_by_label("Result", type="dropdown").props.get("options", ())
        label = next((o for o in offered if o.split(":", 1)[0] == str(rank)), None)
        if label is None:
            raise LookupError(f"the page offers no result of rank {rank} (offered: {_some(offered)})")
        self.choose("Result", label)
        self.choose("Pose at target", target or "(the first it reaches)")
        return self.press("Open result", expect_refusal=expect_refusal)

    # ----------------------------------------------------------- posing
    # The Pose tab: a handle on an end-effector (``/posing/tool_handle``, this
    # page's own), dragged to solve IK live; the workspace as a point cloud
    # (``/posing/workspace``, this page's own).
    def tool_options(self) -> tuple[str, ...]:
        """The end-effectors the Pose tab offers ("L8 (m4 end)", ...)."""
        return tuple(self.client.gui_by_label("End-effector", type="dropdown").props.get("options", ()))

    def choose_tool(self, link_label: str) -> None:
        """Choose end-effector ``link_label`` ("L8", or the full option)."""
        offered = self.tool_options()
        option = next((o for o in offered if o == link_label or o.split(" ", 1)[0] == link_label), None)
        if option is None:
            raise LookupError(f"the page offers no end-effector {link_label!r} (offered: {_some(offered)})")
        self.choose("End-effector", option)

    def _set_checkbox(self, label: str, value: bool) -> None:
        el = self.client.gui_by_label(label, type="checkbox")
        if bool(el.value) != bool(value):
            self._do(lambda: self.client.set_gui_value(el, bool(value)), f"setting {label!r} to {value}")

    def show_tool_handle(self, show: bool = True) -> None:
        self._set_checkbox("Show the tool handle", show)

    def set_position_only(self, on: bool) -> None:
        self._set_checkbox("Position only", on)

    def position_only(self) -> bool:
        return bool(self.client.gui_by_label("Position only", type="checkbox").value)

    def tool_handle_pose(self) -> np.ndarray | None:
        """The tool handle's world pose as the page shows it (None: no handle)."""
        name = "/posing/tool_handle"
        return self.client.world_transform(name) if self.client.has_scene_node(name) else None

    def tool_status(self) -> dict[str, Any]:
        """What the Pose tab says about the tool: ``reached``, ``distance_mm``,
        ``angle_deg`` (None in position-only mode), ``position_only``, ``text``."""
        from ..app._posing_tab import parse_tool_status

        return parse_tool_status(self._text_starting("**Tool**") or "")

    def drag_tool(self, link_label: str, T_world_targets, *, position_only: bool | None = None,
                  settle: bool = True) -> dict[str, Any] | None:
        """Drag end-effector ``link_label``'s handle through one 4x4 world pose
        or a list of them (one drag: start, an update per pose, end) and
        return what the page then says (:meth:`tool_status`). With
        ``settle=False``, return (None) as soon as the server has acknowledged
        the drag's end, before the views that follow it (the Physics view, a
        moment later) have arrived: for timing a drag."""
        from viser import transforms as vtf

        Ts = np.asarray(T_world_targets, dtype=float)
        Ts = Ts[None] if Ts.ndim == 2 else Ts
        self.choose_tool(link_label)
        if position_only is not None:
            self.set_position_only(position_only)
        self.show_tool_handle(True)
        name = "/posing/tool_handle"
        self.client.wait_for(lambda: self.client.has_scene_node(name), timeout=self.timeout,
                             message="the tool handle")
        targets = [(vtf.SO3.from_matrix(T[:3, :3]).wxyz, T[:3, 3]) for T in Ts]
        n = self._acks()
        self._do(lambda: self.client.drag_transform_controls(name, targets), f"dragging the tool {link_label}")
        # Start, one update per pose and the end are each acknowledged.
        self.client.wait_for(lambda: self._acks() >= n + len(targets) + 2, timeout=self.timeout,
                             message="the server to acknowledge the whole drag")
        if not settle:
            return None
        self.harness.settle(self)
        return self.tool_status()

    def sample_workspace(self, samples: int | None = None, *, timeout: float = 120.0) -> dict[str, Any]:
        """Press "Sample the workspace" (with ``samples`` samples) and wait
        for the result; returns :meth:`workspace`."""
        if samples is not None:
            el = self.client.gui_by_label("Workspace samples", type="number")
            if float(el.value) != float(samples):
                self._do(lambda: self.client.set_gui_value(el, int(samples)), f"workspace samples {samples}")
        self.press("Sample the workspace")
        self.client.wait_for(lambda: " points from " in (self._md_starting("**Workspace**") or "")
                             or "could not" in (self._md_starting("**Workspace**") or ""),
                             timeout=timeout, message="the workspace to be sampled")
        self.harness.settle(self)
        return self.workspace()

    def workspace(self) -> dict[str, Any]:
        """The workspace view: its summary (``text``, ``points``, ``samples``,
        ``colliding``, ``volume_cm3``) and the point cloud the page draws
        (``cloud_points`` (n, 3) and ``cloud_colors`` (n, 3), or None)."""
        from ..app._posing_tab import parse_workspace_summary

        out = parse_workspace_summary(self._text_starting("**Workspace**") or "")
        name = "/posing/workspace"
        if self.client.has_scene_node(name):
            props = self.client.scene_node(name).props
            out["cloud_points"] = np.asarray(props["points"], dtype=float).reshape(-1, 3)
            out["cloud_colors"] = np.asarray(props["colors"], dtype=int).reshape(-1, 3)
        else:
            out["cloud_points"] = out["cloud_colors"] = None
        # The colour bar under the summary: (low, high) end values, or None when not shown.
        out["colorbar"] = None
        for el in self.client.gui_elements():
            if el.kind == "html" and "workspace-colorbar" in (el.content or "") and self.client.gui_is_shown(el.uuid):
                ends = re.findall(r"<span>([^<]*)</span>", el.content)
                out["colorbar"] = (float(ends[0]), float(ends[-1]))
        out["hull"] = self.client.has_scene_node("/posing/workspace_hull")
        return out

    def show_workspace_hull(self, shown: bool = True) -> None:
        """Tick or untick 'Show the hull' (the workspace cloud's convex hull, drawn in this page)."""
        self._set_checkbox("Show the hull", shown)


def _marks_reached(page: "DesignerPage", mark: int, epoch: int):
    return lambda: page._counters()[2] >= mark and page._shared_epoch() >= epoch


class DesignerHarness:
    """Start a designer in-process and connect pages to it, or
    (:meth:`attach`) connect pages to a running ``designer serve``."""

    def __init__(self, design: Design | str | Path | None = None, *, autosave: str | Path | None = None,
                 timeout: float = 60.0, examples_dir: Path | None = None, access=None, session=None,
                 catalog_file: str | Path | None = None, mesh_dirs=(), token: str | bool | None = None):
        """``design``: a Design, or a design or AIM file to open (default: the
        embedded default design). ``catalog_file``: your module types (a
        catalog file, as ``designer serve --catalog``), their meshes found
        beside it and in ``mesh_dirs`` (extra folders). ``token``: the
        access token pages must present (True: a random one; the harness's
        pages present it themselves); by default none is needed, the
        designer listening on loopback for the test only. ``access`` (a
        ``designer.app.AccessPolicy``) sets a token or allowed origins
        instead; ``session`` runs the designer on a session of yours."""
        from ..app import AccessPolicy, DesignerApp
        from ..app._guard import new_token
        from ..examples import EXAMPLES_DIR, default_design
        from ..formats import load
        from ..model import DesignerError, default_mesh_library, load_catalog_file
        from ..session import Session

        if token is not None and access is not None:
            raise ValueError("give either token or access (an AccessPolicy with its token), not both")
        if token is True:
            token = new_token()
        if token is not None:
            access = AccessPolicy(token=str(token))
        catalog = None
        meshes = None
        if catalog_file is not None or mesh_dirs:
            meshes = default_mesh_library()
            if catalog_file is not None:
                catalog = load_catalog_file(catalog_file)
                meshes = meshes.with_folder(Path(catalog_file).expanduser().resolve().parent)
            for folder in mesh_dirs:
                folder = Path(folder).expanduser().resolve()
                if not folder.is_dir():
                    raise DesignerError(f"mesh folder {folder}: no such folder")
                meshes = meshes.with_folder(folder)
            if catalog is not None:
                try:
                    meshes.check_types(catalog.types())
                except DesignerError as e:
                    raise DesignerError(f"{catalog_file}: {e}") from None
        if isinstance(design, (str, Path)):
            design = load(Path(design), catalog=catalog)
        self._tmp = tempfile.TemporaryDirectory(prefix="designer-harness-")
        self.autosave = Path(autosave) if autosave else Path(self._tmp.name) / "autosave.json"
        self._session = session or Session(design if design is not None else default_design(), autosave=self.autosave,
                                           catalog=catalog, meshes=meshes)
        self._app = DesignerApp(self._session, host="127.0.0.1", port=0,
                                examples_dir=examples_dir or EXAMPLES_DIR, access=access)
        self.token = self._app.access.token
        self._base = None
        self.timeout = timeout
        self._pages: list[DesignerPage] = []

    @classmethod
    def attach(cls, url: str, token: str | None = None, *, timeout: float = 60.0) -> "DesignerHarness":
        """Pages on a designer that runs elsewhere (``designer serve``): ``url``
        as it printed it (``http://127.0.0.1:8080/?token=...``), or without
        the token and ``token`` beside it. The pages work as on an in-process
        designer, but the harness cannot look inside it: waiting for the
        views computed off the edit path is waiting until the page hears
        nothing for a moment, and ``app``, ``session`` and what needs them
        (``example_labels``, the mesh instances) raise."""
        import urllib.parse

        u = urllib.parse.urlsplit(url)
        if u.scheme not in ("http", "https", "ws", "wss") or not u.hostname:
            raise ValueError(f"{url!r}: expected the address designer serve printed (http://host:port/?token=...)")
        q = urllib.parse.parse_qs(u.query)
        token = token or (q.get("token") or [None])[0]
        self = cls.__new__(cls)
        self._tmp = None
        self.autosave = None
        self._session = self._app = None
        self.token = token
        scheme = {"http": "ws", "https": "wss"}.get(u.scheme, u.scheme)
        self._base = urllib.parse.urlunsplit((scheme, u.netloc, "/", "", ""))
        self.timeout = timeout
        self._pages = []
        return self

    @property
    def remote(self) -> bool:
        """Whether the pages are on a designer running elsewhere (:meth:`attach`)."""
        return self._base is not None

    def _inside(self, what: str):
        if self._app is None:
            raise RuntimeError(f"{what}: the harness is attached to a designer running elsewhere and cannot "
                               "look inside it (start one with DesignerHarness(...) for that)")

    @property
    def app(self):
        self._inside("harness.app")
        return self._app

    @property
    def session(self):
        self._inside("harness.session")
        return self._session

    @property
    def port(self) -> int:
        if self._base is not None:
            import urllib.parse

            return urllib.parse.urlsplit(self._base).port or 80
        return self._app.port

    @property
    def url(self) -> str:
        """The page's address (with ``?token=`` when the designer needs one)."""
        q = f"?token={self.token}" if self.token else ""
        if self._base is not None:
            return self._base.replace("ws", "http", 1) + q
        return f"http://127.0.0.1:{self.port}/{q}"

    def page(self, *, token: str | None = None, origin: str | None = None,
             headers: dict[str, str] | None = None) -> DesignerPage:
        """A new browser-like connection with its own selection (``token``:
        the access token, by default the harness's own; ``origin``: the page
        origin a browser would send). A refused connection raises
        ``designer.testing.ConnectionRefused`` with the server's reason."""
        token = token or self.token
        base = self._base or f"ws://127.0.0.1:{self.port}/"
        url = base.rstrip("/") + (f"/?token={token}" if token else "")
        c = ViserTestClient.connect(url, timeout=self.timeout, origin=origin, headers=headers)
        p = DesignerPage(self, c)
        self._pages.append(p)
        return p

    def settle(self, page: DesignerPage | None = None, quiet: float | None = None, *, timers: bool = True) -> None:
        """Wait until the server has handled everything the pages sent (and
        what it scheduled after, such as the end of a drag) and the pages
        have received everything the server sent since. (``quiet`` is
        accepted for compatibility and ignored: this waits on markers, not
        on silence; attached to a designer elsewhere, it waits until each
        page has heard nothing for half a second.)"""
        if self._app is None:
            for p in [page] if page else self._pages:
                if not p.client.closed:
                    p.client.wait_idle(quiet=0.5, timeout=self.timeout)
            return
        if not self.app.wait_idle(self.timeout, timers=timers):
            raise TimeoutError(f"the designer did not finish handling events within {self.timeout:.0f}s")
        epoch, marks = self.app.mark_streams()
        for p in [page] if page else self._pages:
            if p.client.closed:
                continue
            cid = p.client_id()
            if cid is None or cid not in marks:
                continue
            p.client.wait_for(_marks_reached(p, marks[cid], epoch), timeout=self.timeout,
                              message="the page to receive everything sent so far")

    def close(self) -> None:
        """Close the pages and stop the designer (again: nothing)."""
        if getattr(self, "_closed", False):
            return
        self._closed = True
        for p in self._pages:
            p.client.close()
        if self._app is not None:
            self._app.stop()
        if self._tmp is not None:
            self._tmp.cleanup()

    def __enter__(self) -> "DesignerHarness":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
