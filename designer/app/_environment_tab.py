"""The Surroundings tab of a page: the floor and the obstacles.

Every change is a session edit (undoable, autosaved): the floor (none, under
the root module, or at a height), obstacles added (box, cylinder or sphere,
placed beside the robot), moved with a transform handle in the 3-D view
(one drag is one undo step), resized and removed. Like the rest of the
panel, callbacks only record events; the app's worker runs these methods.
"""

from __future__ import annotations

import numpy as np
import viser
import viser.transforms as vtf

from ..model import DesignerError, Obstacle
from ._events import PageEvent
from ._markup import Md, add_markdown, esc, show
from ._page import Page

FLOOR_CHOICES = ("none", "under the root module", "at a height")
SHAPES = ("box", "cylinder", "sphere", "mesh")
DEFAULT_SIZE = {"box": {"size": (0.1, 0.1, 0.1)}, "cylinder": {"radius": 0.04, "length": 0.2},
                "sphere": {"radius": 0.05}}
HANDLE_PREFIX = "/environment_handles"


GAP = 0.08
"""A new obstacle's clearance from the robot's link origins (m), beyond its own horizontal radius (links have size)."""


PANEL_SIDE = 0.62
"""The part of the canvas (from the left, 0..1) the panel leaves free: viser's panel covers the right."""


def _project(camera, pts: np.ndarray) -> np.ndarray:
    """(n, 3): u, v (0..1 across the page's image, from the top left) and depth of world points."""
    pos = np.asarray(camera.position, dtype=float)
    look = np.asarray(camera.look_at, dtype=float)
    up = np.asarray(getattr(camera, "up_direction", (0.0, 0.0, 1.0)), dtype=float)
    f = look - pos
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = pts - pos
    z = d @ f
    t = np.tan(float(camera.fov) / 2)
    aspect = float(getattr(camera, "aspect", 1.6) or 1.6)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([0.5 + (d @ r) / z / (t * aspect) / 2, 0.5 - (d @ u) / z / t / 2, z], axis=1)


def beside_in_view(d, camera, half: float, z: float = 0.0) -> np.ndarray:
    """Where a new obstacle of horizontal radius ``half`` goes (x, y; the
    caller stands it on the floor at ``z``): the point nearest the robot that keeps ``half + GAP`` from every
    link origin and that the page's camera shows in the part of the canvas
    the panel leaves free (so the obstacle and its handle are in view).
    Without modules, the point the camera looks at; when no point around the
    robot is in view, beside it on the screen's left."""
    look = np.asarray(camera.look_at, dtype=float)
    if not d.modules:
        return look.copy()
    from ..model import model_of

    P = model_of(d).fk(d.q_vector())[:, :3, 3]
    c = P.mean(axis=0)
    span = float(np.linalg.norm(P[:, :2] - c[:2], axis=1).max()) + half + GAP
    g = np.linspace(-1.0, 1.0, 41) * (span + 0.3)
    X, Y = np.meshgrid(c[0] + g, c[1] + g)
    cand = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], axis=1)
    clear = np.linalg.norm(cand[:, None, :2] - P[None, :, :2], axis=2).min(axis=1) >= half + GAP
    uvz = _project(camera, cand)
    seen = clear & (uvz[:, 2] > 0.05) & (uvz[:, 0] > 0.08) & (uvz[:, 0] < PANEL_SIDE - 0.08) & \
        (uvz[:, 1] > 0.08) & (uvz[:, 1] < 0.92)
    if seen.any():
        k = np.flatnonzero(seen)
        return cand[k[np.argmin(np.linalg.norm(cand[k, :2] - c[:2], axis=1))]]
    forward = look - np.asarray(camera.position, dtype=float)
    left = np.cross(np.array([0.0, 0.0, 1.0]), forward)
    left[2] = 0.0
    n = np.linalg.norm(left)
    left = left / n if n > 1e-9 else np.array([0.0, 1.0, 0.0])
    return c + left * (float(((P - c) @ left).max()) + half + GAP)


