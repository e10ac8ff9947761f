"""``designer check``: is this design physically feasible at a pose?

Prints one JSON object (other programs read it)::

    {"feasible": true,
     "collisions": [{"a": {"module", "link", "label"}, "b": {... or "obstacle"}, "depth_mm"}],
     "min_clearance_mm": 12.3, "clearance_pair": [...],
     "gravity_torques": {"J1_q1": 0.0, ...}, "load_ratio": {"J1_q1": 0.12, ...},
     "worst_axis": "J1_q2", "max_load_ratio": 0.81, "mass_kg": 1.0,
     "not_checked": [], "pose": {"J1_q1": 0.0, ...}}

Feasible: no collisions (links, floor, obstacles) and every load ratio at
most 1. ``collisions`` lists at most ``physics._collision.MAX_CONTACTS``
(1000) pairs, those found first, deepest first; ``collisions_truncated``
says there were more (modules piled at one spot, say). Exit status 0 when feasible, 1 when not, 2 on bad input.

``--random`` checks a random pose instead (every axis uniform within its
limits, the axes on loops through joints held), collision-free unless
``--allow-collisions``: draws at which links interpenetrate are refused, and
the object says how many it took (``"random": {"draws": 3, ...}``); after
``--max-draws`` (500) it gives up with a message and status 2.
"""

from __future__ import annotations

import json
import math
import sys

from ._common import _load, _meshes, _with_q


def check_report(design, q=None, meshes=None) -> dict:
    """The ``designer check`` object for ``design`` at ``q`` (default: its own values)."""
    from ..model import model_of
    from ..physics import collision_model_of, statics_summary
    from ..physics._collision import link_dict

    model = model_of(design)
    q = design.q_vector() if q is None else q
    poses = model.fk(q)
    cm = collision_model_of(design, meshes)
    contacts = cm.contacts(poses)
    if cm.truncated:  # a pile of modules: MAX_CONTACTS pairs found, the clearance is 0 anyway
        clearance, pair = 0.0, (contacts[0].a, contacts[0].b)
    else:
        clearance, pair = cm.min_clearance(poses)
    stat = statics_summary(design, q)
    over = [a for a, r in stat["load_ratio"].items() if r is not None and r > 1.0]
    return {
        "feasible": not contacts and not over,
        "collisions": [c.as_dict(design) for c in contacts],
        "collisions_truncated": cm.truncated,
        "min_clearance_mm": None if clearance is None else round(clearance * 1000.0, 3),
        "clearance_pair": None if pair is None else [link_dict(design, r) for r in pair],
        "gravity_torques": {a: round(t, 9) for a, t in stat["gravity_torques"].items()},
        "load_ratio": {a: (None if r is None else round(r, 6)) for a, r in stat["load_ratio"].items()},
        "overloaded_axes": over,
        "worst_axis": stat["worst_axis"],
        "max_load_ratio": None if stat["max_load_ratio"] is None else round(stat["max_load_ratio"], 6),
        "mass_kg": round(stat["mass_kg"], 6),
        "not_checked": list(cm.unchecked_types),
        "pose": {a: float(v) for a, v in zip(model.axis_names, q)},
    }


def cmd_check(a) -> int:

    d = _load(a.file, a.catalog)
    if a.q:
        d = _with_q(d, a.q)
    meshes = _meshes(a.catalog)
    drawn = None
    if a.random:
        from ..motion._workspace import random_pose

        drawn = random_pose(d, a.seed, collision_free=not a.allow_collisions, max_draws=a.max_draws, meshes=meshes)
        d = drawn.design
    report = check_report(d, meshes=meshes)
    if drawn is not None:
        report["random"] = {"seed": a.seed, "draws": drawn.draws, "collision_free": drawn.collision_free,
                            "held_axes": list(drawn.held)}
    text = json.dumps(report, indent=2, allow_nan=False)
    assert not any(isinstance(v, float) and not math.isfinite(v) for v in report["gravity_torques"].values())
    sys.stdout.write(text + "\n")
    return 0 if report["feasible"] else 1


def register(add) -> None:
    from ._common import _positive_int

    sp = add("check", cmd_check, "physical feasibility at a pose: collisions (links, floor, obstacles), clearance, "
                                 "gravity torques and load ratios, mass; exit 0 feasible, 1 not, 2 bad input")
    sp.add_argument("--q", metavar="VALUES.json", help="JSON object mapping joint-axis names (J3_q2) to radians "
                                                      "(as for designer fk; default: the file's own values)")
    sp.add_argument("--random", action="store_true",
                    help="check a random pose within the limits (the axes on loops held at their values), "
                         "collision-free: draws at which links interpenetrate are refused; says how many it took")
    sp.add_argument("--seed", type=int, default=None, help="seed of --random (default: a fresh one each run)")
    sp.add_argument("--allow-collisions", action="store_true", help="with --random: keep the first draw, colliding or not")
    sp.add_argument("--max-draws", type=_positive_int, default=500, metavar="N",
                    help="with --random: give up after N draws (default 500)")
