"""Reconfiguration plans (issue 21): the fewest steps, checked against a brute force over edit sequences;
relabelled copies; the example pairs; every intermediate state feasible by the physics code; plan.json."""

from __future__ import annotations

import dataclasses
import json
import random
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from designer.core import builtin_catalog
from designer.explore import canonical_hash
from designer.explore._canonical import Assembly, assembly_form
from designer.explore._plan import plan, plan_document, structural_plan
from designer.formats import load
from designer.model import Connection, Design, Module, PortRef
from designer.physics import collisions, load_ratios

from .strategies import tree_designs
from .test_canonical import one_link_type, test_catalog

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"


def ex(name: str) -> Design:
    return load(EX / f"{name}.json")


# ------------------------------------------------------------------ small catalogs for the brute force
# "tri": three side faces of a cube (+x, +y, -x), genderless, twists 0 and 2; its geometry gives it a
# half turn about y (ports 1 and 3 swap). "tee" / "stick": gendered (a male plug, female sockets).
TRI = one_link_type("tri", [((1, 0, 0), (0, 0, 1)), ((0, 1, 0), (0, 0, 1)), ((-1, 0, 0), (0, 0, 1))],
                    twists=(0, 2))
TEE = one_link_type("tee", [((0, 0, -1), (1, 0, 0)), ((1, 0, 0), (0, 0, 1)), ((-1, 0, 0), (0, 0, 1))],
                    genders=["male", "female", "female"], twists=(0, 2))
STICK = one_link_type("stick", [((0, 0, -1), (1, 0, 0)), ((0, 0, 1), (1, 0, 0))], genders=["male", "female"],
                      twists=(0, 2))
CAT_TRI = test_catalog(TRI)
CAT_GENDER = test_catalog(TEE, STICK)


def make(cat, types: list[str], conns: list[tuple[int, int, int, int, int]]) -> Design:
    """A design straight from its structure (module i is m{i+1}, module 0 the root): no geometry asked."""
    mods = tuple(Module(f"m{i + 1}", t) for i, t in enumerate(types))
    cs = tuple(Connection(PortRef(f"m{a + 1}", p), PortRef(f"m{b + 1}", q), k) for a, p, b, q, k in conns)
    eye = tuple(tuple(float(i == j) for j in range(4)) for i in range(4))
    return Design(modules=mods, connections=cs, roots=(("m1", eye),), catalog=cat)


# ------------------------------------------------------------------ the brute force
State = tuple  # (types: tuple of (id, type)), conns: frozenset of (id, port, id, port, twist))


def _hash(cat, types: dict, conns) -> str:
    if not types:
        return "empty"
    ids = sorted(types, key=lambda m: (m != "r", m))
    idx = {m: i for i, m in enumerate(ids)}
    asm = Assembly([types[m] for m in ids], [(idx[a], p, idx[b], q, k) for a, p, b, q, k in conns], [0])
    return assembly_form(asm, cat).hash


def _connected(types: dict, conns) -> bool:
    if not types:
        return True
    adj = {m: set() for m in types}
    for a, _, b, _, _ in conns:
        adj[a].add(b)
        adj[b].add(a)
    seen, stack = {"r"}, ["r"]
    while stack:
        for y in adj[stack.pop()]:
            if y not in seen:
                seen.add(y)
                stack.append(y)
    return len(seen) == len(types)


def _moves(cat, types: dict, conns, max_modules: int):
    """Every state one step of the edit model away (place, attach, connect, disconnect, detach, remove)."""
    if not types:
        for t in cat.names:
            if cat[t].role == "module" and t in ("tri", "tee", "stick"):
                yield {"r": t}, frozenset()
        return
    used = {(a, p) for a, p, _, _, _ in conns} | {(b, q) for _, _, b, q, _ in conns}
    free = [(m, p) for m in sorted(types) for p in cat[types[m]].port_numbers if (m, p) not in used]
    twists = [0, 2]

    def mate(t1, p1, t2, p2):
        return cat.genders_mate(cat[t1].port(p1).gender, cat[t2].port(p2).gender)

    if len(types) < max_modules:
        new = f"x{len(types)}"
        while new in types:
            new += "'"
        for m, p in free:
            for t in ("tri", "tee", "stick"):
                if t not in cat:
                    continue
                for q in cat[t].port_numbers:
                    if not mate(types[m], p, t, q):
                        continue
                    for k in twists:
                        yield {**types, new: t}, conns | {(m, p, new, q, k)}
    for i, (m, p) in enumerate(free):
        for n, q in free[i + 1:]:
            if n == m or not mate(types[m], p, types[n], q):
                continue
            for k in twists:
                yield types, conns | {(m, p, n, q, k)}
    for e in conns:
        rest = conns - {e}
        if _connected(types, rest):
            yield types, rest
            continue
        for lone in (e[0], e[2]):
            if lone != "r" and not any(lone in (c[0], c[2]) for c in rest):
                t2 = dict(types)
                del t2[lone]
                if _connected(t2, rest):
                    yield t2, rest
    if len(types) == 1 and not conns:
        yield {}, frozenset()


