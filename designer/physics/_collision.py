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
modules (``bench/bench_physics.py``).

Depths: fcl's broadphase finds the candidate pairs and its boolean GJK test
says whether they touch; the depth of a pair that does is coal's GJK/EPA
(coal, the maintained fork of fcl: within a micrometre of MuJoCo's on every
pair of primitives and hulls at random poses, 0.2 mm at worst for two round
shapes sharing a centre and axis, where python-fcl's default libccd EPA was
off by up to 72 mm). A link below the floor is as deep as its
lowest point (box corners, sphere and capsule ends, cylinder rims, hull
vertices), which is the exact depth into a half space. Nothing here computes
a contact between two shapes itself.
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


def _coal():
    try:
        import coal
    except ImportError as e:
        raise DesignerError("collision depths need coal (pip install coal)") from e
    return coal


class _Depth:
    """coal's GJK/EPA: the penetration depth of two convex shapes at their
    world poses (metres, > 0), or None when they do not interpenetrate.

    coal 3.0's own sphere-cylinder solver measures only along the radius
    (a sphere whose centre is inside a cylinder near an end cap is given
    up to 11 mm too much on the built-in sizes), so that pair goes through
    GJK/EPA with the sphere as a capsule of length 0, the same solid."""

    def __init__(self):
        coal = self._coal = _coal()
        req = coal.CollisionRequest()
        req.enable_contact = True
        req.num_max_contacts = 1
        req.security_margin = 0.0
        self._request = req
        self._capsules: dict[int, tuple] = {}  # id(sphere) -> (sphere, the same as a capsule)

    def _as_capsule(self, sphere):
        got = self._capsules.get(id(sphere))
        if got is None:
            got = self._capsules[id(sphere)] = (sphere, self._coal.Capsule(sphere.radius, 0.0))
        return got[1]

    def transform(self, T: np.ndarray):
        return self._coal.Transform3s(T[:3, :3], T[:3, 3])

    def __call__(self, g1, T1, g2, T2) -> float | None:
        """T1, T2: 4x4 poses or coal transforms (``transform(T)``)."""
        coal = self._coal
        if isinstance(T1, np.ndarray):
            T1 = self.transform(T1)
        if isinstance(T2, np.ndarray):
            T2 = self.transform(T2)
        t1, t2 = type(g1), type(g2)
        if t1 is coal.Sphere and t2 is coal.Cylinder:
            g1 = self._as_capsule(g1)
        elif t2 is coal.Sphere and t1 is coal.Cylinder:
            g2 = self._as_capsule(g2)
        result = coal.CollisionResult()
        if not coal.collide(g1, T1, g2, T2, self._request, result):
            return None
        return max(0.0, -float(result.getContact(0).penetration_depth))


# fcl's boolean test (GJK without EPA): which candidate pairs touch. Its
# contacts name the two geometries; the depth is then coal's.
def _touch_request(fcl):
    return fcl.CollisionRequest(num_max_contacts=1, enable_contact=False)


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
    """(fcl geometry, coal geometry) of a primitive shape."""
    return _fcl_geometry(fcl, shape), _coal_geometry(shape)


def _fcl_geometry(fcl, shape):
    kind = shape.type
    if kind == "box":
        return fcl.Box(*shape.size)
    if kind == "sphere":
        return fcl.Sphere(shape.radius)
    if kind == "cylinder":
        return fcl.Cylinder(shape.radius, shape.length)
    if kind == "capsule":
        return fcl.Capsule(shape.radius, shape.length)
    raise TypeError(f"unknown collision shape {shape!r}")


def _coal_geometry(shape):
    coal = _coal()
    kind = shape.type
    if kind == "box":
        return coal.Box(*shape.size)
    if kind == "sphere":
        return coal.Sphere(shape.radius)
    if kind == "cylinder":
        return coal.Cylinder(shape.radius, shape.length)
    if kind == "capsule":
        return coal.Capsule(shape.radius, shape.length)
    raise TypeError(f"unknown collision shape {shape!r}")


