#!/usr/bin/env python
"""Forward-kinematics benchmark: designer.core's compiled model vs pinocchio,
and vs designer.core before the compiled FK (numpy, commit 265a324).

For chains of 1..128 RobMAT modules (port 1 of each new module on port 4 of
the last) and branched trees (platform hubs with RobMAT arms), measure

- ``fk 1 [us]``: one ``model.fk(q)`` call (all link poses), microseconds;
- ``batch [cfg/s]``: configurations per second of ``model.fk(Q)``, Q (B, n);
- ``J [us]``: one ``space_jacobian(model, q, last link)`` call;
- ``compile [ms]``: ``compile_design`` on a fresh copy of the design
  (layout included);
- beside them pinocchio on the design's exported URDF
  (``pinocchio.buildModelFromXML``, then ``forwardKinematics`` +
  ``updateFramePlacements``; batch = a Python loop), the ratios, and the
  largest difference between pinocchio's link poses and ours at one random q;
- "before": the same fk 1 / batch / J figures of designer.core at commit
  BEFORE (the numpy FK), timed in a subprocess that imports designer from
  ``git archive BEFORE designer`` unpacked in a temp folder (this script
  with BENCH_FK_DESIGNER_SRC pointing there; ``--no-before`` skips it);
- startup: ``import designer.core``, the first FK call of a fresh process
  with an empty numba cache (compile) and with the cache filled, and the
  wall time of ``python -m designer fk examples/fig4_six_chain.json`` and
  ``python -m designer --version`` (cold = empty NUMBA_CACHE_DIR).

Figures are printed, not asserted. pinocchio is optional (``pip install pin``);
without it only our figures are printed.

Usage: python bench/bench_fk.py [--quick] [--sizes 1,2,4] [--batch 1024] [--no-before] [--no-startup]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BEFORE = "265a324"  # the last commit with the numpy FK
# The "before" worker imports designer from an old tree (see run_before).
SRC = Path(os.environ.get("BENCH_FK_DESIGNER_SRC") or ROOT).resolve()
sys.path.insert(0, str(SRC))

import designer  # noqa: E402

assert Path(designer.__file__).resolve().is_relative_to(SRC), f"designer imported from {designer.__file__}, not {SRC}"
from designer.core import Design, compile_design, model_of  # noqa: E402

try:  # noqa: E402
    from designer.kinematics import space_jacobian
except ImportError:  # the "before" tree (commit BEFORE) had designer.core only
    from designer.core._jacobian import space_jacobian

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


def inputs(d: Design, batch: int):
    """The model, one random q and a batch Q (the same in every process: seeded)."""
    model = model_of(d)
    rng = np.random.default_rng(0)
    lim = model.limits
    q = rng.uniform(lim[:, 0], lim[:, 1])
    B = max(8, min(batch, 400_000 // max(1, model.n_links)))  # keep Q's poses to a few hundred MB
    Q = rng.uniform(lim[:, 0], lim[:, 1], size=(B, model.n_axes))
    return model, q, Q


def bench_ours(d: Design, batch: int, min_time: float) -> dict:
    model, q, Q = inputs(d, batch)
    row = {"links": model.n_links, "dof": model.n_axes, "B": len(Q)}
    row["fk1_us"] = best_per_call(lambda: model.fk(q), min_time) * 1e6
    row["batch_cfg_s"] = len(Q) / best_per_call(lambda: model.fk(Q), min_time, repeat=3)
    row["jac_us"] = best_per_call(lambda: space_jacobian(model, q, model.n_links - 1), min_time) * 1e6
    return row


def bench_design(name: str, d: Design, batch: int, min_time: float) -> dict:
    model, q, Q = inputs(d, batch)
    row = {"name": name, **bench_ours(d, batch, min_time)}
    row["compile_ms"] = best_per_call(lambda: compile_design(dataclasses.replace(d)), min_time, repeat=3) * 1e3
    row["poses"] = model.fk(q)

    if pin is not None:
        try:
            from designer.formats import export_urdf
        except ImportError:  # the "before" tree
            from designer.core._urdf import export_urdf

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

        row["pin_batch_cfg_s"] = len(Q) / best_per_call(pin_batch, min_time, repeat=3)
        # Sanity: the same poses at one random q.
        pin_fk()
        ours = row["poses"]
        row["max_err"] = max(float(np.abs(data.oMf[f].homogeneous - ours[i]).max()) for i, f in enumerate(frames))
    return row


def designs(sizes: str):
    out = [(f"chain {n}", chain(n)) for n in (int(s) for s in sizes.split(",") if s)]
    return out + [("hub 5x2 + tools", hub_tree(2, 1)), ("hub 5x2, 4x2 sub-hubs", hub_tree(2, 2))]


def worker(args) -> int:
    """The "before" side: our figures for every design as JSON lines, poses to --poses-dir."""
    for name, d in designs(args.sizes):
        row = {"name": name, **bench_ours(d, args.batch, args.min_time)}
        model, q, _ = inputs(d, args.batch)
        np.save(Path(args.poses_dir) / f"{name}.npy", model.fk(q))
        print(json.dumps(row), flush=True)
    return 0


@contextlib.contextmanager
def before_tree():
    """designer/ at commit BEFORE, unpacked in a temp folder (git archive)."""
    with tempfile.TemporaryDirectory(prefix="bench_fk_before_") as tmp:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", BEFORE, "designer"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        yield tmp


def run_before(args, rows: list[dict], tmp: str) -> None:
    """Time designer.core from the tree in ``tmp`` in a subprocess; adds before_* to rows."""
    env = {**os.environ, "BENCH_FK_DESIGNER_SRC": tmp}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--poses-dir", tmp, "--sizes", args.sizes,
           "--batch", str(args.batch), "--min-time", str(args.min_time)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    by_name = {r["name"]: r for r in map(json.loads, out.splitlines())}
    for r in rows:
        b = by_name[r["name"]]
        for k in ("fk1_us", "batch_cfg_s", "jac_us"):
            r["before_" + k] = b[k]
        r["before_dT"] = float(np.abs(np.load(Path(tmp) / f"{r['name']}.npy") - r["poses"]).max())


# ----------------------------------------------------------------- startup
FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np
from designer.core import Design, model_of
try:
    from designer.kinematics import space_jacobian
except ImportError:  # a tree from before designer.kinematics
    from designer.core._jacobian import space_jacobian
t1 = time.perf_counter()
d = Design().place("robmat")
for _ in range(7):
    d = d.attach("robmat", 1, (d.modules[-1].id, 4))
model = model_of(d)
q = np.zeros(model.n_axes)
t2 = time.perf_counter()
model.fk(q)
t3 = time.perf_counter()
model.fk(np.zeros((4, model.n_axes)))
space_jacobian(model, q, model.n_links - 1)
t4 = time.perf_counter()
print(t1 - t0, t3 - t2, t4 - t3)
"""


