"""What a browser sees of the web designer, measured over its websocket.

For branched trees (or chains) of N RobMAT modules this starts
``designer.testing.DesignerHarness`` on the design, connects browser-like
``ViserTestClient``s and measures, as they receive it:

* the cost of opening the page: bytes / messages until ``ReplayDone`` and
  until the browser's own panel is built (the "Attach" button, the AIM and
  metrics markdown and every joint slider exist), and the time it takes;
* edit latency: from clicking "Attach" at a free port (then "Undo") on one
  browser until the new module's scene nodes, the updated AIM markdown and
  the metrics markdown have all arrived at that browser (and at a second,
  observing browser); median / max over several attach + undo pairs, the
  bytes and mesh messages each edit sends, and the server-side time spent in
  ``Session._changed`` (autosave + ``DesignerApp._on_change``);
* slider latency: from moving the root module's first axis slider (it moves
  every downstream link) until the deepest leaf's link pose has changed at
  the browser; median / max, bytes and messages per move (no mesh may be
  re-sent);
* throughput: a burst of slider moves sent back to back, timed until the
  pose of the last one has arrived ("updates/s").

Run from the repository root::

    python bench/bench_web.py                     # sizes 8,64,256; a few minutes
    python bench/bench_web.py --sizes 8,64 --edits 3
    python bench/bench_web.py --profile           # also cProfile the server side at the largest size

Prints tables; asserts nothing about timings.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import time
from collections import Counter
from contextlib import contextmanager

import numpy as np

from designer.core import Design, model_of
from designer.testing import DesignerHarness, ViserTestClient

MESH_TYPES = ("MeshMessage", "GlbMessage", "BatchedMeshesMessage", "BatchedGlbMessage", "SkinnedMeshMessage")
SLIDER = "J1_q1"  # the root module's first axis: moves every downstream link


# --------------------------------------------------------------- designs
def build_design(n: int, shape: str = "tree") -> Design:
    """``n`` RobMAT modules: a binary tree (children on ports 4 and 5 of each
    end link, breadth first) or a chain (port 1 of each on port 4 of the last)."""
    d = Design().place("robmat")
    free = [(d.modules[0].id, 4)] + ([(d.modules[0].id, 5)] if shape == "tree" else [])
    while len(d.modules) < n:
        to = free.pop(0)
        before = {m.id for m in d.modules}
        d = d.attach("robmat", 1, to)
        new = next(m.id for m in d.modules if m.id not in before)
        free += [(new, 4), (new, 5)] if shape == "tree" else [(new, 4)]
    return d


# --------------------------------------------------------------- helpers
def md_starting(client: ViserTestClient, prefix: str) -> str | None:
    for md in client.markdown_contents():
        if md.startswith(prefix):
            return md
    return None


def aim_md(c: ViserTestClient) -> str | None:
    return md_starting(c, "**AIM**") or md_starting(c, "*empty design*")


def metrics_md(c: ViserTestClient) -> str | None:
    return md_starting(c, "| metric | value |")


def type_counts(msgs) -> Counter:
    return Counter(m.get("type", "?") for m in msgs)


def n_mesh(counts: Counter) -> int:
    return sum(counts.get(t, 0) for t in MESH_TYPES)


def fmt_ms(xs) -> str:
    return f"{1e3 * statistics.median(xs):.0f} / {1e3 * max(xs):.0f}"


@contextmanager
def timed_method(obj, name: str, sink: list):
    """Record the wall time of every call of ``obj.name`` (an instance override)."""
    orig = getattr(obj, name)

    def wrapper(*a, **kw):
        t = time.perf_counter()
        try:
            return orig(*a, **kw)
        finally:
            sink.append(time.perf_counter() - t)

    setattr(obj, name, wrapper)
    try:
        yield sink
    finally:
        delattr(obj, name)


def slider_element(c: ViserTestClient):
    return c.gui_by_label(SLIDER, type="slider")


def set_slider(c: ViserTestClient, el, degrees: float) -> None:
    try:
        c.set_gui_value(el, float(degrees))
    except RuntimeError:  # inside a collapsed/hidden folder: a user would open it first
        c.set_gui_value(el, float(degrees), force=True)


# --------------------------------------------------------------- measurements
def measure_connect(h: DesignerHarness, n_axes: int, timeout: float) -> dict:
    t0 = time.perf_counter()
    c = ViserTestClient.connect(h.port, timeout=timeout)
    t_replay = time.perf_counter() - t0
    b_replay, m_replay = c.bytes_received, c.messages_received
    c.wait_for(lambda: c.gui_by_label("Attach", type="button") and aim_md(c) and metrics_md(c)
               and len(c.gui_elements("slider")) >= n_axes, timeout=timeout, message="the panel")
    t_panel = time.perf_counter() - t0
    b_panel, m_panel = c.bytes_received, c.messages_received
    c.wait_idle(quiet=0.3, timeout=timeout)
    counts = type_counts(c.messages)
    out = dict(t_replay=t_replay, t_panel=t_panel, b_replay=b_replay, m_replay=m_replay,
               b_panel=b_panel, m_panel=m_panel, b_total=c.bytes_received, m_total=c.messages_received,
               mesh_msgs=n_mesh(counts), counts=counts)
    c.close()
    return out


def measure_edits(h: DesignerHarness, a, b, n_edits: int, leaf: str, timeout: float) -> dict:
    """Attach a robmat by port 1 at ``leaf``:4 from page ``a`` (click port, click
    Attach), then press Undo; ``b`` is a second, observing browser."""
    ca, cb = a.client, b.client
    s = h.session
    lat_a, lat_b, undo_a, undo_b = [], [], [], []
    bytes_att, bytes_undo, bytes_att_b, mesh_att, mesh_undo, msgs_att, msgs_undo = [], [], [], [], [], [], []
    server_att, server_undo, save_t = [], [], []
    att_counts = Counter()
    for _ in range(n_edits):
        a.click_port(leaf, 4)  # selection: outside the timing
        h.settle()
        new_id = s.design.new_module_id()
        new_nodes = (f"/design/{new_id}/base/mesh", f"/design/{new_id}/end/mesh")
        aim0, met0 = aim_md(ca), metrics_md(ca)
        ma, mb = ca.mark(), cb.mark()

        def arrived(c):
            return (all(c.has_scene_node(x) for x in new_nodes) and aim_md(c) not in (aim0, None)
                    and metrics_md(c) not in (met0, None))

        changed: list = []
        with timed_method(s, "_changed", changed), timed_method(s, "save_now", save_t):
            t0 = time.perf_counter()
            ca.click_button("Attach")
            ca.wait_for(lambda: arrived(ca), timeout=timeout, message="attach at page A")
            lat_a.append(time.perf_counter() - t0)
            cb.wait_for(lambda: arrived(cb), timeout=timeout, message="attach at page B")
            lat_b.append(time.perf_counter() - t0)
            h.settle(quiet=0.2)
        server_att += changed
        msgs = ca.messages_since(ma)
        cnt = type_counts(msgs)
        att_counts += cnt
        bytes_att.append(ca.bytes_since(ma))
        bytes_att_b.append(cb.bytes_since(mb))
        mesh_att.append(n_mesh(cnt))
        msgs_att.append(len(msgs))

        ma = ca.mark()

        def undone(c):
            return (not any(c.has_scene_node(x) for x in new_nodes) and aim_md(c) == aim0
                    and metrics_md(c) == met0)

        changed = []
        with timed_method(s, "_changed", changed), timed_method(s, "save_now", save_t):
            t0 = time.perf_counter()
            ca.click_button("Undo")
            ca.wait_for(lambda: undone(ca), timeout=timeout, message="undo at page A")
            undo_a.append(time.perf_counter() - t0)
            cb.wait_for(lambda: undone(cb), timeout=timeout, message="undo at page B")
            undo_b.append(time.perf_counter() - t0)
            h.settle(quiet=0.2)
        server_undo += changed
        msgs = ca.messages_since(ma)
        bytes_undo.append(ca.bytes_since(ma))
        mesh_undo.append(n_mesh(type_counts(msgs)))
        msgs_undo.append(len(msgs))
    return dict(lat_a=lat_a, lat_b=lat_b, undo_a=undo_a, undo_b=undo_b, bytes_att=bytes_att,
                bytes_att_b=bytes_att_b, bytes_undo=bytes_undo, mesh_att=mesh_att, mesh_undo=mesh_undo,
                msgs_att=msgs_att, msgs_undo=msgs_undo, server_att=server_att, server_undo=server_undo,
                save_t=save_t, att_counts=att_counts)


def last_link(design: Design) -> tuple[str, int]:
    """The scene name and model index of the deepest leaf's end link."""
    model = model_of(design)
    i = max(i for i, l in enumerate(model.links) if l.module == design.modules[-1].id)
    l = model.links[i]
    return f"/design/{l.module}/{design.type_of(l.module).links[l.index].name}", i


