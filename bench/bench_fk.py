#!/usr/bin/env python
"""Forward-kinematics benchmark: designer.core's compiled model vs pinocchio.

For chains of 1..128 RobMAT modules (port 1 of each new module on port 4 of
the last) and branched trees (platform hubs with RobMAT arms), measure

- ``fk 1 [us]``: one ``model.fk(q)`` call (all link poses), microseconds;
- ``batch [cfg/s]``: configurations per second of ``model.fk(Q)``, Q (B, n);
- ``compile [ms]``: ``compile_design`` on a fresh copy of the design
  (layout included);
- beside them pinocchio on the design's exported URDF
  (``pinocchio.buildModelFromXML``, then ``forwardKinematics`` +
  ``updateFramePlacements``; batch = a Python loop), the ratios, and the
  largest difference between pinocchio's link poses and ours at one random q.

Figures are printed, not asserted. pinocchio is optional (``pip install pin``);
without it only our figures are printed.

Usage: python bench/bench_fk.py [--quick] [--sizes 1,2,4] [--batch 1024]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from designer.core import Design, compile_design, model_of  # noqa: E402
from designer.core._urdf import export_urdf  # noqa: E402

try:
    import pinocchio as pin
except ImportError:  # benchmark-only extra
    pin = None


# ----------------------------------------------------------------- designs
def chain(n: int) -> Design:
    d = Design().place("robmat")
    for _ in range(n - 1):
        d = d.attach("robmat", 1, (d.modules[-1].id, 4))
    return d


def hub_tree(arm: int, levels: int = 1) -> Design:
    """A platform hub with 5 arms of ``arm`` RobMAT modules; with levels = 2
    each arm ends in another hub with 4 more arms. Arms end in tools."""
    d = Design().place("platform")

    def grow_hub(d: Design, hub: str, ports, level: int) -> Design:
        for port in ports:
            d = d.attach("robmat", 1, (hub, port))
            for _ in range(arm - 1):
                d = d.attach("robmat", 1, (d.modules[-1].id, 4))
            if level < levels:
                d = d.attach("platform", 1, (d.modules[-1].id, 4))
                d = grow_hub(d, d.modules[-1].id, (2, 3, 4, 5), level + 1)
            else:
                d = d.attach("tool", 1, (d.modules[-1].id, 4))
        return d

    return grow_hub(d, "m1", (2, 3, 4, 5, 6), 1)


# ----------------------------------------------------------------- timing
def best_per_call(fn, min_time: float = 0.2, repeat: int = 5) -> float:
    """Seconds per call: the best of ``repeat`` runs of about min_time/repeat each."""
    fn()
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt > min_time / repeat / 4 or n > 1 << 20:
            break
        n *= 2
    n = max(1, int(n * (min_time / repeat) / max(dt, 1e-9)))
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def bench_design(name: str, d: Design, batch: int, min_time: float) -> dict:
    model = model_of(d)
    rng = np.random.default_rng(0)
    lim = model.limits
    q = rng.uniform(lim[:, 0], lim[:, 1])
    B = max(8, min(batch, 400_000 // max(1, model.n_links)))  # keep Q's poses to a few hundred MB
    Q = rng.uniform(lim[:, 0], lim[:, 1], size=(B, model.n_axes))

    row = {"name": name, "links": model.n_links, "dof": model.n_axes}
    row["fk1_us"] = best_per_call(lambda: model.fk(q), min_time) * 1e6
    row["batch_cfg_s"] = B / best_per_call(lambda: model.fk(Q), min_time, repeat=3)
    row["B"] = B
    row["compile_ms"] = best_per_call(lambda: compile_design(dataclasses.replace(d)), min_time, repeat=3) * 1e3

    if pin is not None:
        xml = export_urdf(d).xml
        row["pin_build_ms"] = best_per_call(lambda: pin.buildModelFromXML(xml), min_time, repeat=3) * 1e3
        pm = pin.buildModelFromXML(xml)
        data = pm.createData()
        idx_q = np.array([pm.joints[pm.getJointId(a)].idx_q for a in model.axis_names], dtype=int)
        frames = [pm.getFrameId(label) for label in model.labels]

        def to_pin(qq):
            qp = pin.neutral(pm)
            qp[idx_q] = qq
            return qp

        qp = to_pin(q)

        def pin_fk(qp=qp):
            pin.forwardKinematics(pm, data, qp)
            pin.updateFramePlacements(pm, data)

        row["pin_fk1_us"] = best_per_call(pin_fk, min_time) * 1e6
        Qp = [to_pin(x) for x in Q]

        def pin_batch():
            for x in Qp:
                pin.forwardKinematics(pm, data, x)
                pin.updateFramePlacements(pm, data)

        row["pin_batch_cfg_s"] = B / best_per_call(pin_batch, min_time, repeat=3)
        # Sanity: the same poses at one random q.
        pin_fk()
        ours = model.fk(q)
        row["max_err"] = max(float(np.abs(data.oMf[f].homogeneous - ours[i]).max()) for i, f in enumerate(frames))
    return row


def fmt(x, spec):
    return "-" if x is None else format(x, spec)


def print_table(rows: list[dict]) -> None:
    have_pin = pin is not None
    cols = [("design", "name", "<20s"), ("links", "links", ">5d"), ("dof", "dof", ">4d"),
            ("fk 1 [us]", "fk1_us", ">10.1f"), ("batch [cfg/s]", "batch_cfg_s", ">13,.0f"), ("B", "B", ">5d"),
            ("compile [ms]", "compile_ms", ">12.2f")]
    if have_pin:
        cols += [("pin fk 1 [us]", "pin_fk1_us", ">13.1f"), ("pin loop [cfg/s]", "pin_batch_cfg_s", ">16,.0f"),
                 ("pin build [ms]", "pin_build_ms", ">14.2f"), ("fk1 ours/pin", "r1", ">12.2f"),
                 ("batch ours/pin", "rb", ">14.2f"), ("max abs dT", "max_err", ">9.1e")]
        for r in rows:
            r["r1"] = r["fk1_us"] / r["pin_fk1_us"]
            r["rb"] = r["batch_cfg_s"] / r["pin_batch_cfg_s"]
    print("| " + " | ".join(h for h, _, _ in cols) + " |")
    print("|" + "|".join("---" if i == 0 else "---:" for i in range(len(cols))) + "|")
    for r in rows:
        print("| " + " | ".join(fmt(r.get(key), spec).strip() for _, key, spec in cols) + " |")
    if not have_pin:
        print("\nnote: pinocchio is not installed (pip install pin); only designer.core's figures are shown.")
    else:
        print(f"\npinocchio {pin.__version__}: fk 1 = forwardKinematics + updateFramePlacements on the exported URDF; "
              "pin loop = the same in a Python loop over the batch. Ratios < 1 for 'fk1' and > 1 for 'batch' favour designer.core.")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="FK benchmark: designer.core vs pinocchio")
    ap.add_argument("--sizes", default="1,2,4,8,16,32,64,128", help="chain lengths (modules)")
    ap.add_argument("--batch", type=int, default=1024, help="batch size B (capped for large designs)")
    ap.add_argument("--quick", action="store_true", help="shorter timing runs")
    args = ap.parse_args(argv)
    min_time = 0.05 if args.quick else 0.3
    designs = [(f"chain {n}", chain(n)) for n in (int(s) for s in args.sizes.split(",") if s)]
    designs += [("hub 5x2 + tools", hub_tree(2, 1)), ("hub 5x2, 4x2 sub-hubs", hub_tree(2, 2))]
    rows = []
    for name, d in designs:
        rows.append(bench_design(name, d, args.batch, min_time))
        print(f"  measured {name}", file=sys.stderr, flush=True)
    import platform as _platform

    print(f"python {_platform.python_version()}, numpy {np.__version__}, {_platform.machine()}; "
          f"best of several runs; B = batch size of model.fk(Q)\n")
    print_table(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
