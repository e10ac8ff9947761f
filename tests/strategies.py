"""Hypothesis strategies: random designs built by the editor's own edits."""

from __future__ import annotations

from hypothesis import strategies as st

from designer.core import Design, EditError

TYPES = ("robmat", "robmat", "robmat", "platform", "tool")


@st.composite
def random_rigid(draw):
    """A random rigid transform (base pose of a molecule)."""
    import math

    from designer.core import _se3

    a = draw(st.lists(st.floats(-math.pi, math.pi), min_size=3, max_size=3))
    p = draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3))
    return _se3.translation(p) @ _se3.rot_z(a[0]) @ _se3.rot_y(a[1]) @ _se3.rot_x(a[2])


@st.composite
def tree_designs(draw, max_modules: int = 8, types=TYPES, first=None, max_molecules: int = 1,
                 root_poses: bool = False):
    """Random trees (or colonies of up to ``max_molecules`` trees): place a
    module, then attach random types at random free ports with random twists."""
    d = Design()
    for _ in range(draw(st.integers(1, max_molecules))):
        pose = draw(st.one_of(st.none(), random_rigid())) if root_poses else None
        d = d.place(first or draw(st.sampled_from([t for t in types if t != "tool"])), T_world_root=pose)
        for _ in range(draw(st.integers(0, max_modules - 1))):
            hosts = [m.id for m in d.modules if d.free_ports(m.id)]
            if not hosts:
                break
            host = draw(st.sampled_from(hosts))
            port = draw(st.sampled_from(d.free_ports(host)))
            t = draw(st.sampled_from(types))
            new_port = draw(st.sampled_from(d.catalog[t].port_numbers))
            try:
                d = d.attach(t, new_port, (host, port), twist=draw(st.integers(0, 3)))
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