def measure_sliders(h: DesignerHarness, a, n_moves: int, burst: int, timeout: float) -> dict:
    c = a.client
    s = h.session
    el = slider_element(c)
    name, _ = last_link(s.design)
    lat, nbytes, nmsgs, mesh, moved_frames, server = [], [], [], [], [], []
    for i in range(n_moves):
        before = c.world_transform(name)
        m = c.mark()
        with timed_method(s, "_changed", server):
            t0 = time.perf_counter()
            set_slider(c, el, 10.0 + 0.5 * i * (1 if i % 2 else -1))
            c.wait_for(lambda: not np.allclose(c.world_transform(name), before, atol=1e-7),
                       timeout=timeout, message="the leaf's new pose")
            lat.append(time.perf_counter() - t0)
            c.wait_idle(quiet=0.1, timeout=timeout)
        msgs = c.messages_since(m)
        cnt = type_counts(msgs)
        nbytes.append(c.bytes_since(m))
        nmsgs.append(len(msgs))
        mesh.append(n_mesh(cnt))
        moved_frames.append(cnt.get("SetPositionMessage", 0))

    # Burst: `burst` moves back to back, until the last one's pose is shown.
    _, idx = last_link(s.design)
    values = [60.0 + 0.5 * k for k in range(burst)]
    d_last = s.design.set_joint_values({SLIDER: float(np.radians(values[-1]))})
    T_last = model_of(d_last).fk(d_last.q_vector())[idx]
    n_server: list = []
    with timed_method(s, "_changed", n_server):
        t0 = time.perf_counter()
        for v in values:
            set_slider(c, el, v)
        c.wait_for(lambda: np.allclose(c.world_transform(name), T_last, atol=1e-5), timeout=timeout,
                   message="the burst's last pose")
        t_burst = time.perf_counter() - t0
        c.wait_idle(quiet=0.2, timeout=timeout)
    return dict(lat=lat, bytes=nbytes, msgs=nmsgs, mesh=mesh, moved_frames=moved_frames, server=server,
                t_burst=t_burst, burst=burst, burst_server_changes=len(n_server))


