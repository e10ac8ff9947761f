"""One hostile page must not starve the others (issue 22, item 4).

Starts ``designer.testing.DesignerHarness`` on loopback with two pages (no
real browser). For each phase (``--seconds`` each, default 8) the *hostile*
page does one thing in a loop, as fast as it can:

* ``quiet``: nothing (the baseline);
* ``upload``: opens a design file at the size limit (``limits.file_bytes``
  bytes, a design of ``limits.modules + 1`` modules padded with notes, which
  the designer reads and refuses), waiting only for viser's byte acks;
* ``attach``: clicks a free port, then Attach as fast as the socket takes it
  (thousands of clicks a second), without waiting for any answer;
* ``sliders``: moves its first two sliders, alternately, as fast as the
  socket takes it, without waiting for any answer (issue 24, item 3);
* ``slider``: moves its first slider the same way;
* ``search``: presses Start search every 20 ms (one search runs, the other
  presses are refused);
* ``workspace``: sets Workspace samples to the maximum and presses Sample
  the workspace every 20 ms.

Meanwhile the *second* page moves a slider 10 times a second and presses
Clear selection twice a second, each waiting for its own acknowledgement
(the page's event counter) up to 5 s; a move or click with none in 5 s is
*lost*. Prints per phase the slider move -> acknowledged median / p95 / max,
the lost moves, the click acknowledgements and what the hostile page sent.

Run from the repository root (it only talks to 127.0.0.1; about 60 s)::

    python bench/bench_starve.py
    python bench/bench_starve.py --seconds 4 --phases quiet,attach

Prints figures; asserts nothing. The same script runs on the commit before
the limits (it uses only the harness API both share), which is how the
before/after figures in bench/README.md were taken.
"""

from __future__ import annotations

import argparse
import json
import threading
import time

import numpy as np

from designer.testing import DesignerHarness, DesignerPage

PHASES = ("quiet", "upload", "attach", "sliders", "slider", "search", "workspace")
LOST_S = 5.0


def pct(xs: list[float], p: float) -> float:
    return float(np.percentile(xs, p)) if xs else float("nan")


def big_upload() -> bytes:
    """A design file of exactly ``limits.file_bytes`` bytes: one module more
    than a design may hold, padded with notes (read, then refused)."""
    from designer.model._limits import limits

    mods = [{"id": f"m{i}", "type": "robmat"} for i in range(limits.modules + 1)]
    doc = {"format": "modular-designer/design", "version": 1, "title": "big", "notes": "",
           "modules": mods, "connections": [], "roots": ["m0"]}
    text = json.dumps(doc)
    doc["notes"] = "x" * (limits.file_bytes - len(text.encode()))
    data = json.dumps(doc).encode()
    assert len(data) == limits.file_bytes
    return data


def ready(page: DesignerPage) -> None:
    c = page.client
    c.wait_for(lambda: c.gui_all_by_label("Attach", type="button") and page._acks() >= 0, timeout=60)
    c.wait_for(lambda: c.gui_all_by_label("Sample the workspace", type="button"), timeout=60)
    c.wait_for(lambda: c.gui_all_by_label("Start search", type="button"), timeout=60)


def hostile_loop(kind: str, page: DesignerPage, stop: threading.Event, sent: list[int]) -> None:
    c = page.client
    if kind == "quiet":
        stop.wait()
        return
    if kind == "upload":
        data = big_upload()
        while not stop.is_set():
            try:
                c.upload_file("Open file (design or AIM JSON)", "big.json", data, wait=True, timeout=60)
            except (TimeoutError, RuntimeError):
                pass
            sent[0] += 1
        return
    if kind == "attach":
        while not stop.is_set():
            ports = page.free_port_markers()
            if ports:
                try:
                    c.click_scene_node(page.port_marker(*ports[0]))
                except (KeyError, RuntimeError, TypeError):
                    pass
            for _ in range(500):
                if stop.is_set():
                    break
                c.click_button("Attach", force=True)
                sent[0] += 1
        return
    if kind in ("slider", "sliders"):
        names = page.harness.session.design.layout.axis_names
        els = [c.gui_by_label(a, type="slider") for a in names[1:3 if kind == "sliders" else 2]]
        k = 0
        while not stop.is_set():
            for _ in range(200):
                c.set_gui_value(els[k % len(els)], round((k % 100) * 0.4 - 20.0, 1))
                k += 1
            sent[0] += 200
        return
    if kind == "search":
        while not stop.is_set():
            c.click_button("Start search", force=True)
            sent[0] += 1
            stop.wait(0.02)
        try:
            c.click_button("Stop search")
        except Exception:  # noqa: BLE001
            pass
        return
    if kind == "workspace":
        from designer.app._posing_tab import MAX_SAMPLES

        c.set_gui_value(c.gui_by_label("Workspace samples", type="number"), MAX_SAMPLES)
        while not stop.is_set():
            c.click_button("Sample the workspace", force=True)
            sent[0] += 1
            stop.wait(0.02)
        return
    raise ValueError(kind)


