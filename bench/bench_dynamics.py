"""RNEA cost: designer.motion.inverse_dynamics (numba kernel) against
pinocchio's rnea on the exported URDF, chains of 4 to 64 RobMAT modules.

    PYTHONPATH=. python bench/bench_dynamics.py [--sizes 4,8,16,32,64] [--batch 1000]

Columns: one call [us] (best of 7 x 200, FK and screws included: the API a
caller uses), batch [cfg/s] (one call over B configurations), pinocchio one
rnea [us] and a Python loop over the same batch [cfg/s], and the largest
difference of the torques (N m)."""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pinocchio as pin

from designer.core import Design, model_of
from designer.formats import export_urdf
from designer.motion import inverse_dynamics, inverse_dynamics_batch


def chain(n: int) -> Design:
    d = Design().place("robmat")
    for k in range(1, n):
        d = d.attach("robmat", 1, (f"m{k}", 4), twist=k % 4)
    return d


def best(fn, reps=200, rounds=7):
    out = []
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(reps):
            fn()
        out.append((time.perf_counter() - t) / reps)
    return min(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="4,8,16,32,64")
    ap.add_argument("--batch", type=int, default=1000)
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}, batch {a.batch}")
    print("| modules | axes | ours 1 [us] | ours batch [cfg/s] | pin 1 [us] | pin loop [cfg/s] | 1 ours/pin | max abs dtau [N m] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for n in [int(s) for s in a.sizes.split(",")]:
        d = chain(n)
        model = model_of(d)
        rng = np.random.default_rng(0)
        N = model.n_axes
        Q = rng.uniform(model.limits[:, 0], model.limits[:, 1], (a.batch, N))
        Qd, Qdd = rng.normal(size=(a.batch, N)), rng.normal(size=(a.batch, N))
        inverse_dynamics(d, Q[0], Qd[0], Qdd[0])  # compile / load the kernels
        pm = pin.buildModelFromXML(export_urdf(d).xml)
        data = pm.createData()
        iq = [pm.joints[pm.getJointId(x)].idx_q for x in model.axis_names]
        iv = [pm.joints[pm.getJointId(x)].idx_v for x in model.axis_names]
        P = np.zeros((a.batch, pm.nq)), np.zeros((a.batch, pm.nv)), np.zeros((a.batch, pm.nv))
        P[0][:, iq], P[1][:, iv], P[2][:, iv] = Q, Qd, Qdd
        t1 = best(lambda: inverse_dynamics(d, Q[0], Qd[0], Qdd[0]))
        tb = best(lambda: inverse_dynamics_batch(d, Q, Qd, Qdd), reps=3, rounds=3)
        p1 = best(lambda: pin.rnea(pm, data, P[0][0], P[1][0], P[2][0]))

        def loop():
            for k in range(a.batch):
                pin.rnea(pm, data, P[0][k], P[1][k], P[2][k])
        pb = best(loop, reps=1, rounds=3)
        ref = np.array([pin.rnea(pm, data, P[0][k], P[1][k], P[2][k])[iv] for k in range(20)])
        err = np.abs(ref - inverse_dynamics_batch(d, Q[:20], Qd[:20], Qdd[:20])).max()
        print(f"| {n} | {N} | {t1 * 1e6:.1f} | {a.batch / tb:,.0f} | {p1 * 1e6:.1f} | {a.batch / pb:,.0f} | "
              f"{t1 / p1:.1f} | {err:.1e} |")
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
