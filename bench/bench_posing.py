"""Benchmark of the Pose tab (issue 11): a tool drag step, the IK inside it, and workspace sampling.

    python bench/bench_posing.py             # about a minute
    python bench/bench_posing.py --drags 5   # more drags per design

For each design (the Fig. 4 two-module chain, the IMPROV arm, RobMAT chains of 8 and 32 modules; the
end-effector is the design's first), on ``designer.testing.DesignerHarness`` over loopback:

* **drag**: the page drags the tool handle towards a pose the joints can give (forward kinematics at
  random joint values near the current ones), sending its messages without waiting: the time from
  the first message to the acknowledgement of the drag's end, not counting the views that follow a
  moment later (``drag_tool(settle=False)``). A drag of one pose (start, one move, end: one IK step
  on the server, with joint limits, loops and no new collision, then the sliders and the scene sent)
  is the round trip of a step; a drag through 20 poses shows the merging: moves that queue while one
  is solved are merged (the newest wins, as for a hand on the handle), so it costs far less than 20
  steps.
* **IK**: ``solve_ik`` alone with the tab's iteration budget per move (50) and at a drag's end (200,
  to settle on the closest pose), from the current values to such targets.
* **workspace**: ``sample_workspace`` of that end-effector, 5000 samples, collision-free (the
  sampling behind the tab's Sample button, without the manipulability it then computes per point):
  samples tried per second, and how many were dropped as colliding.

Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from designer.app._posing_tab import END_ITERATIONS, STEP_ITERATIONS, end_effectors  # noqa: E402
from designer.core import Design, load, model_of  # noqa: E402
from designer.examples import fig4_chain  # noqa: E402
from designer.motion import sample_workspace, solve_ik
from designer.physics import collision_model_of
from designer.testing import DesignerHarness  # noqa: E402

STEPS = 20


def chain(n: int) -> Design:
    d = Design().place("robmat")
    for _ in range(n - 1):
        d = d.attach("robmat", 1, (d.modules[-1].id, 4))
    return d.set_floor("auto")


def designs() -> list[tuple[str, Design]]:
    return [("fig4 two-module chain", fig4_chain(1)),
            ("IMPROV arm", load(ROOT / "examples" / "improv_arm.json")),
            ("robmat chain of 8", chain(8)),
            ("robmat chain of 32", chain(32))]


def targets(d: Design, link: int, rng: np.random.Generator) -> np.ndarray:
    """A reachable pose near the current one: FK at joint values moved by up to 0.3 rad (within limits)."""
    model = model_of(d)
    q0 = d.q_vector()
    q = np.clip(q0 + rng.uniform(-0.3, 0.3, len(q0)), model.limits[:, 0], model.limits[:, 1])
    return model.fk(q)[link]


def path(T0: np.ndarray, T1: np.ndarray, steps: int) -> list[np.ndarray]:
    import viser.transforms as vtf

    a, b = vtf.SE3.from_matrix(T0), vtf.SE3.from_matrix(T1)
    delta = (a.inverse() @ b).log()
    return [(a @ vtf.SE3.exp(delta * t)).as_matrix() for t in np.linspace(1.0 / steps, 1.0, steps)]


def bench(name: str, d: Design, drags: int, rng: np.random.Generator) -> dict:
    model = model_of(d)
    ref = end_effectors(d)[0]
    link = model.index[ref]
    label = d.layout.link_labels[ref]
    row = {"design": name, "modules": len(d.modules), "axes": len(d.q_vector()), "tool": label}
    # IK alone, with the tab's budget, towards targets like the drag's
    q0 = d.q_vector()
    for col, budget in (("ik step [ms]", STEP_ITERATIONS), ("ik at the end [ms]", END_ITERATIONS)):
        ik = []
        for _ in range(30):
            T = targets(d, link, rng)
            t0 = time.perf_counter()
            solve_ik(model, q0, link, T, position_only=False, max_iter=budget)
            ik.append(time.perf_counter() - t0)
        row[col] = 1e3 * statistics.median(ik[3:])
    # drags through the page
    times: dict[int, list[float]] = {1: [], STEPS: []}
    with DesignerHarness(d, timeout=60.0) as h:
        page = h.page()
        page.drag_tool(label, model.fk(h.session.design.q_vector())[link], position_only=False)  # warm up
        for _ in range(drags):
            for steps in times:
                cur = h.session.design
                T0 = model_of(cur).fk(cur.q_vector())[link]
                poses = path(T0, targets(cur, link, rng), steps)
                t0 = time.perf_counter()
                page.drag_tool(label, poses, position_only=False, settle=False)
                times[steps].append(time.perf_counter() - t0)
                h.settle()
    row["drag of 1 pose [ms]"] = 1e3 * statistics.median(times[1])
    row[f"drag of {STEPS} poses [ms]"] = 1e3 * statistics.median(times[STEPS])
    # workspace, as the tab samples it
    cm = collision_model_of(d)
    t0 = time.perf_counter()
    ws = sample_workspace(model, link, 5000, rng=0, collision_model=cm if cm.checked.any() else None)
    dt = time.perf_counter() - t0
    row["workspace [tried/s]"] = 5000 / dt
    row["colliding"] = ws.n_colliding
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drags", type=int, default=3)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(7)
    rows = [bench(name, d, args.drags, rng) for name, d in designs()]
    cols = list(rows[0])
    print("\n| " + " | ".join(cols) + " |")
    print("|" + "|".join("---" if c in ("design", "tool") else "---:" for c in cols) + "|")
    for r in rows:
        print("| " + " | ".join(f"{r[c]:,.1f}" if isinstance(r[c], float) else str(r[c]) for c in cols) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
