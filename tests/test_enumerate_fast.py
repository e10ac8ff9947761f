"""Issue 19: the fast enumeration (rooted, types without symmetry) against the general construction.

``general=True`` runs the construction as it was before (a canonical labelling and the canonical-parent
test for every candidate child); the fast path must give the very same robots: the same hashes, the same
labelled trees, each once. The subtree split (``plan`` / ``subtree_robots``) must cover every robot once.
"""

from __future__ import annotations

import json

import pytest

from designer.core import builtin_catalog
from designer.explore import canonical_form, count_robots, enumerate_robots
from designer.explore._canonical import form_hash
from designer.explore._enumerate import make_run, plan, subtree_robots

from .test_canonical import cube, test_catalog, tool_auto
from .test_enumerate import port_labelled_counts

CAT = builtin_catalog()

CASES = {
    "robmat, all twists, 3": (["robmat"], 3, {}),
    "robmat, twist 0, 3": (["robmat"], 3, {"twists": 0}),
    "robmat + tool, all twists, 2": (["robmat", "tool"], 2, {}),
    "robmat + tool, twist 0, 3": (["robmat", "tool"], 3, {"twists": 0}),
    "robmat + tool, twists 0 and 2": (["robmat", "tool"], 3, {"twists": [0, 2]}),
    "one tool at most, rooted on robmat": (["robmat", "tool"], 3, {"max_counts": {"tool": 1}, "root_types": ["robmat"]}),
    "rooted on the tool": (["robmat", "tool"], 3, {"twists": 0, "root_types": ["tool"]}),
    "robmat + platform": (["robmat", "platform"], 2, {}),
    "collision free": (["robmat"], 3, {"twists": 0, "collision_free": True}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_the_fast_path_lists_the_same_robots_as_the_general_construction(case):
    types, n, kw = CASES[case]
    assert make_run(CAT, types, n, **kw).fast
    assert not make_run(CAT, types, n, general=True, **kw).fast
    fast = list(enumerate_robots(CAT, types, n, **kw))
    general = list(enumerate_robots(CAT, types, n, general=True, **kw))
    assert len(fast) == len(general) == len({r.hash for r in fast})
    assert sorted(fast, key=lambda r: r.hash) == sorted(general, key=lambda r: r.hash)  # hash, types, connections


def test_hashes_are_the_canonical_forms_hashes():
    robots = list(enumerate_robots(CAT, ["robmat", "tool"], 3))
    for r in robots[::97]:
        assert canonical_form(r.design(CAT)).hash == r.hash
        form = {"format": "modular-designer/canonical", "version": 1, "rooted": True,
                "molecules": [{"modules": list(r.types), "connections": [list(c) for c in r.conns]}]}
        assert form_hash(form) == r.hash  # the pieces written out are the bytes of the form's JSON
    assert json.dumps("robmat") == '"robmat"'


def test_known_counts():
    """Direct counts (every free port holds nothing or a child: its port x twist x subtree)."""
    assert count_robots(CAT, ["robmat", "tool"], 3) == port_labelled_counts(3, {"robmat": 6, "tool": 1}, 4) \
        == {1: 2, 2: 196, 3: 35280}
    assert count_robots(CAT, ["robmat", "tool"], 4, twists=0) == port_labelled_counts(4, {"robmat": 6, "tool": 1}, 1) \
        == {1: 2, 2: 49, 3: 2205, 4: 115640}
    assert count_robots(CAT, ["robmat"], 4, twists=0) == {1: 1, 2: 36, 3: 1620, 4: 82080}


def test_symmetric_types_and_unrooted_runs_take_the_general_construction():
    cat = test_catalog(tool_auto())
    assert not make_run(cat, ["robmat", "tool"], 2).fast
    assert not make_run(CAT, ["robmat"], 2, rooted=False).fast


def test_a_root_type_must_be_one_of_the_types():
    from designer.model import DesignerError

    with pytest.raises(DesignerError, match="root type 'tool' is not one of the types"):
        list(enumerate_robots(CAT, ["robmat"], 2, root_types=["tool"]))


SPLITS = {
    "fast": (CAT, ["robmat", "tool"], 3, {"twists": 0}),
    "fast, all twists": (CAT, ["robmat"], 3, {}),
    "general: cubes": (test_catalog(cube()), ["cube"], 4, {}),
    "general: unrooted": (CAT, ["robmat", "tool"], 3, {"twists": 0, "rooted": False}),
}


@pytest.mark.parametrize("case", list(SPLITS))
@pytest.mark.parametrize("wide", [1, 64])
def test_the_subtrees_hold_every_robot_once(case, wide):
    cat, types, n, kw = SPLITS[case]
    run = make_run(cat, types, n, **kw)
    above, keys = plan(run, min_subtrees=wide)
    got = list(above) + [r for k in keys for r in subtree_robots(run, k)]
    want = list(enumerate_robots(cat, types, n, **kw))
    assert len(got) == len(want) == len({r.hash for r in got})
    assert sorted(got, key=lambda r: r.hash) == sorted(want, key=lambda r: r.hash)
    assert all(len(k[0]) < n for k in keys) or n == 1  # every cut tree has children to list


def test_the_searchs_candidates_are_the_general_constructions_robots():
    from pathlib import Path

    from designer.explore._search import candidates
    from designer.explore._task import load_task, task_catalog

    task, source = load_task(Path(__file__).resolve().parent.parent / "examples" / "tasks" / "reach_three.json")
    cat = task_catalog(task, source)
    got = [c["hash"] for c in candidates(task, cat)]
    limits = task.limits
    want = [r for r in enumerate_robots(cat, list(task.modules), task.size, twists=task.twists,
                                        root_types=task.root_types,
                                        max_counts={t: hi for t, (_, hi) in limits.items()}, general=True)
            if all(r.types.count(t) >= lo for t, (lo, _) in limits.items())]
    assert len(got) == 1657
    assert got == [r.hash for r in sorted(want, key=lambda r: (len(r.types), r.hash))]
