"""Collisions between the links of a design (python-fcl).

Rules (docs/physics.md):

- Every pair of links is checked except the two links joined directly by
  an internal joint of one module (a wrist's base and end prisms touch
  through the joint by construction), and the pairs a type's
  ``collision_exclusions`` name (its own link pairs, and for types that give
  ``joints_apart``, links joined through at most that many internal joints:
  Timor's ``ignore_collisions``, docs/timor.md).
- Links docked at a port touch face to face. A contact counts as a
  collision only when its penetration is deeper than ``tol.contact``
  (0.1 mm), for every pair: docked faces at rest are within that, a joint
  that drives one link into its neighbour is not.
- A module type whose links give no collision shapes is not checked (its
  links collide with nothing); the result says which types those are.

The shapes are compiled once per structural edit into one broadphase
structure (fcl's dynamic AABB tree) with each shape's fixed pose in its
link; a query only updates the transforms of links that moved and asks fcl
for the candidate pairs, so a slider move costs a few milliseconds at 64
modules (``bench/bench_physics.py``). The narrow phase is fcl's (GJK/EPA on
primitives and convex hulls); nothing here computes a contact itself.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable

import numpy as np

from ..geometry import tol
from ..model import Design, DesignerError, LinkRef, ObstacleRef, model_of
from ..model._environment import FLOOR

if TYPE_CHECKING:
    from ..model import MeshLibrary


def _fcl():
    try:
        import fcl
    except ImportError as e:  # an optional dependency that fails only when used
        raise DesignerError("collision checks need python-fcl (pip install python-fcl)") from e
    return fcl


@dataclass(frozen=True)
class Contact:
    """A link that interpenetrates another link, the floor or an obstacle
    (``b`` is then an ObstacleRef), and how deep (metres)."""

    a: LinkRef
    b: "LinkRef | ObstacleRef"
    depth_m: float

    def describe(self, design: Design) -> str:
        """``m1.base (L1) and m2.end (L4), 3.6 mm deep``."""
        return f"{self.pair(design)}, {self.depth_m * 1000:.1f} mm deep"

    def pair(self, design: Design) -> str:
        return f"{link_name(design, self.a)} and {link_name(design, self.b)}"

    def as_dict(self, design: Design) -> dict:
        return {"a": link_dict(design, self.a), "b": link_dict(design, self.b),
                "depth_mm": round(self.depth_m * 1000.0, 3)}


def link_name(design: Design, ref: "LinkRef | ObstacleRef") -> str:
    if isinstance(ref, ObstacleRef):
        return str(ref)
    t = design.type_of(ref.module)
    return f"{ref.module}.{t.links[ref.index].name} ({design.layout.link_labels[ref]})"


def link_dict(design: Design, ref: "LinkRef | ObstacleRef") -> dict:
    if isinstance(ref, ObstacleRef):
        return {"obstacle": ref.name}
    t = design.type_of(ref.module)
    return {"module": ref.module, "link": t.links[ref.index].name, "label": design.layout.link_labels[ref]}


def _geometry(fcl, shape):
    from ..model._shapes import BoxShape, CapsuleShape, CylinderShape, SphereShape

    if isinstance(shape, BoxShape):
        return fcl.Box(*shape.size)
    if isinstance(shape, SphereShape):
        return fcl.Sphere(shape.radius)
    if isinstance(shape, CylinderShape):
        return fcl.Cylinder(shape.radius, shape.length)
    if isinstance(shape, CapsuleShape):
        return fcl.Capsule(shape.radius, shape.length)
    raise TypeError(f"unknown collision shape {shape!r}")


def _convex_hull(fcl, meshes: "MeshLibrary", name: str):
    import trimesh

    data = meshes.load(name)
    hull = trimesh.Trimesh(data.vertices, data.faces, process=False).convex_hull
    faces = np.column_stack([np.full(len(hull.faces), 3), hull.faces]).ravel()
    return fcl.Convex(np.asarray(hull.vertices, dtype=float), len(hull.faces), faces)


def _hull_lowest(vertices: np.ndarray):
    return lambda T: float((vertices @ T[2, :3] + T[2, 3]).min())


def link_shapes(design: Design, ref: LinkRef, fcl, meshes: "MeshLibrary") -> list[tuple] | None:
    """(fcl geometry, T_link_shape, lowest(T_world_shape) -> z) of one link's
    shapes, or None if its type gives none."""
    t = design.type_of(ref.module)
    spec = t.links[ref.index]
    col = getattr(spec, "collision", None)
    if col is None:
        return None
    if col == "mesh":
        if not spec.mesh:
            return None
        geom = _convex_hull(fcl, meshes, spec.mesh)
        return [(geom, np.eye(4), _hull_lowest(meshes.load(spec.mesh).vertices.astype(float)))]
    from ..model._shapes import MeshShape

    out = []
    for s in col:
        if isinstance(s, MeshShape):  # the convex hull of a mesh file, in the shape's frame
            out.append((_convex_hull(fcl, meshes, s.file), s.matrix,
                        _hull_lowest(meshes.load(s.file).vertices.astype(float))))
        else:
            out.append((_geometry(fcl, s), s.matrix, lambda T, s=s: _lowest_z(s, T)))
    return out


def _joints_apart_pairs(design: Design, model) -> set[tuple[int, int]]:
    """Link pairs skipped by the types' ``collision_exclusions.joints_apart``
    rule: links joined through at most that many internal joints (the smaller
    number of the two types; connectors and rigid links count none)."""
    n = model.n_links
    rule = np.full(n, -1)
    for i, ref in enumerate(model.links):
        ex = design.type_of(ref.module).collision_exclusions
        if ex is not None and ex.joints_apart is not None:
            rule[i] = ex.joints_apart
    if not (rule >= 0).any():
        return set()
    index = model.index
    group = list(range(n))  # rigid groups: links joined by connectors only

    def find(x: int) -> int:
        while group[x] != x:
            group[x] = group[group[x]]
            x = group[x]
        return x

    def port_link(ref) -> int:
        t = design.type_of(ref.module)
        return index[LinkRef(ref.module, t.link_index(t.port(ref.port).link))]

    for c in design.connections:
        a, b = find(port_link(c.a)), find(port_link(c.b))
        if a != b:
            group[a] = b
    members: dict[int, list[int]] = {}
    for i in range(n):
        if rule[i] >= 0:
            members.setdefault(find(i), []).append(i)
    out: set[tuple[int, int]] = set()
    for links in members.values():  # joined rigidly: 0 joints apart
        out.update((a, b) for k, a in enumerate(links) for b in links[k + 1:])
    across: set[tuple[int, int]] = set()  # rigid groups one internal joint apart
    for m in design.modules:
        t = design.catalog[m.type]
        for j in t.joints:
            ga = find(index[LinkRef(m.id, t.link_index(j.parent))])
            gb = find(index[LinkRef(m.id, t.link_index(j.child))])
            if ga != gb:
                across.add((min(ga, gb), max(ga, gb)))
    for ga, gb in across:
        for a in members.get(ga, ()):
            for b in members.get(gb, ()):
                if min(rule[a], rule[b]) >= 1:
                    out.add((min(a, b), max(a, b)))
    return out


class CollisionModel:
    """A design's collision shapes in one broadphase structure (structure only;
    poses are given per query). Safe to share between threads."""

    def __init__(self, design: Design, meshes: "MeshLibrary | None" = None):
        from ..model import default_mesh_library

        fcl = _fcl()
        self._fcl = fcl
        meshes = meshes or default_mesh_library()
        model = model_of(design)
        self.n_links = model.n_links
        self.links = model.links
        objects, owner_link, local = [], [], []
        self._lowest: list = []  # per link object: T_world_shape -> its lowest world z
        self._owner: dict[int, int] = {}  # id(geometry) -> object index
        unchecked: set[str] = set()
        self.checked = np.zeros(model.n_links, dtype=bool)
        for i, ref in enumerate(model.links):
            shapes = link_shapes(design, ref, fcl, meshes)
            if shapes is None:
                unchecked.add(design.module(ref.module).type)
                continue
            self.checked[i] = True
            for geom, T, lowest in shapes:
                obj = fcl.CollisionObject(geom, fcl.Transform())
                self._owner[id(geom)] = len(objects)
                objects.append(obj)
                owner_link.append(i)
                local.append(T)
                self._lowest.append(lowest)
        self.unchecked_types = tuple(sorted(unchecked))
        self._n_link_objects = len(objects)
        self._obj_link = np.asarray(owner_link, dtype=int)
        self._local = np.asarray(local, dtype=float).reshape(-1, 4, 4)
        # The environment: static bodies after the links (body index n_links + k).
        self.bodies: list = list(model.links)
        env = design.env
        self.floor_z: float | None = None
        if env.floor is not None:
            z = env.floor.z if env.floor.z != "auto" else floor_height(design, meshes)
            if z is not None:
                # A half space (solid below z). Its AABB is infinite, which fcl's
                # broadphase tree cannot hold: it is checked against each link object.
                self.floor_z = float(z)
                geom = fcl.Halfspace(np.array([0.0, 0.0, 1.0]), self.floor_z)
                self._owner[id(geom)] = -1
                self._floor = fcl.CollisionObject(geom, fcl.Transform())
                self._floor_body = len(self.bodies)
                self.bodies.append(ObstacleRef(FLOOR))
        for ob in env.obstacles:
            geom = _convex_hull(fcl, meshes, ob.shape.file) if ob.shape.type == "mesh" else _geometry(fcl, ob.shape)
            T = ob.matrix
            self._owner[id(geom)] = len(objects)
            objects.append(fcl.CollisionObject(geom, fcl.Transform(T[:3, :3], T[:3, 3])))
            owner_link.append(len(self.bodies))
            self.bodies.append(ObstacleRef(ob.name))
        self._objects = objects
        self._obj_body = np.asarray(owner_link, dtype=int)
        if self.floor_z is None:
            self._floor, self._floor_body = None, -1
        self._root_links = frozenset(i for i, ref in enumerate(model.links) if ref.module in design.root_poses)
        # Pairs never checked: the two links of each internal joint.
        index = model.index
        excluded: set[tuple[int, int]] = set()
        for m in design.modules:
            t = design.catalog[m.type]
            for j in t.joints:
                a, b = index[LinkRef(m.id, t.link_index(j.parent))], index[LinkRef(m.id, t.link_index(j.child))]
                excluded.add((min(a, b), max(a, b)))
            ex = t.collision_exclusions
            if ex is not None:  # a module set's own pairs (e.g. Timor's ignore_collisions)
                for pa, pb in ex.pairs:
                    a, b = index[LinkRef(m.id, t.link_index(pa))], index[LinkRef(m.id, t.link_index(pb))]
                    excluded.add((min(a, b), max(a, b)))
        excluded |= _joints_apart_pairs(design, model)
        docked: set[tuple[int, int]] = set()
        for c in design.connections:
            la = index[LinkRef(c.a.module, design.type_of(c.a.module).link_index(design.type_of(c.a.module).port(c.a.port).link))]
            lb = index[LinkRef(c.b.module, design.type_of(c.b.module).link_index(design.type_of(c.b.module).port(c.b.port).link))]
            docked.add((min(la, lb), max(la, lb)))
        self.excluded = frozenset(excluded)
        self.docked = frozenset(docked)
        self._lock = threading.Lock()
        self._last = np.full((model.n_links, 4, 4), np.nan)
        self._cache: dict[tuple[int, int], float] | None = None  # pair -> deepest contact at self._last
        self._manager = fcl.DynamicAABBTreeCollisionManager()
        if objects:
            self._manager.registerObjects(objects)
            self._manager.setup()

    # ------------------------------------------------------------ poses
    def _set_poses(self, poses: np.ndarray) -> None:
        poses = np.asarray(poses, dtype=float)
        assert poses.shape == (self.n_links, 4, 4), f"expected ({self.n_links}, 4, 4) link poses, got {poses.shape}"
        if not self._objects:
            return
        moved = ~np.all(np.abs(poses - self._last) <= 1e-12, axis=(1, 2))
        if not moved.any():
            return
        which = np.flatnonzero(moved[self._obj_link])  # link objects only (the environment stays)
        world = poses[self._obj_link[which]] @ self._local[which]
        fcl = self._fcl
        for k, T in zip(which, world):
            self._objects[k].setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
        self._manager.update()
        self._last = poses.copy()
        self._cache = None  # it described the old poses (contacts() rebuilds it)

    def _pair(self, c) -> tuple[int, int] | None:
        """The (body, body) pair of a contact, None for pairs not checked
        (one body, an internal joint, or two pieces of the environment)."""
        i, j = self._body_of(c.o1), self._body_of(c.o2)
        p = (min(i, j), max(i, j))
        if i == j or p[0] >= self.n_links or p in self.excluded:
            return None
        return p

    def _body_ref(self, geom):
        """The LinkRef or ObstacleRef a geometry of this model belongs to (None if not ours)."""
        k = self._owner.get(id(geom))
        if k is None:
            return None
        return self.bodies[self._floor_body if k < 0 else int(self._obj_body[k])]

    def _body_of(self, geom) -> int:
        k = self._owner[id(geom)]
        return self._floor_body if k < 0 else int(self._obj_body[k])

    def _floor_checks(self, visit) -> None:
        """``visit(link object, floor object)`` for every link object (the floor
        is not in the broadphase); stops when visit returns True."""
        if self._floor is None:
            return
        for k in range(self._n_link_objects):
            if visit(self._objects[k], self._floor):
                return

    # ---------------------------------------------------------- queries
    def contacts(self, poses: np.ndarray) -> list[Contact]:
        """Link pairs that interpenetrate deeper than ``tol.contact`` at
        ``poses`` (T_world_link per model link), deepest first.

        Consecutive queries are incremental: when the links that moved since
        the last query all moved by one rigid motion (a slider: the subtree
        past one joint), only the pairs across the moved and unmoved sets can
        have changed. Those are found by colliding the smaller set (in a small
        broadphase tree of its own) against the design's tree, and the other
        pairs keep their last result. Anything else is a full query."""
        if not self._objects and self._floor is None:
            return []
        poses = np.asarray(poses, dtype=float)
        assert poses.shape == (self.n_links, 4, 4), f"expected ({self.n_links}, 4, 4) link poses, got {poses.shape}"
        with self._lock:
            moved = self._rigidly_moved(poses)
            if moved is None:
                self._cache = self._full_query(poses)
            elif moved.any():
                self._incremental_query(poses, moved)
            found = [Contact(self.bodies[i], self.bodies[j], d) for (i, j), d in self._cache.items()
                     if d > tol.contact]
        return sorted(found, key=lambda c: (-c.depth_m, str(c.a), str(c.b)))

    def _rigidly_moved(self, poses: np.ndarray) -> np.ndarray | None:
        """(n_links,) bool of the links that moved, if they all moved by the
        same rigid motion and the cache holds the last query; else None."""
        if self._cache is None:
            return None
        moved = ~np.all(np.abs(poses - self._last) <= 1e-12, axis=(1, 2))
        if not moved.any():
            return moved
        idx = np.flatnonzero(moved)
        last = self._last[idx]
        inv = np.zeros_like(last)
        inv[:, :3, :3] = np.transpose(last[:, :3, :3], (0, 2, 1))
        inv[:, :3, 3] = -np.einsum("nij,nj->ni", inv[:, :3, :3], last[:, :3, 3])
        inv[:, 3, 3] = 1.0
        delta = poses[idx] @ inv  # the motion of each moved link, in the world
        return moved if np.all(np.abs(delta - delta[0]) <= 1e-9) else None

    def _collect(self, deepest: dict, request, keep=None):
        fcl = self._fcl

        def callback(o1, o2, _data):
            result = fcl.CollisionResult()
            if fcl.collide(o1, o2, request, result):
                for c in result.contacts:
                    p = self._pair(c)
                    if p is not None and (keep is None or keep(p)) and c.penetration_depth > deepest.get(p, -1.0):
                        deepest[p] = float(c.penetration_depth)
            return False

        return callback

    def _full_query(self, poses: np.ndarray) -> dict[tuple[int, int], float]:
        deepest: dict[tuple[int, int], float] = {}
        request = self._fcl.CollisionRequest(num_max_contacts=4, enable_contact=True)
        callback = self._collect(deepest, request)
        self._set_poses(poses)
        if self._objects:
            self._manager.collide(None, callback)
        self._floor_checks(lambda o, f: callback(o, f, None))
        return deepest

    def _incremental_query(self, poses: np.ndarray, moved_links: np.ndarray) -> None:
        fcl = self._fcl
        cache = self._cache
        self._set_poses(poses)
        n_link_obj = self._n_link_objects
        moved_obj = np.zeros(len(self._objects), dtype=bool)
        moved_obj[:n_link_obj] = moved_links[self._obj_link]
        moved_body = np.zeros(len(self.bodies), dtype=bool)
        moved_body[: self.n_links] = moved_links

        def across(p) -> bool:
            return bool(moved_body[p[0]] != moved_body[p[1]])

        # Forget the pairs across the cut; the others have not changed.
        self._cache = {p: d for p, d in cache.items() if not across(p)}
        request = fcl.CollisionRequest(num_max_contacts=4, enable_contact=True)
        callback = self._collect(self._cache, request, keep=across)
        side = np.flatnonzero(moved_obj) if moved_obj.sum() <= (~moved_obj).sum() else np.flatnonzero(~moved_obj)
        if side.size:
            small = fcl.DynamicAABBTreeCollisionManager()
            small.registerObjects([self._objects[k] for k in side])
            small.setup()
            self._manager.collide(small, None, callback)
        if self._floor is not None:  # the floor does not move: only the moved links' shapes can meet it anew
            for k in np.flatnonzero(moved_obj[:n_link_obj]):
                callback(self._objects[k], self._floor, None)

    def any_contact(self, poses: np.ndarray) -> bool:
        """Whether any pair interpenetrates deeper than ``tol.contact`` (stops
        at the first; for sampling)."""
        if not self._objects:
            return False
        fcl = self._fcl
        hit = [False]
        request = fcl.CollisionRequest(num_max_contacts=4, enable_contact=True)

        def callback(o1, o2, _data):
            result = fcl.CollisionResult()
            if fcl.collide(o1, o2, request, result):
                for c in result.contacts:
                    if c.penetration_depth > tol.contact and self._pair(c) is not None:
                        hit[0] = True
                        return True  # done
            return False

        with self._lock:
            self._set_poses(poses)
            self._manager.collide(None, callback)
            if not hit[0]:
                self._floor_checks(lambda o, f: callback(o, f, None))
        return hit[0]

    def min_clearance(self, poses: np.ndarray) -> tuple[float | None, tuple[LinkRef, LinkRef] | None]:
        """The smallest distance (m) between checked links that are neither
        excluded nor docked to each other (0 if some interpenetrate), and
        which pair; (None, None) when there is no such pair."""
        if not self._objects:
            return None, None
        fcl = self._fcl
        best = [np.inf, None]
        request = fcl.DistanceRequest()

        floor = self._floor_body

        def callback(o1, o2, _data):
            result = fcl.DistanceResult()
            d = fcl.distance(o1, o2, request, result)
            i, j = self._body_of(result.o1), self._body_of(result.o2)
            p = (min(i, j), max(i, j))
            resting = p[1] == floor and p[0] in self._root_links  # the root module stands on the floor
            if i != j and p[0] < self.n_links and p not in self.excluded and p not in self.docked and not resting:
                d = max(float(d), 0.0)
                if d < best[0]:
                    best[0], best[1] = d, p
            return False, best[0]

        with self._lock:
            self._set_poses(poses)
            self._manager.distance(None, callback)
        if self._floor is not None:  # fcl cannot measure to a half space: each shape's lowest point
            world = np.asarray(poses, dtype=float)[self._obj_link] @ self._local
            for k in range(self._n_link_objects):
                i = int(self._obj_link[k])
                if i in self._root_links:
                    continue  # the root module stands on the floor
                d = max(self._lowest[k](world[k]) - self.floor_z, 0.0)
                if d < best[0]:
                    best[0], best[1] = d, (i, self._floor_body)
        if best[1] is None:
            return None, None
        i, j = best[1]
        return best[0], (self.bodies[i], self.bodies[j])

    def colliding_links(self, poses: np.ndarray) -> set[LinkRef]:
        return {r for c in self.contacts(poses) for r in (c.a, c.b) if isinstance(r, LinkRef)}


def _lowest_z(shape, T: np.ndarray) -> float:
    """The lowest world z of a primitive shape whose own frame (its
    T_link_shape applied) is at ``T`` in the world."""
    from ..model._shapes import BoxShape, CapsuleShape, CylinderShape, SphereShape

    c, R = T[:3, 3], T[:3, :3]
    if isinstance(shape, SphereShape):
        return float(c[2] - shape.radius)
    if isinstance(shape, BoxShape):
        h = np.asarray(shape.size) / 2
        return float(c[2] - np.abs(R[2]) @ h)
    if isinstance(shape, (CylinderShape, CapsuleShape)):
        nz = R[2, 2]
        ends = c[2] - abs(nz) * shape.length / 2
        if isinstance(shape, CapsuleShape):
            return float(ends - shape.radius)
        return float(ends - shape.radius * np.sqrt(max(0.0, 1.0 - nz * nz)))
    raise TypeError(f"no lowest point for {shape!r}")


def floor_height(design: Design, meshes=None) -> float | None:
    """The 'auto' floor: the lowest point of the first root module's root link
    (its collision shapes, else its mesh) at the root's base pose; None
    without modules."""
    if not design.roots:
        return None
    root, T = design.roots[0]
    T = np.asarray(T, dtype=float)
    spec = design.type_of(root).links[0]
    col = spec.collision
    if isinstance(col, tuple) and col:
        try:
            return min(_lowest_z(s, T @ s.matrix) for s in col)
        except TypeError:
            pass
    if spec.mesh:
        from ..model import default_mesh_library

        try:
            v = (meshes or default_mesh_library()).load(spec.mesh).vertices.astype(float)
            return float((v @ T[:3, :3].T + T[:3, 3])[:, 2].min())
        except DesignerError:
            return float(T[2, 3])
    return float(T[2, 3])


def collision_model_of(design: Design, meshes: "MeshLibrary | None" = None) -> CollisionModel:
    """The compiled collision model of a design, cached on the design (its
    structure only: a joint move keeps it)."""
    key = "_collision_model"
    m = design.__dict__.get(key)
    if m is None or (meshes is not None and m[1] is not meshes):
        m = (CollisionModel(design, meshes), meshes)
        design.__dict__[key] = m
    return m[0]


def collisions(design: Design, q: np.ndarray | None = None, meshes: "MeshLibrary | None" = None) -> list[Contact]:
    """Interpenetrating link pairs of ``design`` at ``q`` (default: its own values)."""
    model = model_of(design)
    q = design.q_vector() if q is None else np.asarray(q, dtype=float)
    return collision_model_of(design, meshes).contacts(model.fk(q))


def new_module_contacts(before: Design, after: Design, module_id: str, meshes: "MeshLibrary | None" = None) -> list[Contact]:
    """The contacts of ``after`` that involve module ``module_id``, when
    ``after`` is ``before`` with that module attached and nothing else moved
    (an attach): the new module's shapes in a small tree of their own,
    against ``before``'s collision model at ``before``'s pose, plus the new
    module's own link pairs. Nothing of ``after`` is compiled for it."""
    fcl = _fcl()
    meshes = meshes or _default_meshes()
    cm = collision_model_of(before, meshes)
    m_after = model_of(after)
    P_after = m_after.fk(after.q_vector())
    new_refs = [LinkRef(module_id, k) for k in range(len(after.type_of(module_id).links))]
    objs, owner, lowest = [], {}, []
    for ref in new_refs:
        shapes = link_shapes(after, ref, fcl, meshes)
        if shapes is None:
            continue
        T_link = P_after[m_after.index[ref]]
        for geom, T, low in shapes:
            W = T_link @ T
            owner[id(geom)] = ref
            objs.append(fcl.CollisionObject(geom, fcl.Transform(W[:3, :3], W[:3, 3])))
            lowest.append((ref, low, W))
    if not objs:
        return []
    t = after.type_of(module_id)
    excluded = {frozenset((LinkRef(module_id, t.link_index(j.parent)), LinkRef(module_id, t.link_index(j.child))))
                for j in t.joints}
    excluded |= {frozenset(p) for p in _type_exclusions(after, module_id)}
    links_after = m_after.links
    excluded |= {frozenset((links_after[i], links_after[j])) for i, j in _joints_apart_pairs(after, m_after)
                 if links_after[i].module == module_id or links_after[j].module == module_id}
    deepest: dict[frozenset, float] = {}
    request = fcl.CollisionRequest(num_max_contacts=4, enable_contact=True)

    def side(geom):
        if id(geom) in owner:
            return owner[id(geom)]
        return cm._body_ref(geom)

    def callback(o1, o2, _data):
        result = fcl.CollisionResult()
        if fcl.collide(o1, o2, request, result):
            for c in result.contacts:
                a, b = side(c.o1), side(c.o2)
                if a is None or b is None or a == b:
                    continue
                if not (a in new_refs or b in new_refs):
                    continue
                key = frozenset((a, b))
                if key in excluded:
                    continue
                if c.penetration_depth > deepest.get(key, -1.0):
                    deepest[key] = float(c.penetration_depth)
        return False

    small = fcl.DynamicAABBTreeCollisionManager()
    small.registerObjects(objs)
    small.setup()
    with cm._lock:
        cm._set_poses(model_of(before).fk(before.q_vector()))
        if cm._objects:
            cm._manager.collide(small, None, callback)
        small.collide(None, callback)
        if cm._floor is not None:
            for o in objs:
                callback(o, cm._floor, None)
    out = []
    for key, d in deepest.items():
        if d <= tol.contact:
            continue
        a, b = sorted(key, key=lambda r: (isinstance(r, ObstacleRef), m_after.index.get(r, 0), str(r)))  # as full queries
        out.append(Contact(a, b, d))
    return sorted(out, key=lambda c: (-c.depth_m, str(c.a), str(c.b)))


def _default_meshes():
    from ..model import default_mesh_library

    return default_mesh_library()


def _type_exclusions(design: Design, module_id: str) -> list[tuple[LinkRef, LinkRef]]:
    """A type's own excluded link pairs (collision_exclusions.pairs), as LinkRefs."""
    t = design.type_of(module_id)
    ex = getattr(t, "collision_exclusions", None)
    pairs = getattr(ex, "pairs", None) or ()
    return [(LinkRef(module_id, t.link_index(a)), LinkRef(module_id, t.link_index(b))) for a, b in pairs]


def new_contacts(before: Iterable[Contact], after: Iterable[Contact]) -> list[Contact]:
    """Contacts in ``after`` between links that did not collide in ``before``."""
    old = {frozenset((c.a, c.b)) for c in before}
    return [c for c in after if frozenset((c.a, c.b)) not in old]


__all__ = ["CollisionModel", "Contact", "collision_model_of", "collisions", "link_dict", "link_name", "new_contacts"]
