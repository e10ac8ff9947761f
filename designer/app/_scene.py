"""The shared 3-D view.

The scene mirrors the kinematic tree: each link is a frame node under its
parent link's frame (a molecule's root link under ``/design``), placed by
its transform relative to that parent (``/design/m1:base/m1:end/m2:end/...``: module id, a colon, the
link's name). A joint move therefore changes one frame's relative pose (the
link just after the joint), not the world pose of every link downstream.

Every ``ANCHOR_DEPTH`` levels down the tree a link is an *anchor*: its frame
is under ``/design`` again, placed by its world pose. Names nested along a
whole chain grow with its length, so their total grew with its square (a
chain of 1,500 modules: 41 MiB of link names alone, each repeated by every
child node and message: issue 24); with anchors a name has at most
``ANCHOR_DEPTH`` components, and a joint move sends the frame after the
joint plus at most one anchor per ``ANCHOR_DEPTH`` links below it.

Geometry is sent once per kind of link: all links that share a mesh and a
colour are one batched mesh (``/design_meshes/<mesh>``) whose instances
carry the links' world poses and colours (a colliding link's instance turns
red); a click on an instance resolves to its module. Free-port markers
(clickable, numbered), module names and the root / end-effector axes are
children of the link frames, so they follow without being sent again.

Structural edits are applied as a diff: frames keep their names while the
tree keeps its shape; only new, removed or re-parented links are sent.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import viser
import viser.transforms as vtf

from ..model import (
    CatalogError,
    Design,
    LinkRef,
    MeshLibrary,
    default_mesh_library,
    model_of,
)

PORT_RADIUS = 0.007
PORT_LABEL_SCALE = 1.1
"""Port numbers: 13 CSS px (viser draws a screen label 12 px x its scale)."""
NAME_LABEL_SCALE = 1.2
FREE_PORT_COLOR = (40, 200, 90)
BLOCKED_PORT_COLOR = (150, 150, 150)
"""A free port where no module type fits (app/_ghost.py, PortFit)."""
COLLIDING_COLOR = (230, 30, 30)
OBSTACLE_COLOR = (235, 140, 50)
OBSTACLE_OPACITY = 0.4
FLOOR_COLOR = (150, 150, 150)
LOAD_BANDS = ((1.0, (214, 39, 40), "over"), (0.8, (255, 127, 14), "near"), (0.5, (230, 194, 41), "half"))
"""Load ratio |tau| / tau_max from which a joint is marked in the view, its colour and band (as the load chart)."""
LOAD_RADIUS = 0.013
EE_ORIGIN_COLOR = (40, 110, 220)
"""An end-effector's frame origin: blue, far from the red of a collision (issue 17)."""
ROOT = "/design"
MESHES = "/design_meshes"
GRID = "/grid"
ANCHOR_DEPTH = 32
"""Tree levels between two anchors (module doc): names stay short, a joint move sends few frames."""


def scene_parents(parent: np.ndarray) -> np.ndarray:
    """Each link's parent in the scene: its parent link's index, or -1 for a molecule's root and for an
    anchor (every ``ANCHOR_DEPTH``-th level of the tree, module doc). ``parent`` is the model's
    (topological: a parent comes before its children)."""
    parent = np.asarray(parent)
    out = parent.copy()
    depth = np.zeros(len(parent), dtype=np.int64)
    for i, p in enumerate(parent.tolist()):
        if p >= 0:
            depth[i] = depth[p] + 1
            if depth[i] % ANCHOR_DEPTH == 0:
                out[i] = -1
    return out


def shape_mesh(shape, meshes=None):
    """A triangle mesh of a collision shape in its own frame (for drawing);
    a mesh shape is its file's convex hull, read from ``meshes``."""
    import trimesh

    from ..model._shapes import (
        BoxShape,
        CapsuleShape,
        CylinderShape,
        MeshShape,
        SphereShape,
    )

    if isinstance(shape, MeshShape):
        if meshes is None:
            raise TypeError("a mesh shape needs the mesh library")
        data = meshes.load(shape.file)
        m = trimesh.Trimesh(data.vertices, data.faces, process=False).convex_hull
    elif isinstance(shape, BoxShape):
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


