"""One page's flood of moves is bounded per page (issue 24, item 3): moves
of the slider a page's newest queued event already moves are merged into it
(acknowledged for all), at most MAX_WAITING_MOVES distinct moves of a page
wait, more are dropped and the page is told; other pages' events go on."""

from __future__ import annotations

import threading

from designer.app._events import MAX_WAITING_MOVES, EventWorker, PageEvent
from designer.testing import DesignerHarness


class Blocked:
    """An event handler that holds the worker on its first batch until released."""

    def __init__(self):
        self.release = threading.Event()
        self.batches: list[list[PageEvent]] = []
        self.first = threading.Event()

    def __call__(self, batch):
        if not self.first.is_set():
            self.first.set()
            self.release.wait(30)
        self.batches.append(list(batch))


def _worker(**kw):
    h = Blocked()
    told: list[tuple[int, int]] = []
    w = EventWorker(h, on_overflow=lambda cid, n: told.append((cid, n)), **kw)
    w.submit(PageEvent("action", 7, run=lambda: None))
    assert h.first.wait(10)
    return w, h, told


def _taken(h: Blocked) -> list[PageEvent]:
    return [ev for b in h.batches[1:] for ev in b]


def test_a_flood_of_one_slider_keeps_one_event_acknowledged_for_all():
    w, h, told = _worker()
    try:
        for v in range(10_000):
            w.submit(PageEvent("slider", 1, key="a", value=float(v)))
        w.submit(PageEvent("slider", 2, key="a", value=-1.0))  # another page's move is its own
        assert len(w._queue) == 2 and w.merged == 9_999
        assert w.pending(1, "a") and w.pending(2, "a")
        h.release.set()
        assert w.wait_idle(10)
        evs = _taken(h)
        assert [(e.client_id, e.value, e.merged) for e in evs] == [(1, 9_999.0, 9_999), (2, -1.0, 0)]
        assert not told and not w.pending(1, "a")
    finally:
        w.stop()


def test_a_page_keeps_its_order_and_its_excess_moves_are_dropped_and_told():
    w, h, told = _worker()
    try:
        done = []
        w.submit(PageEvent("slider", 1, key="a", value=1.0))
        w.submit(PageEvent("action", 1, run=lambda: done.append("x")))
        w.submit(PageEvent("slider", 1, key="a", value=2.0))  # after the action: not merged into the first
        for v in range(1_000):  # alternating sliders: nothing to merge
            w.submit(PageEvent("slider", 1, key="b" if v % 2 else "c", value=float(v)))
        w.submit(PageEvent("slider", 3, key="a", value=5.0))
        queued_moves = sum(1 for e in w._queue if e.client_id == 1 and e.kind == "slider")
        assert queued_moves == MAX_WAITING_MOVES
        # Past the bound, a move of the slider the page's newest queued move moves is still merged into it.
        assert told == [(1, MAX_WAITING_MOVES)] and w.take_dropped(1) == 1_002 - MAX_WAITING_MOVES - w.merged > 0
        h.release.set()
        assert w.wait_idle(10)
        mine = [(e.kind, e.key, e.value) for e in _taken(h) if e.client_id == 1]
        assert mine[:3] == [("slider", "a", 1.0), ("action", None, None), ("slider", "a", 2.0)]
        assert any(e.client_id == 3 for e in _taken(h))  # the other page was not dropped
    finally:
        w.stop()


def test_a_page_flooding_a_slider_is_acknowledged_for_every_move_and_the_other_page_goes_on():
    with DesignerHarness() as h:
        hostile, other = h.page(), h.page()
        axis = h.session.design.layout.axis_names[0]
        c = hostile.client
        el = c.gui_by_label(axis, type="slider")
        n0 = hostile._acks()
        sent = 3_000
        for k in range(sent):
            c.set_gui_value(el, round((k % 100) * 0.5 - 25.0, 1))
        # The other page's moves are acknowledged while the flood is read (how fast is bench/bench_starve.py's
        # measure, not this test's: on a loaded machine the harness's clients share this process's GIL with
        # the server, and a wait of 30 s was once too short with two CPU-bound processes beside the suite).
        for v in (10.0, -10.0, 5.0):
            n = other._acks()
            other.client.set_gui_value(other.client.gui_by_label(axis, type="slider"), v)
            other.client.wait_for(lambda: other._acks() > n, timeout=180,
                                  message=f"the other page's move to {v} acknowledged")
        hostile.client.wait_for(lambda: hostile._acks() >= n0 + sent, timeout=180,
                                message="every move of the flooding page acknowledged")
        assert hostile._acks() == n0 + sent
        assert h.app.events.merged > 0
