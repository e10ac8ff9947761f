"""The floor and obstacles: in the file, in every collision check, in the workspace."""

import json
from pathlib import Path

import numpy as np
import pytest

from designer.core import (
    Design,
    EditError,
    FileFormatError,
    LinkRef,
    aim_document,
    dumps,
    load,
    model_of,
    sample_workspace,
)
from designer.examples import fig4_chain
from designer.model import Environment, Obstacle, ObstacleRef
from designer.physics import collision_model_of, collisions

ROOT = Path(__file__).resolve().parent.parent


def box(name, size, at, rz=0.0):
    c, s = np.cos(rz), np.sin(rz)
    T = [[c, -s, 0, at[0]], [s, c, 0, at[1]], [0, 0, 1, at[2]], [0, 0, 0, 1]]
    return Obstacle.model_validate({"name": name, "shape": {"type": "box", "size": list(size)}, "T_world": T})


def test_old_files_have_no_floor_and_a_new_floor_sits_under_the_root_module():
    old = json.loads((ROOT / "examples" / "fig4_two_chain.json").read_text())
    old.pop("environment", None)  # a file from before surroundings (the shipped examples all have a floor now)
    d = load(json.dumps(old))
    assert d.environment is None and collision_model_of(d).floor_z is None
    d = d.set_floor("auto")
    assert collision_model_of(d).floor_z == pytest.approx(-0.025)  # the bottom face of m1's base prism
    assert collisions(d) == []  # it rests on the floor: no contact counts
    clearance, pair = collision_model_of(d).min_clearance(model_of(d).fk(d.q_vector()))
    assert clearance is not None and clearance >= 0.0


def test_the_six_chain_at_a_random_pose_reports_its_floor_contacts_by_link():
    from designer.model import default_mesh_library

    d = load(ROOT / "examples" / "fig4_six_chain.json").set_floor("auto")
    lim = d.axis_limits()
    q = np.random.default_rng(3).uniform(lim[:, 0], lim[:, 1])  # a uniform draw, colliding (no random_pose)
    found = {c.a: c for c in collisions(d, q) if c.b == ObstacleRef("floor")}
    assert len(found) >= 3
    for c in found.values():
        assert c.as_dict(d)["b"] == {"obstacle": "floor"} and "and the floor" in c.describe(d)
    # Independently: the lowest vertex of each link's mesh at that pose.
    model, meshes = model_of(d), default_mesh_library()
    P = model.fk(q)
    for i, ref in enumerate(model.links):
        v = meshes.load(d.type_of(ref.module).links[ref.index].mesh).vertices.astype(float)
        lowest = float((v @ P[i][:3, :3].T + P[i][:3, 3])[:, 2].min())
        if lowest < -0.025 - 0.003:
            assert ref in found, (ref, lowest)  # 3 mm below the floor: reported
        if lowest > -0.025 + 0.003:
            assert ref not in found, (ref, lowest)  # 3 mm above it: not


def test_an_obstacle_collides_like_a_link_and_is_named():
    d = fig4_chain(1).add_obstacle(box("pillar", (0.04, 0.04, 0.3), (0.12, 0.0, 0.06)))
    found = collisions(d)
    assert found and all(c.b == ObstacleRef("pillar") for c in found)
    assert "obstacle 'pillar'" in found[0].describe(d)
    moved = d.replace_obstacle("pillar", T_world=np.eye(4) + np.array([[0, 0, 0, 1.0]] + [[0, 0, 0, 0]] * 3))
    assert collisions(moved) == [] and moved != d
    assert collisions(moved.remove_obstacle("pillar")) == []


def test_an_obstacle_across_the_links_path_makes_the_workspace_smaller():
    d = fig4_chain(1).set_floor("auto")
    model = model_of(d)
    leaf = model.labels.index("L4")
    free = sample_workspace(model, leaf, 3000, rng=5, collision_model=collision_model_of(d))
    walled = d.add_obstacle(box("wall", (0.02, 0.6, 0.6), (0.16, 0.0, 0.2)))
    blocked = sample_workspace(model, leaf, 3000, rng=5, collision_model=collision_model_of(walled))
    assert blocked.n_colliding > free.n_colliding
    assert blocked.n_points < free.n_points
    assert blocked.hull_volume < free.hull_volume
    print(f"\nworkspace of L4 (3000 samples): floor only {free.n_points} points, hull {free.hull_volume * 1e6:.0f} cm3;"
          f" with the wall {blocked.n_points} points, hull {blocked.hull_volume * 1e6:.0f} cm3")


