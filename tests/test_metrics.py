"""Graph metrics, each against a design whose answer is known by hand."""

import networkx as nx
import pytest
from hypothesis import given, settings

from designer.core import Design, kinematic_graph, metrics, module_graph
from designer.examples import fig3b_ring, fig4_chain, fig5_platforms

from .strategies import tree_designs


def test_fig3b_ring_metrics():
    m = metrics(fig3b_ring())
    assert (m["links"], m["joints"], m["dof"], m["loops"]) == (8, 8, 12, 1)
    assert m["joints_by_type"] == {"c": 4, "s": 4}
    assert m["mobility_gruebler"] == 12 - 6 and m["rigid_loops"] == 1 and m["mobility_effective"] == 12
    assert m["complexity"] == 16 and m["molecules"] == 1
    assert m["branch_points"] == ["L2", "L4", "L6", "L7"]  # the ring's four links each have three joints


@pytest.mark.parametrize("pairs", [1, 2, 3])
def test_fig4_chains(pairs):
    n = 2 * pairs
    m = metrics(fig4_chain(pairs))
    assert m["links"] == 2 * n and m["joints"] == n + (n - 1) and m["dof"] == 3 * n
    assert m["loops"] == 0 and m["longest_chain"] == 2 * n and m["diameter"] == 2 * n - 1
    assert len(m["end_effectors"]) == 1 and m["branch_points"] == []
    if pairs >= 2:
        assert m["repeated_pattern"]["unit_modules"] == 2 and m["repeated_pattern"]["copies"] == pairs
    else:
        assert m["repeated_pattern"] is None


def test_fig5_platform_design_is_three_copies_of_a_unit():
    m = metrics(fig5_platforms())
    rp = m["repeated_pattern"]
    assert rp["copies"] == 3 and rp["unit_types"] == ["platform", "robmat", "robmat"]
    assert len(m["end_effectors"]) == 6 and m["longest_chain"] < metrics(fig4_chain(3))["longest_chain"]


def test_pattern_is_not_reported_when_units_differ():
    d = fig4_chain(2)
    d2 = d.attach("tool", 1, ("m4", 1))  # an extra tool breaks the 2 x pair pattern (5 modules)
    assert metrics(d2)["repeated_pattern"] is None
    # Two pairs joined differently (twist) are still two copies: only the joint between sets differs.
    d3 = Design().place("robmat").attach("robmat", 4, ("m1", 4)).attach("robmat", 1, ("m2", 1), twist=1)
    d3 = d3.attach("robmat", 4, ("m3", 4))
    assert metrics(d3)["repeated_pattern"]["copies"] == 2


def test_colony_counts_molecules():
    d = fig4_chain(1).place("robmat").place("tool")
    m = metrics(d)
    assert m["molecules"] == 3 and m["loops"] == 0


def test_graph_labels_as_in_the_paper():
    g = kinematic_graph(fig3b_ring())
    s_edges = [d for *_, d in g.edges(data=True) if d["type"] == "s"]
    assert all(d["source"] != d["target"] for d in s_edges)
    c = next(d for *_, d in g.edges(data=True) if d["label"] == "J2")
    assert c["type"] == "c" and sorted(c["ports"].values()) == [4, 4]
    mg = module_graph(fig3b_ring())
    assert mg.number_of_nodes() == 4 and mg.number_of_edges() == 4


@settings(max_examples=40, deadline=None)
@given(tree_designs(max_modules=10))
def test_tree_invariants(d):
    m = metrics(d, pattern_budget=2000)
    assert m["loops"] == 0 and m["joints"] == m["links"] - 1
    assert m["mobility_gruebler"] == m["dof"] == m["mobility_effective"]
    assert m["diameter"] <= m["links"] - 1 and 1 <= m["longest_chain"] <= m["links"]
    g = kinematic_graph(d)
    assert nx.is_tree(nx.Graph(g))


def _counts_agree(d):
    from designer.graph import graph_counts

    m = metrics(d, pattern_budget=0)
    assert graph_counts(d) == {k: m[k] for k in ("modules", "links", "joints", "loops", "molecules")}


def test_graph_counts_are_the_metrics_counts_on_the_examples():
    """designer validate counts without building the graph: the same numbers as metrics."""
    from pathlib import Path

    from designer.formats import load

    files = sorted((Path(__file__).resolve().parent.parent / "examples").glob("*.json"))
    assert len(files) >= 5
    for f in files:
        _counts_agree(load(f))
    _counts_agree(Design())


@settings(max_examples=60, deadline=None)
@given(tree_designs(max_modules=8, max_molecules=3))
def test_graph_counts_are_the_metrics_counts_on_random_colonies(d):
    _counts_agree(d)
    free = [(m.id, p) for m in d.modules for p in d.free_ports(m.id)]
    for a, b in zip(free[::2], free[1::2]):  # close what loops the geometry allows
        try:
            d = d.connect(a, b)
        except Exception:  # noqa: BLE001 - a loop that does not close is the editor's refusal, not this test's
            continue
    _counts_agree(d)