def profile_server(h: DesignerHarness, leaf: str, top: int = 25) -> str:
    """cProfile Session.attach + undo and a few joint moves called from this
    thread (everything up to queueing the messages; viser's serialisation runs
    on its event-loop thread and is not in here)."""
    s = h.session
    out = io.StringIO()
    for title, fn in (
        ("attach + undo (x2), called directly on the session", lambda: [(s.attach("robmat", 1, (leaf, 4)), s.undo())
                                                                        for _ in range(2)]),
        ("10 joint moves of J1_q1 (set_joint_values)", lambda: [s.set_joint_values({SLIDER: 0.01 * k})
                                                                 for k in range(1, 11)]),
    ):
        pr = cProfile.Profile()
        t0 = time.perf_counter()
        pr.enable()
        fn()
        pr.disable()
        dt = time.perf_counter() - t0
        h.settle(quiet=0.3)
        print(f"\n--- profile: {title}: {dt:.2f} s wall", file=out)
        st = pstats.Stats(pr, stream=out)
        st.sort_stats("cumulative").print_stats(top)
        st.sort_stats("tottime").print_stats(12)
    return out.getvalue()


# --------------------------------------------------------------- main
def run_size(n: int, shape: str, n_edits: int, n_moves: int, burst: int, profile: bool) -> dict:
    design = build_design(n, shape)
    model = model_of(design)
    timeout = 30.0 + n * 0.5
    t0 = time.perf_counter()
    h = DesignerHarness(design, timeout=timeout)
    t_start = time.perf_counter() - t0
    try:
        cold = measure_connect(h, design.n_axes, timeout)  # the first browser computes the metrics
        conn = measure_connect(h, design.n_axes, timeout)
        conn["t_panel_cold"] = cold["t_panel"]
        a, b = h.page(), h.page()
        leaf = design.modules[-1].id
        edits = measure_edits(h, a, b, n_edits, leaf, timeout)
        sliders = measure_sliders(h, a, n_moves, burst, timeout)
        prof = profile_server(h, leaf) if profile else None
    finally:
        h.close()
    return dict(n=n, links=len(model.links), dof=design.n_axes, t_start=t_start, conn=conn, edits=edits,
                sliders=sliders, profile=prof)


def kib(x: float) -> str:
    return f"{x / 1024:,.0f}" if x >= 10 * 1024 else f"{x / 1024:,.1f}"


