"""Independent answers to compare the collision model with (tests and
bench/bench_agreement.py): a probe design that puts one shape against
another at any relative pose, its MuJoCo export with ``mj_geomDistance``,
and MuJoCo's own contacts of an exported design, by link pair.

Nothing here uses designer.core._collision: the probe is an ordinary module
type, its poses come from model.fk, and MuJoCo loads the MJCF export.
"""

from __future__ import annotations

import math

import numpy as np

from designer.core import Design, builtin_catalog, model_of, parse_module_type

# One shape of each kind the collision model knows, about the size of a
# RobMAT link (m). "mesh" is the convex hull of platform.stl, a box
# 0.15 x 0.15 x 0.05 (its closed forms are a box's).
SHAPES = {
    "box": {"type": "box", "size": [0.05, 0.03, 0.04]},
    "cylinder": {"type": "cylinder", "radius": 0.015, "length": 0.06},
    "sphere": {"type": "sphere", "radius": 0.02},
    "capsule": {"type": "capsule", "radius": 0.012, "length": 0.04},
    "mesh": {"type": "mesh", "file": "platform.stl"},
}
PLATFORM_HALF = (0.075, 0.075, 0.025)  # platform.stl's half sizes


def probe_type(name: str, shape_a: dict, shape_b: dict, reach: float = 0.12):
    """A module type whose first link holds ``shape_a`` and whose last holds
    ``shape_b``, joined by three slides (x, y, z within +-reach) and three
    hinges (z, y, x: any orientation): q is the second shape's pose in the
    first's frame (translation, then ZYX Euler angles)."""
    links = [{"name": "a", "type": "P", "collision": [shape_a]}]
    links += [{"name": f"k{i}", "type": "P"} for i in range(5)]
    links += [{"name": "b", "type": "P", "collision": [shape_b]}]
    names = [l["name"] for l in links]
    axes = [{"w": [0, 0, 0], "v": [1, 0, 0], "limits": [-reach, reach]},
            {"w": [0, 0, 0], "v": [0, 1, 0], "limits": [-reach, reach]},
            {"w": [0, 0, 0], "v": [0, 0, 1], "limits": [-reach, reach]},
            {"w": [0, 0, 1], "q": [0, 0, 0], "limits": [-math.pi, math.pi]},
            {"w": [0, 1, 0], "q": [0, 0, 0], "limits": [-math.pi / 2, math.pi / 2]},
            {"w": [1, 0, 0], "q": [0, 0, 0], "limits": [-math.pi, math.pi]}]
    joints = [{"name": f"j{i}", "type": "p" if i < 3 else "r", "parent": names[i], "child": names[i + 1],
               "axes": [axes[i]], "home": np.eye(4).tolist()} for i in range(6)]
    return parse_module_type({
        "name": name, "description": "test probe: two shapes at any relative pose",
        "links": links, "joints": joints,
        "ports": [{"number": 1, "link": "a", "T_link_port": np.eye(4).tolist()}],
    })


def probe_design(shape_a: str | dict, shape_b: str | dict, floor_z: float | None = None) -> Design:
    """The probe with two shapes (a kind of SHAPES, or a shape as a type
    file gives it), on a floor at ``floor_z`` if given."""
    a, b = (SHAPES[s] if isinstance(s, str) else s for s in (shape_a, shape_b))
    t = probe_type("probe", a, b)
    d = Design(catalog=builtin_catalog().with_types([t])).place("probe", module_id="p")
    return d if floor_z is None else d.set_floor(floor_z)


def random_probe_q(rng: np.random.Generator, spread: float) -> np.ndarray:
    """A uniformly random orientation (ZYX angles of a random rotation) at a
    position uniform in a cube of half side ``spread``."""
    from scipy.spatial.transform import Rotation

    zyx = Rotation.random(random_state=rng).as_euler("ZYX")
    return np.concatenate([rng.uniform(-spread, spread, 3), zyx])


def mujoco_model(design: Design):
    """(MjModel, MjData) of the design's MJCF export, meshes named where
    the designer's library finds them; MuJoCo's convex solver run to a
    tighter tolerance than its default (it is the oracle)."""
    import mujoco

    from designer.formats import export_mjcf
    from designer.model import default_mesh_library

    library = default_mesh_library()
    ex = export_mjcf(design, mesh_filename=lambda name: str(library.path(name)))
    m = mujoco.MjModel.from_xml_string(ex.xml)
    m.opt.ccd_iterations = 2000
    m.opt.ccd_tolerance = 1e-12
    return m, mujoco.MjData(m)


def set_qpos(m, data, design: Design, q) -> None:
    for name, v in zip(model_of(design).axis_names, q):
        data.qpos[m.jnt_qposadr[m.joint(name).id]] = v


def geom_distance(m, data, g1: str, g2: str, distmax: float = 1.0) -> float:
    """MuJoCo's signed distance between two named geoms (negative: depth)."""
    import mujoco

    return float(mujoco.mj_geomDistance(m, data, m.geom(g1).id, m.geom(g2).id, distmax, None))


def body_name(m, geom: int) -> str:
    """The link label (or 'floor', the obstacle's name) a geom belongs to."""
    b = int(m.geom_bodyid[geom])
    if b == 0:
        name = m.geom(geom).name
        return "floor" if name == "floor" else name.removeprefix("obstacle_")
    return m.body(b).name


