"""The AIM: the paper's Fig. 3(b) golden, AIM JSON round trips, bare import."""

import json
from pathlib import Path

import jsonschema
import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings

from designer._schemas import json_schemas
from designer.core import (
    Design,
    FileFormatError,
    aim_document,
    build_aim,
    design_document,
    design_from_aim_data,
    dumps,
    load,
    paper_fig3b_aim,
)
from designer.examples import example_files, fig3b_ring

from .strategies import tree_designs

ROOT = Path(__file__).resolve().parent.parent

PAPER = np.array(paper_fig3b_aim()["matrix"])
PAPER_JOINT_TYPES = [j["type"] for j in paper_fig3b_aim()["joints"]]


def aim_graph(matrix, link_types, joint_types) -> nx.Graph:
    """A bipartite labelled graph of an AIM: link and joint vertices, edges
    labelled with the matrix entry. Two AIMs are equal up to a renumbering of
    links and joints exactly when these graphs are isomorphic."""
    g = nx.Graph()
    M = np.asarray(matrix)
    for i, t in enumerate(link_types):
        g.add_node(("L", i), kind="link", type=t)
    for j, t in enumerate(joint_types):
        g.add_node(("J", j), kind="joint", type=t)
    for i, j in zip(*np.nonzero(M)):
        g.add_edge(("L", i), ("J", j), entry=int(M[i, j]))
    return g


def same_up_to_renumbering(a, b) -> bool:
    return nx.is_isomorphic(a, b, node_match=lambda x, y: x == y, edge_match=lambda x, y: x == y)


def paper_graph():
    return aim_graph(PAPER, ["P"] * 8, PAPER_JOINT_TYPES)


def build_fig3b_port_by_port(t: str, twists=(0, 0, 0, 0)) -> Design:
    """The paper's molecule as a user builds it, module by module."""
    d = Design().place(t).attach(t, 4, ("m1", 4), twist=twists[0]).attach(t, 5, ("m1", 6), twist=twists[1])
    d = d.attach(t, 1, ("m3", 4), twist=twists[2])
    return d.connect(("m2", 5), ("m4", 2), twist=twists[3])


@pytest.mark.parametrize("t, twists", [("robmat_seed", (0, 0, 0, 0)), ("robmat", (0, 0, 2, 2))])
def test_fig3b_golden_built_port_by_port(t, twists):
    d = build_fig3b_port_by_port(t, twists)
    aim = build_aim(d)
    assert same_up_to_renumbering(aim_graph(aim.matrix, aim.link_types, aim.joint_types), paper_graph())
    # Our numbering reproduces the paper's joint numbering exactly.
    assert list(aim.joint_types) == PAPER_JOINT_TYPES
    # And a wrong matrix is not isomorphic (the check can fail).
    wrong = PAPER.copy()
    wrong[2, 6] = 6
    assert not same_up_to_renumbering(aim_graph(aim.matrix, aim.link_types, aim.joint_types),
                                      aim_graph(wrong, ["P"] * 8, PAPER_JOINT_TYPES))


@pytest.mark.parametrize("t", ["robmat", "robmat_seed"])
def test_bare_paper_aim_rebuilds_the_ring(t):
    d = design_from_aim_data(paper_fig3b_aim(), "paper", module_type=t)
    assert len(d.modules) == 4 and all(m.type == t for m in d.modules) and len(d.connections) == 4
    aim = build_aim(d)
    assert same_up_to_renumbering(aim_graph(aim.matrix, aim.link_types, aim.joint_types), paper_graph())
    from designer.core import model_of

    model = model_of(d)
    assert len(model.chords) == 1 and model.chords[0].rigid  # the ring is a closed loop, not dropped


def test_aim_text_is_as_the_paper_prints_it():
    text = build_aim(fig3b_ring()).to_text()
    lines = text.splitlines()
    assert lines[0].split() == [f"J{j}" for j in range(1, 9)]
    assert lines[-1].split() == PAPER_JOINT_TYPES + ["0"]
    assert lines[1].split() == ["-1"] + ["0"] * 7 + ["P", "L1"]


