"""Enumeration (issue 10): counts against an independent brute force, each robot once, the CLI.

The brute force builds every labelled tree (root module 0, modules attached
one after another at every free port, by every port, with every allowed
twist) and deduplicates it twice: by the canonical hash, and by a slower
check that uses neither the canonical form nor the enumeration: networkx
finds the module bijections (types and root kept), and a backtracking
search looks for one symmetry per module that maps every connection's ports
and twist (``twist + add_a + add_b``) onto the other's.
"""

from __future__ import annotations

import json
import subprocess
import sys

import networkx as nx
import pytest
from networkx.algorithms import isomorphism as iso

from designer.core import builtin_catalog, load
from designer.explore import (
    canonical_form,
    count_robots,
    enumerate_robots,
    symmetry_group,
)
from designer.explore._canonical import Assembly, assembly_form
from designer.explore._enumerate import assembly_design
from designer.physics import collisions

from .test_canonical import cube, gendered_types, test_catalog, tile, tool_auto


# ------------------------------------------------------------- brute force
def labelled_trees(cat, types, n_max, twists=(0, 1, 2, 3), root_types=None):
    """Every labelled tree of 1..n_max modules: (types, conns) with conns (parent, port, child, port, twist)."""
    out = {1: [((t,), ()) for t in (root_types or types)]}
    for n in range(2, n_max + 1):
        level = []
        for ts, cs in out[n - 1]:
            used = {(a, p) for a, p, _, _, _ in cs} | {(b, q) for _, _, b, q, _ in cs}
            for m, tm in enumerate(ts):
                for p in cat[tm].port_numbers:
                    if (m, p) in used:
                        continue
                    for u in types:
                        for q in cat[u].port_numbers:
                            sa, sb = cat[tm].port(p), cat[u].port(q)
                            if (sa.connector, sa.size) != (sb.connector, sb.size) or not cat.genders_mate(sa.gender, sb.gender):
                                continue
                            for k in twists:
                                if k in cat[tm].twists and k in cat[u].twists:
                                    level.append((ts + (u,), cs + ((m, p, n - 1, q, k),)))
        out[n] = level
    return out


def by_hash(cat, trees, rooted=True):
    return {assembly_form(Assembly(list(ts), list(cs), [0]), cat, rooted=rooted).hash for ts, cs in trees}


def _graph(ts, cs, rooted):
    g = nx.Graph()
    for i, t in enumerate(ts):
        g.add_node(i, type=t, root=rooted and i == 0)
    for a, p, b, q, k in cs:
        g.add_edge(a, b, ends={a: p, b: q}, twist=k)
    return g


def same_under_symmetries(A, B, groups, rooted=True) -> bool:
    """The slow check: is there a module bijection and one symmetry per module mapping tree A onto tree B?"""
    ga, gb = _graph(*A, rooted), _graph(*B, rooted)
    matcher = iso.GraphMatcher(ga, gb, node_match=lambda x, y: x["type"] == y["type"] and x["root"] == y["root"])
    for sigma in matcher.isomorphisms_iter():
        order = list(nx.bfs_tree(ga, next(iter(ga.nodes))).nodes) if len(ga) else []
        chosen = {}

        def fits(m, g):
            for c in ga.neighbors(m):
                if c not in chosen and c != m:
                    continue
                ea, eb = ga.edges[m, c], gb.edges[sigma[m], sigma[c]]
                if g.perm[ea["ends"][m]] != eb["ends"][sigma[m]]:
                    return False
                h = chosen[c]
                if h.perm[ea["ends"][c]] != eb["ends"][sigma[c]]:
                    return False
                if (ea["twist"] + g.add[ea["ends"][m]] + h.add[ea["ends"][c]]) % 4 != eb["twist"]:
                    return False
            return True

        def search(i):
            if i == len(order):
                return True
            m = order[i]
            for g in groups(ga.nodes[m]["type"]):
                if fits(m, g):
                    chosen[m] = g
                    if search(i + 1):
                        return True
                    del chosen[m]
            return False

        if search(0):
            return True
    return False


def by_isomorphism(cat, trees, rooted=True) -> int:
    """How many classes the slow check finds (buckets by types and degrees, then pairwise)."""
    cache = {}

    def groups(t):
        if t not in cache:
            cache[t] = symmetry_group(cat[t])
        return cache[t]

    reps: dict = {}
    for ts, cs in trees:
        deg = [0] * len(ts)
        for a, _, b, _, _ in cs:
            deg[a] += 1
            deg[b] += 1
        key = (tuple(sorted(ts)), tuple(sorted(deg)), ts[0] if rooted else None)
        bucket = reps.setdefault(key, [])
        if not any(same_under_symmetries((ts, cs), r, groups, rooted) for r in bucket):
            bucket.append((ts, cs))
    return sum(len(b) for b in reps.values())


