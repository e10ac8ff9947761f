"""Example designs from the seed paper, built with the editor's own edits.

``scripts/make_examples.py`` writes them to ``examples/*.json``; the designer
embeds ``default_design()`` so it starts without any file.
"""

from __future__ import annotations

from pathlib import Path

from ._resources import EXAMPLES_DIR
from .formats import (
    aim_document,
    design_document,
    design_from_aim_data,
    dumps,
    load,
    paper_fig3b_aim,
)
from .model import Design
from .model._files import regular_files


def fig3b_ring(module_type: str = "robmat") -> Design:
    """The paper's Fig. 3(b) 4-module molecule, rebuilt from its printed AIM."""
    return design_from_aim_data(paper_fig3b_aim(), "paper Fig. 3(b)", module_type=module_type)


def fig4_chain(pairs: int) -> Design:
    """Fig. 4: a chain of ``pairs`` copies of one two-module pair.

    Interpretation: the pair is two RobMAT modules docked end to end (port 4
    to port 4, as the paper's J2); consecutive pairs are joined base to base
    (port 1 to port 1), the only difference between the sets, with connector
    twist 2: with twist 0 there the chain folds back on itself, and at home
    pose the third pair sits inside the first (50 mm deep).
    """
    d = Design().place("robmat", module_id="m1")
    d = d.attach("robmat", 4, ("m1", 4), module_id="m2")
    for k in range(1, pairs):
        a, b = f"m{2 * k + 1}", f"m{2 * k + 2}"
        d = d.attach("robmat", 1, (f"m{2 * k}", 1), module_id=a, twist=2)
        d = d.attach("robmat", 4, (a, 4), module_id=b)
    return d


def fig5_platforms() -> Design:
    """Fig. 5 style: six modules in three pairs, each pair sharing a platform.

    Interpretation: each unit is a platform with one module hanging from each
    of two opposite sides (module port 1 on platform ports 2 and 4), the
    units joined platform to platform (port 3 to port 5) into a six-legged
    walker.
    """
    d = Design().place("platform", module_id="p1")
    mods = 0
    for u in range(3):
        p = f"p{u + 1}"
        if u:
            d = d.attach("platform", 5, (f"p{u}", 3), module_id=p)
        for side in (2, 4):
            mods += 1
            d = d.attach("robmat", 1, (p, side), module_id=f"m{mods}")
    return d


EXAMPLES = {
    "fig3b_ring": (
        fig3b_ring,
        "Paper Fig. 3(b): the 4-module RobMAT molecule whose connectors close a ring L2-L3-L7-L6.",
        "Rebuilt from the paper's printed AIM with the default face-centred robmat type; the ring closes with "
        "connector twists k = 2 on the L6-L7 and L3-L7 connectors (chosen by the importer). Links L3 and L4 swap "
        "labels against the paper because our numbering lists a module's base link first.",
    ),
    "fig4_two_chain": (
        lambda: fig4_chain(1),
        "Paper Fig. 4: two-module chain, the repeated pair.",
        "The pair is two modules docked end to end at port 4 (as the paper's J2); figure geometry not given.",
    ),
    "fig4_four_chain": (
        lambda: fig4_chain(2),
        "Paper Fig. 4: four-module chain, two copies of the pair.",
        "Pairs joined base to base at port 1 (twist 2), our reading of 'the only difference is the connection between "
        "each set'. With twist 0 on those connectors the chain folds back on itself (the six-module chain then "
        "interpenetrates at home pose).",
    ),
    "fig4_six_chain": (
        lambda: fig4_chain(3),
        "Paper Fig. 4: six-module chain, three copies of the pair.",
        "Pairs joined base to base at port 1 (twist 2; with twist 0 the third pair sits inside the first at home pose). "
        "Meant to be infeasible: held out straight it loads its base joint J1_q2 to 1.83 times its rating "
        "(designer check exits 1 and names it).",
    ),
    "fig5_platforms": (
        fig5_platforms,
        "Paper Fig. 5 style: six modules, a platform as common connection of each pair.",
        "Each pair hangs from opposite sides of a platform; the three platforms are joined side to side. The "
        "paper does not print this figure's AIM, so the layout is ours.",
    ),
}


def default_design() -> Design:
    """The design the designer opens on: the paper's Fig. 3(b) ring, standing
    on a floor (as examples/fig3b_ring.json: the plane under its root module)."""
    return on_floor(fig3b_ring())


def on_floor(d: Design) -> Design:
    """``d`` standing on a floor (what the checks see; issue 17): the plane
    under its root module ('auto') when nothing then reaches below it, else
    the plane at the lowest point of the design at its pose (a chain whose
    links hang below its root lies on them), to the 0.1 mm below."""
    import math

    from .model import Environment, Floor, new_design_environment
    from .physics import collisions, floor_height

    on = d.with_environment(new_design_environment())
    z = floor_height(on)
    deepest = max((c.depth_m for c in collisions(on)
                  if any(getattr(r, "is_floor", False) for r in (c.a, c.b))), default=None)
    if deepest is None or z is None:
        return on
    low = math.floor((z - deepest) * 1e4) / 1e4
    return d.with_environment(Environment(floor=Floor(z=low), obstacles=d.env.obstacles))


def example_document(name: str, *, aim: bool = False) -> dict:
    build, title, notes = EXAMPLES[name]
    d = on_floor(build())
    return aim_document(d, title=title, notes=notes) if aim else design_document(d, title=title, notes=notes)


def example_files(folder: Path | None = None) -> list[Path]:
    folder = folder or EXAMPLES_DIR
    return regular_files(folder)


def write_examples(folder: Path | None = None) -> list[Path]:
    folder = folder or EXAMPLES_DIR
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name in EXAMPLES:
        p = folder / f"{name}.json"
        p.write_text(dumps(example_document(name)))
        out.append(p)
    # The paper's matrix as a bare AIM (no design section), for import-aim.
    p = folder / "fig3b_bare_aim.json"
    p.write_text(dumps(paper_fig3b_aim()))
    out.append(p)
    return out


__all__ = ["EXAMPLES", "EXAMPLES_DIR", "default_design", "example_files", "fig3b_ring", "fig4_chain",
           "fig5_platforms", "load", "on_floor", "write_examples"]