def brute_force_distance(cat, A: Design | None, B: Design, max_modules: int, limit: int) -> int | None:
    """The fewest steps from A to B over every edit sequence whose states have at most ``max_modules``
    modules (same robot = same rooted canonical hash), or None if more than ``limit``. Every move of the
    edit model has its inverse among the moves (attach/detach, connect/disconnect, place/remove), so the
    search runs breadth-first from both ends, a level at a time from the smaller frontier."""
    def state_of(d):
        if d is None or not d.modules:
            return {}, frozenset()
        ren = {d.roots[0][0]: "r"}
        for m in d.modules:
            ren.setdefault(m.id, f"a{len(ren)}")
        return ({ren[m.id]: m.type for m in d.modules},
                frozenset((ren[c.a.module], c.a.port, ren[c.b.module], c.b.port, c.twist) for c in d.connections))

    memo: dict = {}

    def h(types, conns):
        key = (tuple(sorted(types.items())), conns)
        if key not in memo:
            memo[key] = _hash(cat, types, conns)
        return memo[key]

    ends = [state_of(A), state_of(B)]
    dist = [{h(*ends[0]): 0}, {h(*ends[1]): 0}]
    frontier = [[ends[0]], [ends[1]]]
    if set(dist[0]) & set(dist[1]):
        return 0
    depth = [0, 0]
    while frontier[0] and frontier[1] and depth[0] + depth[1] < limit:
        side = 0 if len(frontier[0]) <= len(frontier[1]) else 1
        other = dist[1 - side]
        nxt = []
        best = None
        for types, conns in frontier[side]:
            for t2, c2 in _moves(cat, types, conns, max_modules):
                k = h(t2, c2)
                if k in other:
                    total = depth[side] + 1 + other[k]
                    best = total if best is None else min(best, total)
                if k not in dist[side]:
                    dist[side][k] = depth[side] + 1
                    nxt.append((t2, c2))
        depth[side] += 1
        if best is not None:
            return best if best <= limit else None
        frontier[side] = nxt
    return None


def random_design(cat, rng: random.Random, n_max: int, loops: bool = True) -> Design:
    """A random molecule of up to n_max modules from cat's test types (structure only)."""
    names = [t for t in ("tri", "tee", "stick") if t in cat]
    types = {"r": rng.choice(names)}
    conns: set = set()
    for _ in range(rng.randint(0, n_max - 1) + (1 if loops else 0)):
        opts = [s for s in _moves(cat, types, frozenset(conns), n_max)
                if len(s[1]) > len(conns)]  # docking moves only
        if not opts:
            break
        types, c2 = rng.choice(opts)
        conns = set(c2)
    ids = sorted(types, key=lambda m: (m != "r", m))
    idx = {m: i for i, m in enumerate(ids)}
    return make(cat, [types[m] for m in ids], [(idx[a], p, idx[b], q, k) for a, p, b, q, k in conns])


@pytest.mark.parametrize("cat,seed", [(CAT_TRI, s) for s in range(16)] + [(CAT_GENDER, s) for s in range(12)])
def test_plan_length_is_the_brute_force_minimum(cat, seed):
    rng = random.Random(seed)
    A = random_design(cat, rng, 3 if seed % 2 else 4)
    B = random_design(cat, rng, 4 if seed % 2 else 3)
    p = structural_plan(A, B)
    assert p.feasible and p.exact
    assert canonical_hash(p.final) == canonical_hash(B)
    n = max(len(A.modules), len(B.modules))
    bf = brute_force_distance(cat, A, B, max_modules=n + 1, limit=p.length)
    assert bf == p.length, (A, B, [s.describe() for s in p.steps])


@pytest.mark.parametrize("seed", range(4))
def test_from_empty_is_the_brute_force_minimum(seed):
    rng = random.Random(100 + seed)
    B = random_design(CAT_TRI, rng, 4)
    p = structural_plan(None, B)
    assert p.length == brute_force_distance(CAT_TRI, None, B, max_modules=4, limit=p.length)