# A type's primitive shapes are shared by every link of that type: what does not
# depend on the link (its pose in the link, its lowest point, its coal geometry,
# which coal only reads) is made once per shape. (fcl's geometries stay one per
# object: its contacts name the geometry, which must say whose it is.)
_PRIMITIVES: dict[int, tuple] = {}  # id(shape) -> (shape, T_link_shape, _Lowest, coal geometry)


def _primitive(shape) -> tuple:
    got = _PRIMITIVES.get(id(shape))
    if got is None or got[0] is not shape:
        got = _PRIMITIVES[id(shape)] = (shape, shape.matrix, _Lowest(shape), _coal_geometry(shape))
    return got


def _convex_hull(fcl, meshes: "MeshLibrary", name: str):
    """(fcl geometry, coal geometry) of the convex hull of a mesh file."""
    import trimesh

    coal = _coal()
    data = meshes.load(name)
    hull = trimesh.Trimesh(data.vertices, data.faces, process=False).convex_hull
    vertices = np.asarray(hull.vertices, dtype=float)
    faces = np.column_stack([np.full(len(hull.faces), 3), hull.faces]).ravel()
    points, triangles = coal.StdVec_Vec3s(), coal.StdVec_Triangle()
    points.extend(list(vertices))
    triangles.extend([coal.Triangle(int(a), int(b), int(c)) for a, b, c in hull.faces])
    return fcl.Convex(vertices, len(hull.faces), faces), coal.Convex(points, triangles)


class _Lowest:
    """The lowest world z of one shape at its world pose T (callable), and
    what ``_lowest_points`` needs to compute it for many shapes at once: a
    hull's vertices, or a primitive's support below its centre,
    ``|R[2]| . half + round + disc * sqrt(1 - R[2, 2]^2)`` (a box's half
    sizes; a sphere's radius as ``round``; a cylinder's half length along z
    and its radius as ``disc``, the rim; a capsule's half length and radius)."""

    __slots__ = ("vertices", "half", "round", "disc")

    def __init__(self, shape=None, vertices: np.ndarray | None = None):
        self.vertices = vertices
        self.half, self.round, self.disc = np.zeros(3), 0.0, 0.0
        kind = getattr(shape, "type", None)
        if kind == "box":
            self.half = np.asarray(shape.size, dtype=float) / 2
        elif kind == "sphere":
            self.round = float(shape.radius)
        elif kind == "cylinder":
            self.half, self.disc = np.array([0.0, 0.0, shape.length / 2]), float(shape.radius)
        elif kind == "capsule":
            self.half, self.round = np.array([0.0, 0.0, shape.length / 2]), float(shape.radius)
        elif vertices is None:
            raise TypeError(f"no lowest point for {shape!r}")

    def __call__(self, T: np.ndarray) -> float:
        if self.vertices is not None:
            return float((self.vertices @ T[2, :3] + T[2, 3]).min())
        r2 = T[2, :3]
        return float(T[2, 3] - np.abs(r2) @ self.half - self.round
                     - self.disc * np.sqrt(max(0.0, 1.0 - r2[2] * r2[2])))


def _hull_lowest(vertices: np.ndarray) -> _Lowest:
    return _Lowest(vertices=vertices)


