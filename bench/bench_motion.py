"""Planning, timing and tracking figures of designer move (designer/motion/_plan.py, _simulate.py).

    PYTHONPATH=. python bench/bench_motion.py [--repeats 3]

For fig4_four_chain and improv_arm, between two poses each (their own and a
goal below), and for a two-module arm with a ball in the way (the planner
has to go round it: tests/test_motion.py's scene), each also with OMPL
forced (no straight-line shortcut first): planning time (OMPL
RRT-Connect + simplifyMax, or the straight line when it is free; best and
median of --repeats, fresh seeds), collision checks, the timed duration, the
peak torque fraction, and MuJoCo's tracking error of the move with the
default-gain servos (designer.motion._simulate). Prints the load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import designer.core as core  # noqa: E402
from designer.core import Design, model_of  # noqa: E402
from designer.formats import export_mjcf  # noqa: E402
from designer.model import Obstacle, default_mesh_library  # noqa: E402
from designer.motion._plan import plan_move  # noqa: E402
from designer.motion._simulate import track_in_mujoco  # noqa: E402

GOALS = {
    "fig4_four_chain": {"J1_q1": 1.5, "J1_q2": 0.9, "J3_q2": -0.9, "J5_q1": 2.0},
    "improv_arm": {"J2_q1": 0.8, "J3_q1": -0.6, "J6_q1": 0.5},
}
Q0 = np.array([-0.225, 0.857, 0.0, -0.282, 0.227, 1.866])
Q1 = np.array([1.692, -0.075, 0.972, -0.01, 0.055, 1.077])


def ball():
    d = Design().place("robmat").attach("robmat", 1, ("m1", 4)).attach("tool", 1, ("m2", 4)).set_floor("auto")
    T = np.eye(4)
    T[:3, 3] = (0.0724, -0.1322, 0.1921)
    return d.add_obstacle(Obstacle(name="ball", shape={"type": "sphere", "radius": 0.03}, T_world=T.tolist()))


def cases():
    for name, goal in GOALS.items():
        d = core.load(ROOT / "examples" / f"{name}.json")
        yield name, d, d.q_vector(), d.set_joint_values(goal).q_vector()
    yield "two modules round a ball", ball(), Q0, Q1


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    lib = default_mesh_library()
    print(f"load average at start {os.getloadavg()[0]:.2f}")
    print("| design | axes | planner | planning [s] best / median | checks | timing [s] | duration [s] | "
          "peak torque / effort | min clearance [mm] | MuJoCo max / RMS tracking error [rad] | saturated |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for (name, d, q0, q1), straight in [(c, s) for c in cases() for s in (True, False)]:
        if not straight:
            name += " (OMPL forced)"
        runs = []
        for r in range(a.repeats):
            t = time.perf_counter()
            mo = plan_move(d, q0, q1, seed=None, straight_first=straight)  # a fresh OMPL seed each run
            runs.append((time.perf_counter() - t, mo))
        pl = [mo.planning_s for _, mo in runs]
        mo = runs[-1][1]
        rep = mo.report()
        sim = track_in_mujoco(mo, export_mjcf(d, mesh_filename=lambda n: str(lib.path(n))).xml)
        print(f"| {name} | {model_of(d).n_axes} | {rep['planner']} | {min(pl):.3f} / {statistics.median(pl):.3f} | "
              f"{rep['collision_checks']} | {rep['timing_s']:.3f} | {rep['duration_s']:.3f} | {rep['max_peak_fraction']:.3f} | "
              f"{rep['min_clearance_mm']:.1f} | {sim['max_tracking_error_rad']:.4f} / "
              f"{sim['rms_tracking_error_rad']:.4f} | {', '.join(sim['saturated']) or 'none'} |")
    print(f"load average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
