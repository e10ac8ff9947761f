"""The kinematic graph's sizes, counted from the design without building the
graph (so without networkx: ``designer validate`` prints them and starts in
half the time).

The graph has a vertex per link and an edge per joint (a module's internal
joints and one per connection), so its cycle rank, the number of
independent loops, is ``joints - links + molecules`` (a molecule is a
connected component: a module's links are joined by its own joints).
``metrics`` gives the same numbers from the graph itself (the tests hold
them equal).
"""

from __future__ import annotations

from typing import Any

Design = Any  # designer.model.Design

__all__ = ["graph_counts"]


def graph_counts(design: Design) -> dict[str, int]:
    """``modules``, ``links``, ``joints``, ``loops`` and ``molecules`` of the design's kinematic graph."""
    lay = design.layout
    n, m = len(lay.links), len(lay.joints)
    c = len(design.molecules) if design.modules else 0
    return {"modules": len(design.modules), "links": n, "joints": m, "loops": m - n + c, "molecules": c}
