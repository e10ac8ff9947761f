#!/usr/bin/env python
"""How long the ``designer`` commands take to start and finish (issue 19, "Commands that start at once").

Each command runs in a fresh process (``python -m designer ...`` with PYTHONPATH at the tree being
measured), best of ``--runs`` (5) wall times, with a warm numba cache (one unmeasured run first).
``--cold`` adds ``fk`` with an empty NUMBA_CACHE_DIR (the first run on a machine compiles kernels).
``--repo DIR`` measures another checkout, e.g. main before a change:

    python bench/bench_cli.py                     # this tree
    python bench/bench_cli.py --repo /work/main   # another tree, the same commands

Targets on an idle machine: --version and --help 0.3 s or less; aim and validate 0.6 s; fk and check
on the examples 1.0 s. Figures are printed with the load average beside them, never asserted.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

COMMANDS = [
    ("--version", ["--version"], 0.3),
    ("--help", ["--help"], 0.3),
    ("aim", ["aim", "examples/fig3b_ring.json"], 0.6),
    ("validate", ["validate", "examples/fig3b_ring.json"], 0.6),
    ("fk", ["fk", "examples/fig3b_ring.json"], 1.0),
    ("check", ["check", "examples/fig4_two_chain.json"], 1.0),
]


def wall(repo: Path, args: list[str], env_extra: dict | None = None) -> float:
    env = {**os.environ, "PYTHONPATH": str(repo), **(env_extra or {})}
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "designer", *args], cwd=repo, env=env,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    dt = time.perf_counter() - t0
    if r.returncode not in (0, 1):  # check exits 1 for an infeasible design
        raise SystemExit(f"designer {' '.join(args)} exited {r.returncode}: {r.stderr.strip()[-400:]}")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", type=Path, default=ROOT, help="the tree to measure (default: this one)")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--cold", action="store_true", help="also time fk with an empty numba cache")
    a = ap.parse_args()
    repo = a.repo.resolve()
    print(f"tree {repo}; load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} at start")
    print(f"{'command':<12} {'best [s]':>9} {'median [s]':>11} {'target [s]':>11}")
    for name, args, target in COMMANDS:
        wall(repo, args)  # warm the numba cache and the OS's file cache
        times = sorted(wall(repo, args) for _ in range(a.runs))
        print(f"{name:<12} {times[0]:>9.3f} {times[len(times) // 2]:>11.3f} {target:>11.1f}")
    if a.cold:
        with tempfile.TemporaryDirectory() as d:
            t = wall(repo, ["fk", "examples/fig3b_ring.json"], {"NUMBA_CACHE_DIR": d})
        print(f"{'fk (cold)':<12} {t:>9.3f} {'':>11} {'':>11}  (empty NUMBA_CACHE_DIR: kernels compiled)")
    print(f"load average {os.getloadavg()[0]:.2f} at end")


if __name__ == "__main__":
    main()
