"""Hypothesis strategies: random designs built by the editor's own edits."""

from __future__ import annotations

from hypothesis import strategies as st

from designer.core import Design, EditError

TYPES = ("robmat", "robmat", "robmat", "platform", "tool")


@st.composite
def tree_designs(draw, max_modules: int = 8, types=TYPES, first=None):
    """A random tree: place a module, then attach modules at random free ports."""
    d = Design().place(first or draw(st.sampled_from([t for t in types if t != "tool"])))
    n = draw(st.integers(1, max_modules))
    for _ in range(n - 1):
        hosts = [m.id for m in d.modules if d.free_ports(m.id)]
        if not hosts:
            break
        host = draw(st.sampled_from(hosts))
        port = draw(st.sampled_from(d.free_ports(host)))
        t = draw(st.sampled_from(types))
        new_port = draw(st.sampled_from(d.catalog[t].port_numbers))
        twist = draw(st.integers(0, 3))
        try:
            d = d.attach(t, new_port, (host, port), twist=twist)
        except EditError:
            pass
    return d


@st.composite
def joint_values(draw, design: Design):
    import numpy as np

    lim = design.axis_limits()
    vals = [draw(st.floats(float(lo), float(hi), allow_nan=False)) for lo, hi in lim]
    return design.with_q_vector(np.array(vals))


def loop_design():
    """Three RobMAT modules closed into a ring through their wrists, an arm with a tool on the ring."""
    return (
        Design().place("robmat")
        .attach("robmat", 1, ("m1", 4))
        .attach("robmat", 1, ("m2", 4))
        .connect(("m1", 2), ("m3", 6), twist=1)
        .attach("robmat", 1, ("m2", 5))
        .attach("tool", 1, ("m4", 4))
    )
