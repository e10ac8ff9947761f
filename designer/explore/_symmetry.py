"""Symmetries of module types: which relabellings of a type's ports give the same module.

A symmetry ``g`` of a module type is a permutation ``g.perm`` of its port
numbers and, per port, the quarter turns ``g.add[p]`` it adds to the twist
of a connector at that port: relabelling one module of a design by ``g``
turns a connection at its port ``p`` with twist ``k`` into one at port
``g.perm[p]`` with twist ``k + g.add[p]`` (mod 4), and describes the same
physical robot. Relabelling both ends of one connector adds both offsets.

The rule, from the docking transform of conventions.md
(``T_A_B = T_A_a D Rz(k) inv(T_B_b)``): let ``G`` be a rigid motion of the
module's (root link's) frame that maps the module onto itself, with
``G T_link_p = T_link_pi(p) Rz(d_p * 90deg)`` for every port p. Calling the
module's frame ``F' = F G^-1`` instead of ``F`` describes the same body, and
its port pi(p) then sits where p sat, turned by ``-d_p`` about the port axis:
``F' T_pi(p) = F T_p Rz(-d_p)``. The partner's port frame is
``F T_p D Rz(k) = F' T_pi(p) Rz(d_p) D Rz(k) = F' T_pi(p) D Rz(k - d_p)``
(``Rz(t) D = D Rz(-t)``). So pi(p) with twist ``k - d_p``: ``add[p] = -d_p``.
The same holds on either side of the connector, because swapping the two ends
keeps the twist (``inv(T_A_B) = T_B_b D Rz(k) inv(T_A_a)``).

A type's ``symmetry`` field (catalog):

- ``"none"`` (default): only the identity;
- ``"auto"``: the rigid motions G found from the geometry. Candidates are
  ``G = T_p' Rz(d) T_p0^-1`` for one port p0 of the first link, every port p'
  of that link and d in 0..3 (any symmetry maps p0's frame onto some port's,
  up to a quarter turn). A candidate is kept when, at the home pose, with
  ``G_l = X_l^-1 G X_l`` its action in each link l's frame (X_l the link's
  home pose in the first link's frame; every link maps onto itself):
  every port maps onto a port of the same link, gender, connector and size
  up to a quarter turn about its axis; the link's collision shapes map onto
  its shapes; its mesh's vertices onto its vertices; every joint axis onto
  itself or its reverse (a reversed axis needs limits symmetric about 0),
  which makes the home pose map onto itself; and the type's allowed twists
  are unchanged by the offsets. For a one-link cube with a port on every
  face that is the cube's 24 rotations; for the default RobMAT only the
  identity (its end prism sits off the base axis at home, and a half turn
  about the base axis would need the wrist turned by pi, which is not a
  home-pose symmetry);
- a list of ``{"ports": {p: p'}, "twist": {p: quarter turns}}``: the group
  they generate (closed under composition). Each must map ports onto ports
  of the same gender, connector and size, and keep the type's twists.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..geometry import _se3
from ..model import CatalogError, ModuleType

if TYPE_CHECKING:
    from ..model import MeshLibrary

__all__ = ["Symmetry", "symmetry_group", "compose", "identity_of", "auto_symmetries"]

MAX_GROUP = 4096  # an explicit list may generate at most this many symmetries


@dataclass(frozen=True)
class Symmetry:
    """One symmetry of a module type: ``perm[p]`` is where port p goes, ``add[p]``
    the quarter turns added to a connector's twist at port p. ``turn`` is the
    rigid motion G of the type's frame when it was derived from geometry."""

    perm: dict
    add: dict
    turn: np.ndarray | None = None

    @property
    def key(self) -> tuple:
        return tuple(sorted((p, self.perm[p], self.add.get(p, 0) % 4) for p in self.perm))

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other) -> bool:
        return isinstance(other, Symmetry) and self.key == other.key

    @property
    def is_identity(self) -> bool:
        return all(self.perm[p] == p and self.add.get(p, 0) % 4 == 0 for p in self.perm)

    def as_dict(self) -> dict:
        return {"ports": {str(p): q for p, q in sorted(self.perm.items())},
                "twist": {str(p): k % 4 for p, k in sorted(self.add.items()) if k % 4}}


def identity_of(t: ModuleType) -> Symmetry:
    return Symmetry({p: p for p in t.port_numbers}, {p: 0 for p in t.port_numbers}, np.eye(4))


def compose(g: Symmetry, h: Symmetry) -> Symmetry:
    """``g`` after ``h``: port p -> g(h(p)), twist offsets added along the way."""
    perm = {p: g.perm[h.perm[p]] for p in h.perm}
    add = {p: (h.add.get(p, 0) + g.add.get(h.perm[p], 0)) % 4 for p in h.perm}
    turn = g.turn @ h.turn if g.turn is not None and h.turn is not None else None
    return Symmetry(perm, add, turn)


