"""Same robot (issue 10): module symmetries, the twist rule, the canonical form and hash, `designer same`."""

from __future__ import annotations

import json
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from designer.core import (
    CatalogError,
    Design,
    _se3,
    builtin_catalog,
    load,
    model_of,
    parse_module_type,
)
from designer.explore import (
    canonical_design,
    canonical_form,
    same_robot,
    symmetry_group,
)
from designer.model import Connection, Module, PortRef

from .strategies import loop_design, tree_designs

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"
S = 0.05  # cube / tile side


# ------------------------------------------------------------------ test catalogs
def _face(normal, up) -> list:
    """A port frame at the centre of the face with outward ``normal``; its x axis ``up``."""
    z = np.asarray(normal, float)
    x = np.asarray(up, float)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, z * S / 2
    return T.round(12).tolist()


SIDES = [((1, 0, 0), (0, 0, 1)), ((0, 1, 0), (0, 0, 1)), ((-1, 0, 0), (0, 0, 1)), ((0, -1, 0), (0, 0, 1))]
CUBE_FACES = SIDES + [((0, 0, 1), (1, 0, 0)), ((0, 0, -1), (1, 0, 0))]


def one_link_type(name, faces, *, symmetry="auto", twists=(0, 1, 2, 3), genders=None, shape=(S, S, S)):
    return parse_module_type({
        "name": name, "role": "module", "twists": list(twists), "symmetry": symmetry,
        "links": [{"name": "body", "type": "C", "collision": [{"type": "box", "size": list(shape)}]}],
        "ports": [{"number": i + 1, "link": "body", "gender": (genders or ["genderless"] * len(faces))[i],
                   "T_link_port": _face(n, u)} for i, (n, u) in enumerate(faces)],
    })


def test_catalog(*types):
    return builtin_catalog().with_types(list(types))


test_catalog.__test__ = False  # a helper, not a test


def cube(symmetry="auto", name="cube", **kw):
    return one_link_type(name, CUBE_FACES, symmetry=symmetry, **kw)


def tile(symmetry="auto", name="tile"):
    """A flat square tile: ports on its four sides, twists 0 and 2 (8 rotations map it onto itself)."""
    return one_link_type(name, SIDES, symmetry=symmetry, twists=(0, 2), shape=(S, S, S / 5))


def gendered_types(symmetry="auto"):
    """'tee': a male plug below, female sockets at +x and -x; 'stick': male below, female on top."""
    tee = one_link_type("tee", [((0, 0, -1), (1, 0, 0)), ((1, 0, 0), (0, 0, 1)), ((-1, 0, 0), (0, 0, 1))],
                        symmetry=symmetry, genders=["male", "female", "female"])
    stick = one_link_type("stick", [((0, 0, -1), (1, 0, 0)), ((0, 0, 1), (1, 0, 0))], symmetry=symmetry,
                          genders=["male", "female"], shape=(S / 2, S / 2, S))
    return tee, stick


def tool_auto():
    return builtin_catalog()["tool"].model_copy(update={"symmetry": "auto"})


# The RobMAT module turned half a turn about its base axis, its first wrist axis turned back by pi:
# base ports 2 and 3 swap, every base port's connector gains two quarter turns (derived in docs/exploration.md).
ROBMAT_HALF_TURN = {"ports": {"1": 1, "2": 3, "3": 2, "4": 4, "5": 5, "6": 6}, "twist": {"1": 2, "2": 2, "3": 2}}


def robmat_half_turn():
    data = builtin_catalog()["robmat"].model_dump(mode="json")
    data["symmetry"] = [ROBMAT_HALF_TURN]
    return parse_module_type(data)


