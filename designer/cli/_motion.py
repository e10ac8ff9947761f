"""``designer move``: plan a collision-free move, time it to the servos, check every joint's torque.

    designer move FILE (--to Q.json | --target NAME=x,y,z [--target ...]) [--from Q0.json]
                  [-o motion.json] [--speed F] [--dt S] [--time-limit S] [--seed N] [--simulate]

Prints one JSON object: the summary of motion.json (schemas/motion.schema.json)
without its samples: ``feasible``, ``message``, ``violations`` (axis, kind,
first time, by how much), ``duration_s``, per joint the peak torque and peak
fraction of its effort, ``min_clearance_mm``, the planning time and the
limits used with their sources. ``-o`` writes motion.json with the timed
samples (t, q, qd, qdd, tau). ``--simulate`` adds MuJoCo's tracking check
(designer.motion._simulate). Exit 0 feasible, 1 not (the move collides at
its goal, no path is found, a torque or the tracking check fails: the
message names the joint, when, and by how much), 2 bad input.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ._common import _load, _meshes, _with_q


def _parse_target(text: str) -> tuple[str, tuple[float, float, float]]:
    import argparse

    name, sep, rest = text.partition("=")
    parts = rest.split(",")
    try:
        xyz = tuple(float(p) for p in parts)
    except ValueError:
        xyz = ()
    if not sep or not name or len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
        raise argparse.ArgumentTypeError(f"expected NAME=x,y,z (a link label and a point in metres), got {text!r}")
    return name, xyz


def _finite(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x


def cmd_move(a) -> int:
    from ..model import DesignerError
    from ..motion._plan import MotionError, goal_for_targets, plan_move

    d = _load(a.file, a.catalog)
    if a.start:
        d = _with_q(d, a.start)
    meshes = _meshes(a.catalog)
    q0 = d.q_vector()
    if not 0.0 < a.speed <= 10.0:
        raise DesignerError(f"--speed must be in (0, 10], got {a.speed}")
    if not 1e-4 <= a.dt <= 1.0:
        raise DesignerError(f"--dt must be in [0.0001, 1] s, got {a.dt}")
    try:
        if a.to:
            q1 = _with_q(d, a.to).q_vector()
        else:
            q1 = goal_for_targets(d, dict(a.target), q0, seed=a.seed or 0, meshes=meshes)
        motion = plan_move(d, q0, q1, speed=a.speed, dt=a.dt, time_limit=a.time_limit, seed=a.seed, meshes=meshes)
    except MotionError as e:
        sys.stdout.write(json.dumps({"feasible": False, "message": f"infeasible: {e}", "violations": []}, indent=2)
                         + "\n")
        print(f"infeasible: {e}", file=sys.stderr)
        return 1
    report = motion.report()
    if a.simulate:
        from ..formats import export_mjcf
        from ..motion._simulate import track_in_mujoco

        xml = export_mjcf(d, mesh_filename=lambda name: str(meshes.path(name))).xml
        try:
            report["simulation"] = track_in_mujoco(motion, xml)
        except MotionError as e:
            raise DesignerError(str(e)) from None
        if not report["simulation"]["ok"]:
            report["feasible"] = False
            report["message"] += "; " + report["simulation"]["message"]
    report = _finite(report)
    if a.output:
        Path(a.output).write_text(json.dumps(report, allow_nan=False) + "\n")
    summary = {k: v for k, v in report.items() if k not in ("samples", "waypoints")}
    summary["samples"] = len(report["samples"]["t"])
    sys.stdout.write(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    if not report["feasible"]:
        print(report["message"], file=sys.stderr)
    return 0 if report["feasible"] else 1


def register(add) -> None:
    sp = add("move", cmd_move, "plan a collision-free move to a pose or target points, time it within each "
                               "servo's velocity and acceleration limits, report every joint's peak torque; "
                               "exit 0 feasible, 1 not, 2 bad input")
    goal = sp.add_mutually_exclusive_group(required=True)
    goal.add_argument("--to", metavar="Q.json", help="goal pose: JSON object mapping joint-axis names to radians "
                                                     "(axes not named keep the start's values)")
    goal.add_argument("--target", metavar="NAME=x,y,z", type=_parse_target, action="append",
                      help="put link NAME's origin at the world point x,y,z (m); repeat for several links")
    sp.add_argument("--from", dest="start", metavar="Q0.json", help="start pose (default: the file's own values)")
    sp.add_argument("-o", "--output", metavar="motion.json", help="write the timed samples here")
    sp.add_argument("--speed", type=float, default=1.0, help="scale every velocity and acceleration limit (default 1)")
    sp.add_argument("--dt", type=float, default=0.01, help="sample period of the timed move (s, default 0.01)")
    sp.add_argument("--time-limit", type=float, default=10.0, help="planner time limit (s, default 10)")
    sp.add_argument("--seed", type=int, default=0, help="planner seed (default 0)")
    sp.add_argument("--simulate", action="store_true",
                    help="also track the move in MuJoCo with position servos (tracking error, saturation)")
