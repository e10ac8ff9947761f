"""The shared 3-D view: one frame per link at its live pose, its mesh, free
port markers, the root and end-effector frames.

Structure edits are applied as a diff keyed by (module id, link index): a
link's mesh is sent once when its module appears and afterwards only moved;
pose changes send only the frames whose pose changed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import viser
import viser.transforms as vtf

from ..core import CatalogError, Design, LinkRef, model_of
from ..core._meshes import MeshLibrary, default_mesh_library

PORT_RADIUS = 0.007
FREE_PORT_COLOR = (40, 200, 90)
COLLIDING_COLOR = (230, 30, 30)
OBSTACLE_COLOR = (235, 140, 50)
OBSTACLE_OPACITY = 0.4
FLOOR_COLOR = (150, 150, 150)


def shape_mesh(shape):
    """A triangle mesh of a collision shape in its own frame (for drawing)."""
    import trimesh

    from ..core._shapes import BoxShape, CapsuleShape, CylinderShape, SphereShape

    if isinstance(shape, BoxShape):
        m = trimesh.creation.box(extents=shape.size)
    elif isinstance(shape, SphereShape):
        m = trimesh.creation.icosphere(subdivisions=2, radius=shape.radius)
    elif isinstance(shape, CylinderShape):
        m = trimesh.creation.cylinder(radius=shape.radius, height=shape.length, sections=32)
    elif isinstance(shape, CapsuleShape):
        m = trimesh.creation.capsule(radius=shape.radius, height=shape.length, count=[16, 16])
    else:
        raise TypeError(f"cannot draw {shape!r}")
    return np.asarray(m.vertices, dtype=np.float32), np.asarray(m.faces, dtype=np.uint32)


def node_name(module: str, link: str) -> str:
    return f"/design/{module}/{link}"


def port_node_name(module: str, link: str, port: int) -> str:
    return f"/design/{module}/{link}/port{port}"


@dataclass
class _LinkNodes:
    frame: viser.FrameHandle
    mesh: object | None
    extras: dict[str, object] = field(default_factory=dict)  # name -> handle (ports, axes, labels)
    hidden: dict[str, object] = field(default_factory=dict)  # port markers of ports just taken, soon removed
    pose: np.ndarray | None = None
    color: tuple[int, int, int] = (180, 180, 190)  # the link's own colour
    red: bool = False  # shown as colliding


class SceneView:
    """Keeps ``server.scene`` in step with the session's design."""

    def __init__(self, server: viser.ViserServer, *, meshes: MeshLibrary | None = None,
                 on_port_click: Callable | None = None, on_module_click: Callable | None = None,
                 on_warning: Callable[[str], None] | None = None,
                 defer: Callable[[object, Callable[[], None]], None] | None = None):
        """``defer(key, fn)`` runs ``fn`` a moment later (with the session lock
        held); without it, markers of taken ports are removed at once."""
        self.server = server
        self.defer = defer
        self.meshes = meshes or default_mesh_library()
        self.on_warning = on_warning
        self.on_port_click = on_port_click
        self.on_module_click = on_module_click
        self._links: dict[tuple[str, int], _LinkNodes] = {}
        self._types: dict[str, str] = {}
        self._env: dict[str, tuple[object, object, tuple]] = {}  # name -> (handle, shape, T_world)
        server.scene.add_frame("/design", show_axes=False)
        server.scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.05, position=(0.0, 0.0, -0.026))

    # ------------------------------------------------------------------
    def sync(self, design: Design, poses: np.ndarray) -> None:
        """Bring the scene to ``design`` at ``poses`` (T_world_link per model link)."""
        model = model_of(design)
        scene = self.server.scene
        want = {(l.module, l.index) for l in model.links}
        # Modules whose type changed under the same id are redrawn.
        for key in list(self._links):
            mid = key[0]
            if key not in want or design.module(mid).type != self._types.get(mid):
                self._remove_link(key)
        for m in design.modules:
            self._types[m.id] = m.type
        roots = {r for r, _ in design.roots}
        for i, l in enumerate(model.links):
            key = (l.module, l.index)
            t = design.type_of(l.module)
            spec = t.links[l.index]
            nodes = self._links.get(key)
            if nodes is None:
                name = node_name(l.module, spec.name)
                frame = scene.add_frame(name, show_axes=False)
                mesh = None
                if spec.mesh:
                    try:
                        data = self.meshes.load(spec.mesh)
                    except CatalogError as e:  # checked when the design was opened; the file changed since
                        if self.on_warning is not None:
                            self.on_warning(f"{l.module} ({t.name}): {e}; the link is drawn without it")
                    else:
                        mesh = scene.add_mesh_simple(f"{name}/mesh", data.vertices, data.faces, color=spec.color)
                        self._bind_module_click(mesh, l.module)
                nodes = _LinkNodes(frame, mesh, color=tuple(spec.color))
                self._links[key] = nodes
                if l.index == 0:
                    nodes.extras["name"] = scene.add_label(f"{name}/name", l.module, position=(0.0, 0.0, 0.0),
                                                           font_screen_scale=0.8)
            self._sync_extras(design, l, spec, nodes, is_root=(l.index == 0 and l.module in roots))
        self.sync_environment(design)
        self.set_poses(design, poses)

    def _bind_module_click(self, handle, module: str) -> None:
        if self.on_module_click is not None:
            cb = self.on_module_click

            async def clicked(event, m=module) -> None:  # async: run in arrival order, only records
                cb(event, m)

            handle.on_click(clicked)

    def _sync_extras(self, design: Design, l: LinkRef, spec, nodes: _LinkNodes, *, is_root: bool) -> None:
        scene = self.server.scene
        t = design.type_of(l.module)
        base = node_name(l.module, spec.name)
        free = {p for p in design.free_ports(l.module) if t.port(p).link == spec.name}
        want: dict[str, Callable[[], object]] = {}
        for p in free:
            T = t.port(p).matrix
            nm = f"port{p}"

            def make(p=p, T=T, nm=nm):
                h = scene.add_icosphere(f"{base}/{nm}", radius=PORT_RADIUS, color=FREE_PORT_COLOR,
                                        position=T[:3, 3] + T[:3, 2] * PORT_RADIUS, subdivisions=1)
                scene.add_label(f"{base}/{nm}/label", str(p), position=(0.0, 0.0, 0.0), font_screen_scale=0.7)
                if self.on_port_click is not None:
                    cb = self.on_port_click

                    async def clicked(event, m=l.module, pp=p) -> None:
                        cb(event, m, pp)

                    h.on_click(clicked)
                return h

            want[nm] = make
        if is_root:
            want["root_axes"] = lambda: scene.add_frame(f"{base}/root_axes", axes_length=0.05, axes_radius=0.002)
        if spec.end_effector or self._is_leaf_end(design, l):
            want["ee_axes"] = lambda: scene.add_frame(f"{base}/ee_axes", axes_length=0.035, axes_radius=0.0015,
                                                      origin_color=(220, 40, 40))
        for nm in list(nodes.extras):
            if nm == "name":
                continue
            if nm not in want:
                h = nodes.extras.pop(nm)
                if nm.startswith("port") and self.defer is not None:
                    # A port just taken: hide its marker and remove it a moment later,
                    # so a click already on its way still reaches the designer (which
                    # says the port is taken) instead of vanishing with the node.
                    h.visible = False
                    nodes.hidden[nm] = h
                    self.defer(("reap", l.module, l.index, nm), lambda n=nodes, nm=nm: self._reap(n, nm))
                else:
                    h.remove()
        for nm, make in want.items():
            if nm not in nodes.extras:
                h = nodes.hidden.pop(nm, None)
                if h is not None:
                    h.visible = True
                    nodes.extras[nm] = h
                else:
                    nodes.extras[nm] = make()

    def _reap(self, nodes: "_LinkNodes", nm: str) -> None:
        h = nodes.hidden.pop(nm, None)
        if h is not None:
            h.remove()

    @staticmethod
    def _is_leaf_end(design: Design, l: LinkRef) -> bool:
        """An end-effector frame: the free end link of a module at a leaf of the design."""
        t = design.type_of(l.module)
        if len(t.links) < 2 or l.index != len(t.links) - 1:
            return False
        link = t.links[l.index].name
        used = [c for c in design.connections if c.touches(l.module)]
        on_this = [c for c in used if t.port(c.end(l.module).port).link == link]
        return not on_this

    def _remove_link(self, key) -> None:
        nodes = self._links.pop(key)
        for h in [*nodes.extras.values(), *nodes.hidden.values()]:
            h.remove()
        nodes.hidden.clear()
        if nodes.mesh is not None:
            nodes.mesh.remove()
        nodes.frame.remove()

    def sync_environment(self, design: Design) -> None:
        """Draw the floor (a thin translucent slab at its height) and the
        obstacles (translucent); only what changed is sent."""
        from ..core._collision import floor_height

        scene = self.server.scene
        env = design.env
        want: dict[str, tuple[object, tuple]] = {}
        if env.floor is not None:
            z = env.floor.z if env.floor.z != "auto" else floor_height(design, self.meshes)
            if z is not None:
                from ..core._shapes import BoxShape

                T = np.eye(4)
                T[2, 3] = float(z) - 0.001
                want["floor"] = (BoxShape(type="box", size=(2.0, 2.0, 0.002)), tuple(map(tuple, T)))
        for ob in env.obstacles:
            want[f"obstacle/{ob.name}"] = (ob.shape, tuple(map(tuple, ob.matrix)))
        for key in list(self._env):
            if key not in want or self._env[key][1] != want[key][0]:
                self._env.pop(key)[0].remove()
        for key, (shape, T) in want.items():
            have = self._env.get(key)
            M = np.array(T)
            if have is None:
                v, f = shape_mesh(shape)
                floor = key == "floor"
                h = scene.add_mesh_simple(f"/environment/{key}", v, f,
                                          color=FLOOR_COLOR if floor else OBSTACLE_COLOR,
                                          opacity=0.35 if floor else OBSTACLE_OPACITY,
                                          wxyz=vtf.SO3.from_matrix(M[:3, :3]).wxyz, position=M[:3, 3])
                self._env[key] = (h, shape, T)
            elif have[2] != T:
                h = have[0]
                h.wxyz = vtf.SO3.from_matrix(M[:3, :3]).wxyz
                h.position = M[:3, 3]
                self._env[key] = (h, shape, T)

    def show_collisions(self, colliding: set) -> None:
        """Colliding links (LinkRefs) red, the others in their own colour;
        only links whose state changed are sent."""
        for (mid, idx), nodes in self._links.items():
            red = LinkRef(mid, idx) in colliding
            if red != nodes.red and nodes.mesh is not None:
                nodes.mesh.color = COLLIDING_COLOR if red else nodes.color
                nodes.red = red

    def set_poses(self, design: Design, poses: np.ndarray) -> int:
        """Move link frames to ``poses``; only frames whose pose changed are sent.
        Returns how many frames moved."""
        model = model_of(design)
        keys = [(l.module, l.index) for l in model.links]
        nodes = [self._links.get(k) for k in keys]
        last = np.stack([n.pose if n is not None and n.pose is not None else np.full((4, 4), np.nan)
                         for n in nodes]) if nodes else np.zeros((0, 4, 4))
        changed = ~np.all(np.abs(last - poses) <= 1e-9, axis=(1, 2))
        idx = np.flatnonzero(changed)
        if idx.size == 0:
            return 0
        wxyz = vtf.SO3.from_matrix(poses[idx, :3, :3]).wxyz  # one batched conversion
        for k, i in enumerate(idx):
            n = nodes[i]
            if n is None:
                continue
            n.pose = poses[i].copy()
            n.frame.wxyz = wxyz[k]
            n.frame.position = poses[i, :3, 3]
        return int(idx.size)