# --------------------------------------------------------------- symmetry groups
def test_symmetry_groups_from_geometry():
    cat = builtin_catalog()
    assert len(symmetry_group(cube())) == 24
    assert len(symmetry_group(tile())) == 8
    assert len(symmetry_group(cat["platform"].model_copy(update={"symmetry": "auto"}))) == 8
    g = symmetry_group(tool_auto())
    assert [s.as_dict() for s in g] == [{"ports": {"1": 1}, "twist": {}}, {"ports": {"1": 1}, "twist": {"1": 2}}]
    # RobMAT: its end prism sits off the base axis at home, so no rotation keeps the home pose: only the identity.
    assert len(symmetry_group(cat["robmat"].model_copy(update={"symmetry": "auto"}))) == 1
    assert len(symmetry_group(cat["robmat"])) == 1  # "none"
    tee, stick = gendered_types()
    assert len(symmetry_group(tee)) == 2 and len(symmetry_group(stick)) == 4
    # A cube whose faces carry different genders keeps only the rotations that respect them.
    assert len(symmetry_group(cube(genders=["male", "female"] * 3))) < 24


def test_every_group_element_is_a_rotation_that_maps_ports_as_it_says():
    t = cube()
    for g in symmetry_group(t):
        G = g.turn
        assert np.allclose(G[:3, :3] @ G[:3, :3].T, np.eye(3)) and np.isclose(np.linalg.det(G[:3, :3]), 1)
        for p in t.port_numbers:
            # G T_p = T_pi(p) Rz(d), add = -d
            d = (-g.add[p]) % 4
            assert np.allclose(G @ t.port(p).matrix, t.port(g.perm[p]).matrix @ _se3.rot_z_quarter(d), atol=1e-9)


def test_explicit_symmetries_generate_a_group_and_are_checked():
    g = symmetry_group(robmat_half_turn())
    assert len(g) == 2
    quarter = {"ports": {"1": 2, "2": 3, "3": 4, "4": 1}}
    t = one_link_type("sq", SIDES, symmetry=[quarter])
    assert len(symmetry_group(t)) == 4  # generated, closed under composition
    # Offsets that do not add up to whole turns around the cycle generate pure twist shifts as well.
    skew = one_link_type("sq2", SIDES, symmetry=[{"ports": quarter["ports"], "twist": {"1": 1}}])
    assert len(symmetry_group(skew)) == 16
    bad = one_link_type("bad", SIDES, symmetry=[{"ports": {"1": 2, "2": 1, "3": 3, "4": 4}}],
                        genders=["male", "female", "male", "female"])
    with pytest.raises(CatalogError, match="cannot map to port"):
        symmetry_group(bad)
    off = one_link_type("off", SIDES, symmetry=[{"ports": {"1": 1, "2": 2, "3": 3, "4": 4}, "twist": {"1": 1}}],
                        twists=(0, 2))
    with pytest.raises(CatalogError, match="does not allow"):
        symmetry_group(off)


# ---------------------------------------------------------------- the twist rule
def _relabelled(design: Design, module: str, g) -> Design:
    """``design`` with one module relabelled by symmetry ``g``: its ports renumbered, ``g.add`` added to the twists."""
    conns = []
    for c in design.connections:
        a, b, k = c.a, c.b, c.twist
        if a.module == module:
            k += g.add[a.port]
            a = PortRef(module, g.perm[a.port])
        if b.module == module:
            k += g.add[b.port]
            b = PortRef(module, g.perm[b.port])
        conns.append(Connection(a, b, k % 4))
    return Design(modules=design.modules, connections=tuple(conns), roots=design.roots,
                  joint_values=design.joint_values, catalog=design.catalog)


@pytest.mark.parametrize("side", ["child", "parent"])
def test_twist_rule_is_the_physical_turn(side):
    """Relabelling a cube by G (port p -> pi(p), twist k -> k + add[p]) leaves every body where it was:
    the relabelled module's frame is F G^-1, the other module's frame is unchanged."""
    cat = test_catalog(cube())
    rng = random.Random(3)
    for _ in range(20):
        p, q, k = rng.randint(1, 6), rng.randint(1, 6), rng.randint(0, 3)
        d = Design(catalog=cat).place("cube").attach("cube", q, ("m1", p), twist=k)
        poses = model_of(d).fk(d.q_vector())
        for g in symmetry_group(cat["cube"]):
            who = "m2" if side == "child" else "m1"
            e = _relabelled(d, who, g)
            if who == "m1":  # the root's frame is F G^-1: its base pose says so
                e = e.set_root_pose("m1", np.array(d.roots[0][1]) @ _se3.inv(g.turn))
            new = model_of(e).fk(e.q_vector())
            i = model_of(d).index
            for ref, j in i.items():
                expect = poses[j] @ _se3.inv(g.turn) if ref.module == who else poses[j]
                assert np.allclose(new[model_of(e).index[ref]], expect, atol=1e-9)