class _LowestPoints:
    """The lowest world z of many shapes at once (``_Lowest`` each): numpy
    over the primitives, one reduction over all hull vertices."""

    def __init__(self, lowest: list[_Lowest]):
        n = len(lowest)
        self.half = np.array([l.half for l in lowest], dtype=float).reshape(n, 3)
        self.round = np.array([l.round for l in lowest], dtype=float)
        self.disc = np.array([l.disc for l in lowest], dtype=float)
        self.hulls = np.array([k for k, l in enumerate(lowest) if l.vertices is not None], dtype=int)
        verts = [lowest[k].vertices for k in self.hulls]
        self.hull_vertices = np.concatenate(verts) if verts else np.zeros((0, 3))
        self.hull_start = np.cumsum([0] + [len(v) for v in verts[:-1]]).astype(int)
        self.hull_owner = np.repeat(np.arange(len(verts)), [len(v) for v in verts]).astype(int)

    def __call__(self, world: np.ndarray, objects: np.ndarray) -> np.ndarray:
        """(len(objects),) lowest z of the given shapes, ``world`` holding every shape's pose."""
        r2 = world[objects, 2, :3]
        z = (world[objects, 2, 3] - np.einsum("ij,ij->i", np.abs(r2), self.half[objects]) - self.round[objects]
             - self.disc[objects] * np.sqrt(np.clip(1.0 - r2[:, 2] ** 2, 0.0, None)))
        if self.hulls.size:
            where = np.flatnonzero(np.isin(objects, self.hulls))
            if where.size:
                T = world[self.hulls][self.hull_owner]
                vz = np.einsum("ij,ij->i", self.hull_vertices, T[:, 2, :3]) + T[:, 2, 3]
                low = np.minimum.reduceat(vz, self.hull_start)
                pos = np.searchsorted(self.hulls, objects[where])
                z[where] = low[pos]
        return z


def link_shapes(design: Design, ref: LinkRef, fcl, meshes: "MeshLibrary") -> list[tuple] | None:
    """((fcl geometry, coal geometry), T_link_shape, lowest(T_world_shape) -> z)
    of one link's shapes, or None if its type gives none."""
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
            _, T, lowest, cgeom = _primitive(s)
            out.append(((_fcl_geometry(fcl, s), cgeom), T, lowest))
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


def weld_groups(model) -> np.ndarray:
    """Per link of the model: which of its rigid groups it is in, as MuJoCo
    welds the exported bodies (``body_weldid``): a link with no joint axis
    to its parent in the spanning tree is in its parent's group, and the
    links fixed to the world are in group -1, with the floor and the
    obstacles. Two links of one group never move against each other (a
    chord's two links may: the loop opens when q does not close it)."""
    n = model.n_links
    group = np.empty(n, dtype=int)
    moves = (model.qidx >= 0).any(axis=1)
    for i in range(n):  # topological order: a parent before its children
        p = int(model.parent[i])
        group[i] = i if moves[i] else (-1 if p < 0 else group[p])
    return group


def excluded_pairs(design: Design, model=None) -> set[tuple[int, int]]:
    """The link pairs never checked (indices into ``model.links``, smaller
    first): the two links of each internal joint, a type's own
    ``collision_exclusions`` pairs, and its ``joints_apart`` rule. The MJCF
    export excludes exactly these (and the faces its welds hold together)."""
    model = model or model_of(design)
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
    return excluded | _joints_apart_pairs(design, model)


MAX_CONTACTS = 1000
"""Interpenetrating pairs a full collision query looks for at most
(``CollisionModel.truncated`` says it stopped there): a design is infeasible
with the first, and a pile of N modules at one spot has about N^2 / 2."""