def victim_loop(page: DesignerPage, axis: str, seconds: float, out: dict) -> None:
    c = page.client
    el = c.gui_by_label(axis, type="slider")
    lo, hi = float(el.props.get("min", -90)) + 1, float(el.props.get("max", 90)) - 1
    t_end = time.monotonic() + seconds
    k = 0
    while time.monotonic() < t_end:
        t_next = time.monotonic() + 0.1
        click = k % 5 == 4
        n = page._acks()
        t0 = time.monotonic()
        if click:
            c.click_button("Clear selection")
        else:
            c.set_gui_value(el, round(lo + (k * 3.7) % (hi - lo), 1))
        try:
            c.wait_for(lambda: page._acks() > n, timeout=LOST_S)
            out["click_ms" if click else "move_ms"].append((time.monotonic() - t0) * 1000)
        except TimeoutError:
            out["click_lost" if click else "move_lost"] += 1
        k += 1
        time.sleep(max(0.0, t_next - time.monotonic()))


def run(phases: list[str], seconds: float) -> list[dict]:
    """Each phase on a designer of its own (a backlog one phase leaves must
    not count against the next)."""
    rows = []
    for kind in phases:
        with DesignerHarness(timeout=60) as h:
            victim, hostile = h.page(), h.page()
            ready(victim)
            ready(hostile)
            axis = h.session.design.layout.axis_names[0]
            out = {"move_ms": [], "click_ms": [], "move_lost": 0, "click_lost": 0}
            stop = threading.Event()
            sent = [0]
            t = threading.Thread(target=hostile_loop, args=(kind, hostile, stop, sent), daemon=True)
            t0 = time.monotonic()
            t.start()
            victim_loop(victim, axis, seconds, out)
            stop.set()
            t.join(60)
            wall = time.monotonic() - t0
            backlog = len(h.app.events._queue) if hasattr(h.app.events, "_queue") else -1
            said = [n.body for n in hostile.client.all_notifications]
            rows.append(dict(kind=kind, wall=wall, sent=sent[0], backlog=backlog, **out, said=said[-1] if said else ""))
            m = out["move_ms"]
            print(f"{kind:9s} moves {len(m):3d}  ack median {pct(m, 50):6.0f}  p95 {pct(m, 95):6.0f}  "
                  f"max {max(m) if m else float('nan'):6.0f} ms  lost {out['move_lost']}  clicks "
                  f"{len(out['click_ms'])} p95 {pct(out['click_ms'], 95):6.0f} ms lost {out['click_lost']}  "
                  f"hostile sent {sent[0]}, left queued {backlog}", flush=True)
            h.app.events.stop(1.0)  # drop what the hostile page left queued
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=8.0, help="length of each phase")
    ap.add_argument("--phases", default=",".join(PHASES))
    a = ap.parse_args()
    rows = run([p for p in a.phases.split(",") if p], a.seconds)
    print("\n| hostile page | second page: slider move -> ack, median / p95 / max [ms] | moves lost | "
          "clicks -> ack, p95 [ms] | clicks lost | hostile actions sent | left queued |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        m = r["move_ms"]
        print(f"| {r['kind']} | {pct(m, 50):.0f} / {pct(m, 95):.0f} / {max(m) if m else float('nan'):.0f} | "
              f"{r['move_lost']} | {pct(r['click_ms'], 95):.0f} | {r['click_lost']} | {r['sent']} | {r['backlog']} |")
    for r in rows:
        if r["said"]:
            print(f"{r['kind']}: the hostile page was last told: {r['said'][:160]}")


if __name__ == "__main__":
    main()