def test_twist_rule_on_robmat_half_turn():
    """The explicit RobMAT symmetry: turned half a turn about its base axis with q1 -> q1 - pi, every link of the
    neighbours stays where it was."""
    t = robmat_half_turn()
    cat = test_catalog(t)
    g = symmetry_group(t)[1]
    G = _se3.rot_z_quarter(2)
    for port in (1, 2, 3):
        for k in range(4):
            d = Design(catalog=cat).place("robmat").attach("robmat", port, ("m1", 4), twist=k)
            d = d.set_joint_values({"J3_q1": 0.3, "J3_q2": -0.4, "J3_q3": 0.2})
            e = _relabelled(d, "m2", g)
            q = e.q_vector()
            q[model_of(e).axis_names.index("J3_q1")] -= np.pi
            a, b = model_of(d).fk(d.q_vector()), model_of(e).fk(q)
            for ref, j in model_of(d).index.items():
                want = a[j] @ _se3.inv(G) if (ref.module, ref.index) == ("m2", 0) else a[j]
                assert np.allclose(b[model_of(e).index[ref]], want, atol=1e-9), (port, k, ref)


# ------------------------------------------------------------------ same robot
def _shuffled(design: Design, seed: int, *, syms: bool = True) -> Design:
    """The same robot written differently: ids renamed, modules and connections reordered, connection ends
    swapped, and (``syms``) every non-root module relabelled by a random symmetry of its type."""
    rng = random.Random(seed)
    out = design
    if syms:
        for m in design.modules:
            if m.id in dict(design.roots):
                continue
            g = rng.choice(symmetry_group(design.catalog[m.type]))
            out = _relabelled(out, m.id, g)
    names = {m.id: f"x{i}_{rng.randint(0, 999)}" for i, m in enumerate(design.modules)}
    mods = [Module(names[m.id], m.type) for m in out.modules]
    rng.shuffle(mods)
    conns = []
    for c in out.connections:
        a, b = PortRef(names[c.a.module], c.a.port), PortRef(names[c.b.module], c.b.port)
        conns.append(Connection(*((b, a) if rng.random() < 0.5 else (a, b)), c.twist))
    rng.shuffle(conns)
    return Design(modules=tuple(mods), connections=tuple(conns), roots=tuple((names[r], T) for r, T in out.roots),
                  joint_values=tuple((names[m], v) for m, v in out.joint_values), catalog=design.catalog)


def test_renamed_and_reordered_is_the_same_robot():
    d = load(EX / "fig4_six_chain.json")
    e = _shuffled(d, 1)
    assert canonical_form(d).hash == canonical_form(e).hash
    assert same_robot(d, e).same
    ring = load(EX / "fig3b_ring.json")  # loops too
    assert same_robot(ring, _shuffled(ring, 2)).same
    assert same_robot(loop_design(), _shuffled(loop_design(), 3)).same


def test_joint_values_base_pose_and_edit_order_do_not_change_the_hash():
    d = load(EX / "fig5_platforms.json")
    moved = d.set_root_pose(d.roots[0][0], _se3.translation([1, 2, 3]) @ _se3.rot_z(0.7))
    q = d.with_q_vector(np.random.default_rng(0).uniform(-0.5, 0.5, d.n_axes))
    assert canonical_form(d).hash == canonical_form(moved).hash == canonical_form(q).hash
    res = same_robot(d, moved)
    assert res.same and any("base poses differ" in n for n in res.notes)
    # Built in another order: the same arm.
    a = Design().place("robmat").attach("robmat", 1, ("m1", 4)).attach("tool", 1, ("m1", 5))
    b = Design().place("robmat").attach("tool", 1, ("m1", 5)).attach("robmat", 1, ("m1", 4))
    assert canonical_form(a).hash == canonical_form(b).hash


