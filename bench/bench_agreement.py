"""How far the collision model is from independent physics (issue 18).

Two figures, each against MuJoCo (the ``mujoco`` package, test extra):

* depths: for every pair of shape kinds (box, cylinder, sphere, capsule,
  convex mesh) and each kind against the floor, random relative poses of a
  probe design (tests/oracles.py: two shapes joined by three slides and
  three hinges); the collision model's depth of the pair against
  ``-mj_geomDistance`` on the design's MJCF export (0 where either says
  apart). Prints the worst difference per pair of kinds.
* contacts: random poses of every example with surroundings
  (tests/oracles.py ``with_surroundings``: a floor under the root and a few
  obstacles); the link pairs ``designer check`` reports deeper than 2 mm
  against those MuJoCo's ``mj_forward`` on the exported model finds deeper
  than 2 mm. Prints the pairs only one of them finds (pairs within 0.3 mm
  of 2 mm in either engine are not counted: the two engines' depths differ
  by up to about 0.1 mm).

Run from the repository root (``PYTHONPATH`` chooses the designer measured,
e.g. an older tree unpacked with ``git archive``)::

    python bench/bench_agreement.py                  # 200 pairs per kind, 50 poses per example
    python bench/bench_agreement.py --pairs 50 --poses 10

Prints tables; asserts nothing.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT))  # tests/oracles.py (designer: the installed one, or PYTHONPATH's)

from designer.core import load, model_of  # noqa: E402
from designer.physics import collision_model_of
from tests import oracles  # noqa: E402


def depth_errors(n_pairs: int, rng: np.random.Generator) -> list[list[str]]:
    import mujoco

    rows = []
    kinds = list(oracles.SHAPES)
    cases = list(itertools.combinations_with_replacement(kinds, 2)) + [(k, "floor") for k in kinds]
    for a, b in cases:
        # Against the floor: the plane z = 0 under the second shape (the first, a sphere at the
        # origin, is not compared).
        d = oracles.probe_design("sphere", a, floor_z=0.0) if b == "floor" else oracles.probe_design(a, b)
        m, data = oracles.mujoco_model(d)
        model = model_of(d)
        cm = collision_model_of(d)
        first, last = model.links[0], model.links[-1]
        g1 = "floor" if b == "floor" else "L1_collision1"
        worst, worst_at, n_deep = 0.0, None, 0
        for _ in range(n_pairs):
            q = oracles.random_probe_q(rng, 0.06)
            oracles.set_qpos(m, data, d, q)
            mujoco.mj_kinematics(m, data)
            truth = max(0.0, -oracles.geom_distance(m, data, g1, "L7_collision1"))
            want = {last, "floor"} if b == "floor" else {first, last}
            ours = max([c.depth_m for c in cm.contacts(model.fk(q))
                        if {c.a, getattr(c.b, "name", c.b)} == want], default=0.0)
            n_deep += truth > 1e-4
            err = abs(ours - truth)
            if err > worst:
                worst, worst_at = err, (ours, truth)
        rows.append([f"{a} / {b}", str(n_pairs), str(n_deep), f"{worst * 1000:.3f}",
                     "-" if worst_at is None else f"{worst_at[0] * 1000:.2f} vs {worst_at[1] * 1000:.2f}"])
    return rows


def contact_disagreements(n_poses: int, rng: np.random.Generator) -> list[list[str]]:
    import mujoco

    rows = []
    for path in sorted((ROOT / "examples").glob("*.json")):
        d = oracles.with_surroundings(load(path))
        model = model_of(d)
        cm = collision_model_of(d)
        m, data = oracles.mujoco_model(d)
        missing = extra = compared = 0
        for q in oracles.random_poses(d, n_poses, rng):
            oracles.set_qpos(m, data, d, q)
            mujoco.mj_forward(m, data)
            ours = oracles.designer_pairs(d, cm.contacts(model.fk(q)), 0.0)
            theirs = oracles.mujoco_pairs(m, data, 0.0)
            for key in set(ours) | set(theirs):
                a, b = ours.get(key, 0.0), theirs.get(key, 0.0)
                if oracles.near_threshold(a, b):
                    continue
                compared += (a > oracles.THRESHOLD) or (b > oracles.THRESHOLD)
                missing += a > oracles.THRESHOLD and b <= oracles.THRESHOLD
                extra += b > oracles.THRESHOLD and a <= oracles.THRESHOLD
        rows.append([path.name, str(n_poses), str(compared), str(missing), str(extra)])
    return rows


def table(head: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(head) + " |", "|---" + "|---:" * (len(head) - 1) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=200, help="random poses per pair of shape kinds")
    ap.add_argument("--poses", type=int, default=50, help="random poses per example")
    a = ap.parse_args()
    import designer

    print(f"designer from {Path(designer.__file__).parent}\n")
    rng = np.random.default_rng(0)
    print(table(["shapes", "poses", "interpenetrating", "worst |ours - MuJoCo| [mm]", "there: ours vs MuJoCo [mm]"],
                depth_errors(a.pairs, rng)), flush=True)
    print()
    print(table(["example", "poses", "pairs deeper than 2 mm", "designer only (missing in MuJoCo)", "MuJoCo only"],
                contact_disagreements(a.poses, rng)))


if __name__ == "__main__":
    main()