def test_the_brute_force_finds_a_reroute_the_rooted_sub_assembly_misses():
    """A: root -1/1- x -2/3- y (a chain). B: root -3/3- y -2/3- x... with the x-y connector kept: connect y
    to the root first (a loop), then undock x from the root: 2 steps, where keeping only the common
    rooted sub-assembly (the root) would take 4."""
    A = make(CAT_TRI, ["tri", "tri", "tri"], [(0, 1, 1, 1, 0), (1, 2, 2, 3, 0)])
    B = make(CAT_TRI, ["tri", "tri", "tri"], [(0, 2, 2, 1, 0), (1, 2, 2, 3, 0)])
    p = structural_plan(A, B)
    assert brute_force_distance(CAT_TRI, A, B, max_modules=4, limit=p.length) == p.length
    assert p.kept_connectors >= 1 and p.length == 2
    assert [s.action for s in p.steps] == ["connect", "disconnect"]


def test_a_reroute_through_the_roots_symmetry_is_found():
    """A chain hanging from the root's port 1 whose first connector turns a half turn in B. Keeping the
    chain's two connectors in place cannot be ordered (the chain would float), but the root's own half
    turn maps B's port 1 onto A's free port 3: dock the chain's far end there, then undock the near end.
    The planner used to tell mappings apart by the connectors they keep alone, so it never tried the
    root's half turn and rebuilt everything in 6 steps."""
    A = make(CAT_TRI, ["tri"] * 4, [(0, 1, 1, 3, 0), (1, 1, 2, 3, 0), (2, 1, 3, 3, 0)])
    B = make(CAT_TRI, ["tri"] * 4, [(0, 1, 1, 3, 2), (1, 1, 2, 3, 0), (2, 1, 3, 3, 0)])
    p = structural_plan(A, B)
    assert [s.action for s in p.steps] == ["connect", "disconnect"] and p.exact
    assert brute_force_distance(CAT_TRI, A, B, max_modules=5, limit=p.length) == p.length == p.structural_length


def test_a_best_mapping_no_order_can_do_does_not_set_the_fewest_steps():
    """platform -1/2- robmat -1/2- robmat, where B turns the first connector a quarter turn. Keeping the
    robmat-robmat connector is the mapping that keeps most (bound: 2 steps), but no order does it: the
    pair would float. Found by the hypothesis test below; the fewest steps are 4, and fewest_steps says so."""
    def chain(k):
        return Design(modules=(Module("m1", "platform"), Module("m2", "robmat"), Module("m3", "robmat")),
                      connections=(Connection(PortRef("m1", 1), PortRef("m2", 2), k),
                                   Connection(PortRef("m2", 1), PortRef("m3", 2), 1)),
                      roots=(("m1", tuple(tuple(float(i == j) for j in range(4)) for i in range(4))),),
                      catalog=builtin_catalog())
    p, q = structural_plan(chain(0), chain(1)), structural_plan(chain(1), chain(0))
    assert p.length == q.length == p.structural_length == 4 and p.exact
    assert [s.action for s in p.steps] == ["detach", "detach", "attach", "attach"]


def relabelled(d: Design, rng: random.Random, symmetric: bool = True) -> Design:
    """The same robot: module ids renamed and shuffled, connections reordered and their ends swapped, and
    each module relabelled by a random symmetry of its type."""
    from designer.explore import symmetry_group

    ids = [m.id for m in d.modules]
    new = {m: f"q{n}" for m, n in zip(ids, rng.sample(range(100), len(ids)))}
    sym = {m: (rng.choice(symmetry_group(d.type_of(m))) if symmetric else None) for m in ids}

    def port(ref):
        g = sym[ref.module]
        return (g.perm[ref.port] if g else ref.port), (g.add.get(ref.port, 0) if g else 0)

    conns = []
    for c in d.connections:
        (pa, ka), (pb, kb) = port(c.a), port(c.b)
        a, b = PortRef(new[c.a.module], pa), PortRef(new[c.b.module], pb)
        if rng.random() < 0.5:
            a, b = b, a
        conns.append(Connection(a, b, (c.twist + ka + kb) % 4))
    rng.shuffle(conns)
    root = d.roots[0][0]
    mods = [Module(new[m.id], m.type) for m in d.modules]
    first, rest = [m for m in mods if m.id == new[root]], [m for m in mods if m.id != new[root]]
    rng.shuffle(rest)
    return dataclasses.replace(d, modules=tuple(first + rest), connections=tuple(conns),
                               roots=((new[root], d.roots[0][1]),),
                               joint_values=tuple((new[m], v) for m, v in d.joint_values))