def test_a_module_turned_by_a_symmetry_is_the_same_robot():
    cat = test_catalog(cube(), tool_auto())
    d = (Design(catalog=cat).place("cube").attach("cube", 3, ("m1", 1), twist=1).attach("cube", 5, ("m2", 2))
         .attach("tool", 1, ("m3", 1), twist=1))
    for i, g in enumerate(symmetry_group(cat["cube"])):
        e = _relabelled(d, "m2", g)
        assert same_robot(d, e).same, i
    e = _relabelled(d, "m4", symmetry_group(cat["tool"])[1])  # the tool turned half a turn: twist 1 -> 3
    assert e.connections[-1].twist == 3 and same_robot(d, e).same
    # With the built-in tool (symmetry 'none') twist 3 is another robot.
    plain = test_catalog(cube())
    d0 = Design(modules=d.modules, connections=d.connections, roots=d.roots, catalog=plain)
    e0 = Design(modules=e.modules, connections=e.connections, roots=e.roots, catalog=plain)
    assert not same_robot(d0, e0).same


def _polycube(cells, cat):
    """Cubes at integer cells, each attached to an earlier neighbour (a path through the cells)."""
    normals = {tuple(int(x) for x in n): i + 1 for i, (n, _) in enumerate(CUBE_FACES)}
    d = Design(catalog=cat).place("cube")
    for i in range(1, len(cells)):
        step = tuple(np.subtract(cells[i], cells[i - 1]))
        p = normals[step]
        q = normals[tuple(-x for x in step)]
        # Keep the new cube's axes parallel to the first: choose the twist that does.
        for k in range(4):
            e = d.attach("cube", q, (f"m{i}", p), twist=k)
            if np.allclose(model_of(e).fk(e.q_vector())[-1][:3, :3], np.eye(3), atol=1e-9):
                d = e
                break
    return d


def test_a_mirror_image_no_rotation_maps_is_not_the_same_robot():
    cat = test_catalog(cube())
    right = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (1, 1, 1)]
    left = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (1, 1, -1)]  # its mirror image in the plane z = 0
    a, b = _polycube(right, cat), _polycube(left, cat)
    pa = model_of(a).fk(a.q_vector())[:, :3, 3] / S
    pb = model_of(b).fk(b.q_vector())[:, :3, 3] / S
    assert np.allclose(pa, right) and np.allclose(pb, left)
    # Independently: no rotation of the 24 maps one path of cells onto the other (the chain reads the same
    # either way round only if reversed, which the root forbids; check both).
    rotations = [g.turn[:3, :3] for g in symmetry_group(cat["cube"])]
    for R in rotations:
        for order in (pb, pb[::-1]):
            assert not np.allclose((pa - pa[0]) @ R.T, order - order[0])
    res = same_robot(a, b)
    assert not res.same
    assert canonical_form(a, rooted=False).hash != canonical_form(b, rooted=False).hash
    # ...while a rotated copy is the same robot: the path turned a quarter turn about x.
    R = _se3.rot_x(np.pi / 2)[:3, :3]
    turned = [tuple(np.rint(R @ c).astype(int)) for c in right]
    assert same_robot(a, _polycube(turned, cat)).same


def test_the_root_is_part_of_the_robot():
    a = Design().place("robmat").attach("robmat", 1, ("m1", 4))
    b = Design().place("robmat").attach("robmat", 4, ("m1", 1))  # the same pair, welded at the other module
    res = same_robot(a, b)
    assert not res.same and "welded to the ground at a different module" in res.message
    assert canonical_form(a, rooted=False).hash == canonical_form(b, rooted=False).hash


