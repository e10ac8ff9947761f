#!/usr/bin/env python
"""Time reading design files: what an upload or ``designer validate`` costs.

Each case is a design file made in memory (bytes, as the web upload hands
them to ``designer.core.load``):

- ``unconnected N``: N robmat modules, no connections (N = 4096, the module
  limit, and 8000, over it);
- ``duplicate ids 40000``: 40,000 modules all called ``m1`` (about 1.3 MB);
- ``chain 256``: 256 robmat modules, port 1 of each on port 4 of the last,
  with a root pose and joint values;
- ``tree 4000``: 4000 robmat modules, each one's children by port 1 on
  ports 4, 5 and 6 of its end link, breadth first;
- ``rigid grid 32x32``: 1024 platforms side to side (961 rigid loops);
- ``chain N + k closed joint loops``: k rings of three robmat modules
  closed through their wrists, hung from a chain, with joint values that
  close them (as the designer saves such a design).

Columns: file size, ``load`` (parse + checks + the Design), ``validate``
(``load`` plus ``metrics(pattern_budget=0)``, what ``designer validate``
runs), and the outcome (modules loaded, or the start of the refusal).
Figures are printed, not asserted.

``--commands`` times, instead, what ``designer aim``, ``validate`` and
``check`` do at the stored pose on the designs of issue 24 (``chain 400``,
``chain 1500``, ``isolated 4096``: a chain of robmat modules, and the
module limit of unconnected ones, piled at the origin as the file leaves
them or spread on a grid), in this process (after the imports and
numba's start, which every command pays once: about 1-3 s on this machine)
and, with ``--wall``, as the command in a fresh process (``aim``'s text
going to /dev/null): columns load, aim (the text, streamed to a null
sink), validate (the mesh check and metrics), check (``check_report``).

``--page`` opens each of those designs in the web designer instead
(``designer.testing.DesignerHarness`` in this process, one page): the
designer's start, the page's panel until it is acknowledged, and the
process's resident memory after each (the test client's mirror of the page
included).

Usage: python bench/bench_load_files.py [--cases tree,chain] [--repeat 3]
       python bench/bench_load_files.py --commands [--wall] [--cases chain1500,isolated4096]
       python bench/bench_load_files.py --page [--cases chain1500]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from designer.core import DesignerError, load, metrics  # noqa: E402

EYE = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]


def doc(modules, connections=(), roots=(), joint_values=None) -> bytes:
    return json.dumps({"format": "modular-designer/design", "version": 1, "modules": list(modules),
                       "connections": list(connections), "roots": list(roots),
                       "joint_values": joint_values or {}}).encode()


def unconnected(n: int) -> bytes:
    return doc({"id": f"m{i + 1}", "type": "robmat"} for i in range(n))


def duplicate_ids(n: int) -> bytes:
    return doc({"id": "m1", "type": "robmat"} for _ in range(n))


def conn(a, pa, b, pb, twist=0):
    return {"a": {"module": a, "port": pa}, "b": {"module": b, "port": pb}, "twist": twist}


def chain(n: int) -> bytes:
    ids = [f"m{i + 1}" for i in range(n)]
    return doc(({"id": m, "type": "robmat"} for m in ids),
               (conn(ids[i - 1], 4, ids[i], 1) for i in range(1, n)),
               [{"module": ids[0], "T_world_root": EYE}],
               {m: [0.1, -0.2, 0.3] for m in ids})


def tree(n: int) -> bytes:
    ids = [f"m{i + 1}" for i in range(n)]
    conns = [conn(ids[(i - 1) // 3], 4 + (i - 1) % 3, ids[i], 1) for i in range(1, n)]
    return doc(({"id": m, "type": "robmat"} for m in ids), conns)


def rigid_grid(k: int) -> bytes:
    """k x k platforms, each joined to its +x neighbour (port 2 to 4) and its
    +y neighbour (port 3 to 5): (k-1)^2 rigid loops that close (twist 2
    side to side along x, 0 along y)."""
    ids = [[f"p{r}_{c}" for c in range(k)] for r in range(k)]
    conns = []
    for r in range(k):
        for c in range(k):
            if c + 1 < k:
                conns.append(conn(ids[r][c], 2, ids[r][c + 1], 4, twist=2))
            if r + 1 < k:
                conns.append(conn(ids[r][c], 3, ids[r + 1][c], 5))
    return doc(({"id": m, "type": "platform"} for row in ids for m in row), conns)


def rings(k: int, chain_len: int, closed: bool = True) -> bytes:
    """A chain of robmat modules with k rings of three robmat modules hung
    from it, each ring closed through the wrists (a loop through joints);
    with ``closed``, joint values that close every ring (solved once for one
    ring, as the designer would save them)."""
    ids = [f"c{i}" for i in range(chain_len)]
    mods = [{"id": m, "type": "robmat"} for m in ids]
    conns = [conn(ids[i - 1], 4, ids[i], 1) for i in range(1, chain_len)]
    for r in range(k):
        a, b, c = f"r{r}a", f"r{r}b", f"r{r}c"
        mods += [{"id": x, "type": "robmat"} for x in (a, b, c)]
        conns += [conn(ids[r % chain_len], 5 if r < chain_len else 6, a, 3), conn(a, 4, b, 1), conn(b, 4, c, 1),
                  conn(a, 2, c, 6, twist=1)]
    q = {}
    if closed:
        qm = _closed_ring()
        q = {f"r{r}{x}": list(qm[f"r0{x}"]) for r in range(k) for x in "abc"}
    return doc(mods, conns, joint_values=q)


def _closed_ring() -> dict:
    """Joint values that close one ring to machine precision: solved on
    reading (a small file), then polished by Gauss-Newton steps."""
    from designer.core import model_of

    d = load(rings(1, 1, closed=False), "one ring")
    model = model_of(d)
    q = d.q_vector()
    free = sorted({a for c in model.chords for a in c.axes})
    for _ in range(5):
        r = model.closure_residual(model.fk(q))
        J = np.empty((r.size, len(free)))
        for k, a in enumerate(free):
            dq = q.copy()
            dq[a] += 1e-7
            J[:, k] = (model.closure_residual(model.fk(dq)) - r) / 1e-7
        q[free] -= np.linalg.lstsq(J, r, rcond=None)[0]
    return d.with_q_vector(q).q_by_module


CASES = {
    "unconnected4096": ("unconnected 4096", lambda: unconnected(4096)),
    "unconnected8000": ("unconnected 8000", lambda: unconnected(8000)),
    "duplicates": ("duplicate ids 40000", lambda: duplicate_ids(40000)),
    "chain": ("chain 256", lambda: chain(256)),
    "tree": ("tree 4000", lambda: tree(4000)),
    "grid": ("rigid grid 32x32", lambda: rigid_grid(32)),
    "ring": ("chain 3900 + 1 closed joint loop", lambda: rings(1, 3900)),
    "rings": ("chain 64 + 64 closed joint loops", lambda: rings(64, 64)),
}


def spread(n: int, step: float = 0.5) -> bytes:
    """n unconnected robmat modules, each a root on a square grid ``step`` apart."""
    k = int(np.ceil(np.sqrt(n)))
    roots = [{"module": f"m{i + 1}", "T_world_root": [[1.0, 0.0, 0.0, step * (i % k)], [0.0, 1.0, 0.0, step * (i // k)],
                                                        [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]} for i in range(n)]
    return doc(({"id": f"m{i + 1}", "type": "robmat"} for i in range(n)), (), roots)


COMMAND_CASES = {
    "chain400": ("chain 400", lambda: chain(400)),
    "chain1500": ("chain 1500", lambda: chain(1500)),
    "isolated4096": ("isolated 4096 (all at the origin)", lambda: unconnected(4096)),
    "spread4096": ("isolated 4096 (0.5 m apart)", lambda: spread(4096)),
}


class _Null:
    def write(self, s):
        return len(s)


def commands(cases: list[str], wall: bool) -> None:
    import os
    import subprocess
    import tempfile

    from designer.cli._common import _meshes
    from designer.cli._physics import check_report
    from designer.graph import build_aim

    meshes = _meshes(None)
    load(chain(3), "warm-up")  # numba's start and the first compiles are not the design's
    check_report(load(chain(3), "warm-up"), meshes=meshes)
    print("| design | load [s] | aim [s] | validate [s] | check [s] |" + (" wall: aim / validate / check [s] |" if wall else ""))
    print("|---|---:|---:|---:|---:|" + ("---:|" if wall else ""))
    for key in cases:
        name, make = COMMAND_CASES[key]
        data = make()
        t_load, d = timed(lambda: load(data, name))
        t_aim, _ = timed(lambda: build_aim(load(data, name)).write_text(_Null()))

        def validate():
            dd = load(data, name)
            meshes.check_types([dd.catalog[t] for t in sorted({m.type for m in dd.modules})])
            return metrics(dd, pattern_budget=0)

        t_val, _ = timed(validate)
        t_chk, _ = timed(lambda: check_report(load(data, name), meshes=meshes))
        row = f"| {name} | {t_load:.3f} | {t_aim:.3f} | {t_val:.3f} | {t_chk:.3f} |"
        if wall:
            with tempfile.TemporaryDirectory() as tmp:
                path = os.path.join(tmp, f"{key}.json")
                with open(path, "wb") as f:
                    f.write(data)
                walls = []
                for cmd in ("aim", "validate", "check"):
                    t0 = time.perf_counter()
                    subprocess.run([sys.executable, "-m", "designer.cli", cmd, path], stdout=subprocess.DEVNULL,
                                   env={**os.environ, "PYTHONPATH": str(ROOT)})
                    walls.append(time.perf_counter() - t0)
            row += " " + " / ".join(f"{w:.2f}" for w in walls) + " |"
        print(row, flush=True)


def page_open(cases: list[str]) -> None:
    from designer.testing import DesignerHarness

    def rss() -> float:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) / 1024 for line in f if line.startswith("VmRSS:"))

    print("| design | designer start [s] | RSS after [MiB] | page acknowledged [s] | RSS after [MiB] |")
    print("|---|---:|---:|---:|---:|")
    for key in cases:
        name, make = COMMAND_CASES[key]
        d = load(make(), name)
        t0 = time.perf_counter()
        h = DesignerHarness(d, timeout=900)
        t1, r1 = time.perf_counter(), rss()
        try:
            h.page()
            t2, r2 = time.perf_counter(), rss()
        finally:
            h.close()
        print(f"| {name} | {t1 - t0:.1f} | {r1:.0f} | {t2 - t1:.1f} | {r2:.0f} |", flush=True)


def timed(fn):
    t0 = time.perf_counter()
    try:
        out = fn()
    except DesignerError as e:
        out = e
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, from {','.join(CASES)}")
    ap.add_argument("--repeat", type=int, default=1, help="best of this many runs")
    ap.add_argument("--commands", action="store_true", help="time aim / validate / check on issue 24's designs")
    ap.add_argument("--wall", action="store_true", help="with --commands: also each command in a fresh process")
    ap.add_argument("--page", action="store_true", help="open issue 24's designs in the web designer (one page)")
    a = ap.parse_args()
    if a.page:
        page_open(list(COMMAND_CASES)[:2] if a.cases == ",".join(CASES) else a.cases.split(","))
        return
    if a.commands:
        keys = list(COMMAND_CASES) if a.cases == ",".join(CASES) else a.cases.split(",")
        commands(keys, a.wall)
        return
    print("| case | file [KB] | load [s] | validate [s] | outcome |")
    print("|---|---:|---:|---:|---|")
    for key in a.cases.split(","):
        name, make = CASES[key]
        data = make()
        best_load = best_val = float("inf")
        outcome = ""
        for _ in range(a.repeat):
            t_load, d = timed(lambda: load(data, name))
            t_val, m = timed(lambda: metrics(load(data, name), pattern_budget=0))
            best_load, best_val = min(best_load, t_load), min(best_val, t_val)
            if isinstance(d, DesignerError):
                outcome = "refused: " + str(d).splitlines()[0].split(": ", 1)[-1][:70]
            else:
                outcome = f"{len(d.modules)} modules, {m['loops']} loops" if isinstance(m, dict) else str(m)[:70]
        print(f"| {name} | {len(data) / 1000:.0f} | {best_load:.3f} | {best_val:.3f} | {outcome} |", flush=True)


if __name__ == "__main__":
    main()