@pytest.mark.parametrize("path", example_files(ROOT / "examples"), ids=lambda p: p.name)
def test_examples_round_trip_through_aim_json(path):
    d = load(path)
    doc = aim_document(d)
    text = dumps(doc)
    d2 = load(text.encode(), "roundtrip")
    assert d2 == d
    assert dumps(aim_document(d2)) == text
    assert design_document(load(dumps(design_document(d)).encode())) == design_document(d)
    jsonschema.validate(doc, json.loads((ROOT / "schemas" / "aim.schema.json").read_text()))


@settings(max_examples=60, deadline=None)
@given(tree_designs(max_modules=10))
def test_random_designs_round_trip(d):
    doc = aim_document(d)
    d2 = load(dumps(doc).encode(), "rt")
    assert d2 == d
    # A bare AIM of a tree design rebuilds the same AIM up to renumbering.
    bare = {k: doc[k] for k in ("format", "version", "links", "joints", "matrix")}
    d3 = design_from_aim_data(bare, "bare")
    a, b = build_aim(d), build_aim(d3)
    assert same_up_to_renumbering(aim_graph(a.matrix, a.link_types, a.joint_types),
                                  aim_graph(b.matrix, b.link_types, b.joint_types))


def test_published_schemas_are_current():
    for name, schema in json_schemas().items():
        assert json.loads((ROOT / "schemas" / name).read_text()) == schema, f"rerun scripts/make_schemas.py ({name})"


def edited(i, j, v):
    """The paper's matrix with entry (i, j) replaced."""
    M = PAPER.copy()
    M[i, j] = v
    return M.tolist()


def bare(**over):
    doc = paper_fig3b_aim()
    doc.update(over)
    return doc


@pytest.mark.parametrize(
    "doc, match",
    [
        (bare(format="something"), "at format"),
        (bare(version=2), "at version"),
        (bare(matrix=PAPER.tolist()[:7]), "7 rows for 8 links"),
        (bare(matrix=[r[:7] for r in PAPER.tolist()]), "matrix.0 \\(L1\\): 7 entries for 8 joints"),
        (bare(matrix=edited(3, 2, 0)), "column J3: an internal joint \\(s\\) needs -1 on one link and 1 on another"),
        (bare(matrix=edited(4, 1, 3)), "column J2: a connector needs two positive port numbers"),
        (bare(matrix=edited(1, 1, 9)), "row L2, column J2: robmat has no port 9"),
        (bare(matrix=edited(1, 1, 2)), "row L2, column J2: port 2 is on the base link of robmat, but L2 is its end link"),
        (bare(links=[{"label": "L1", "type": "Q"}] + paper_fig3b_aim()["links"][1:]), "no module type"),
    ],
)
def test_malformed_aim_refused(doc, match):
    with pytest.raises(FileFormatError, match=match):
        design_from_aim_data(doc, "bad.json")


def test_full_aim_with_inconsistent_matrix_refused():
    doc = aim_document(fig3b_ring())
    doc["matrix"][1][1] = 5
    with pytest.raises(FileFormatError, match="does not match the design section.*row L2, column J2"):
        design_from_aim_data(doc, "bad.json")


DATA = Path(__file__).resolve().parent / "data"


def test_bare_aim_round_trip_with_a_multi_joint_type():
    """A custom type with two internal joints: the bare AIM maps each joint
    column onto the type's joint tree, not onto the first joint of its letter."""
    from designer.core import load_catalog_file

    cat = load_catalog_file(DATA / "arm2_catalog.json")
    name = next(n for n in cat.names if n == "arm2")
    t = cat[name]
    d = Design(catalog=cat).place(name)
    d = d.attach(name, t.ports[0].number, ("m1", t.ports[-1].number))
    doc = aim_document(d)
    bare = {k: doc[k] for k in ("format", "version", "links", "joints", "matrix")}
    d2 = design_from_aim_data(bare, "bare", module_type=name, catalog=cat)
    a, b = build_aim(d), build_aim(d2)
    assert same_up_to_renumbering(aim_graph(a.matrix, a.link_types, a.joint_types),
                                  aim_graph(b.matrix, b.link_types, b.joint_types))


def test_many_rigid_cycles_are_refused_by_a_bounded_search():
    """12 connectors on rigid loops that no twists close: refused with the
    connectors named (the search is lazy and bounded, not all 4^12 designs)."""
    with pytest.raises(FileFormatError, match=r"no choice of twists on the connectors of its rigid loops \(m1:4-m2:4"):
        load(DATA / "many_rigid_cycles_aim.json")