def test_colonies():
    a = Design().place("robmat").attach("tool", 1, ("m1", 4)).place("platform", T_world_root=_se3.translation([1, 0, 0]))
    b = Design().place("platform").place("robmat", T_world_root=_se3.translation([0, 1, 0])).attach("tool", 1, ("m2", 4))
    assert same_robot(a, b).same
    c = Design().place("platform").place("robmat").attach("tool", 1, ("m2", 5))
    assert not same_robot(a, c).same


def test_differences_are_named():
    a = Design().place("robmat").attach("robmat", 1, ("m1", 4))
    assert "A has 2 robmat, B has 1 robmat" in same_robot(a, Design().place("robmat")).message
    b = Design().place("robmat").attach("robmat", 1, ("m1", 5))
    msg = same_robot(a, b).message
    assert "robmat port" in msg and not same_robot(a, b).same
    c = Design().place("robmat").attach("robmat", 1, ("m1", 4), twist=1)
    msg = same_robot(a, c).message
    assert "twist" in msg and "m1 port 4 to m2 port 1" in msg


def test_canonical_design_is_the_same_robot_and_a_fixed_point():
    for name in ("fig3b_ring", "fig4_four_chain", "fig5_platforms"):
        d = load(EX / f"{name}.json")
        cd = canonical_design(d)
        assert same_robot(d, cd).same
        assert canonical_design(cd).connections == cd.connections


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree_designs(max_modules=7, max_molecules=2), st.integers(0, 10**6))
def test_random_designs_keep_their_hash_when_rewritten(d, seed):
    assert canonical_form(d).hash == canonical_form(_shuffled(d, seed, syms=False)).hash


SYM_CAT = test_catalog(cube(), tile(name="tile2"), tool_auto())


@st.composite
def symmetric_trees(draw, max_modules=6, types=("cube", "cube", "tile2", "tool")):
    """Random trees of symmetric types, built with the editor's attach."""
    d = Design(catalog=SYM_CAT).place(draw(st.sampled_from(["cube", "tile2"])))
    for _ in range(draw(st.integers(0, max_modules - 1))):
        hosts = [m.id for m in d.modules if d.free_ports(m.id)]
        if not hosts:
            break
        host = draw(st.sampled_from(hosts))
        t = draw(st.sampled_from(types))
        try:
            d = d.attach(t, draw(st.sampled_from(SYM_CAT[t].port_numbers)), (host, draw(st.sampled_from(d.free_ports(host)))),
                         twist=draw(st.sampled_from([0, 2])))
        except Exception:
            pass
    return d


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(symmetric_trees(), st.integers(0, 10**6))
def test_random_symmetric_designs_keep_their_hash_when_relabelled(d, seed):
    e = _shuffled(d, seed)
    assert canonical_form(d).hash == canonical_form(e).hash
    assert canonical_form(d, rooted=False).hash == canonical_form(e, rooted=False).hash


# ------------------------------------------------------------------------ CLI
def run(*args):
    p = subprocess.run([sys.executable, "-m", "designer.cli", *map(str, args)], capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


def test_cli_same_and_canonical(tmp_path):
    from designer.core import design_document, dumps

    d = load(EX / "fig4_four_chain.json")
    other = tmp_path / "shuffled.json"
    other.write_text(dumps(design_document(_shuffled(d, 5))))
    code, out, err = run("same", EX / "fig4_four_chain.json", other)
    assert code == 0 and out.startswith("same robot"), err
    code, out, _ = run("same", EX / "fig4_four_chain.json", EX / "fig4_six_chain.json")
    assert code == 1 and "A has 4 robmat, B has 6 robmat" in out
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    code, _, err = run("same", bad, other)
    assert code == 2 and "not valid JSON" in err and "Traceback" not in err
    code, out, err = run("canonical", other, "-o", tmp_path / "c.json")
    assert code == 0, err
    res = json.loads(out)
    assert res["hash"] == canonical_form(d).hash and len(res["hash"]) == 16
    assert same_robot(load(tmp_path / "c.json"), d).same