def link_key(module: str, link: str) -> str:
    """A link frame's own name component: ``m3:end`` (module ids hold no ':')."""
    return f"{module}:{link.replace('/', '_')}"


def group_name(mesh: str, color) -> str:
    return f"{MESHES}/{re.sub(r'[^A-Za-z0-9_.-]', '_', mesh)}-{color[0]}-{color[1]}-{color[2]}"


@dataclass
class _LinkNodes:
    name: str
    frame: viser.FrameHandle
    extras: dict[str, object] = field(default_factory=dict)  # name -> handle (ports, axes, labels)
    hidden: dict[str, object] = field(default_factory=dict)  # port markers of ports just taken, soon removed
    rel: np.ndarray | None = None  # the relative pose last sent


@dataclass
class _Group:
    """One batched mesh: every link drawn with this mesh and colour."""

    handle: object
    color: tuple[int, int, int]
    links: list[LinkRef]
    poses: np.ndarray | None = None  # (n, 4, 4) world poses last sent
    colors: np.ndarray | None = None  # (n, 3) last sent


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
        self.on_port_click = on_port_click
        self.on_module_click = on_module_click
        self.on_warning = on_warning
        self._links: dict[LinkRef, _LinkNodes] = {}
        self._groups: dict[str, _Group] = {}
        self._types: dict[str, str] = {}
        self._colliding: set = set()
        self._module_sig: dict[str, tuple] = {}  # module -> what its links' markers were made from
        self._env: dict[str, tuple[object, object, tuple]] = {}  # name -> (handle, shape, T_world)
        self._loads: dict[LinkRef, tuple[str, object]] = {}  # joint's link -> (band, marker) drawn
        self._boxes: dict = {}  # mesh -> its box's corners (framing, picking); ('hull', mesh) -> highlight mesh
        server.scene.add_frame(ROOT, show_axes=False)
        server.scene.add_frame(MESHES, show_axes=False)
        # The grid (and the shadows it receives) is drawn at the floor the checks
        # use, and not at all when the design has none (sync_environment).
        self._grid = server.scene.add_grid(GRID, width=2.0, height=2.0, cell_size=0.05, visible=False)
        self._grid_z: float | None = None
        self._sp_cache: tuple | None = None  # (model, its scene_parents)
        self.removals = 0  # link frames removed so far

    # --------------------------------------------------------- structure
    def _scene_parents(self, model) -> np.ndarray:
        cached = self._sp_cache
        if cached is None or cached[0] is not model:
            cached = self._sp_cache = (model, scene_parents(model.parent))
        return cached[1]

    def sync(self, design: Design, poses: np.ndarray) -> None:
        """Bring the scene to ``design`` at ``poses`` (T_world_link per model link)."""
        model = model_of(design)
        scene = self.server.scene
        names: dict[LinkRef, str] = {}
        sp = self._scene_parents(model).tolist()
        cat = design.catalog
        type_of = {m.id: cat[m.type] for m in design.modules}  # one look-up per module, not per link and loop
        links = model.links
        for i, l in enumerate(links):  # topological order: a parent is named before its children
            p = sp[i]
            base = ROOT if p < 0 else names[links[p]]
            names[l] = f"{base}/{link_key(l.module, type_of[l.module].links[l.index].name)}"
        self._drop_stale_loads(model, names)  # the rest stay; the Physics view that follows updates their bands
        # Links gone, re-parented, or whose module changed type: removed (deepest first,
        # so a parent's removal never takes a child we still hold a handle to).
        mods = {m.id: m.type for m in design.modules}
        stale = [l for l, nodes in self._links.items()
                 if mods.get(l.module) is None or mods[l.module] != self._types.get(l.module)
                 or names.get(l) != nodes.name]
        for l in sorted(stale, key=lambda r: -self._links[r].name.count("/")):
            if l in self._links:  # not already removed with its parent
                self._remove_link(l)
        self._types = mods
        used_ports: dict[str, set[int]] = {}
        used_links: dict[str, set[str]] = {}
        for c in design.connections:
            for end in (c.a, c.b):
                used_ports.setdefault(end.module, set()).add(end.port)
                used_links.setdefault(end.module, set()).add(type_of[end.module].port(end.port).link)
        free = {m: set(t.port_numbers) - used_ports.get(m, set()) for m, t in type_of.items()}
        roots = {r for r, _ in design.roots}
        sigs = {m.id: (m.type, frozenset(free[m.id]), m.id in roots, frozenset(used_links.get(m.id, ())))
                for m in design.modules}
        old_sig = self._module_sig
        for l in links:
            nodes = self._links.get(l)
            if nodes is not None and old_sig.get(l.module) == sigs[l.module]:
                continue  # its ports, root and end marks are as they were
            t = type_of[l.module]
            spec = t.links[l.index]
            if nodes is None:
                frame = scene.add_frame(names[l], show_axes=False)
                nodes = _LinkNodes(names[l], frame)
                self._links[l] = nodes  # names and port numbers are each page's own (_ghost.PageLabels)
            is_leaf_end = len(t.links) >= 2 and l.index == len(t.links) - 1 and spec.name not in used_links.get(l.module, ())
            self._sync_extras(design, l, spec, nodes, free[l.module], is_root=(l.index == 0 and l.module in roots),
                              is_end=spec.end_effector or is_leaf_end)
        self._module_sig = sigs
        self._sync_groups(model, type_of)
        self.sync_environment(design)
        self.set_poses(design, poses)

    def _sync_groups(self, model, type_of: dict) -> None:
        """One batched mesh per (mesh file, colour); re-sent only when its set of links changes.
        ``type_of``: module id -> its type (sync's own table)."""
        want: dict[str, tuple[str, tuple[int, int, int], list[LinkRef]]] = {}
        group_of: dict[int, tuple | None] = {}  # id(link spec) -> its group's (name, mesh, colour), once per spec
        for l in model.links:
            spec = type_of[l.module].links[l.index]
            if id(spec) not in group_of:
                group_of[id(spec)] = None
                if spec.mesh:
                    color = tuple(int(c) for c in spec.color)
                    group_of[id(spec)] = (group_name(spec.mesh, color), spec.mesh, color)
            hit = group_of[id(spec)]
            if hit is not None:
                want.setdefault(hit[0], (hit[1], hit[2], []))[2].append(l)
        for g in list(self._groups):
            if g not in want:
                self._groups.pop(g).handle.remove()
        scene = self.server.scene
        for g, (mesh, color, links) in want.items():
            have = self._groups.get(g)
            if have is not None and have.links == links:
                continue
            n = len(links)
            wxyz = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
            pos = np.zeros((n, 3))
            if have is not None:  # same geometry, other instances: send only the arrays
                have.links = links
                have.poses = None
                have.colors = np.tile(np.array(color, dtype=np.uint8), (n, 1))
                have.handle.batched_colors = have.colors
                have.handle.batched_wxyzs = wxyz
                have.handle.batched_positions = pos
                continue
            try:
                data = self.meshes.load(mesh)
            except CatalogError as e:  # checked when the design was opened; the file changed since
                if self.on_warning is not None:
                    self.on_warning(f"{mesh}: {e}; links of that mesh are drawn without it")
                continue
            colors = np.tile(np.array(color, dtype=np.uint8), (n, 1))
            h = scene.add_batched_meshes_simple(g, data.vertices, data.faces, batched_wxyzs=wxyz,
                                                batched_positions=pos, batched_colors=colors)
            grp = _Group(h, color, links, colors=colors)
            self._groups[g] = grp
            self._bind_group_click(h, grp)

    def _bind_group_click(self, handle, grp: _Group) -> None:
        if self.on_module_click is None:
            return
        cb = self.on_module_click

        async def clicked(event) -> None:  # async: run in arrival order, only records
            k = getattr(event, "instance_index", None)
            if k is not None and 0 <= k < len(grp.links):
                cb(event, grp.links[k].module)

        handle.on_click(clicked)

    def _sync_extras(self, design: Design, l: LinkRef, spec, nodes: _LinkNodes, free_ports: set[int], *,
                     is_root: bool, is_end: bool) -> None:
        scene = self.server.scene
        t = design.type_of(l.module)
        base = nodes.name
        want: dict[str, Callable[[], object]] = {}
        for p in sorted(free_ports):
            if t.port(p).link != spec.name:
                continue
            T = t.port(p).matrix
            nm = f"port{p}"

            def make(p=p, T=T, nm=nm):
                h = scene.add_icosphere(f"{base}/{nm}", radius=PORT_RADIUS, color=FREE_PORT_COLOR,
                                        position=T[:3, 3] + T[:3, 2] * PORT_RADIUS, subdivisions=1)
                if self.on_port_click is not None:
                    cb = self.on_port_click

                    async def clicked(event, m=l.module, pp=p) -> None:
                        cb(event, m, pp)

                    h.on_click(clicked)
                return h

            want[nm] = make
        if is_root:
            want["root_axes"] = lambda: scene.add_frame(f"{base}/root_axes", axes_length=0.05, axes_radius=0.002)
        if is_end:
            want["ee_axes"] = lambda: scene.add_frame(f"{base}/ee_axes", axes_length=0.035, axes_radius=0.0015,
                                                      origin_color=EE_ORIGIN_COLOR)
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

    def _reap(self, nodes: _LinkNodes, nm: str) -> None:
        h = nodes.hidden.pop(nm, None)
        if h is not None and any(v is nodes for v in self._links.values()):  # else it went with its link
            h.remove()

    def _remove_link(self, key: LinkRef) -> None:
        self.removals += 1  # pages drop their scene anchors of removed frames (ClientPanel._show_selection)
        nodes = self._links.pop(key)
        nodes.hidden.clear()
        nodes.extras.clear()
        nodes.frame.remove()  # its children (markers, labels, axes, child links' frames) go with it
        for k in [k for k, v in self._links.items() if v.name.startswith(nodes.name + "/")]:
            self._links.pop(k)  # already removed with their parent frame

    # ------------------------------------------------------ environment
    def sync_environment(self, design: Design) -> None:
        """Draw the floor (a thin translucent slab at its height) and the
        obstacles (translucent); only what changed is sent."""
        from ..physics import floor_height

        scene = self.server.scene
        env = design.env
        want: dict[str, tuple[object, tuple]] = {}
        z = None
        if env.floor is not None:
            z = env.floor.z if env.floor.z != "auto" else floor_height(design, self.meshes)
            if z is not None:
                from ..model._shapes import BoxShape

                T = np.eye(4)
                T[2, 3] = float(z) - 0.001
                want["floor"] = (BoxShape(type="box", size=(2.0, 2.0, 0.002)), tuple(map(tuple, T)))
        z = None if z is None else float(z)
        if z != self._grid_z:
            self._grid_z = z
            if z is not None:
                self._grid.position = (0.0, 0.0, z)
            self._grid.visible = z is not None
        for ob in env.obstacles:
            want[f"obstacle/{ob.name}"] = (ob.shape, tuple(map(tuple, ob.matrix)))
        for key in list(self._env):
            if key not in want or self._env[key][1] != want[key][0]:
                self._env.pop(key)[0].remove()
        for key, (shape, T) in want.items():
            have = self._env.get(key)
            M = np.array(T)
            if have is None:
                try:
                    v, f = shape_mesh(shape, self.meshes)
                except CatalogError as e:  # a mesh that went missing since the design was opened
                    if self.on_warning is not None:
                        self.on_warning(f"{key.replace('/', ' ')} cannot be drawn: {e}")
                    continue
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

    # ----------------------------------------------------------- loads
    def _drop_stale_loads(self, model, names: dict) -> None:
        """Remove the torque marks whose joint is gone or hangs from another frame
        now (a structural edit elsewhere leaves the others as they are: re-making
        every mark on each attach cost a few hundred messages on large designs)."""
        for l in list(self._loads):
            h = self._loads[l][1]
            i = model.index.get(l)
            p = int(model.parent[i]) if i is not None else -1
            if p < 0 or h.name.rsplit("/load_", 1)[0] != names[model.links[p]]:
                h.remove()
                del self._loads[l]

    def clear_loads(self) -> None:
        for _band, h in self._loads.values():
            h.remove()
        self._loads.clear()

    def show_loads(self, design: Design, ratios: dict) -> None:
        """Mark each joint whose axes use at least half their torque limit
        (``ratios``: axis name -> |tau| / tau_max) with a sphere at the joint,
        coloured by band (LOAD_BANDS), labelled when over the limit. A marker
        is a child of the joint's parent link frame (it moves with the design
        for free) and is sent only when its joint's band changes."""
        model = model_of(design)
        want: dict[LinkRef, tuple[str, tuple, str, np.ndarray]] = {}
        for i, l in enumerate(model.links):
            axes = [int(a) for a in model.qidx[i] if a >= 0]
            p = int(model.parent[i])
            if not axes or p < 0 or model.links[p] not in self._links:
                continue
            rs = [ratios.get(model.axis_names[a]) for a in axes]
            r = max((x for x in rs if x is not None), default=None)
            band = next(((b, c) for t, c, b in LOAD_BANDS if r is not None and r >= t), None)
            if band is None:
                continue
            S = model.screws[i, :len(axes)]
            w, v = S[:, :3], S[:, 3:]
            pts = np.cross(w, v) / np.maximum((w * w).sum(axis=1), 1e-12)[:, None]  # a point on each axis
            at = model.pre[i][:3, :3] @ pts.mean(axis=0) + model.pre[i][:3, 3]
            joint = design.layout.axis_names[axes[0]].rsplit("_q", 1)[0]
            want[l] = (band[0], band[1], joint, at)
        for l in list(self._loads):
            if l not in want or self._loads[l][0] != want[l][0]:
                self._loads.pop(l)[1].remove()
        scene = self.server.scene
        for l, (band, color, joint, at) in want.items():
            if l in self._loads:
                continue
            parent = self._links[model.links[int(model.parent[model.index[l]])]].name
            h = scene.add_icosphere(f"{parent}/load_{joint}", radius=LOAD_RADIUS, color=color, opacity=0.75,
                                    position=at, subdivisions=2, cast_shadow=False)
            if band == "over":
                scene.add_label(f"{parent}/load_{joint}/label", f"{joint}: over its torque limit",
                                position=(0.0, 0.0, LOAD_RADIUS + 0.006), font_screen_scale=0.8)
            self._loads[l] = (band, h)

    def frame_points(self, design: Design, poses: np.ndarray) -> np.ndarray:
        """World points that bound what is drawn of ``design`` at ``poses``: the
        corners of each link mesh's box (the link's origin if it has none)."""
        model = model_of(design)
        poses = np.asarray(poses, dtype=float)
        out = []
        for i, l in enumerate(model.links):
            spec = design.type_of(l.module).links[l.index]
            box = self._mesh_box(spec.mesh) if spec.mesh else None
            T = poses[i]
            out.append(T[:3, 3][None] if box is None else box @ T[:3, :3].T + T[:3, 3])
        return np.concatenate(out) if out else np.zeros((0, 3))

    def _mesh_box(self, mesh: str) -> np.ndarray | None:
        """The 8 corners of a mesh's bounding box in its link's frame (cached)."""
        cache = self._boxes
        if mesh not in cache:
            try:
                v = np.asarray(self.meshes.load(mesh).vertices, dtype=float)
                lo, hi = v.min(axis=0), v.max(axis=0)
                cache[mesh] = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                                        for z in (lo[2], hi[2])])
            except CatalogError:
                cache[mesh] = None
        return cache[mesh]

    # ------------------------------------------------------------ picking
    def link_frame(self, module: str, link: str) -> str | None:
        """The scene name of a link's frame (``/design/m1:base/.../m2:end``), if drawn."""
        for ref, nodes in self._links.items():
            if ref.module == module and nodes.name.rsplit("/", 1)[-1] == link_key(module, link):
                return nodes.name
        return None

    def free_port_poses(self, design: Design, poses: np.ndarray) -> list[tuple[str, int, np.ndarray, np.ndarray]]:
        """(module, port, marker centre, outward axis) in the world of every free port."""
        model = model_of(design)
        out = []
        for m in design.modules:
            t = design.type_of(m.id)
            names = [l.name for l in t.links]
            for p in design.free_ports(m.id):
                port = t.port(p)
                T = poses[model.index[LinkRef(m.id, names.index(port.link))]] @ port.matrix
                out.append((m.id, p, T[:3, 3] + T[:3, 2] * PORT_RADIUS, T[:3, 2]))
        return out

    def port_on_ray(self, design: Design, poses: np.ndarray, origin, direction,
                    tolerance: float = 1.8 * PORT_RADIUS) -> tuple[str, int] | None:
        """The free port whose marker the ray passes (within ``tolerance``) and
        whose face looks towards the ray's origin, nearest first: a click on a
        port half sunk in its face or partly behind a neighbour."""
        o, d = np.asarray(origin, float), np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        best = None
        for m, p, c, n in self.free_port_poses(design, poses):
            t = float(np.dot(c - o, d))
            if t <= 0 or np.linalg.norm(o + t * d - c) > tolerance or np.dot(n, -d) < -0.2:
                continue
            if best is None or t < best[0]:
                best = (t, m, p)
        return None if best is None else (best[1], best[2])

    def ray_hits(self, design: Design, poses: np.ndarray, origin, direction) -> bool:
        """Whether a ray meets anything clickable: a link mesh's box or a free port's marker."""
        o, d = np.asarray(origin, float), np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        if self.port_on_ray(design, poses, o, d, tolerance=1.5 * PORT_RADIUS) is not None:
            return True
        model = model_of(design)
        for i, l in enumerate(model.links):
            spec = design.type_of(l.module).links[l.index]
            box = self._mesh_box(spec.mesh) if spec.mesh else None
            if box is None:
                continue
            R, t = poses[i][:3, :3], poses[i][:3, 3]
            ol, dl = R.T @ (o - t), R.T @ d
            lo, hi = box.min(axis=0), box.max(axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                t1, t2 = (lo - ol) / dl, (hi - ol) / dl
            t1 = np.where(np.isnan(t1), -np.inf, t1)
            t2 = np.where(np.isnan(t2), np.inf, t2)
            near, far = np.minimum(t1, t2).max(), np.maximum(t1, t2).min()
            if near <= far and far > 0:
                return True
        return False

    def hull(self, mesh: str) -> tuple[np.ndarray, np.ndarray] | None:
        """A mesh's convex hull, grown 3 % about its centre (a highlight that wraps the mesh; cached)."""
        key = ("hull", mesh)
        if key not in self._boxes:
            try:
                import trimesh

                data = self.meshes.load(mesh)
                h = trimesh.Trimesh(data.vertices, data.faces, process=False).convex_hull
                v = np.asarray(h.vertices, dtype=float)
                c = 0.5 * (v.min(axis=0) + v.max(axis=0))
                self._boxes[key] = ((c + (v - c) * 1.03).astype(np.float32), np.asarray(h.faces, dtype=np.uint32))
            except CatalogError:
                self._boxes[key] = None
        return self._boxes[key]

    def show_port_fit(self, blocked) -> None:
        """Free-port markers where nothing can be attached (``blocked``: PortRefs) grey, the others green."""
        refs = {(r.module, r.port) for r in blocked}
        for l, nodes in self._links.items():
            for nm, h in nodes.extras.items():
                if nm.startswith("port"):
                    c = BLOCKED_PORT_COLOR if (l.module, int(nm[4:])) in refs else FREE_PORT_COLOR
                    if tuple(h.color) != c:
                        h.color = c

    def mesh_instances(self) -> dict[LinkRef, tuple[str, int]]:
        """Where each link's mesh is drawn: (batched mesh node, instance index)."""
        return {l: (g, k) for g, grp in self._groups.items() for k, l in enumerate(grp.links)}

    # ------------------------------------------------------------- poses
    def show_collisions(self, colliding: set) -> None:
        """Colliding links (LinkRefs) red in their batched mesh, the others in
        their own colour; a group is sent only when one of its links changed."""
        self._colliding = set(colliding)
        for grp in self._groups.values():
            colors = np.array([COLLIDING_COLOR if l in self._colliding else grp.color for l in grp.links], dtype=np.uint8)
            if grp.colors is None or not np.array_equal(grp.colors, colors):
                grp.colors = colors
                grp.handle.batched_colors = colors

    def set_poses(self, design: Design, poses: np.ndarray) -> int:
        """Move what moved: each link frame whose pose relative to its parent
        changed, and the batched meshes whose links' world poses changed.
        Returns how many frames moved."""
        model = model_of(design)
        poses = np.asarray(poses, dtype=float)
        assert poses.shape == (model.n_links, 4, 4), f"expected ({model.n_links}, 4, 4) poses, got {poses.shape}"
        parent = self._scene_parents(model)
        rel = poses.copy()
        has = parent >= 0
        if has.any():
            P = poses[parent[has]]
            R = np.transpose(P[:, :3, :3], (0, 2, 1))
            inv = np.zeros_like(P)
            inv[:, :3, :3] = R
            inv[:, :3, 3] = -np.einsum("nij,nj->ni", R, P[:, :3, 3])
            inv[:, 3, 3] = 1.0
            rel[has] = inv @ poses[has]
        nodes = [self._links.get(l) for l in model.links]
        if not nodes:
            return 0
        last = np.stack([n.rel if n is not None and n.rel is not None else np.full((4, 4), np.nan) for n in nodes])
        changed = np.flatnonzero(~np.all(np.abs(last - rel) <= 1e-9, axis=(1, 2)))
        if changed.size:
            wxyz = vtf.SO3.from_matrix(rel[changed, :3, :3]).wxyz  # one batched conversion
            for k, i in enumerate(changed):
                n = nodes[i]
                if n is None:
                    continue
                n.rel = rel[i].copy()
                n.frame.wxyz = wxyz[k]
                n.frame.position = rel[i, :3, 3]
        index = model.index
        for grp in self._groups.values():
            world = poses[[index[l] for l in grp.links]]
            if grp.poses is not None and grp.poses.shape == world.shape and np.all(np.abs(grp.poses - world) <= 1e-9):
                continue
            grp.poses = world.copy()
            grp.handle.batched_wxyzs = vtf.SO3.from_matrix(world[:, :3, :3]).wxyz
            grp.handle.batched_positions = world[:, :3, 3]
        return int(changed.size)


__all__ = ["ANCHOR_DEPTH", "COLLIDING_COLOR", "SceneView", "group_name", "link_key", "scene_parents", "shape_mesh"]