def startup(before_src: str | None, repeat: int = 3) -> list[tuple]:
    """(what, cold [ms], warm [ms], before [ms]): cold with an empty
    NUMBA_CACHE_DIR, warm with the one the cold run filled, before with the
    numpy FK of ``before_src`` (None: not timed); medians of ``repeat`` runs."""

    def wall(cmd, env, cwd=ROOT):
        t0 = time.perf_counter()
        subprocess.run(cmd, env=env, cwd=cwd, stdout=subprocess.DEVNULL, check=True)
        return (time.perf_counter() - t0) * 1e3

    def first_call(env, cwd=ROOT):
        out = subprocess.run([sys.executable, "-c", FIRST_CALL], env=env, cwd=cwd, capture_output=True, text=True,
                             check=True).stdout.split()
        return [float(x) * 1e3 for x in out]

    env0 = {k: v for k, v in os.environ.items() if k != "BENCH_FK_DESIGNER_SRC"}
    example = str(ROOT / "examples" / "fig4_six_chain.json")
    fk_cmd = [sys.executable, "-m", "designer", "fk", example]
    ver_cmd = [sys.executable, "-m", "designer", "--version"]
    # The old tree has no designer/__main__.py: its CLI's main() directly.
    old_fk_cmd = [sys.executable, "-c", f"from designer.cli import main; raise SystemExit(main(['fk', {example!r}]))"]
    cold, warm, old = [], [], []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="bench_fk_cache_", ignore_cleanup_errors=True) as tmp:
            env = {**env0, "NUMBA_CACHE_DIR": tmp}
            c = first_call(env)  # compiles and fills the cache
            w = first_call(env) + [wall(fk_cmd, env), wall(ver_cmd, env)]
            shutil.rmtree(tmp)
            cold.append(c + [wall(fk_cmd, env)])  # the CLI with the cache emptied again
            warm.append(w)
        if before_src:
            old.append(first_call(env0, before_src) + [wall(old_fk_cmd, env0, before_src)])

    def med(rows, i):
        return statistics.median(r[i] for r in rows) if rows else None

    return [
        ("import numpy, designer.core", med(cold, 0), med(warm, 0), med(old, 0)),
        ("first model.fk(q), chain of 8 (compile or cache load)", med(cold, 1), med(warm, 1), med(old, 1)),
        ("then first batch fk + space_jacobian", med(cold, 2), med(warm, 2), med(old, 2)),
        ("designer fk examples/fig4_six_chain.json (wall)", med(cold, 3), med(warm, 3), med(old, 3)),
        ("designer --version (wall, no FK)", None, med(warm, 4), None),
    ]


def fmt(x, spec):
    return "-" if x is None else format(x, spec)