@pytest.mark.parametrize("seed", range(6))
def test_relabelled_and_reordered_targets_give_the_same_length(seed):
    rng = random.Random(200 + seed)
    A = random_design(CAT_TRI, rng, 4)
    B = random_design(CAT_TRI, rng, 4)
    B2 = relabelled(B, rng)
    assert canonical_hash(B2) == canonical_hash(B)
    assert structural_plan(A, B2).length == structural_plan(A, B).length
    assert structural_plan(relabelled(A, rng), B).length == structural_plan(A, B).length


# ------------------------------------------------------------------ the examples, with the physics
def assert_every_state_feasible(p, meshes=None):
    for s in p.steps:
        d = s.design
        if not d.modules:
            continue
        assert len(d.molecules) == 1, f"step {s.describe()}: something floats"
        assert not collisions(d, meshes=meshes), s.describe()
        r = load_ratios(d)
        assert not (r[~(r != r)] > 1.0).any(), s.describe()


def test_a_design_to_itself_is_empty():
    for name in ("fig4_two_chain", "fig3b_ring", "fig5_platforms"):
        d = ex(name)
        p = plan(d, d)
        assert p.feasible and p.length == 0 and p.steps == []
        # and to a relabelled copy of itself
        assert plan(d, relabelled(d, random.Random(1), symmetric=False)).length == 0


def test_two_chain_to_four_chain_is_two_attaches():
    p = plan(ex("fig4_two_chain"), ex("fig4_four_chain"))
    assert p.feasible and [s.action for s in p.steps] == ["attach", "attach"]
    assert p.kept_connectors == 1
    assert_every_state_feasible(p)
    # each step names the module, its port, the port it docks to, the twist and the sides' genders
    first = p.steps[0].as_dict()
    assert first["module_type"] == "robmat" and first["port"] in range(1, 7) and first["to"]["port"] in range(1, 7)
    assert first["twist"] in range(4) and first["genders"] == {"module_port": "genderless", "to_port": "genderless"}
    assert first["male_side"] is None
    back = plan(ex("fig4_four_chain"), ex("fig4_two_chain"))
    assert [s.action for s in back.steps] == ["detach", "detach"]


def test_fig3b_ring_from_empty():
    """The ring has 4 modules and 4 connectors, one of which closes the loop L2-L3-L7-L6. From empty,
    one module is placed (the root: a step, no connector), each of the other 3 arrives by an attach (one
    connector each: nothing may float, so each docks to the molecule as it comes), and the 4th connector
    joins two modules already there: a connect of its own. 1 + 3 + 1 = 5, and no plan is shorter: every
    connector of B is docked once (4 steps) and the root must be put down (1)."""
    p = plan(None, ex("fig3b_ring"))
    assert p.feasible
    assert p.counts() == {"place": 1, "attach": 3, "connect": 1, "disconnect": 0, "detach": 0, "remove": 0}
    assert [s.action for s in p.steps][0] == "place" and p.steps[-1].action == "connect"
    assert p.steps[-1].note == "closes a loop"
    assert_every_state_feasible(p)


def weak_robmat() -> dict:
    """The RobMAT type with a torque limit of 1 mN m on every axis (it cannot hold even one other module)."""
    from designer.model import builtin_catalog

    weak = builtin_catalog()["robmat"].model_dump(mode="json")
    for axis in weak["joints"][0]["axes"]:
        axis["effort"] = 1e-3
    return weak


