"""Many browsers at once, and browsers that come and go (issue 7, items 5 and 6).

Starts ``designer.testing.DesignerHarness`` on loopback and connects
browser-like ``ViserTestClient``s (no real browser). Two parts:

* **load**: ``--browsers`` pages (default 16) edit for ``--seconds`` (default
  30). Each of the first 12 (one per joint axis of the default Fig. 3(b)
  design) drags its own slider as a hand does, ``--rate`` moves per second
  (default 30) without waiting for the server; its latency is the time until
  a *different* page shows that move (or a later one of the same slider:
  the page follows the newest value). The other pages edit: select a free
  port, Attach a tool, Undo, Random pose, over and over, each click waiting
  up to 5 s for the page's event counter to move; a click with no
  acknowledgement in 5 s is *lost*. Prints the latency median / p95 / max of
  a move showing elsewhere, moves that never show, clicks, their
  acknowledgement times and the lost ones.
* **fast closes**: ``--closes`` (default 100) connections that close as soon
  as the server has counted them as a client (before their panel can be
  built): how many panels the app still holds afterwards, and the growth of
  the process's resident memory over ``2 * --closes`` such connections.

Run from the repository root (it only talks to 127.0.0.1)::

    python bench/bench_load.py                    # about 40 s
    python bench/bench_load.py --seconds 10 --browsers 8

The same script runs on older commits of the designer (it uses only the
harness API they share), which is how the before/after figures in
bench/README.md were taken. Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import gc
import os
import threading
import time

import numpy as np

from designer.testing import DesignerHarness, ViserTestClient


def rss_mib() -> float:
    with open(f"/proc/{os.getpid()}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def acks(client: ViserTestClient) -> int:
    for el in client.gui_elements("markdown"):
        c = el.content or ""
        if c.startswith("ack "):
            return int(c.split()[1])
    return -1


def panel_ready(client: ViserTestClient) -> None:
    client.wait_for(lambda: client.gui_by_label("Attach", type="button") and acks(client) >= 0, timeout=30)
    client.wait_for(lambda: client.gui_all_by_label("J8_q3", type="slider"), timeout=30)


def pct(xs: list[float], p: float) -> float:
    return float(np.percentile(xs, p)) if xs else float("nan")


def load(browsers: int, seconds: float, rate: float = 30.0) -> None:
    with DesignerHarness(timeout=30) as h:
        clients = [ViserTestClient.connect(h.port, timeout=30, keep_messages=False) for _ in range(browsers)]
        for c in clients:
            panel_ready(c)
        axes = list(h.session.design.layout.axis_names)
        movers = clients[: min(len(axes), browsers - 1)]
        clickers = clients[len(movers):]
        stop = threading.Event()
        latencies: list[float] = []
        misses = [0]
        moves = [0]
        clicks = [0]
        click_ms: list[float] = []
        lost_kinds: dict[str, int] = {}
        lost = [0]
        lock = threading.Lock()

        def drag(i: int, c: ViserTestClient) -> None:
            """Move one slider at ``rate`` Hz as a dragging hand does (without
            waiting for the server); each value is unique, so the value another
            page shows tells which move it is. A move counts as shown once that
            page shows it or a later move of the same slider (the page follows
            the newest value; it need not replay every stale one)."""
            axis = axes[i]
            me = c.gui_by_label(axis, type="slider")
            observer = clients[(i + 1) % len(clients)]
            theirs = observer.gui_by_label(axis, type="slider").uuid
            lo = float(me.props.get("min", -90)) + 1
            span = float(me.props.get("max", 90)) - 1 - lo
            sent: list[tuple[int, float]] = []  # (k, time) not yet shown
            index: dict[float, int] = {}
            done = threading.Event()

            def watch() -> None:
                last = None
                while not done.is_set():
                    try:
                        v = observer.wait_for(lambda: (x := round(float(observer.gui_value(theirs)), 3)) != last and x,
                                              timeout=0.2)
                    except TimeoutError:
                        v = None
                    now = time.monotonic()
                    if v is not None:
                        last = v
                        k = index.get(v)
                        if k is not None:
                            with lock:
                                while sent and sent[0][0] <= k:
                                    latencies.append(now - sent.pop(0)[1])
                                    moves[0] += 1
                    with lock:
                        while sent and now - sent[0][1] > 5.0:
                            sent.pop(0)
                            misses[0] += 1

            w = threading.Thread(target=watch, daemon=True)
            w.start()
            k = 0
            while not stop.is_set():
                v = round(lo + (k * 0.1) % span, 1)
                index[round(v, 3)] = k
                with lock:
                    sent.append((k, time.monotonic()))
                c.set_gui_value(me, v)
                k += 1
                time.sleep(1.0 / rate)
            time.sleep(1.0)
            done.set()
            w.join(5)

        def click(j: int, c: ViserTestClient) -> None:
            """Edit the structure and the pose, as a second user does: select a
            free port, attach a tool there, undo (the newest edit, whoever made
            it), press Random pose; each click waits up to 5 s for the page's
            event counter to move."""
            rng = np.random.default_rng(100 + j)

            def free_port() -> str | None:
                # Ports of the design's own modules (they stay; tools come and go with Undo).
                ports = sorted(n for n in c.scene_names("/design") if n.rsplit("/", 1)[-1].startswith("port")
                               and n.rsplit("/", 2)[-2].split(":")[0] in ("m1", "m2", "m3", "m4") and c.is_visible(n))
                return ports[int(rng.integers(len(ports)))] if ports else None

            def press(action, kind: str = "") -> None:
                n = acks(c)
                t0 = time.monotonic()
                try:
                    action()
                except (KeyError, RuntimeError):  # another page's edit took the port away: skip
                    return
                try:
                    c.wait_for(lambda: acks(c) > n, timeout=5.0)
                    with lock:
                        click_ms.append((time.monotonic() - t0) * 1000)
                except TimeoutError:
                    with lock:
                        lost[0] += 1
                        lost_kinds[kind] = lost_kinds.get(kind, 0) + 1
                with lock:
                    clicks[0] += 1

            c.set_gui_value("Module type", "tool")
            while not stop.is_set():
                port = free_port()
                if port is not None:
                    press(lambda: c.click_scene_node(port), "port")
                press(lambda: c.click_button("Attach"), "Attach")
                press(lambda: c.click_button("Undo"), "Undo")
                press(lambda: c.click_button("Random pose"), "Random pose")
                stop.wait(0.25)

        threads = [threading.Thread(target=drag, args=(i, c), daemon=True) for i, c in enumerate(movers)]
        threads += [threading.Thread(target=click, args=(j, c), daemon=True) for j, c in enumerate(clickers)]
        t0 = time.monotonic()
        for t in threads:
            t.start()
        stop.wait(seconds)
        stop.set()
        for t in threads:
            t.join(10)
        wall = time.monotonic() - t0
        for c in clients:
            c.close()
    ms = [x * 1000 for x in latencies]
    print(f"load: {browsers} browsers ({len(movers)} dragging their own slider, {len(clickers)} clicking) "
          f"for {wall:.0f} s")
    print("| figure | value |\n|---|---:|")
    print(f"| slider move -> shown at another page, median [ms] | {pct(ms, 50):.0f} |")
    print(f"| ... p95 [ms] | {pct(ms, 95):.0f} |")
    print(f"| ... max [ms] | {max(ms) if ms else float('nan'):.0f} |")
    print(f"| moves sent [per s] | {(moves[0] + misses[0]) / wall:.0f} |")
    print(f"| moves not shown (nor a later one) within 5 s | {misses[0]} |")
    print(f"| clicks (port, Attach, Undo, Random pose) | {clicks[0]} |")
    print(f"| click -> acknowledged, median / p95 [ms] | {pct(click_ms, 50):.0f} / {pct(click_ms, 95):.0f} |")
    print(f"| clicks with no acknowledgement in 5 s | {lost[0]} "
          f"{'(' + ', '.join(f'{k}: {n}' for k, n in lost_kinds.items()) + ')' if lost_kinds else ''}|")


def fast_closes(n: int) -> None:
    with DesignerHarness(timeout=30) as h:
        keep = ViserTestClient.connect(h.port, timeout=30, keep_messages=False)
        panel_ready(keep)
        base = len(h.app._panels)

        def churn(k: int) -> None:
            for _ in range(k):
                c = ViserTestClient.connect(h.port, timeout=30, keep_messages=False)
                c.close()

        churn(n)
        time.sleep(3.0)  # let every connect / disconnect be handled
        leaked = len(h.app._panels) - base
        gc.collect()
        before = rss_mib()
        churn(2 * n)
        time.sleep(3.0)
        gc.collect()
        grown = rss_mib() - before
        leaked2 = len(h.app._panels) - base
        keep.close()
    print(f"\nfast closes: {n} connections closed before their panel was built")
    print("| figure | value |\n|---|---:|")
    print(f"| panels left behind after {n} fast closes | {leaked} |")
    print(f"| panels left behind after {3 * n} in all | {leaked2} |")
    print(f"| resident memory growth over the next {2 * n} [MiB] | {grown:.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--browsers", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--rate", type=float, default=30.0, help="slider moves per second per dragging page")
    ap.add_argument("--closes", type=int, default=100)
    ap.add_argument("--skip-load", action="store_true")
    ap.add_argument("--skip-closes", action="store_true")
    a = ap.parse_args()
    if not a.skip_load:
        load(a.browsers, a.seconds, a.rate)
    if not a.skip_closes:
        fast_closes(a.closes)


if __name__ == "__main__":
    main()