def _same_connector(t: ModuleType, p: int, q: int) -> bool:
    a, b = t.port(p), t.port(q)
    return (a.gender, a.connector, a.size, a.link) == (b.gender, b.connector, b.size, b.link)


def _keeps_twists(t: ModuleType, g: Symmetry) -> tuple[int, int] | None:
    """(port, twist) that ``g`` maps outside the type's allowed twists, or None."""
    allowed = set(t.twists)
    for p in t.port_numbers:
        for k in sorted(allowed):
            if (k + g.add.get(p, 0)) % 4 not in allowed:
                return p, k
    return None


def _closure(gens: list[Symmetry], ident: Symmetry, name: str) -> tuple[Symmetry, ...]:
    group = {ident.key: ident}
    order = [ident]
    frontier = [ident]
    while frontier:
        nxt = []
        for a in frontier:
            for g in gens:
                c = compose(g, a)
                if c.key not in group:
                    group[c.key] = c
                    order.append(c)
                    nxt.append(c)
                    if len(order) > MAX_GROUP:
                        raise CatalogError(f"module type {name!r}: its symmetries generate more than {MAX_GROUP} "
                                           "relabellings")
        frontier = nxt
    return tuple(order)


def _explicit(t: ModuleType) -> tuple[Symmetry, ...]:
    gens = []
    for i, s in enumerate(t.symmetry):
        g = Symmetry(dict(s.ports), {p: int(s.twist.get(p, 0)) % 4 for p in t.port_numbers})
        for p, q in g.perm.items():
            if not _same_connector(t, p, q):
                a, b = t.port(p), t.port(q)
                raise CatalogError(
                    f"module type {t.name!r}: at symmetry.{i}: port {p} ({a.gender} on {a.link}) cannot map to "
                    f"port {q} ({b.gender} on {b.link}): a symmetry keeps each port's link, gender, connector and size")
        bad = _keeps_twists(t, g)
        if bad:
            p, k = bad
            raise CatalogError(f"module type {t.name!r}: at symmetry.{i}: twist {k} at port {p} becomes "
                               f"{(k + g.add[p]) % 4}, which the type does not allow (twists: {list(t.twists)})")
        gens.append(g)
    return _closure(gens, identity_of(t), t.name)


# ------------------------------------------------------------------ auto
def _link_homes(t: ModuleType) -> dict[str, np.ndarray]:
    """Each link's home pose in the first link's frame."""
    X = {t.links[0].name: np.eye(4)}
    pending = list(t.joints)
    while pending:
        rest = []
        for j in pending:
            if j.parent in X:
                X[j.child] = X[j.parent] @ j.home_matrix
            else:
                rest.append(j)
        pending = rest
    return X


def _quarter(M: np.ndarray, eps: float) -> int | None:
    """d if M is Rz(d * 90deg) within eps, else None."""
    if np.abs(M[:3, 3]).max() > eps:
        return None
    for d in range(4):
        if np.abs(M - _se3.rot_z_quarter(d)).max() <= eps:
            return d
    return None