def mujoco_pairs(m, data, deeper_than: float) -> dict[frozenset, float]:
    """After mj_forward: the body pairs MuJoCo has a contact between, deeper
    than ``deeper_than`` (m), with the deepest depth of each."""
    out: dict[frozenset, float] = {}
    for c in data.contact[: data.ncon]:
        depth = -float(c.dist)
        if depth <= deeper_than:
            continue
        key = frozenset((body_name(m, c.geom1), body_name(m, c.geom2)))
        out[key] = max(out.get(key, 0.0), depth)
    return out


def designer_pairs(design: Design, contacts, deeper_than: float) -> dict[frozenset, float]:
    """The collision model's contacts by the names MuJoCo's bodies have."""
    from designer.model import ObstacleRef

    labels = design.layout.link_labels

    def name(r):
        return r.name if isinstance(r, ObstacleRef) else labels[r]

    return {frozenset((name(c.a), name(c.b))): c.depth_m for c in contacts if c.depth_m > deeper_than}


# ------------------------------------------------ examples with surroundings
THRESHOLD = 2e-3  # m: the pairs compared are those deeper than this
BAND = 0.3e-3  # m: a pair either engine puts within this of THRESHOLD is not compared


def near_threshold(*depths: float) -> bool:
    """Whether any of the depths lies within BAND of THRESHOLD: MuJoCo's and
    coal's depths of one pair differ by up to about 0.1 mm, so such a pair
    may fall on either side of the threshold in either engine."""
    return any(abs(d - THRESHOLD) < BAND for d in depths)


def random_poses(design: Design, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` poses uniform within the limits; the axes on loops through
    joints keep the design's values (which close the loops)."""
    model = model_of(design)
    lim = design.axis_limits()
    held = sorted({a for c in model.chords if not c.rigid for a in c.axes})
    out = []
    for _ in range(n):
        q = rng.uniform(lim[:, 0], lim[:, 1]) if design.n_axes else np.zeros(0)
        q[held] = design.q_vector()[held]
        out.append(q)
    return out


def fixed_links(design: Design) -> list[int]:
    """The links no joint moves (indices into model.links): each molecule's
    root and what is docked to it without a joint between."""
    model = model_of(design)
    fixed: list[int] = []
    for i in range(model.n_links):  # topological order
        p = int(model.parent[i])
        if not (model.qidx[i] >= 0).any() and (p < 0 or p in fixed):
            fixed.append(i)
    return fixed


def with_surroundings(design: Design) -> Design:
    """The design on a floor under its root, with four obstacles of every
    kind (box, cylinder, sphere, a mesh's hull) within reach of its links
    and clear of the links that cannot move (each pushed away from the root
    until its bounding sphere is 10 mm clear of every such link's mesh's),
    so that every contact with them is one a pose makes."""
    from designer.model import Obstacle

    model = model_of(design)
    P = model.fk(design.q_vector())
    root = P[0][:3, 3]
    reach = max(0.12, float(np.linalg.norm(P[:, :3, 3] - root, axis=1).max()))
    from designer.model import default_mesh_library

    library = default_mesh_library()
    fixed = fixed_links(design)
    still = P[fixed, :3, 3]

    def extent(i: int) -> float:  # how far the link's mesh reaches from its origin
        ref = model.links[i]
        mesh = design.type_of(ref.module).links[ref.index].mesh
        return float(np.linalg.norm(library.load(mesh).vertices, axis=1).max()) if mesh else 0.1

    room = np.array([extent(i) for i in fixed])
    d = design.set_floor("auto")
    r = reach
    # name, shape, its size (bounding radius, or across its long axis; m), where (from the root), turned about x
    for name, shape, size, at, rx in (
            ("pillar", {"type": "box", "size": [0.04, 0.06, 0.5]}, 0.05, (0.55 * r, 0.1 * r, 0.25), 0.0),
            ("rod", {"type": "cylinder", "radius": 0.012, "length": 2 * r}, 0.02, (-0.45 * r, 0.0, 0.45 * r),
             math.pi / 2),
            ("ball", {"type": "sphere", "radius": 0.045}, 0.045, (0.1 * r, 0.55 * r, 0.35 * r), 0.0),
            ("block", {"type": "mesh", "file": "platform.stl"}, 0.11, (-0.1 * r, -0.55 * r, 0.4 * r), 0.0)):
        at = np.array(at, dtype=float)
        # The pillar is long along z, the rod along y: their distance is measured across.
        axis = {"pillar": np.array([0.0, 0.0, 1.0]), "rod": np.array([0.0, 1.0, 0.0])}.get(name)
        while True:
            rel = still - (root + at)
            if axis is not None:
                rel = rel - np.outer(rel @ axis, axis)
            if np.all(np.linalg.norm(rel, axis=1) > room + size + 0.01):
                break
            at[:2] *= 1.15  # away from the root, sideways
        c, s = math.cos(rx), math.sin(rx)
        p = root + at
        T = [[1, 0, 0, p[0]], [0, c, -s, p[1]], [0, s, c, p[2]], [0, 0, 0, 1]]
        d = d.add_obstacle(Obstacle.model_validate({"name": name, "shape": shape, "T_world": T}))
    return d