def print_table(rows: list[dict], before: str | None) -> None:
    have_pin = pin is not None
    for r in rows:
        if have_pin:
            r["r1"] = r["fk1_us"] / r["pin_fk1_us"]
            r["rb"] = r["batch_cfg_s"] / r["pin_batch_cfg_s"]
            if before:
                r["before_r1"] = r["before_fk1_us"] / r["pin_fk1_us"]
                r["before_rb"] = r["before_batch_cfg_s"] / r["pin_batch_cfg_s"]
    cols = [("design", "name", "<20s"), ("links", "links", ">5d"), ("dof", "dof", ">4d"),
            ("fk 1 [us]", "fk1_us", ">10.1f")]
    if have_pin:
        cols += [("pin fk 1 [us]", "pin_fk1_us", ">13.1f"), ("fk1 ours/pin", "r1", ">12.2f")]
    if before:
        cols += [("before fk 1 [us]", "before_fk1_us", ">10.1f")]
        cols += [("before fk1/pin", "before_r1", ">12.2f")] if have_pin else []
    cols += [("batch [cfg/s]", "batch_cfg_s", ">13,.0f")]
    if have_pin:
        cols += [("pin loop [cfg/s]", "pin_batch_cfg_s", ">16,.0f"), ("batch ours/pin", "rb", ">14.2f")]
    if before:
        cols += [("before batch [cfg/s]", "before_batch_cfg_s", ">13,.0f")]
        cols += [("before batch/pin", "before_rb", ">12.2f")] if have_pin else []
    cols += [("B", "B", ">5d"), ("J [us]", "jac_us", ">8.1f")]
    cols += [("before J [us]", "before_jac_us", ">8.1f")] if before else []
    cols += [("compile [ms]", "compile_ms", ">12.2f")]
    if have_pin:
        cols += [("pin build [ms]", "pin_build_ms", ">14.2f"), ("max abs dT pin", "max_err", ">9.1e")]
    cols += [("max abs dT before", "before_dT", ">9.1e")] if before else []
    print("| " + " | ".join(h for h, _, _ in cols) + " |")
    print("|" + "|".join("---" if i == 0 else "---:" for i in range(len(cols))) + "|")
    for r in rows:
        print("| " + " | ".join(fmt(r.get(key), spec).strip() for _, key, spec in cols) + " |")
    if not have_pin:
        print("\nnote: pinocchio is not installed (pip install pin); only designer.core's figures are shown.")
        return
    print(f"\npinocchio {pin.__version__}: fk 1 = forwardKinematics + updateFramePlacements on the exported URDF; "
          "pin loop = the same in a Python loop over the batch. Ratios < 1 for 'fk1' and > 1 for 'batch' favour "
          "designer.core." + (f" before = designer.core at {before} (numpy FK)." if before else ""))
    chains = [r for r in rows if r["name"].startswith("chain ") and int(r["name"][6:]) >= 4]
    if not chains:
        return
    print("\n| figure | " + " | ".join(f"{r['name'][6:]} modules" for r in chains) + " |")
    print("|---|" + "---:|" * len(chains))
    lines = [("batch FK / pinocchio in a Python loop (target >= 2)", "rb"), ("one FK call / pinocchio's (target <= 5 at 64)", "r1")]
    for label, key in lines:
        if before:
            print(f"| {label}, before | " + " | ".join(f"{r['before_' + key]:.2f}" for r in chains) + " |")
        print(f"| {label}{', after' if before else ''} | " + " | ".join(f"{r[key]:.2f}" for r in chains) + " |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="FK benchmark: designer.core vs pinocchio (and vs designer.core before)")
    ap.add_argument("--sizes", default="1,2,4,8,16,32,64,128", help="chain lengths (modules)")
    ap.add_argument("--batch", type=int, default=1024, help="batch size B (capped for large designs)")
    ap.add_argument("--quick", action="store_true", help="shorter timing runs")
    ap.add_argument("--no-before", action="store_true", help=f"do not time designer.core at {BEFORE}")
    ap.add_argument("--no-startup", action="store_true", help="do not time imports, compile and the CLI")
    ap.add_argument("--min-time", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--poses-dir", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.min_time is None:
        args.min_time = 0.05 if args.quick else 0.3
    if args.worker:
        return worker(args)
    rows = []
    for name, d in designs(args.sizes):
        rows.append(bench_design(name, d, args.batch, args.min_time))
        print(f"  measured {name}", file=sys.stderr, flush=True)
    with contextlib.ExitStack() as stack:
        before_src = None if args.no_before else stack.enter_context(before_tree())
        if before_src:
            print(f"  timing designer.core at {BEFORE} ...", file=sys.stderr, flush=True)
            run_before(args, rows, before_src)
        import platform as _platform

        import numba

        print(f"python {_platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
              f"{_platform.machine()}, {os.cpu_count()} cores; best of several runs; B = batch size of model.fk(Q)\n")
        print_table(rows, BEFORE if before_src else None)
        if not args.no_startup:
            print("  timing startup (fresh processes) ...", file=sys.stderr, flush=True)
            print(f"\n| fresh process | cold cache [ms] | warm cache [ms] | before ({BEFORE}, numpy) [ms] |\n"
                  "|---|---:|---:|---:|")
            for what, cold, warm, old in startup(before_src):
                print(f"| {what} | {fmt(cold, '.0f')} | {fmt(warm, '.0f')} | {fmt(old, '.0f')} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