def brute_counts(cat, types, n_max, *, twists=(0, 1, 2, 3), rooted=True, slow=False, collision_free=False):
    trees = labelled_trees(cat, types, n_max, twists)
    out, out_slow = {}, {}
    for n, level in trees.items():
        if collision_free:
            level = [tr for tr in level if not collisions(assembly_design(tr[0], tr[1], cat))]
        out[n] = len(by_hash(cat, level, rooted))
        if slow:
            out_slow[n] = by_isomorphism(cat, level, rooted)
    return out, out_slow


CASES = {
    # name: (catalog, types, N for the hash check, N for the slow check, twists)
    "robmat, twist 0": (builtin_catalog(), ["robmat"], 3, 2, (0,)),
    "robmat, all twists": (builtin_catalog(), ["robmat"], 2, 2, (0, 1, 2, 3)),
    "robmat + tool, twist 0": (builtin_catalog(), ["robmat", "tool"], 3, 2, (0,)),
    "robmat + symmetric tool": (test_catalog(tool_auto()), ["robmat", "tool"], 2, 2, (0, 1, 2, 3)),
    "cube (24 rotations)": (test_catalog(cube()), ["cube"], 3, 2, (0, 1, 2, 3)),
    "cube without symmetry": (test_catalog(cube("none")), ["cube"], 2, 2, (0, 1, 2, 3)),
    "tile (8 rotations, twists 0/2)": (test_catalog(tile()), ["tile"], 4, 3, (0, 2)),
    "tile without symmetry": (test_catalog(tile("none")), ["tile"], 3, 2, (0, 2)),
    "genders: tee + stick": (test_catalog(*gendered_types()), ["tee", "stick"], 4, 3, (0, 1, 2, 3)),
    "genders, no symmetry": (test_catalog(*gendered_types("none")), ["tee", "stick"], 3, 2, (0, 1, 2, 3)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_counts_match_the_brute_force(case):
    cat, types, n, n_slow, twists = CASES[case]
    tw = "all" if twists == (0, 1, 2, 3) else (0 if twists == (0,) else twists)
    got = count_robots(cat, types, n, twists=tw)
    want, _ = brute_counts(cat, types, n, twists=twists)
    assert got == want, (case, got, want)
    got_small = {k: v for k, v in got.items() if k <= n_slow}
    by_hash_small = {k: v for k, v in want.items() if k <= n_slow}
    _, slow = brute_counts(cat, types, n_slow, twists=twists, slow=True)
    assert slow == by_hash_small == got_small, (case, slow, by_hash_small)


@pytest.mark.parametrize("case", ["robmat + tool, twist 0", "tile (8 rotations, twists 0/2)", "genders: tee + stick"])
def test_unrooted_counts_match_the_brute_force(case):
    cat, types, n, n_slow, twists = CASES[case]
    n = min(n, 3)
    tw = "all" if twists == (0, 1, 2, 3) else (0 if twists == (0,) else twists)
    got = count_robots(cat, types, n, twists=tw, rooted=False)
    want, slow = brute_counts(cat, types, n, twists=twists, rooted=False, slow=n <= n_slow)
    assert got == want
    if slow:
        assert slow == want


def test_known_counts():
    """Small counts worked out by hand (docs/exploration.md)."""
    cat = builtin_catalog()
    assert count_robots(cat, ["robmat"], 2) == {1: 1, 2: 144}  # 6 x 6 ports x 4 twists, the root distinguished
    assert count_robots(cat, ["robmat"], 2, rooted=False) == {1: 1, 2: 84}  # (36 + 6) / 2 port pairs x 4
    assert count_robots(cat, ["robmat", "tool"], 2) == {1: 2, 2: 196}  # 144 + 24 + 24 + 4
    # A tree of cubes: every twist is undone by turning a cube about its connector, so twist 0 changes nothing;
    # two cubes: one robot; three: a chain from the root, straight or bent, or the root between two, on
    # opposite or adjacent faces (4); free of the root, straight or bent (2).
    c = test_catalog(cube())
    assert count_robots(c, ["cube"], 3) == count_robots(c, ["cube"], 3, twists=0) == {1: 1, 2: 1, 3: 4}
    assert count_robots(c, ["cube"], 3, rooted=False) == {1: 1, 2: 1, 3: 2}


def test_each_robot_once_with_its_own_hash_and_a_valid_design(tmp_path):
    from designer.core import design_document, dumps

    cat = test_catalog(tool_auto())
    seen = set()
    for r in enumerate_robots(cat, ["robmat", "tool"], 3, twists=0):
        assert r.hash not in seen
        seen.add(r.hash)
        d = r.design(cat)
        assert canonical_form(d).hash == r.hash
        assert all(c.twist == 0 for c in d.connections)  # written in a labelling with the allowed twists
    assert len(seen) == sum(count_robots(cat, ["robmat", "tool"], 3, twists=0).values())
    f = tmp_path / "d.json"
    f.write_text(dumps(design_document(d)))
    assert canonical_form(load(f, catalog=cat)).hash == r.hash  # it loads with every editor check


def test_restricted_twists_with_symmetric_types_are_written_with_allowed_twists():
    """With the symmetric tool, twist 2 is the same connection as twist 0: --twists 0 keeps it, written as 0."""
    cat = test_catalog(tool_auto())
    robots = list(enumerate_robots(cat, ["robmat", "tool"], 2, twists=0))
    assert all(c[4] == 0 for r in robots for c in r.conns)
    assert len(robots) == sum(brute_counts(cat, ["robmat", "tool"], 2, twists=(0,))[0].values())


def test_collision_free_matches_the_brute_force():
    cat = builtin_catalog()
    got = count_robots(cat, ["robmat"], 3, twists=0, collision_free=True)
    want, _ = brute_counts(cat, ["robmat"], 3, twists=(0,), collision_free=True)
    assert got == want
    assert got[3] < 1620  # some three-module assemblies interpenetrate at home pose
    for r in enumerate_robots(cat, ["robmat"], 3, twists=0, collision_free=True):
        assert not collisions(r.design(cat))


def test_type_limits_and_root_types():
    cat = builtin_catalog()
    robots = list(enumerate_robots(cat, ["robmat", "tool"], 3, twists=0, max_counts={"tool": 1}, root_types=["robmat"]))
    assert all(r.types[0] == "robmat" and r.types.count("tool") <= 1 for r in robots)
    everything = list(enumerate_robots(cat, ["robmat", "tool"], 3, twists=0))
    keep = {r.hash for r in everything if r.types[0] == "robmat" and r.types.count("tool") <= 1}
    assert {r.hash for r in robots} == keep


# ------------------------------------------------------------------------ CLI
def run(*args):
    p = subprocess.run([sys.executable, "-m", "designer.cli", *map(str, args)], capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


def test_cli_enumerate(tmp_path):
    code, out, err = run("enumerate", "--types", "robmat,tool", "--max-modules", "3", "--twists", "0", "--count")
    assert code == 0, err
    assert json.loads(out) == {"counts": {"1": 2, "2": 49, "3": 2205}}
    f = tmp_path / "robots.jsonl"
    code, out, err = run("enumerate", "--types", "robmat", "--max-modules", "2", "-o", f)
    assert code == 0, err
    lines = [json.loads(x) for x in f.read_text().splitlines()]
    assert len(lines) == 145 and len({x["hash"] for x in lines}) == 145
    assert {"hash", "design", "metrics", "modules"} <= set(lines[0])
    d = load(json.dumps(lines[-1]["design"]))
    assert canonical_form(d).hash == lines[-1]["hash"] and lines[-1]["metrics"]["modules"] == len(d.modules) == 2
    code, _, err = run("enumerate", "--types", "nope", "--max-modules", "2")
    assert code == 2 and "unknown module type 'nope'" in err
    code, _, err = run("enumerate", "--types", "robmat", "--max-modules", "0")
    assert code == 2


def port_labelled_counts(n_max, type_ports: dict[str, int], twists: int) -> dict[int, int]:
    """Rooted trees of genderless types without symmetry, counted directly: every free port holds nothing or
    a child (its port x twist x its own subtree), and distinct ports make every filling a distinct robot."""
    slot = [0] * (n_max + 1)

    def fill(m, n):
        f = [1] + [0] * n
        for _ in range(m):
            g = [0] * (n + 1)
            for a in range(n + 1):
                for b in range(n + 1 - a):
                    g[a + b] += f[a] * (1 if b == 0 else slot[b])
            f = g
        return f[n]

    for n in range(1, n_max + 1):
        slot[n] = sum(twists * p * fill(p - 1, n - 1) for p in type_ports.values())
    return {n: sum(fill(p, n - 1) for p in type_ports.values()) for n in range(1, n_max + 1)}


def test_counts_for_four_modules_match_a_direct_count():
    assert port_labelled_counts(3, {"robmat": 6}, 4) == {1: 1, 2: 144, 3: 25920}
    assert port_labelled_counts(3, {"robmat": 6, "tool": 1}, 4) == {1: 2, 2: 196, 3: 35280}
    got = count_robots(builtin_catalog(), ["robmat"], 4, twists=0)
    assert got == port_labelled_counts(4, {"robmat": 6}, 1) == {1: 1, 2: 36, 3: 1620, 4: 82080}