class EnvironmentTab:
    def __init__(self, panel: Page, gui):
        self.panel = panel
        self.app = panel.app
        self.selected: str | None = None
        self._handle = None
        self.status_md = add_markdown(gui)
        self.floor_dd = gui.add_dropdown("Floor", FLOOR_CHOICES, initial_value=FLOOR_CHOICES[0])
        self.floor_z = gui.add_number("Floor height (m)", 0.0, step=0.005, visible=False)
        self.shape_dd = gui.add_dropdown("New obstacle's shape", SHAPES, initial_value="box")
        meshes = tuple(self.app.meshes.names()) or ("(no meshes)",)
        self.mesh_dd = gui.add_dropdown("Mesh file", meshes, initial_value=meshes[0], visible=False,
                                        hint="A mesh in the designer's trusted folders; the checks use its convex hull")
        self.add_btn = gui.add_button("Add obstacle", hint="Add one beside the robot (then move it with the handle)")
        self.obstacle_dd = gui.add_dropdown("Obstacle", ("(none)",), initial_value="(none)")
        self.size_v3 = gui.add_vector3("Box size (m)", (0.1, 0.1, 0.1), min=(0.001,) * 3, step=0.005, visible=False)
        self.radius_n = gui.add_number("Radius (m)", 0.05, min=0.001, step=0.005, visible=False)
        self.length_n = gui.add_number("Length (m)", 0.2, min=0.001, step=0.005, visible=False)
        self.remove_btn = gui.add_button("Remove obstacle", color="red", visible=False)
        on = panel.on
        on(self.floor_dd, self._floor_changed, "on_update")
        on(self.floor_z, self._floor_changed, "on_update")
        on(self.shape_dd, self._shape_changed, "on_update")
        on(self.mesh_dd, lambda: None, "on_update")
        on(self.add_btn, self._add)
        on(self.obstacle_dd, self._select_from_dropdown, "on_update")
        for h in (self.size_v3, self.radius_n, self.length_n):
            on(h, self._resize, "on_update")
        on(self.remove_btn, self._remove)
        self.show()

    # ----------------------------------------------------------- showing
    def show(self) -> None:
        """Bring the tab to the session's environment (after any change)."""
        d = self.app.session.design
        env = d.env
        floor = env.floor
        choice = "none" if floor is None else ("under the root module" if floor.z == "auto" else "at a height")
        if self.floor_dd.value != choice:
            self.floor_dd.value = choice
        self.floor_z.visible = choice == "at a height"
        if floor is not None and floor.z != "auto" and abs(self.floor_z.value - floor.z) > 1e-9:
            self.floor_z.value = float(floor.z)
        names = [o.name for o in env.obstacles]
        if self.selected not in names:
            self.selected = None
        options = tuple(names) or ("(none)",)
        if tuple(self.obstacle_dd.options) != options:
            self.obstacle_dd.options = options
        want = self.selected or options[0]
        if self.obstacle_dd.value != want:
            self.obstacle_dd.value = want
        self._show_selected(d)
        from ..physics import floor_height

        z = None
        if floor is not None:
            try:
                z = floor.z if floor.z != "auto" else floor_height(d, self.app.meshes)
            except Exception:  # noqa: BLE001 - the status line is best effort
                z = None
        if floor is None:
            head = ("**No floor.** Choose one in the Floor field below so that the checks see where the robot stands."
                    if d.modules else "**No floor.**")
        elif z is None:
            head = "**Floor**: under the root module (place a module first)."
        else:
            head = f"**Floor** at z = {z:.3f} m" + (" (under the root module)" if floor.z == "auto" else "")
        show(self.status_md, Md(head + f"\n\n**Obstacles**: {len(names) or 'none'}" + (
            f" ({esc(', '.join(names[:8]))}{' ...' if len(names) > 8 else ''})" if names else "")))

    def _show_selected(self, d) -> None:
        ob = None
        if self.selected is not None:
            try:
                ob = d.env.obstacle(self.selected)
            except KeyError:
                ob = None
        kind = ob.shape.type if ob is not None else None
        self.size_v3.visible = kind == "box"
        self.radius_n.visible = kind in ("cylinder", "sphere", "capsule")
        self.length_n.visible = kind in ("cylinder", "capsule")
        self.remove_btn.visible = ob is not None
        if ob is None:
            if self._handle is not None:
                self._handle.remove()
                self._handle = None
            return
        if kind == "box" and tuple(self.size_v3.value) != tuple(ob.shape.size):
            self.size_v3.value = tuple(float(x) for x in ob.shape.size)
        if kind in ("cylinder", "sphere", "capsule") and abs(self.radius_n.value - ob.shape.radius) > 1e-12:
            self.radius_n.value = float(ob.shape.radius)
        if kind in ("cylinder", "capsule") and abs(self.length_n.value - ob.shape.length) > 1e-12:
            self.length_n.value = float(ob.shape.length)
        T = np.array(ob.T_world, dtype=float)
        name = f"{HANDLE_PREFIX}/{ob.name}"
        if self._handle is None or self._handle.name != name:
            if self._handle is not None:
                self._handle.remove()
            self._handle = self.panel.client.scene.add_transform_controls(
                name, scale=0.12, wxyz=vtf.SO3.from_matrix(T[:3, :3]).wxyz, position=T[:3, 3])
            self._bind_handle(self._handle, ob.name)
        elif not self.app.events.pending(self.panel.client.client_id, ("obstacle", ob.name)):
            if not np.allclose(self._handle.position, T[:3, 3]):
                self._handle.position = T[:3, 3]
            wxyz = vtf.SO3.from_matrix(T[:3, :3]).wxyz
            if not np.allclose(self._handle.wxyz, wxyz):
                self._handle.wxyz = wxyz

    def _bind_handle(self, handle: viser.TransformControlsHandle, name: str) -> None:
        app, cid = self.app, self.panel.client.client_id

        async def moved(event) -> None:
            if getattr(event, "client", None) is None:
                return
            T = vtf.SE3.from_rotation_and_translation(vtf.SO3(np.asarray(handle.wxyz)), np.asarray(handle.position))
            app.events.submit(PageEvent("drag", cid, key=("obstacle", name), value=None,
                                        run=lambda M=T.as_matrix(): self._move(name, M)))

        handle.on_update(moved)

    # ------------------------------------------------------------ edits
    def run(self, fn, done: str | None = None) -> bool:
        return self.panel.run(fn, done)

    def _floor_changed(self) -> None:
        choice = self.floor_dd.value
        self.floor_z.visible = choice == "at a height"
        z = None if choice == "none" else ("auto" if choice == "under the root module" else float(self.floor_z.value))
        current = self.app.session.design.env.floor
        if (current is None and z is None) or (current is not None and current.z == z):
            return
        self.run(lambda: self.app.session.set_floor(z))

    def _free_name(self, base: str) -> str:
        names = {o.name for o in self.app.session.design.env.obstacles}
        k = 1
        while f"{base}{k}" in names:
            k += 1
        return f"{base}{k}"

    def _shape_changed(self) -> None:
        self.mesh_dd.visible = self.shape_dd.value == "mesh"

    def _add(self) -> None:
        d = self.app.session.design
        kind = self.shape_dd.value
        if kind == "mesh":
            file = self.mesh_dd.value
            try:
                data = self.app.meshes.load(file)
            except DesignerError as e:
                self.panel.message(f"no mesh obstacle: {e}", error=True)
                return
            shape = {"type": "mesh", "file": file}
        else:
            shape = {"type": kind, **DEFAULT_SIZE[kind]}
        from ..physics import floor_height

        fl = d.env.floor
        z0 = None if fl is None else (fl.z if fl.z != "auto" else floor_height(d, self.app.meshes))
        if kind == "mesh":  # its lowest point on the floor
            half = -float(data.vertices[:, 2].min())
        else:
            half = (shape.get("size", (0, 0, 2 * shape.get("radius", 0.05)))[2] / 2 if kind == "box" else
                    shape.get("length", 2 * shape["radius"]) / 2 if kind == "cylinder" else shape["radius"])
        z = (z0 if z0 is not None else 0.0) + half
        T = np.eye(4)
        if kind == "mesh":
            radius = float(np.linalg.norm(data.vertices[:, :2], axis=1).max())
        elif kind == "box":
            radius = float(np.hypot(*shape["size"][:2])) / 2
        else:
            radius = float(shape["radius"])
        T[:3, 3] = beside_in_view(d, self.panel.client.camera, radius, z)
        T[2, 3] = z
        name = self._free_name(kind)
        try:
            ob = Obstacle.model_validate({"name": name, "shape": shape, "T_world": T.tolist()})
        except ValueError as e:
            self.panel.message(str(e), error=True)
            return
        if self.run(lambda: self.app.session.add_obstacle(ob), f"added obstacle {name}; drag its handle to move it"):
            self.selected = name
            self.show()

    def _select_from_dropdown(self) -> None:
        v = self.obstacle_dd.value
        self.selected = None if v == "(none)" else v
        self._show_selected(self.app.session.design)

    def _move(self, name: str, T: np.ndarray) -> None:
        self.run(lambda: self.app.session.move_obstacle(name, T, origin=self.panel.client.client_id))

    def _resize(self) -> None:
        name = self.selected
        if name is None:
            return
        try:
            ob = self.app.session.design.env.obstacle(name)
        except KeyError:
            return
        kind = ob.shape.type
        data = ob.shape.model_dump()
        if kind == "box":
            data["size"] = tuple(float(x) for x in self.size_v3.value)
        else:
            data["radius"] = float(self.radius_n.value)
            if kind in ("cylinder", "capsule"):
                data["length"] = float(self.length_n.value)
        if data == ob.shape.model_dump():
            return
        try:
            shape = type(ob.shape).model_validate(data)
        except ValueError as e:
            self.panel.message(f"obstacle {name}: {e}", error=True)
            self._show_selected(self.app.session.design)
            return
        self.run(lambda: self.app.session.reshape_obstacle(name, shape))

    def _remove(self) -> None:
        name = self.selected
        if name is None:
            self.panel.message("select an obstacle first", error=True)
            return
        if self.run(lambda: self.app.session.remove_obstacle(name), f"removed obstacle {name}"):
            self.selected = None
            self.show()


__all__ = ["EnvironmentTab"]