def print_tables(rows: list[dict], shape: str) -> str:
    lines = []
    lines.append(f"Opening the page (a fresh browser; {shape}s of N robmat modules)\n")
    lines.append("| N | links | dof | server start [s] | replay [KiB / msgs] | + panel [KiB / msgs] | all [KiB / msgs] | meshes sent | to ReplayDone [s] | to panel [s] | first browser to panel [s] |")
    lines.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        c = r["conn"]
        lines.append(f"| {r['n']} | {r['links']} | {r['dof']} | {r['t_start']:.2f} | {kib(c['b_replay'])} / {c['m_replay']} | "
                     f"{kib(c['b_panel'])} / {c['m_panel']} | {kib(c['b_total'])} / {c['m_total']} | {c['mesh_msgs']} | "
                     f"{c['t_replay']:.2f} | {c['t_panel']:.2f} | {c['t_panel_cold']:.2f} |")
    lines.append("")
    lines.append("Edits: click Attach at a free leaf port, then Undo (two browsers connected); times median / max [ms]\n")
    lines.append("| N | attach -> page A | attach -> page B | server _changed attach | undo -> page A | undo -> page B | server _changed undo | autosave | KiB per attach (A / B) | msgs per attach | meshes per attach | KiB / msgs / meshes per undo |")
    lines.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        e = r["edits"]
        lines.append(
            f"| {r['n']} | {fmt_ms(e['lat_a'])} | {fmt_ms(e['lat_b'])} | {fmt_ms(e['server_att'])} | "
            f"{fmt_ms(e['undo_a'])} | {fmt_ms(e['undo_b'])} | {fmt_ms(e['server_undo'])} | {fmt_ms(e['save_t'])} | "
            f"{kib(statistics.median(e['bytes_att']))} / {kib(statistics.median(e['bytes_att_b']))} | "
            f"{statistics.median(e['msgs_att']):.0f} | {max(e['mesh_att'])} | "
            f"{kib(statistics.median(e['bytes_undo']))} / {statistics.median(e['msgs_undo']):.0f} / {max(e['mesh_undo'])} |")
    lines.append("")
    lines.append(f"Slider moves of {SLIDER} (root axis; every link moves); times median / max [ms]\n")
    lines.append("| N | move -> leaf pose at page | server _changed | closed loop [updates/s] | KiB per move | msgs per move | frames moved | meshes per move | burst: moves sent | until last pose [s] | moves/s absorbed | server pose updates | pose updates/s |")
    lines.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        s = r["sliders"]
        lines.append(
            f"| {r['n']} | {fmt_ms(s['lat'])} | {fmt_ms(s['server'])} | {1 / statistics.median(s['lat']):.1f} | "
            f"{kib(statistics.median(s['bytes']))} | "
            f"{statistics.median(s['msgs']):.0f} | {statistics.median(s['moved_frames']):.0f} | {max(s['mesh'])} | "
            f"{s['burst']} | {s['t_burst']:.2f} | {s['burst'] / s['t_burst']:.1f} | "
            f"{s['burst_server_changes']} | {s['burst_server_changes'] / s['t_burst']:.1f} |")
    text = "\n".join(lines)
    print(text)
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="8,64,256", help="comma-separated module counts")
    ap.add_argument("--shape", choices=("tree", "chain"), default="tree")
    ap.add_argument("--edits", type=int, default=5, help="attach + undo pairs per size")
    ap.add_argument("--moves", type=int, default=20, help="single slider moves per size")
    ap.add_argument("--burst", type=int, default=30, help="back-to-back slider moves for the throughput")
    ap.add_argument("--profile", action="store_true", help="cProfile the server side at the largest size")
    args = ap.parse_args(argv)
    sizes = [int(x) for x in args.sizes.split(",") if x]
    rows = []
    for n in sizes:
        t0 = time.perf_counter()
        print(f"[{args.shape} of {n} modules ...]", file=sys.stderr, flush=True)
        r = run_size(n, args.shape, args.edits, args.moves, args.burst, args.profile and n == max(sizes))
        print(f"[... {time.perf_counter() - t0:.0f} s]", file=sys.stderr, flush=True)
        rows.append(r)
    print()
    print_tables(rows, args.shape)
    big = rows[-1]
    print("\nmessage types per attach at N=%d (page A, summed over %d attaches):" % (big["n"], args.edits))
    print(", ".join(f"{k}: {v}" for k, v in big["edits"]["att_counts"].most_common()))
    for r in rows:
        if r["profile"]:
            print(f"\n===== server-side profile, N={r['n']} =====")
            print(r["profile"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