def _shape_points(shape) -> tuple[str, tuple, np.ndarray]:
    """A shape as (kind, sizes, points) whose points move with the shape and
    together with the sizes fix it: a box's corners, a sphere's centre, a
    cylinder's or capsule's two axis end points."""
    T = shape.matrix
    kind = shape.type
    if kind == "box":
        h = np.asarray(shape.size) / 2
        corners = np.array([[sx * h[0], sy * h[1], sz * h[2], 1.0]
                            for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return kind, tuple(sorted(np.round(h, 9))), (T @ corners.T).T[:, :3]
    if kind == "sphere":
        return kind, (round(shape.radius, 9),), T[:3, 3][None, :]
    half = shape.length / 2
    ends = np.array([[0, 0, -half, 1.0], [0, 0, half, 1.0]])
    return kind, (round(shape.radius, 9), round(shape.length, 9)), (T @ ends.T).T[:, :3]


def _same_point_sets(a: np.ndarray, b: np.ndarray, eps: float) -> bool:
    if a.shape != b.shape:
        return False
    used = np.zeros(len(b), dtype=bool)
    for x in a:
        d = np.linalg.norm(b - x, axis=1)
        d[used] = np.inf
        i = int(np.argmin(d))
        if d[i] > eps:
            return False
        used[i] = True
    return True


def _shapes_map(link, G: np.ndarray, eps: float) -> bool:
    col = link.collision
    if col is None or col == "mesh":
        return True  # "mesh": the mesh check covers it
    if any(getattr(s, "type", None) not in ("box", "sphere", "cylinder", "capsule") for s in col):
        return bool(np.abs(G - np.eye(4)).max() <= eps)  # a shape this check cannot compare: only the identity
    mine = [_shape_points(s) for s in col]
    left = list(range(len(mine)))
    for kind, sizes, pts in mine:
        moved = (G[:3, :3] @ pts.T).T + G[:3, 3]
        hit = next((i for i in left if mine[i][0] == kind and mine[i][1] == sizes
                    and _same_point_sets(moved, mine[i][2], eps)), None)
        if hit is None:
            return False
        left.remove(hit)
    return True


def _mesh_maps(vertices: np.ndarray, G: np.ndarray, eps: float) -> bool:
    from scipy.spatial import cKDTree

    v = np.asarray(vertices, dtype=float)
    moved = v @ G[:3, :3].T + G[:3, 3]
    d, _ = cKDTree(v).query(moved, k=1)
    return bool(np.all(d <= eps))


def _axis_sign(S: np.ndarray, G: np.ndarray, eps: float) -> int | None:
    """+1 or -1 if Ad(G) S = +-S, else None."""
    moved = _se3.adjoint(G) @ S
    if np.abs(moved - S).max() <= eps:
        return 1
    if np.abs(moved + S).max() <= eps:
        return -1
    return None


def auto_symmetries(t: ModuleType, meshes: "MeshLibrary | None" = None) -> tuple[Symmetry, ...]:
    """The symmetries of ``t`` derived from its geometry (see the module doc)."""
    from ..model import default_mesh_library

    scale = max([1e-3] + [float(np.abs(p.matrix[:3, 3]).max()) for p in t.ports])
    eps = 1e-6 * max(1.0, scale) + 1e-9
    X = _link_homes(t)
    root = t.links[0].name
    root_ports = [p for p in t.ports if p.link == root]
    if not root_ports:  # no port on the first link to anchor candidates: only the identity
        return (identity_of(t),)
    p0 = root_ports[0]
    mesh_vertices = {}
    lib = None
    for link in t.links:
        if link.mesh:
            lib = lib or meshes or default_mesh_library()
            try:
                mesh_vertices[link.name] = lib.load(link.mesh).vertices
            except CatalogError as e:
                raise CatalogError(f"module type {t.name!r}: symmetry 'auto' needs the mesh of link {link.name!r}: {e}") from None
    mesh_eps = {n: 1e-5 * max(1e-3, float(np.abs(v).max())) for n, v in mesh_vertices.items()}
    found = []
    for target in root_ports:
        if not _same_connector(t, p0.number, target.number):
            continue
        for d in range(4):
            G = target.matrix @ _se3.rot_z_quarter(d) @ _se3.inv(p0.matrix)
            g = _check_candidate(t, G, X, eps, mesh_vertices, mesh_eps)
            if g is not None and g not in found:
                found.append(g)
    ident = identity_of(t)
    found.sort(key=lambda g: (not g.is_identity, g.key))
    assert found and found[0] == ident, "the identity is always a symmetry"
    return tuple(found)


def _check_candidate(t: ModuleType, G: np.ndarray, X: dict, eps: float, mesh_vertices: dict,
                     mesh_eps: dict) -> Symmetry | None:
    G_link = {name: _se3.inv(Xl) @ G @ Xl for name, Xl in X.items()}
    perm, add = {}, {}
    for p in t.ports:
        Gl = G_link[p.link]
        moved = Gl @ p.matrix
        for q in t.ports:
            if q.link != p.link or not _same_connector(t, p.number, q.number):
                continue
            dq = _quarter(_se3.inv(q.matrix) @ moved, eps)
            if dq is not None:
                perm[p.number], add[p.number] = q.number, (-dq) % 4
                break
        else:
            return None
    if sorted(perm.values()) != sorted(perm):
        return None
    for link in t.links:
        Gl = G_link[link.name]
        if not _shapes_map(link, Gl, eps):
            return None
        if link.name in mesh_vertices and not _mesh_maps(mesh_vertices[link.name], Gl, mesh_eps[link.name]):
            return None
    for j in t.joints:
        Gp = G_link[j.parent]
        for S, axis in zip(j.twists, j.axes):
            sign = _axis_sign(S, Gp, eps)
            if sign is None:
                return None
            lo, hi = axis.limits
            if sign < 0 and abs(lo + hi) > 1e-9:
                return None
    g = Symmetry(perm, add, G)
    if _keeps_twists(t, g) is not None:
        return None
    return g


# ---------------------------------------------------------------- public
_CACHE: dict[tuple[int, int], tuple[ModuleType, tuple[Symmetry, ...]]] = {}


def symmetry_group(t: ModuleType, meshes: "MeshLibrary | None" = None) -> tuple[Symmetry, ...]:
    """All symmetries of module type ``t`` (the identity first), from its
    ``symmetry`` field; cached per type. Raises CatalogError when an explicit
    list breaks a rule or 'auto' cannot read a mesh."""
    key = (id(t), id(meshes) if meshes is not None else 0)
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is t:
        return hit[1]
    if t.symmetry == "none":
        group = (identity_of(t),)
    elif t.symmetry == "auto":
        group = auto_symmetries(t, meshes)
    else:
        group = _explicit(t)
    _CACHE[key] = (t, group)
    return group
