"""Physics checks: how long a collision check takes per slider move, and what
a structural edit costs (issue 8).

For binary trees (and chains) of N RobMAT modules this times, with
``designer.physics._collision``:

* compile: building the collision model (shapes into fcl's broadphase), once
  per structural edit;
* slider move: ``contacts(poses)`` after moving one axis near the root (every
  downstream link moves) and one near a leaf (two links move), median over
  moves, poses from the compiled FK;
* random pose: ``contacts`` and ``any_contact`` at random poses (all links move);
* clearance: ``min_clearance`` at home pose;
* statics: ``gravity_torques`` at one pose and ``worst_load`` over 2000 samples
  (when designer.physics._statics exists).

Run from the repository root::

    python bench/bench_physics.py                 # sizes 8, 64, 256
    python bench/bench_physics.py --sizes 8,64
    python bench/bench_physics.py --floor         # each design also on a floor under its root (as new designs are)
    python bench/bench_physics.py --floor --sizes 64 --only "tree 64 + floor"   # one row

Prints a table; asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from designer.core import Design, model_of
from designer.physics import CollisionModel


def tree(n: int) -> Design:
    """``n`` RobMAT modules, children on ports 4 and 5 of each end link, breadth first
    (the shape bench_web.py uses)."""
    d = Design().place("robmat")
    free = [(d.modules[0].id, 4), (d.modules[0].id, 5)]
    while len(d.modules) < n:
        to = free.pop(0)
        d = d.attach("robmat", 1, to)
        m = d.modules[-1].id
        free += [(m, 4), (m, 5)]
    return d


def chain(n: int) -> Design:
    d = Design().place("robmat")
    while len(d.modules) < n:
        d = d.attach("robmat", 1, (d.modules[-1].id, 4))
    return d


def ms(f, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1000


def bench(name: str, d: Design, rng: np.random.Generator) -> list[str]:
    model = model_of(d)
    q0 = d.q_vector()
    compile_ms = ms(lambda: CollisionModel(d), 5)
    cm = CollisionModel(d)
    cm.contacts(model.fk(q0))
    lim = d.axis_limits()

    def moves(axis: int, k: int = 30):
        poses = []
        for v in np.linspace(-0.5, 0.5, k):
            q = q0.copy()
            q[axis] = v
            poses.append(model.fk(q))
        return poses

    root_moves, leaf_moves = moves(1), moves(d.n_axes - 2)
    it = iter(root_moves * 3)
    root_ms = ms(lambda: cm.contacts(next(it)), len(root_moves) * 3)
    it = iter(leaf_moves * 3)
    leaf_ms = ms(lambda: cm.contacts(next(it)), len(leaf_moves) * 3)
    Q = rng.uniform(lim[:, 0], lim[:, 1], size=(40, d.n_axes))
    P = model.fk(Q)
    it = iter(P)
    rand_ms = ms(lambda: cm.contacts(next(it)), len(P))
    it = iter(P)
    any_ms = ms(lambda: cm.any_contact(next(it)), len(P))
    clear_ms = ms(lambda: cm.min_clearance(model.fk(q0)), 5)
    row = [name, str(model.n_links), str(len(cm._objects)), f"{compile_ms:.1f}", f"{root_ms:.2f}", f"{leaf_ms:.2f}",
           f"{rand_ms:.2f}", f"{any_ms:.2f}", f"{clear_ms:.1f}"]
    try:
        from designer.physics import _statics
    except ImportError:
        row += ["-", "-"]
    else:
        g_ms = ms(lambda: _statics.gravity_torques(d), 20)
        w_ms = ms(lambda: _statics.worst_load(d, 2000, rng=np.random.default_rng(0)), 2)
        row += [f"{g_ms:.2f}", f"{w_ms:.0f}"]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="8,64,256")
    ap.add_argument("--floor", action="store_true", help="also time each design on a floor under its root")
    ap.add_argument("--only", metavar="ROW", help='time only the design of this row ("tree 64 + floor")')
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    head = ["design", "links", "shapes", "compile [ms]", "root-axis move [ms]", "leaf-axis move [ms]",
            "random pose [ms]", "any_contact [ms]", "clearance [ms]", "gravity [ms]", "worst of 2000 [ms]"]
    print("| " + " | ".join(head) + " |")
    print("|---" + "|---:" * (len(head) - 1) + "|")
    for n in (int(x) for x in a.sizes.split(",")):
        designs = [(f"tree {n}", tree(n)), (f"chain {n}", chain(n))]
        if a.floor:
            designs += [(f"{name} + floor", d.set_floor("auto")) for name, d in designs]
        for name, d in designs:
            if a.only is None or name == a.only:
                print("| " + " | ".join(bench(name, d, rng)) + " |", flush=True)


if __name__ == "__main__":
    main()
