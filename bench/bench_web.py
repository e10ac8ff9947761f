"""What a browser sees of the web designer, measured over its websocket (issue 9).

For binary trees of N RobMAT modules (children by port 1 on ports 4 and 5 of
each end link, breadth first; ``--shape chain`` for chains) this starts
``designer.testing.DesignerHarness`` and measures with ``ViserTestClient``s
what a connected browser receives:

* **open**: bytes and messages a fresh page receives until its panel is
  complete (its event counter says "ack"), and the time;
* **slider move -> leaf pose**: page A moves the root module's first axis
  ("J1_q1": every other link moves); the time until the deepest leaf's pose
  has changed at page B, and the server time of the edit
  (``Session._changed``); messages per move as page B receives them;
* **dragging**: page A sends moves of J1_q1 at 120 per second for
  ``--drag`` seconds, as a dragging hand does; distinct poses of the leaf
  page B receives per second;
* **attach -> both pages**: page A clicks "Attach" (a robmat by port 1 at a
  leaf's free port 4), timed until the new module's link frames and the new
  AIM have arrived at page A and at page B (the server time in brackets);
  the metrics (computed after the edit, off its path) timed apart at page B;
  then "Undo". (Before 8af20bc the metrics came with the edit.)

``--before REV`` also runs this script on the designer as of git revision REV
(unpacked with ``git archive`` into a temporary folder, run in a subprocess)
and prints both, row by row, with the targets of issue 9. The script works
with either version (it finds link frames by their names in either scene
layout: ``/design/m3/end`` before, ``.../m3:end`` after).

Run from the repository root (loopback only)::

    python bench/bench_web.py                        # sizes 8, 64, 256
    python bench/bench_web.py --before 265a324       # before and after, one table
    python bench/bench_web.py --sizes 8,64 --moves 10
    python bench/bench_web.py --before REV --rounds 3   # in turns, 3 times: on a noisy machine

Prints tables; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def build_design(n: int, shape: str):
    from designer.core import Design

    d = Design().place("robmat")
    free = [(d.modules[0].id, 4)] + ([(d.modules[0].id, 5)] if shape == "tree" else [])
    while len(d.modules) < n:
        to = free.pop(0)
        d = d.attach("robmat", 1, to)
        m = d.modules[-1].id
        free += [(m, 4), (m, 5)] if shape == "tree" else [(m, 4)]
    return d


# ----------------------------------------------------- version-agnostic
def link_name(c, module: str, link: str) -> str | None:
    """The scene name of a link frame, in either scene layout. One pass over
    the mirror's names, unsorted (``scene_names`` sorts them: at 256
    modules, a sort of 2,000 names on every frame the predicates below see
    was a cost of this script's, not of the page's)."""
    old = f"/design/{module}/{link}"
    if c.has_scene_node(old):
        return old
    want = "/" + f"{module}:{link}"
    with c._cond:
        for n in c._scene:
            if n.endswith(want) and n.startswith("/design/"):
                return n
    return None


def acks(c) -> int:
    for el in c.gui_elements("markdown"):
        s = el.content or ""
        if s.startswith("ack "):
            return int(s.split()[1])
    return -1


def md(c, prefix: str) -> str | None:
    """The markdown starting with ``prefix`` (case aside: the metrics table's head
    was "| metric |" before issue 17 and "| Metric |" after)."""
    for m in c.markdown_contents():
        if m.lower().startswith(prefix.lower()):
            return m
    return None


def pose(c, name: str) -> np.ndarray:
    return c.world_transform(name)


def ms(xs) -> str:
    return f"{statistics.median(xs) * 1000:.0f}" if xs else "-"


class Timed:
    """Wall times of calls to ``obj.name`` while inside the block."""

    def __init__(self, obj, name: str):
        self.obj, self.name, self.times = obj, name, []

    def __enter__(self):
        fn = getattr(self.obj, self.name)

        def wrapper(*a, **kw):
            t = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                self.times.append(time.perf_counter() - t)

        setattr(self.obj, self.name, wrapper)
        return self

    def __exit__(self, *exc):
        delattr(self.obj, self.name)


def settle(h, clients, quiet: float = 0.15) -> None:
    if hasattr(h.app, "wait_idle"):
        h.app.wait_idle(10)
    for c in clients:
        c.wait_idle(quiet=quiet, timeout=10)


def run_size(n: int, shape: str, moves: int, drag_s: float, edits: int) -> dict:
    from designer.core import model_of
    from designer.testing import DesignerHarness, ViserTestClient

    d = build_design(n, shape)
    out: dict = {"n": n}
    with DesignerHarness(d, timeout=60) as h:
        # Warm-up page (the first page also warms caches), then a fresh one measured.
        warm = ViserTestClient.connect(h.port, timeout=60, keep_messages=False)
        warm.wait_for(lambda: acks(warm) >= 0, timeout=60)
        warm.close()
        t0 = time.perf_counter()
        a = ViserTestClient.connect(h.port, timeout=60)
        a.wait_for(lambda: acks(a) >= 0 and md(a, "**AIM**") is not None, timeout=60)
        settle(h, [a], 0.3)
        out["open_s"] = time.perf_counter() - t0
        out["open_kib"] = a.bytes_received / 1024
        out["open_msgs"] = a.messages_received
        b = ViserTestClient.connect(h.port, timeout=60)
        b.wait_for(lambda: acks(b) >= 0 and md(b, "**AIM**") is not None, timeout=60)
        settle(h, [a, b], 0.3)
        model = model_of(h.session.design)
        leaf_ref = model.links[-1]
        leaf = link_name(b, leaf_ref.module, h.session.design.type_of(leaf_ref.module).links[leaf_ref.index].name)
        slider = a.gui_by_label("J1_q1", type="slider")

        # Single moves: until the leaf's pose changes at page B.
        lat, server, msgs = [], [], []
        with Timed(h.session, "_changed") as tm:
            for k in range(moves):
                v = float(10 + 5 * (k % 20))
                before = pose(b, leaf)
                mark = b.mark()
                t = time.perf_counter()
                a.set_gui_value(slider, v)
                b.wait_for(lambda: not np.allclose(pose(b, leaf), before, atol=1e-9), timeout=30)
                lat.append(time.perf_counter() - t)
                settle(h, [a, b], 0.1)
                msgs.append(len(b.messages_since(mark)))
            server = list(tm.times)
        out.update(move_lat=lat, move_server=server, move_msgs=msgs)

        # Dragging: moves at 120/s for drag_s seconds; distinct leaf poses at page B per second.
        seen: list[np.ndarray] = []
        stop = threading.Event()

        def watch():
            last = pose(b, leaf)
            while not stop.is_set():
                try:
                    b.wait_for(lambda: not np.allclose(pose(b, leaf), last, atol=1e-9), timeout=0.2)
                except TimeoutError:
                    continue
                last = pose(b, leaf)
                seen.append(last)

        w = threading.Thread(target=watch, daemon=True)
        w.start()
        t = time.perf_counter()
        k = 0
        while time.perf_counter() - t < drag_s:
            a.set_gui_value(slider, float(-60 + (k % 240) * 0.5))
            k += 1
            time.sleep(max(0.0, t + k / 120.0 - time.perf_counter()))
        time.sleep(0.5)
        stop.set()
        w.join(5)
        out["drag_poses_per_s"] = len(seen) / drag_s
        out["drag_sent"] = k
        settle(h, [a, b], 0.2)

        # Attach at a free leaf port 4, then Undo.
        att_a, att_b, att_server, att_metrics = [], [], [], []
        for _ in range(edits):
            d0 = h.session.design
            leaf_mod = next(m.id for m in reversed(d0.modules) if 4 in d0.free_ports(m.id))
            marker = next(x for x in a.scene_names("/design") if x.endswith("/port4")
                          and (f"/{leaf_mod}/" in x or f"/{leaf_mod}:" in x) and a.is_visible(x))
            n0 = acks(a)
            a.click_scene_node(marker)
            a.wait_for(lambda: acks(a) > n0, timeout=30)
            settle(h, [a, b], 0.1)
            new_id = d0.new_module_id()
            aim0, met0 = md(a, "**AIM**"), md(a, "| metric |")

            def arrived(c):  # the scene and the AIM (the metrics may follow: measured apart); the cheap test first
                return (md(c, "**AIM**") not in (aim0, None) and link_name(c, new_id, "base") is not None
                        and link_name(c, new_id, "end") is not None)

            def metrics_arrived(c):
                return md(c, "| metric |") not in (met0, None)

            with Timed(h.session, "_changed") as tm:
                t = time.perf_counter()
                a.click_button("Attach")
                a.wait_for(lambda: arrived(a), timeout=60)
                att_a.append(time.perf_counter() - t)
                b.wait_for(lambda: arrived(b), timeout=60)
                att_b.append(time.perf_counter() - t)
                b.wait_for(lambda: metrics_arrived(b), timeout=60)
                att_metrics.append(time.perf_counter() - t)
                settle(h, [a, b], 0.1)
            att_server += tm.times
            n0 = acks(a)
            a.click_button("Undo")
            a.wait_for(lambda: acks(a) > n0 and link_name(a, new_id, "base") is None, timeout=60)
            settle(h, [a, b], 0.2)
        out.update(attach_a=att_a, attach_b=att_b, attach_server=att_server, attach_metrics=att_metrics)
        a.close()
        b.close()
    return out


def measure(sizes, shape, moves, drag_s, edits) -> list[dict]:
    rows = []
    for n in sizes:
        print(f"[{shape} of {n} modules ...]", file=sys.stderr, flush=True)
        rows.append(run_size(n, shape, moves, drag_s, edits))
    return rows


def merge_rounds(rounds: list[list[dict]]) -> list[dict]:
    """One row per size from several rounds: the timed samples pooled, the
    per-round figures (poses/s, bytes) by their median."""
    out = []
    for rows in zip(*rounds):
        merged: dict = {}
        for key, val in rows[0].items():
            vals = [r[key] for r in rows]
            if isinstance(val, list):
                merged[key] = [x for v in vals for x in v]
            elif isinstance(val, (int, float)) and key != "n":
                merged[key] = statistics.median(vals)
            else:
                merged[key] = val
        out.append(merged)
    return out


def summarise(r: dict) -> dict:
    return {
        "move": f"{ms(r['move_lat'])} ms ({ms(r['move_server'])})",
        "drag": f"{r['drag_poses_per_s']:.0f}",
        "msgs": f"{statistics.median(r['move_msgs']):.0f}",
        "attach": f"{ms(r['attach_a'])} / {ms(r['attach_b'])} ms ({ms(r['attach_server'])})",
        "metrics": f"{ms(r['attach_metrics'])} ms" if r.get("attach_metrics") else "-",
        "open": f"{r['open_kib']:,.0f} KiB",
    }


ROWS = [
    ("move", "slider move -> leaf pose at a page (of which server time)", "<= 10 ms at 64, <= 25 ms at 256"),
    ("drag", "distinct poses/s while dragging", ">= 60 at 256"),
    ("msgs", "messages per root-axis slider move", "proportional to the axes moved"),
    ("attach", "attach -> scene and AIM at page A / page B (server)", "<= 25 ms at 64, <= 60 ms at 256"),
    ("metrics", "attach -> metrics at page B (computed after the edit)", "-"),
    ("open", "bytes to open the page", "<= 300 KiB at 256"),
]


def table(results: dict[str, list[dict]]) -> str:
    sizes = [r["n"] for r in next(iter(results.values()))]
    head = "| figure | " + " | ".join(f"{n} modules" for n in sizes) + " | target |"
    lines = [head, "|---" + "|---:" * len(sizes) + "|---|"]
    for key, label, target in ROWS:
        for version, rows in results.items():
            cells = [summarise(r)[key] for r in rows]
            lines.append(f"| {label}, {version} | " + " | ".join(cells) + f" | {target} |")
    return "\n".join(lines)


def run_before(rev: str, args) -> list[dict]:
    """Run this script on the designer as of ``rev`` (git archive), in a subprocess."""
    tmp = tempfile.mkdtemp(prefix="bench-web-before-")
    archive = subprocess.run(["git", "archive", rev, "designer", "static_meshes", "examples"], cwd=ROOT,
                             capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--json", "--sizes", args.sizes, "--shape", args.shape,
           "--moves", str(args.moves), "--drag", str(args.drag), "--edits", str(args.edits)]
    env = dict(os.environ, PYTHONPATH=tmp)
    p = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"the before run failed:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="8,64,256")
    ap.add_argument("--shape", choices=("tree", "chain"), default="tree")
    ap.add_argument("--moves", type=int, default=15)
    ap.add_argument("--drag", type=float, default=3.0, help="seconds of dragging")
    ap.add_argument("--edits", type=int, default=4)
    ap.add_argument("--before", metavar="REV", help="also run on this git revision and print both")
    ap.add_argument("--rounds", type=int, default=1,
                    help="measure before and after in turns this many times, samples pooled (for a noisy machine)")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    import warnings

    warnings.filterwarnings("ignore")
    sizes = [int(x) for x in a.sizes.split(",")]
    if a.json:
        print(json.dumps(measure(sizes, a.shape, a.moves, a.drag, a.edits)))
        return 0
    results: dict[str, list[list[dict]]] = {}
    for k in range(a.rounds):  # before and after in turns: a busy spell of the machine hits both alike
        if a.before:
            print(f"[before: {a.before}, round {k + 1}]", file=sys.stderr, flush=True)
            results.setdefault(f"before ({a.before})", []).append(run_before(a.before, a))
        print(f"[after: this tree, round {k + 1}]", file=sys.stderr, flush=True)
        results.setdefault("after", []).append(measure(sizes, a.shape, a.moves, a.drag, a.edits))
    results = {v: merge_rounds(rounds) for v, rounds in results.items()}
    rounds = f"; {a.rounds} rounds, before and after in turns, every sample pooled" if a.rounds > 1 else ""
    print(f"{a.shape}s of N robmat modules; medians{rounds}; page B observes what page A does\n")
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
