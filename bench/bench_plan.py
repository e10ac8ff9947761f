"""Plan lengths and planning times for every pair of example designs, and how long the instructions take.

    PYTHONPATH=$PWD python bench/bench_plan.py [--instructions fig5_platforms]

Prints one line per pair: steps (by action), fewest steps by structure, exact, seconds. Timings depend on the
machine's load: read them with the load average printed beside them.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from designer.explore._plan import plan
from designer.formats import load

EX = Path(__file__).resolve().parent.parent / "examples"
NAMES = ["fig3b_ring", "fig4_two_chain", "fig4_four_chain", "fig4_six_chain", "fig5_platforms", "improv_arm"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--instructions", default="fig5_platforms")
    a = ap.parse_args()
    designs = {n: load(EX / f"{n}.json") for n in NAMES if (EX / f"{n}.json").exists()}
    plan(None, designs["fig4_two_chain"])  # warm the compiled kernels
    print(f"load average {os.getloadavg()[0]:.1f}")
    print(f"{'from':18s} {'to':18s} {'steps':>5s} {'fewest':>6s} exact  seconds  actions")
    for a_name in [None] + list(designs):
        for b_name in designs:
            A = designs[a_name] if a_name else None
            t = time.perf_counter()
            p = plan(A, designs[b_name])
            dt = time.perf_counter() - t
            acts = ", ".join(f"{n} {k}" for k, n in p.counts().items() if n)
            print(f"{a_name or '(empty)':18s} {b_name:18s} {p.length if p.feasible else '-':>5} "
                  f"{p.structural_length:>6d} {str(p.exact):5s} {dt:8.2f}  {acts or '-'}"
                  + ("" if p.feasible else f"  INFEASIBLE at step {p.failure['step']}: {p.failure['reason']}"))
    from designer.formats._instructions import write_instructions

    d = designs[a.instructions]
    t = time.perf_counter()
    p = plan(None, d)
    t_plan = time.perf_counter() - t
    write_instructions(Path("/tmp/bench_instructions.html"), d, [s.design for s in p.steps],
                       [s.as_dict() for s in p.steps], title=a.instructions)
    t_all = time.perf_counter() - t
    print(f"instructions for {a.instructions}: {p.length} steps, plan {t_plan:.2f} s, plan + render + write "
          f"{t_all:.2f} s (480x360), load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