class CollisionModel:
    """A design's collision shapes in one broadphase structure (structure only;
    poses are given per query). Safe to share between threads."""

    def __init__(self, design: Design, meshes: "MeshLibrary | None" = None):
        from ..model import default_mesh_library

        fcl = _fcl()
        self._fcl = fcl
        self._depth = _Depth()
        self._touch = _touch_request(fcl)
        meshes = meshes or default_mesh_library()
        model = model_of(design)
        self.n_links = model.n_links
        self.links = model.links
        objects, owner_link, local, shapes_coal = [], [], [], []
        self._lowest: list = []  # per link object: T_world_shape -> its lowest world z
        self._owner: dict[int, int] = {}  # id(fcl geometry) -> object index
        unchecked: set[str] = set()
        self.checked = np.zeros(model.n_links, dtype=bool)
        for i, ref in enumerate(model.links):
            shapes = link_shapes(design, ref, fcl, meshes)
            if shapes is None:
                unchecked.add(design.module(ref.module).type)
                continue
            self.checked[i] = True
            for (geom, cgeom), T, lowest in shapes:
                obj = fcl.CollisionObject(geom, fcl.Transform())
                self._owner[id(geom)] = len(objects)
                objects.append(obj)
                shapes_coal.append(cgeom)
                owner_link.append(i)
                local.append(T)
                self._lowest.append(lowest)
        self.unchecked_types = tuple(sorted(unchecked))
        self._n_link_objects = len(objects)
        self._lowest_points = _LowestPoints(self._lowest)  # the same, for many link objects at once
        self._obj_link = np.asarray(owner_link, dtype=int)
        self._local = np.asarray(local, dtype=float).reshape(-1, 4, 4)
        # The environment: static bodies after the links (body index n_links + k).
        self.bodies: list = list(model.links)
        env = design.env
        self.floor_z: float | None = None
        self._floor_body = -1
        if env.floor is not None:
            z = env.floor.z if env.floor.z != "auto" else floor_height(design, meshes)
            if z is not None:
                # A half space (solid below z): a shape is as deep in it as its lowest
                # point is below z, computed exactly per shape (not in the broadphase,
                # whose tree cannot hold an infinite box).
                self.floor_z = float(z)
                self._floor_body = len(self.bodies)
                self.bodies.append(ObstacleRef(FLOOR))
        world = [np.full((4, 4), np.nan)] * len(objects)
        for ob in env.obstacles:
            geom, cgeom = (_convex_hull(fcl, meshes, ob.shape.file) if ob.shape.type == "mesh"
                           else _geometry(fcl, ob.shape))
            T = ob.matrix
            self._owner[id(geom)] = len(objects)
            objects.append(fcl.CollisionObject(geom, fcl.Transform(T[:3, :3], T[:3, 3])))
            shapes_coal.append(cgeom)
            world.append(T)
            owner_link.append(len(self.bodies))
            self.bodies.append(ObstacleRef(ob.name))
        self._objects = objects
        self._coal = shapes_coal  # per object: its coal geometry (the exact depths)
        self._world = np.asarray(world, dtype=float).reshape(-1, 4, 4)  # per object: its pose at self._last
        self._obj_body = np.asarray(owner_link, dtype=int)
        self._tf: dict = {}
        # Per object: its rigid group (the environment is the world's, -1).
        self._group = np.concatenate([weld_groups(model), np.full(len(self.bodies) - self.n_links, -1)])[self._obj_body]
        self._rigid_depth: dict[tuple[int, int], float | None] = {}
        self.resting = self._resting_links(model, design)
        # The link objects whose clearance to the floor counts.
        self._not_resting = np.flatnonzero(~np.isin(self._obj_link, sorted(self.resting))).astype(int)
        index = model.index
        docked: set[tuple[int, int]] = set()
        for c in design.connections:
            la = index[LinkRef(c.a.module, design.type_of(c.a.module).link_index(design.type_of(c.a.module).port(c.a.port).link))]
            lb = index[LinkRef(c.b.module, design.type_of(c.b.module).link_index(design.type_of(c.b.module).port(c.b.port).link))]
            docked.add((min(la, lb), max(la, lb)))
        self.excluded = frozenset(excluded_pairs(design, model))  # never checked
        self.docked = frozenset(docked)
        self._lock = threading.Lock()
        self._last = np.full((model.n_links, 4, 4), np.nan)
        self._cache: dict[tuple[int, int], float] | None = None  # pair -> deepest contact at self._last
        self.truncated = False  # the last contacts() stopped at MAX_CONTACTS pairs
        self._manager = fcl.DynamicAABBTreeCollisionManager()
        if objects:
            self._manager.registerObjects(objects)
            self._manager.setup()

    def _resting_links(self, model, design: Design) -> frozenset[int]:
        """The links that rest on the floor by construction: fixed to the
        world (no joint moves them) with their lowest point within
        ``tol.contact`` of the floor plane (a root module's base prism, a
        platform's plate, a module docked to its side). A root module's
        links that a joint moves are not among them."""
        if self.floor_z is None:
            return frozenset()
        fixed = weld_groups(model) < 0
        P = model.fk(design.q_vector())  # the fixed links sit where every pose puts them
        lowest: dict[int, float] = {}
        for k in range(self._n_link_objects):
            i = int(self._obj_link[k])
            if fixed[i]:
                lowest[i] = min(lowest.get(i, np.inf), self._lowest[k](P[i] @ self._local[k]))
        return frozenset(i for i, z in lowest.items() if abs(z - self.floor_z) <= tol.contact)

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
        self._world[which] = world
        self._tf = {}  # coal transforms of self._world, made when a depth needs them
        objects = self._objects
        for k, T in zip(which, world):  # (a quarter cheaper than setTransform(fcl.Transform(R, t)))
            o = objects[k]
            o.setRotation(T[:3, :3])
            o.setTranslation(T[:3, 3])
        self._manager.update()
        self._last = poses.copy()
        self._cache = None  # it described the old poses (contacts() rebuilds it)

    def _pair_of(self, k1: int, k2: int) -> tuple[int, int] | None:
        """The (body, body) pair of two objects, None for pairs not checked
        (one body, an internal joint, or two pieces of the environment)."""
        i, j = int(self._obj_body[k1]), int(self._obj_body[k2])
        p = (min(i, j), max(i, j))
        if i == j or p[0] >= self.n_links or p in self.excluded:
            return None
        return p

    def _touching(self, o1, o2) -> tuple[int, int] | None:
        """The two objects' indices if fcl's boolean test says they touch."""
        fcl = self._fcl
        result = fcl.CollisionResult()
        if not fcl.collide(o1, o2, self._touch, result):
            return None
        c = result.contacts[0]
        return self._owner[id(c.o1)], self._owner[id(c.o2)]

    def _object_depth(self, k1: int, k2: int) -> float | None:
        """coal's depth of two objects at their current poses. Two objects
        of one rigid group (``weld_groups``) never move against each other:
        theirs is computed once."""
        rigid = self._group[k1] == self._group[k2]
        if rigid and (k1, k2) in self._rigid_depth:
            return self._rigid_depth[(k1, k2)]
        tf = self._tf
        t1, t2 = tf.get(k1), tf.get(k2)
        if t1 is None:
            t1 = tf[k1] = self._depth.transform(self._world[k1])
        if t2 is None:
            t2 = tf[k2] = self._depth.transform(self._world[k2])
        d = self._depth(self._coal[k1], t1, self._coal[k2], t2)
        if rigid:
            self._rigid_depth[(k1, k2)] = d
        return d

    def _body_ref(self, geom):
        """The LinkRef or ObstacleRef an fcl geometry of this model belongs to (None if not ours)."""
        k = self._owner.get(id(geom))
        if k is None:
            return None
        return self.bodies[int(self._obj_body[k])]

    def _floor_depths(self, objects) -> list[tuple[int, float]]:
        """(link, depth below the floor) of the given link objects that reach below it."""
        objects = np.asarray(objects, dtype=int)
        if self.floor_z is None or not objects.size:
            return []
        if objects.size <= 8:  # a move near a leaf: a few shapes, cheaper one by one than through numpy
            out = []
            for k in objects:
                d = self.floor_z - self._lowest[k](self._world[k])
                if d > 0.0:
                    out.append((int(self._obj_link[k]), d))
            return out
        depth = self.floor_z - self._lowest_points(self._world, objects)
        below = np.flatnonzero(depth > 0.0)
        return [(int(self._obj_link[objects[k]]), float(depth[k])) for k in below]

    # ---------------------------------------------------------- queries
    def contacts(self, poses: np.ndarray) -> list[Contact]:
        """Link pairs that interpenetrate deeper than ``tol.contact`` at
        ``poses`` (T_world_link per model link), deepest first.

        Consecutive queries are incremental: when the links that moved since
        the last query all moved by one rigid motion (a slider: the subtree
        past one joint), only the pairs across the moved and unmoved sets can
        have changed. Those are found by colliding the smaller set (in a small
        broadphase tree of its own) against the design's tree, and the other
        pairs keep their last result. Anything else is a full query.

        A full query stops once ``MAX_CONTACTS`` pairs interpenetrate (a
        pile of modules at one spot has a number of pairs that grows with
        the square of the design): ``truncated`` then says the list holds
        those found first, and the next query is a full one again."""
        if not self._objects:
            self.truncated = False
            return []
        poses = np.asarray(poses, dtype=float)
        assert poses.shape == (self.n_links, 4, 4), f"expected ({self.n_links}, 4, 4) link poses, got {poses.shape}"
        with self._lock:
            moved = None if self.truncated else self._rigidly_moved(poses)
            self.truncated = False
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

    def _collect(self, deepest: dict, keep=None, cap: int | None = None):
        """A broadphase callback that records each checked pair's deepest
        contact in ``deepest`` (pairs for which ``keep(pair)`` holds); with
        ``cap``, it stops the query once that many pairs interpenetrate
        deeper than ``tol.contact`` (and sets ``truncated``)."""
        deep = [0]

        def callback(o1, o2, _data):
            ks = self._touching(o1, o2)
            if ks is not None:
                p = self._pair_of(*ks)
                if p is not None and (keep is None or keep(p)):
                    d = self._object_depth(*ks)
                    if d is not None and d > deepest.get(p, -1.0):
                        if cap is not None and d > tol.contact and deepest.get(p, -1.0) <= tol.contact:
                            deep[0] += 1
                            if deep[0] >= cap:
                                deepest[p] = d
                                self.truncated = True
                                return True  # done: enough pairs to report
                        deepest[p] = d
            return False

        return callback

    def _floor_into(self, deepest: dict, objects) -> None:
        fb = self._floor_body
        for i, d in self._floor_depths(objects):
            if d > deepest.get((i, fb), -1.0):
                deepest[(i, fb)] = d

    def _full_query(self, poses: np.ndarray) -> dict[tuple[int, int], float]:
        deepest: dict[tuple[int, int], float] = {}
        self._set_poses(poses)
        self._manager.collide(None, self._collect(deepest, cap=MAX_CONTACTS))
        self._floor_into(deepest, range(self._n_link_objects))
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
        callback = self._collect(self._cache, keep=across)
        side = np.flatnonzero(moved_obj) if moved_obj.sum() <= (~moved_obj).sum() else np.flatnonzero(~moved_obj)
        if side.size:
            small = fcl.DynamicAABBTreeCollisionManager()
            small.registerObjects([self._objects[k] for k in side])
            small.setup()
            self._manager.collide(small, None, callback)
        # The floor does not move: only the moved links' shapes can meet it anew.
        self._floor_into(self._cache, np.flatnonzero(moved_obj[:n_link_obj]))

    def any_contact(self, poses: np.ndarray) -> bool:
        """Whether any pair interpenetrates deeper than ``tol.contact`` (stops
        at the first; for sampling)."""
        if not self._objects:
            return False
        hit = [False]

        def callback(o1, o2, _data):
            ks = self._touching(o1, o2)
            if ks is not None and self._pair_of(*ks) is not None:
                d = self._object_depth(*ks)
                if d is not None and d > tol.contact:
                    hit[0] = True
                    return True  # done
            return False

        with self._lock:
            self._set_poses(poses)
            if any(d > tol.contact for _, d in self._floor_depths(range(self._n_link_objects))):
                return True
            self._manager.collide(None, callback)
        return hit[0]

    def min_clearance(self, poses: np.ndarray) -> tuple[float | None, tuple[LinkRef, LinkRef] | None]:
        """The smallest distance (m) between checked links that are neither
        excluded nor docked to each other, and from them to the floor and
        obstacles, except the floor's from the links that rest on it
        (``resting``); 0 if some interpenetrate. With which pair; (None,
        None) when there is no such pair."""
        if not self._objects:
            return None, None
        fcl = self._fcl
        best = [np.inf, None]
        request = fcl.DistanceRequest()

        def callback(o1, o2, _data):
            result = fcl.DistanceResult()
            d = fcl.distance(o1, o2, request, result)
            i = int(self._obj_body[self._owner[id(result.o1)]])
            j = int(self._obj_body[self._owner[id(result.o2)]])
            p = (min(i, j), max(i, j))
            if i != j and p[0] < self.n_links and p not in self.excluded and p not in self.docked:
                d = max(float(d), 0.0)
                if d < best[0]:
                    best[0], best[1] = d, p
            return False, best[0]

        with self._lock:
            self._set_poses(poses)
            self._manager.distance(None, callback)
            # fcl cannot measure to a half space: each shape's lowest point. The resting links
            # stand on the floor: touching by construction, not a clearance.
            ks = self._not_resting
            if self.floor_z is not None and ks.size:
                gap = np.maximum(self._lowest_points(self._world, ks) - self.floor_z, 0.0)
                k = int(np.argmin(gap))
                if gap[k] < best[0]:
                    best[0], best[1] = float(gap[k]), (int(self._obj_link[ks[k]]), self._floor_body)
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
    objs, owner, shapes_new = [], {}, []  # owner: id(fcl geometry) -> index into shapes_new
    for ref in new_refs:
        shapes = link_shapes(after, ref, fcl, meshes)
        if shapes is None:
            continue
        T_link = P_after[m_after.index[ref]]
        for (geom, cgeom), T, low in shapes:
            W = T_link @ T
            owner[id(geom)] = len(shapes_new)
            objs.append(fcl.CollisionObject(geom, fcl.Transform(W[:3, :3], W[:3, 3])))
            shapes_new.append((ref, cgeom, W, low))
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
    request = _touch_request(fcl)

    def side(geom):
        """(body, coal geometry, world pose) of an fcl geometry, or None."""
        k = owner.get(id(geom))
        if k is not None:
            ref, cgeom, W, _ = shapes_new[k]
            return ref, cgeom, W
        k = cm._owner.get(id(geom))
        if k is None:
            return None
        return cm.bodies[int(cm._obj_body[k])], cm._coal[k], cm._world[k]

    def callback(o1, o2, _data):
        result = fcl.CollisionResult()
        if fcl.collide(o1, o2, request, result):
            c = result.contacts[0]
            sa, sb = side(c.o1), side(c.o2)
            if sa is None or sb is None or sa[0] == sb[0]:
                return False
            a, b = sa[0], sb[0]
            key = frozenset((a, b))
            if not (a in new_refs or b in new_refs) or key in excluded:
                return False
            d = cm._depth(sa[1], sa[2], sb[1], sb[2])
            if d is not None and d > deepest.get(key, -1.0):
                deepest[key] = d
        return False

    small = fcl.DynamicAABBTreeCollisionManager()
    small.registerObjects(objs)
    small.setup()
    with cm._lock:
        cm._set_poses(model_of(before).fk(before.q_vector()))
        if cm._objects:
            cm._manager.collide(small, None, callback)
        small.collide(None, callback)
    if cm.floor_z is not None:  # the exact depth below the floor: each shape's lowest point
        floor = ObstacleRef(FLOOR)
        for ref, _, W, low in shapes_new:
            d = cm.floor_z - low(W)
            key = frozenset((ref, floor))
            if d > 0.0 and d > deepest.get(key, -1.0):
                deepest[key] = d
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
