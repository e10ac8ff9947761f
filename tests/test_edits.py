"""Every kind of edit: accepted ones do what they say, refused ones name the
problem and leave the design exactly as it was."""

import copy

import numpy as np
import pytest
from hypothesis import given, settings

from designer.core import (
    Design,
    EditError,
    LoopClosureError,
    PortRef,
    builtin_catalog,
    load_catalog_file,
)
from designer.examples import fig3b_ring

from .strategies import tree_designs


def chain(n=2):
    d = Design().place("robmat")
    for k in range(1, n):
        d = d.attach("robmat", 1, (f"m{k}", 4))
    return d


def refused(design, edit, match):
    before = copy.deepcopy(design)
    with pytest.raises(EditError, match=match):
        edit(design)
    assert design == before  # unchanged (immutable values, but check anyway)
    return before


def test_place_attach_connect_remove():
    d = chain(2)
    assert [m.id for m in d.modules] == ["m1", "m2"]
    assert d.connections[0].a == PortRef("m1", 4) and d.connections[0].b == PortRef("m2", 1)
    assert d.free_ports("m1") == [1, 2, 3, 5, 6]
    d2 = d.attach("tool", 1, ("m2", 4))
    assert d2.removal_plan("m2") == ["m2", "m3"]
    assert [m.id for m in d2.remove("m2").modules] == ["m1"]
    assert len(d.modules) == 2  # original untouched


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d.attach("robmat", 1, ("m9", 4)), "unknown module 'm9'"),
        (lambda d: d.attach("robmat", 1, ("m1", 7)), "has no port 7"),
        (lambda d: d.attach("robmat", 8, ("m1", 5)), "module type robmat has no port 8"),
        (lambda d: d.attach("robmat", 1, ("m1", 4)), "port 4 of module m1 is already used"),
        (lambda d: d.attach("gizmo", 1, ("m1", 5)), "unknown module type 'gizmo'"),
        (lambda d: d.attach("robmat", 1, ("m1", 5), twist=4), "twist must be 0, 1, 2 or 3"),
        (lambda d: d.attach("robmat", 1, ("m1", 5), module_id="m2"), "already used"),
        (lambda d: d.connect(("m1", 5), ("m1", 5)), "itself"),
        (lambda d: d.connect(("m1", 4), ("m2", 5)), "already used"),
        (lambda d: d.connect(("m1", 9), ("m2", 5)), "no port 9"),
        (lambda d: d.remove("m7"), "unknown module"),
        (lambda d: d.set_joint_values({"J9_q1": 0.1}), "unknown joint axis"),
        (lambda d: d.set_joint_values({"J1_q2": 2.0}), "outside its limits"),
        (lambda d: d.set_joint_values(module="m1", module_values=[0.0]), "has 3 joint axes"),
        (lambda d: d.set_joint_values({"J1_q1": float("nan")}), "finite"),
        (lambda d: d.place("robmat", T_world_root=np.ones((4, 4))), "rigid"),
    ],
)
def test_refused_edits_leave_design_unchanged(edit, match):
    refused(chain(2), edit, match)


def _gendered_catalog(tmp_path):
    data = builtin_catalog()["tool"].model_dump(mode="json")
    data["name"] = "male_tool"
    data["ports"][0]["gender"] = "male"
    data["twists"] = [0, 2]
    p = tmp_path / "t.json"
    import json

    p.write_text(json.dumps(data))
    return load_catalog_file(p)


def test_genders_that_do_not_mate_refused(tmp_path):
    d = Design(catalog=_gendered_catalog(tmp_path)).place("robmat")
    refused(d, lambda d: d.attach("male_tool", 1, ("m1", 4)), "do not mate: port 4 of robmat is genderless, port 1 of male_tool is male")


def test_twist_not_allowed_refused(tmp_path):
    cat = _gendered_catalog(tmp_path)
    data = cat["male_tool"].model_dump(mode="json")
    data.update(name="female_socket")
    data["ports"][0]["gender"] = "female"
    d = Design(catalog=cat.with_types([cat["male_tool"].model_validate(data)])).place("female_socket")
    refused(d, lambda d: d.attach("male_tool", 1, ("m1", 1), twist=1), "twist 1 is not allowed by female_socket \\(allowed: 0, 2\\)")
    assert len(d.attach("male_tool", 1, ("m1", 1), twist=2).modules) == 2


def test_rigid_loop_that_does_not_close_is_refused_with_distance_and_twists():
    ring = fig3b_ring()
    # Rebuild the ring with the wrong twist on the closing connector.
    d = Design().place("robmat").attach("robmat", 4, ("m1", 4)).attach("robmat", 5, ("m1", 6))
    d = d.attach("robmat", 1, ("m3", 4), twist=2)
    with pytest.raises(LoopClosureError) as e:
        d.connect(("m2", 5), ("m4", 2), twist=0)
    assert "mm" in str(e.value) and "deg" in str(e.value) and "twist 2 would close it" in str(e.value)
    assert e.value.closing_twists == [2] and np.isclose(np.degrees(e.value.angle_rad), 180.0)
    closed = d.connect(("m2", 5), ("m4", 2), twist=2)
    assert closed.connections == ring.connections