def test_the_environment_round_trips_through_design_and_aim_files():
    d = fig4_chain(1).set_floor(-0.03).add_obstacle(box("table", (0.4, 0.3, 0.02), (0.25, 0, 0.1), 0.3))
    text = dumps(aim_document(d))
    assert json.loads(text)["design"]["environment"]["floor"] == {"z": -0.03}
    again = load(text.encode(), "d.aim.json")
    assert again == d and again.environment == d.environment
    d2 = fig4_chain(1).set_floor("auto")
    assert load(dumps(aim_document(d2)).encode(), "x").environment.floor.z == "auto"


@pytest.mark.parametrize("env, where", [
    ({"obstacles": [{"name": "a", "shape": {"type": "box", "size": [0.1, -1, 0.1]}}]},
     "environment.obstacles.0.shape.box.size"),
    ({"obstacles": [{"name": "a/b", "shape": {"type": "sphere", "radius": 0.1}}]}, "environment.obstacles.0.name"),
    ({"obstacles": [{"name": "a", "shape": {"type": "sphere", "radius": 0.1}},
                    {"name": "a", "shape": {"type": "sphere", "radius": 0.2}}]}, "obstacle names repeat"),
    ({"floor": {"z": "high"}}, "environment.floor.z"),
    ({"obstacles": [{"name": "a", "shape": {"type": "sphere", "radius": 0.1}, "T_world": [[2, 0, 0, 0]] * 4}]},
     "environment.obstacles.0.T_world"),
])
def test_a_bad_environment_is_refused_saying_where(env, where):
    doc = json.loads((ROOT / "examples" / "fig4_two_chain.json").read_text())
    doc["environment"] = env
    with pytest.raises(FileFormatError) as e:
        load(json.dumps(doc).encode(), "bad.json")
    assert where in str(e.value)


def test_obstacle_edits_refuse_what_cannot_be():
    d = fig4_chain(1).add_obstacle(box("a", (0.1, 0.1, 0.1), (1, 0, 0)))
    with pytest.raises(EditError, match="an obstacle named 'a' exists already"):
        d.add_obstacle(box("a", (0.1, 0.1, 0.1), (2, 0, 0)))
    with pytest.raises(EditError, match="unknown obstacle 'b'"):
        d.remove_obstacle("b")
    with pytest.raises(EditError, match="T_world is not a rigid"):
        d.replace_obstacle("a", T_world=np.full((4, 4), 2.0))
    assert d.remove_obstacle("a").environment is None  # nothing left: no environment section
    assert Environment().empty


def test_mujoco_loads_the_exported_floor_and_obstacles_and_feels_them(tmp_path):
    import mujoco

    from designer.formats import export_mjcf

    wall = box("wall", (0.02, 0.6, 0.6), (0.16, 0.0, 0.2), 0.2)
    d = fig4_chain(1).set_floor("auto").add_obstacle(wall)
    ex = export_mjcf(d, mesh_dir=str(ROOT / "static_meshes"))
    m = mujoco.MjModel.from_xml_string(ex.xml)
    data = mujoco.MjData(m)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    w = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "obstacle_wall")
    assert floor >= 0 and w >= 0 and m.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE
    mujoco.mj_forward(m, data)
    assert data.geom_xpos[floor][2] == pytest.approx(-0.025)
    assert np.allclose(data.geom_xpos[w], wall.matrix[:3, 3]) and np.allclose(data.geom_xmat[w].reshape(3, 3),
                                                                               wall.matrix[:3, :3])
    assert np.allclose(m.geom_size[w], [0.01, 0.3, 0.3])


def test_the_urdf_export_writes_the_surroundings_beside_the_robot(tmp_path):
    import yourdfpy

    from designer.cli import main

    wall = box("wall", (0.02, 0.6, 0.6), (0.16, 0.0, 0.2), 0.2)
    d = fig4_chain(1).set_floor("auto").add_obstacle(wall)
    src = tmp_path / "d.json"
    src.write_text(dumps(aim_document(d)))
    assert main(["export-urdf", str(src), "-o", str(tmp_path / "out" / "robot.urdf")]) == 0
    env = yourdfpy.URDF.load(str(tmp_path / "out" / "environment.urdf"))
    assert set(env.link_map) == {"world", "floor", "obstacle_wall"}
    assert np.allclose(env.get_transform("obstacle_wall", "world"), wall.matrix, atol=1e-9)
    assert env.get_transform("floor", "world")[2, 3] == pytest.approx(-0.025 - 0.005)


