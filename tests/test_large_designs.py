"""Large valid designs stay fast (issue 24, item 2): the parts made linear
give the same answers as the straightforward ones they replace.

Timings are in bench/bench_load_files.py --commands; these tests check the
results: the AIM text (laid out with numpy) against right-justifying every
cell, chord axes (walked to the common ancestor) against the symmetric
difference of root paths, and the collision query that stops at
MAX_CONTACTS pairs.
"""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from designer.core import load, model_of
from designer.geometry import tol
from designer.graph import AIM, build_aim

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import bench_load_files as files  # noqa: E402


def reference_text(aim: AIM) -> str:
    """The AIM text as it was written before: every cell right-justified."""
    table = [[str(int(v)) for v in row] + [t] for row, t in zip(aim.matrix, aim.link_types)]
    table.append(list(aim.joint_types) + ["0"])
    head = list(aim.joint_labels) + [""]
    width = [max(len(head[j]), *(len(r[j]) for r in table)) for j in range(len(head))]
    fmt = lambda cells: "  ".join(c.rjust(width[j]) for j, c in enumerate(cells))  # noqa: E731
    lines = ["      " + fmt(head)]
    for i, row in enumerate(table):
        label = aim.link_labels[i] if i < len(aim.link_labels) else ""
        lines.append(("AIM = " if i == len(table) // 2 else "      ") + fmt(row) + "  " + label)
    return "\n".join(line.rstrip() for line in lines)


label = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=0, max_size=6)


@st.composite
def aims(draw):
    n = draw(st.integers(0, 7))
    m = draw(st.integers(0, 7))
    values = st.sampled_from([0, 0, 0, 1, -1, 4, 12, 999, -12, 1234, -99999])
    matrix = np.array(draw(st.lists(st.lists(values, min_size=m, max_size=m), min_size=n, max_size=n)),
                      dtype=np.int64).reshape(n, m)
    return AIM(matrix, tuple(draw(st.lists(label, min_size=n, max_size=n))),
               tuple(draw(st.lists(label, min_size=n, max_size=n))),
               tuple(draw(st.lists(label, min_size=m, max_size=m))),
               tuple(draw(st.lists(label, min_size=m, max_size=m))))


@settings(max_examples=300, deadline=None)
@given(aims(), st.integers(1, 4))
def test_aim_text_is_every_cell_right_justified(aim, rows_per_write):
    out = io.StringIO()
    aim.write_text(out, rows_per_write=rows_per_write)
    assert out.getvalue() == reference_text(aim)
    assert aim.to_text() == reference_text(aim)


@pytest.mark.parametrize("make", [lambda: files.chain(60), lambda: files.tree(90), lambda: files.rigid_grid(4),
                                  lambda: files.rings(3, 5), lambda: files.unconnected(20)])
def test_aim_text_of_designs(make):
    aim = build_aim(load(make(), "case"))
    assert aim.to_text() == reference_text(aim)


def test_aim_command_streams_the_same_text(tmp_path, capsys):
    from designer.cli import main

    p = tmp_path / "chain.json"
    p.write_bytes(files.chain(30))
    assert main(["aim", str(p)]) == 0
    assert capsys.readouterr().out == reference_text(build_aim(load(p.read_bytes(), "chain"))) + "\n"


def test_chord_axes_are_those_between_the_ends():
    """Each loop's axes: those on the tree path between its ends, i.e. the
    symmetric difference of the axes from each end up to its root (read off
    the compiled model's parents and axis indices)."""
    for data in (files.rings(4, 6), files.rings(2, 40), files.rigid_grid(3)):
        model = model_of(load(data, "rings"))

        def to_root(i):
            axes = set()
            while i >= 0:
                axes |= {int(a) for a in model.qidx[i] if a >= 0}
                i = int(model.parent[i])
            return axes

        assert model.chords
        for c in model.chords:
            want = () if c.rigid else tuple(sorted(to_root(c.link_a) ^ to_root(c.link_b)))
            assert c.axes == want


def pile(n: int) -> bytes:
    """n unconnected modules at the origin: every pair of links of two modules interpenetrates."""
    return files.unconnected(n)


def test_a_pile_stops_at_max_contacts(monkeypatch):
    from designer.cli._physics import check_report
    from designer.physics import _collision

    d = load(pile(12), "pile")
    full = _collision.CollisionModel(d).contacts(model_of(d).fk(d.q_vector()))
    assert len(full) > 40
    monkeypatch.setattr(_collision, "MAX_CONTACTS", 25)
    cm = _collision.CollisionModel(d)
    poses = model_of(d).fk(d.q_vector())
    some = cm.contacts(poses)
    assert cm.truncated and len(some) == 25
    want = {(c.a, c.b): c.depth_m for c in full}
    # The pairs found are real; a pair of links with several shapes may not have met its deepest yet.
    assert all(tol.contact < c.depth_m <= want[(c.a, c.b)] for c in some)
    assert cm.contacts(poses) == some and cm.truncated  # a full query again, the same answer
    report = check_report(load(pile(12), "pile"))
    assert report["collisions_truncated"] is True and len(report["collisions"]) == 25
    assert report["min_clearance_mm"] == 0.0 and report["feasible"] is False
    json.dumps(report, allow_nan=False)


def test_below_the_cap_nothing_changes():
    from designer.cli._physics import check_report
    from designer.physics import _collision

    d = load(pile(6), "pile")
    cm = _collision.CollisionModel(d)
    found = cm.contacts(model_of(d).fk(d.q_vector()))
    assert not cm.truncated and len(found) < _collision.MAX_CONTACTS
    report = check_report(d)
    assert report["collisions_truncated"] is False and len(report["collisions"]) == len(found)
    chain = check_report(load(files.chain(8), "chain"))
    assert chain["collisions_truncated"] is False and chain["min_clearance_mm"] is not None