def test_joint_loop_is_solved_not_dropped():
    """A connection that closes a loop through three wrists: the designer
    solves the joint values so the loop closes, and keeps the connection."""
    from designer.core import model_of

    d = Design().place("robmat").attach("robmat", 1, ("m1", 1)).attach("robmat", 1, ("m1", 4))
    d2 = d.connect(("m2", 4), ("m3", 4))
    m = model_of(d2)
    assert len(d2.connections) == 3 and len(m.chords) == 1 and not m.chords[0].rigid
    assert np.linalg.norm(m.closure_residual(m.fk(d2.q_vector()))) < 1e-6
    # Driving one joint moves the others so the loop stays closed.
    d3 = d2.set_joint_values({"J1_q1": 0.2})
    m3 = model_of(d3)
    assert np.isclose(d3.q_vector()[0], 0.2)
    assert np.linalg.norm(m3.closure_residual(m3.fk(d3.q_vector()))) < 1e-6


def test_joint_loop_that_cannot_close_is_refused():
    d = Design().place("platform").attach("robmat", 1, ("m1", 2)).attach("robmat", 1, ("m1", 4))
    with pytest.raises(LoopClosureError, match="no joint values within limits close this loop"):
        d.connect(("m2", 4), ("m3", 4))


def test_remove_root_keeps_largest_piece_in_place():
    from designer.core import forward_kinematics_design

    d = chain(4).set_joint_values({"J3_q1": 0.3, "J5_q2": 0.2})
    before = forward_kinematics_design(d)
    plan = d.removal_plan("m1")
    assert plan == ["m1"]
    d2 = d.remove("m1")
    assert d2.roots[0][0] == "m2"
    after = forward_kinematics_design(d2)
    for key in after:
        assert np.allclose(after[key], before[key])


def test_connect_two_molecules_merges_them():
    d = Design().place("robmat").place("robmat", T_world_root=np.eye(4))
    assert len(d.molecules) == 2 and len(d.roots) == 2
    d2 = d.connect(("m1", 4), ("m2", 1))
    assert len(d2.molecules) == 1 and [r for r, _ in d2.roots] == ["m1"]


@settings(max_examples=40, deadline=None)
@given(tree_designs())
def test_random_edit_sequences_keep_ports_exclusive(d):
    used = [e for c in d.connections for e in (c.a, c.b)]
    assert len(used) == len(set(used))
    for m in d.modules:
        t = d.type_of(m.id)
        assert set(d.free_ports(m.id)) | {e.port for e in used if e.module == m.id} == set(t.port_numbers)


def test_refusal_suggests_retwisting_another_connector_of_the_loop():
    """Building the face-centred ring with every twist 0 cannot close; the
    message says which other connector's twist would."""
    d = Design().place("robmat").attach("robmat", 4, ("m1", 4)).attach("robmat", 5, ("m1", 6))
    d = d.attach("robmat", 1, ("m3", 4))
    before = d
    with pytest.raises(LoopClosureError, match=r"twist 2 on J6 \(m3:4-m4:1\) with twist 2 here would"):
        d.connect(("m2", 5), ("m4", 2))
    assert d == before


def test_rigid_loops_do_not_depend_on_the_order_of_connections():
    """A hinge H docked twice to a block B by its base (a rigid loop) and once
    by its arm (a loop through the hinge): the same design built in two
    orders has the same metrics, and the rigid loop is refused as rigid."""
    from pathlib import Path

    from designer.core import metrics

    cat = load_catalog_file(Path(__file__).parent / "data" / "hinge_catalog.json")
    a = (Design(catalog=cat).place("hinge", module_id="H").attach("block", 1, ("H", 4), module_id="B", twist=2)
         .connect(("H", 3), ("B", 3), twist=2).connect(("H", 5), ("B", 5), twist=2))
    b = (Design(catalog=cat).place("hinge", module_id="H").attach("block", 1, ("H", 4), module_id="B", twist=2)
         .connect(("H", 5), ("B", 5), twist=2).connect(("H", 3), ("B", 3), twist=2))
    ma, mb = metrics(a), metrics(b)
    for key in ("loops", "rigid_loops", "mobility_gruebler", "mobility_effective"):
        assert ma[key] == mb[key], key
    assert ma["loops"] == 2 and ma["rigid_loops"] == 1
    d = Design(catalog=cat).place("hinge", module_id="H").attach("block", 1, ("H", 4), module_id="B", twist=2)
    d = d.connect(("H", 3), ("B", 3), twist=2)
    with pytest.raises(LoopClosureError, match="holds only rigid links.*twist 2 would close it"):
        d.connect(("H", 5), ("B", 5), twist=0)