def mesh_obstacle(name, file, at):
    T = np.eye(4)
    T[:3, 3] = at
    return Obstacle.model_validate({"name": name, "shape": {"type": "mesh", "file": file}, "T_world": T.tolist()})


def test_a_mesh_obstacle_collides_as_its_convex_hull_and_is_refused_outside_the_trusted_folders(tmp_path):
    import trimesh

    from designer.model import default_mesh_library
    from designer.session import Session

    # A platform's mesh centred on m1's end prism: that link collides with it; far off, nothing does.
    base = fig4_chain(1)
    at = model_of(base).fk(base.q_vector())[1][:3, 3]
    d = base.add_obstacle(mesh_obstacle("fixture", "platform.stl", at))
    found = collisions(d)
    assert found and {c.b for c in found} == {ObstacleRef("fixture")}
    assert model_of(d).links[1] in {c.a for c in found}
    hull = trimesh.load(ROOT / "static_meshes" / "platform.stl").convex_hull
    assert hull.contains([[0.0, 0.0, 0.0]]).all()  # (the link's origin is inside the hull, independently)
    assert collisions(d.replace_obstacle("fixture", T_world=mesh_obstacle("f", "platform.stl", (1, 0, 0)).T_world)) == []
    # In files: round trip; a name outside the trusted folders is refused at parse, a missing one on opening.
    doc = aim_document(d)
    assert load(dumps(doc)) == d
    for bad, words in ((("../secret.stl"), ["'..'"]), ("/etc/passwd", ["absolute"])):
        data = json.loads(dumps(doc))
        data["design"]["environment"]["obstacles"][0]["shape"]["file"] = bad
        with pytest.raises(FileFormatError) as e:
            load(json.dumps(data))
        assert "environment.obstacles.0.shape" in str(e.value) and any(w in str(e.value) for w in words), str(e.value)
    data = json.loads(dumps(doc))
    data["design"]["environment"]["obstacles"][0]["shape"]["file"] = "nowhere.stl"
    s = Session(fig4_chain(2), meshes=default_mesh_library())
    before = s.design
    with pytest.raises(FileFormatError) as e:
        s.load_bytes(json.dumps(data).encode(), "f.json")
    assert "obstacle 'fixture'" in str(e.value) and "not in the designer's trusted mesh folders" in str(e.value)
    assert s.design is before
    with pytest.raises(EditError, match="obstacle 'x'"):
        s.add_obstacle(mesh_obstacle("x", "nowhere.stl", (1, 0, 0)))
    assert s.design is before


def test_a_mesh_obstacle_travels_to_mujoco_and_urdf_with_its_file(tmp_path):
    import mujoco
    import yourdfpy

    from designer.cli import main

    d = fig4_chain(1).set_floor("auto").add_obstacle(mesh_obstacle("fixture", "platform.stl", (0.3, 0.0, 0.05)))
    src = tmp_path / "d.json"
    src.write_text(dumps(aim_document(d)))
    assert main(["export-mjcf", str(src), "-o", str(tmp_path / "mj" / "robot.xml")]) == 0
    assert (tmp_path / "mj" / "meshes" / "platform.stl").is_file()
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "mj" / "robot.xml"))
    data = mujoco.MjData(m)
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "obstacle_fixture")
    assert g >= 0 and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
    mujoco.mj_forward(m, data)
    hull = __import__("trimesh").load(ROOT / "static_meshes" / "platform.stl").convex_hull
    # MuJoCo recentres a mesh at its centre of mass: compare the geom's world centre with the hull's.
    assert np.allclose(data.geom_xpos[g], np.add(hull.center_mass, (0.3, 0.0, 0.05)), atol=1e-4)
    assert main(["export-urdf", str(src), "-o", str(tmp_path / "ur" / "robot.urdf")]) == 0
    env = yourdfpy.URDF.load(str(tmp_path / "ur" / "environment.urdf"))
    assert "obstacle_fixture" in env.link_map and (tmp_path / "ur" / "meshes" / "platform.stl").is_file()
    assert np.allclose(env.get_transform("obstacle_fixture", "world")[:3, 3], (0.3, 0.0, 0.05))