def test_infeasible_step_is_named(tmp_path):
    """With a torque limit no pose can satisfy, the plan is infeasible and names the step and the reason;
    the command exits 1."""
    from designer.model import builtin_catalog

    cat = builtin_catalog()
    weak_cat = cat.with_types([type(cat["robmat"]).model_validate(weak_robmat())])
    B = dataclasses.replace(ex("fig4_four_chain"), catalog=weak_cat)
    p = plan(None, B)
    assert not p.feasible and p.steps == []
    assert p.failure["step"] >= 1 and "torque limit" in p.failure["reason"], p.failure
    catalog = tmp_path / "weak.json"
    catalog.write_text(json.dumps({"format": "modular-designer/catalog", "version": 1, "types": [weak_robmat()]}))
    r = subprocess.run([sys.executable, "-m", "designer.cli", "plan", "--from-empty", str(EX / "fig4_four_chain.json"),
                        "--catalog", str(catalog)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 1, r.stderr
    assert "no feasible plan: step" in r.stderr and "torque limit" in r.stderr
    doc = json.loads(r.stdout)
    assert doc["feasible"] is False and doc["failure"]["reason"]
    jsonschema.validate(doc, json.loads((ROOT / "schemas" / "plan.schema.json").read_text()))


# ------------------------------------------------------------------ plan.json and the command
def test_plan_json_follows_the_schema_and_exit_codes(tmp_path):
    schema = json.loads((ROOT / "schemas" / "plan.schema.json").read_text())
    out = tmp_path / "plan.json"
    r = subprocess.run([sys.executable, "-m", "designer.cli", "plan", str(EX / "fig4_two_chain.json"),
                        str(EX / "fig4_four_chain.json"), "-o", str(out)], capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    jsonschema.validate(doc, schema)
    assert doc["length"] == 2 and doc["counts"]["attach"] == 2 and doc["feasible"]
    r = subprocess.run([sys.executable, "-m", "designer.cli", "plan", "--from-empty", str(EX / "fig3b_ring.json")],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    jsonschema.validate(doc, schema)
    assert doc["length"] == 5 and doc["from"]["hash"] is None
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    r = subprocess.run([sys.executable, "-m", "designer.cli", "plan", str(bad), str(EX / "fig3b_ring.json")],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "bad.json" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "designer.cli", "plan", str(EX / "fig3b_ring.json")],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "--from-empty" in r.stderr


def test_plan_document_round_trip():
    schema = json.loads((ROOT / "schemas" / "plan.schema.json").read_text())
    p = plan(ex("fig4_four_chain"), ex("fig3b_ring"))
    doc = plan_document(p, "a.json", "b.json")
    jsonschema.validate(doc, schema)
    assert json.loads(json.dumps(doc)) == doc
    assert [s["action"] for s in doc["steps"]].count("connect") == 1
    assert doc["length"] == doc["fewest_steps"] == len(doc["steps"])


def test_a_robot_is_taken_apart_in_its_own_surroundings_and_built_in_the_targets():
    """fig5_platforms stands on a floor 85 mm below its platform, its legs hanging; the ring's floor is
    'auto' (under its root module). Taking the walker apart under the ring's floor would put its legs through
    that floor at the first step; in its own surroundings every step is feasible. The roots' types differ
    (platform, robmat): 8 detaches, remove, place, 3 attaches, 1 connect."""
    A, B = ex("fig5_platforms"), ex("fig3b_ring")
    p = plan(A, B)
    assert p.feasible, p.failure
    actions = [s.action for s in p.steps]
    assert actions == ["detach"] * 8 + ["remove", "place"] + ["attach"] * 3 + ["connect"]
    assert all(s.design.env == A.env for s in p.steps[:8])
    assert all(s.design.env == B.env for s in p.steps[9:])
    assert_every_state_feasible(p)


def test_bad_input_is_refused_naming_what(tmp_path):
    """A colony (two molecules) is not planned: the message says so; an empty target likewise; exit 2."""
    from designer.formats import design_document, dumps
    from designer.model import DesignerError

    far = np.eye(4)
    far[0, 3] = 0.5
    colony = ex("fig4_two_chain").place("robmat", module_id="far", T_world_root=far)
    with pytest.raises(DesignerError, match="2 molecules"):
        plan(None, colony)
    with pytest.raises(DesignerError, match="no modules"):
        plan(ex("fig4_two_chain"), Design())
    f = tmp_path / "colony.json"
    f.write_text(dumps(design_document(colony)))
    r = subprocess.run([sys.executable, "-m", "designer.cli", "plan", str(EX / "fig4_two_chain.json"), str(f)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "2 molecules" in r.stderr and "Traceback" not in r.stderr


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree_designs(max_modules=5, types=("robmat", "robmat", "platform")),
       tree_designs(max_modules=5, types=("robmat", "robmat", "platform")), st.randoms(use_true_random=False))
def test_plan_invariants_on_random_trees(A, B, rng):
    """Every move has its inverse, so A -> B and B -> A take as many steps; the plan ends at B; a relabelled
    B changes nothing; each state is one molecule; the length is m_A + m_B - 2 * kept (+2 for a new root)."""
    p, q = structural_plan(A, B), structural_plan(B, A)
    assert p.feasible and q.feasible
    assert p.length == q.length == p.structural_length
    assert canonical_hash(p.final) == canonical_hash(B)
    assert structural_plan(A, relabelled(B, rng, symmetric=False)).length == p.length
    same_root = A.type_of(A.roots[0][0]).name == B.type_of(B.roots[0][0]).name
    extra = 0 if same_root and p.counts()["remove"] == 0 else 2
    assert p.length == len(A.connections) + len(B.connections) - 2 * p.kept_connectors + extra
    assert all(len(s.design.molecules) <= 1 for s in p.steps)