def lowest_point(d, link_label: str, q) -> float:
    """The lowest world z of a RobMAT link's collision shapes at q, from
    their corners and rims (independent of the collision model): a box's
    8 corners, a cylinder's two rims sampled every 0.1 degree."""
    from designer.model._shapes import BoxShape, CylinderShape

    model = model_of(d)
    i = model.labels.index(link_label)
    ref = model.links[i]
    T_link = model.fk(np.asarray(q, dtype=float))[i]
    zs = []
    for s in d.type_of(ref.module).links[ref.index].collision:
        T = T_link @ s.matrix
        if isinstance(s, BoxShape):
            h = np.array(s.size) / 2
            pts = np.array([[x, y, z] for x in (-h[0], h[0]) for y in (-h[1], h[1]) for z in (-h[2], h[2])])
        elif isinstance(s, CylinderShape):
            t = np.linspace(0, 2 * np.pi, 3600, endpoint=False)
            rim = np.column_stack([s.radius * np.cos(t), s.radius * np.sin(t), np.zeros_like(t)])
            pts = np.concatenate([rim + [0, 0, s.length / 2], rim - [0, 0, s.length / 2]])
        else:
            continue
        zs.append(float((pts @ T[:3, :3].T + T[:3, 3])[:, 2].min()))
    return min(zs)


def test_the_root_module_s_moving_link_is_measured_to_the_floor_and_only_resting_links_are_exempt():
    """A lone RobMAT module on its floor: the base prism rests on it by
    construction (fixed to the world, its bottom face on the plane), the end
    prism is moved by the wrist. Its clearance to the floor is the end
    prism's height above it (was: no pair at all, every link of the root
    module being exempt), and driven in it is a contact."""
    d = Design().place("robmat").set_floor("auto")
    cm = collision_model_of(d)
    model = model_of(d)
    assert cm.floor_z == pytest.approx(-0.025)
    for a in (-0.8, -0.6, -0.2, 0.0, 0.7):
        q = np.array([0.3, a, 0.5])
        clearance, pair = cm.min_clearance(model.fk(q))
        assert pair == (LinkRef("m1", 1), ObstacleRef("floor"))
        assert clearance == pytest.approx(lowest_point(d, "L2", q) - cm.floor_z, abs=1e-6)
    q = np.array([0.3, -1.2, 0.5])
    (c,) = collisions(d, q)
    assert (c.a, c.b) == (LinkRef("m1", 1), ObstacleRef("floor"))
    assert c.depth_m == pytest.approx(cm.floor_z - lowest_point(d, "L2", q), abs=1e-6)
    assert cm.min_clearance(model.fk(q)) == (0.0, (LinkRef("m1", 1), ObstacleRef("floor")))
    assert cm.resting == {model.labels.index("L1")}


def test_links_rest_on_the_floor_only_when_fixed_and_on_its_plane():
    from designer.examples import fig5_platforms

    # A platform root: the plate, and the base prisms docked to its sides (their bottom faces on the
    # plate's plane), rest; the end prisms do not, nor anything docked above or below.
    d = fig5_platforms().set_floor("auto")
    model, cm = model_of(d), collision_model_of(d)
    resting = {model.labels[i] for i in cm.resting}
    for i, ref in enumerate(model.links):
        fixed = not any((model.qidx[j] >= 0).any() for j in path_to_root(model, i))
        on_plane = abs(lowest_point_any(d, i) - cm.floor_z) <= 1e-4
        assert (model.labels[i] in resting) == (fixed and on_plane), (model.labels[i], fixed, on_plane)
    assert "L1" in resting and len(resting) >= 3
    # A floor 5 mm under the root: nothing rests, and the base prism's clearance is those 5 mm.
    d = Design().place("robmat").set_floor(-0.03)
    cm = collision_model_of(d)
    assert cm.resting == frozenset()
    q = np.array([0.0, 1.2, 0.0])  # the end prism up and away
    assert cm.min_clearance(model_of(d).fk(q)) == (pytest.approx(0.005), (LinkRef("m1", 0), ObstacleRef("floor")))


def path_to_root(model, i: int) -> list[int]:
    out = []
    while i >= 0:
        out.append(i)
        i = int(model.parent[i])
    return out


def lowest_point_any(d, i: int) -> float:
    """The lowest world z of link i's mesh at the design's pose (the built-in
    meshes' bottoms are their collision shapes' bottoms)."""
    from designer.model import default_mesh_library

    model = model_of(d)
    ref = model.links[i]
    P = model.fk(d.q_vector())[i]
    v = default_mesh_library().load(d.type_of(ref.module).links[ref.index].mesh).vertices.astype(float)
    return float((v @ P[:3, :3].T + P[:3, 3])[:, 2].min())
