"""Browser events, applied one at a time in the order the server received them.

viser runs synchronous callbacks on a thread pool, where two events can be
handled out of order or at the same time; under many browsers that meant
dozens of threads queueing on the session lock, slider values applied out
of order, and a browser that closed before its panel was built never being
forgotten. Instead, every callback the designer registers is ``async`` and
only *records* the event (viser awaits those on its event loop, in arrival
order, and the value a slider carried is read right then); one worker
thread applies the recorded events in that order.

While events queue up, consecutive slider moves are merged (the newest
value of each slider wins), so a burst of moves from many browsers costs
one edit and one page update, not one each: the page follows the newest
value instead of replaying every stale one.

No page starves the others (docs/limits.md): the worker takes, in each
round, every page's queued moves but at most one action (a click, an
upload) of each page, in arrival order; the rest of a page's events wait
for the next round, in their order. At most ``MAX_WAITING_ACTIONS`` actions
of one page wait; more are dropped and ``on_overflow(client_id, dropped)``
says so (the page is told). A page's moves are bounded too: a move of the
slider (or handle) the page's newest queued event already moves replaces
that event's value (``merged`` counts the moves folded in, each
acknowledged), so a page dragging one slider as fast as its socket allows
keeps one event queued; at most ``MAX_WAITING_MOVES`` moves of one page
wait (a page alternating between sliders), more are dropped and the page
is told like for actions. An action may carry a ``prepare`` step (an
upload's reading and checking) that runs on a thread of its own, without
any lock; the action is applied, in its page's order, once it is ready, and
meanwhile the other pages' events go on.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

JOB_START_DELAY_S = 0.03
"""Views computed off the edit path start this long after the edit."""
MAX_WAITING_ACTIONS = 32
"""Actions (clicks, uploads) of one page that may wait to be applied; more
are dropped, and the page is told (docs/limits.md)."""
MAX_WAITING_MOVES = 256
"""Slider moves and handle drags of one page that may wait, once merged
(consecutive moves of one slider are one); more are dropped, and the page is
told (docs/limits.md)."""


@dataclass(eq=False)
class PageEvent:
    """One thing a browser did (or a connect/disconnect)."""

    kind: str  # "slider", "drag" (a transform handle), "action", "task", "connect", "disconnect"
    client_id: int
    run: Callable[[], Any] | None = None  # "action": what to do
    key: Any = None  # "slider": which slider
    value: float | None = None  # "slider": the value the browser sent
    acknowledge: bool = True  # count it in the page's event counter
    extra: dict = field(default_factory=dict)
    prepare: Callable[[], Any] | None = None  # "action": work done off the worker, before ``run``
    ready: bool = True  # False while ``prepare`` runs
    merged: int = 0  # "slider", "drag": later moves folded into this one (acknowledged with it)


class EventWorker:
    """A thread that hands queued events, in order, to ``handle(batch)``.

    ``handle`` receives every event queued since the last call (at least
    one); it decides how to merge them. ``pending(client_id, key)`` tells
    whether a slider event from that client for that slider is still queued,
    not yet taken by the handler (a page update must not overwrite a value
    the user has just sent)."""

    def __init__(self, handle: Callable[[Sequence[PageEvent]], None], *, name: str = "designer-events",
                 on_overflow: Callable[[int, int], Any] | None = None,
                 max_waiting_actions: int = MAX_WAITING_ACTIONS, max_waiting_moves: int = MAX_WAITING_MOVES):
        self._handle = handle
        self._on_overflow = on_overflow
        self.max_waiting_actions = max_waiting_actions
        self.max_waiting_moves = max_waiting_moves
        self._waiting_actions: dict[int, int] = {}  # client -> actions queued
        self._waiting_moves: dict[int, int] = {}  # client -> moves queued (after merging)
        self._newest: dict[int, PageEvent] = {}  # client -> its newest event still queued
        self.merged = 0  # moves folded into a queued one
        self._dropped: dict[int, int] = {}  # client -> actions dropped since it was last told
        self.dropped = 0
        self._prepare_pool = None
        self._queue: deque[PageEvent] = deque()
        self._cond = threading.Condition()
        self._pending: dict[tuple[int, Any], int] = {}
        self._timers: dict[Any, tuple[float, Callable[[], Any]]] = {}  # key -> (due, fn)
        self._background: set[Any] = set()
        self._jobs = 0  # computations running off the worker (run_off_worker)
        self._job_pool = None
        self._long_pool = None
        self._busy = False
        self._stopped = False
        self.handled = 0
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, event: PageEvent) -> None:
        tell = None
        with self._cond:
            if self._stopped:
                return
            if event.kind == "action":
                cid = event.client_id
                if self._waiting_actions.get(cid, 0) >= self.max_waiting_actions:
                    self.dropped += 1
                    n = self._dropped[cid] = self._dropped.get(cid, 0) + 1
                    if n == 1:
                        tell = cid
                else:
                    self._waiting_actions[cid] = self._waiting_actions.get(cid, 0) + 1
                    event = self._start_prepare(event)
                    self._queue.append(event)
            elif event.kind in ("slider", "drag"):
                cid = event.client_id
                last = self._newest.get(cid)
                if last is not None and last.kind == event.kind and last.key == event.key and cid >= 0:
                    # The page moves the same slider again before its last move was
                    # taken: the newest value replaces it (merge_slider_runs would
                    # keep only the newest anyway), acknowledged for both.
                    last.value, last.run = event.value, event.run
                    last.extra = dict(event.extra)
                    last.merged += 1 + event.merged if event.acknowledge else event.merged
                    self.merged += 1
                    self._cond.notify()
                    return
                if self._waiting_moves.get(cid, 0) >= self.max_waiting_moves:
                    self.dropped += 1
                    n = self._dropped[cid] = self._dropped.get(cid, 0) + 1
                    if n == 1:
                        tell = cid
                else:
                    self._waiting_moves[cid] = self._waiting_moves.get(cid, 0) + 1
                    self._queue.append(event)
                    k = (cid, event.key)
                    self._pending[k] = self._pending.get(k, 0) + 1
            else:
                self._queue.append(event)
            if self._queue and self._queue[-1] is event:
                self._newest[event.client_id] = event
            self._cond.notify()
        if tell is not None and self._on_overflow is not None:
            self._on_overflow(tell, self.max_waiting_actions if event.kind == "action" else self.max_waiting_moves)

    def take_dropped(self, client_id: int) -> int:
        """How many actions of the page were dropped since this was last asked (and forget them)."""
        with self._cond:
            return self._dropped.pop(client_id, 0)

    def _start_prepare(self, event: PageEvent) -> PageEvent:
        """Run ``event.prepare`` off the worker; the event waits until it is done (lock held)."""
        if event.prepare is None:
            return event
        from concurrent.futures import ThreadPoolExecutor

        if self._prepare_pool is None:
            self._prepare_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="designer-prepare")
        event.ready = False
        prepare = event.prepare

        def job():
            try:
                prepare()
            except Exception:  # noqa: BLE001 - run() meets the problem again and reports it
                pass
            with self._cond:
                event.ready = True
                self._cond.notify_all()

        self._prepare_pool.submit(job)
        return event

    def schedule(self, key: Any, delay: float, fn: Callable[[], Any], *, background: bool = False) -> None:
        """Run ``fn()`` on the worker ``delay`` seconds from now; scheduling
        the same ``key`` again postpones it (a debounce). ``background``
        tasks (housekeeping nobody sees) do not count in :meth:`wait_idle`."""
        with self._cond:
            self._timers[key] = (time.monotonic() + delay, fn)
            if background:
                self._background.add(key)
            else:
                self._background.discard(key)
            self._cond.notify()

    def schedule_once(self, key: Any, delay: float, fn: Callable[[], Any]) -> None:
        """Like :meth:`schedule`, but a task already scheduled keeps its time
        (a throttle: under a steady stream of changes it still runs every
        ``delay`` seconds, with the newest ``fn``)."""
        with self._cond:
            due = self._timers.get(key, (time.monotonic() + delay, fn))[0]
            self._timers[key] = (due, fn)
            self._background.discard(key)
            self._cond.notify()

    def on_worker(self) -> bool:
        """Whether the caller runs on the worker thread (applying an event)."""
        return threading.current_thread() is self._thread

    def pending(self, client_id: int, key: Any) -> bool:
        with self._cond:
            return self._pending.get((client_id, key), 0) > 0

    def _idle(self, timers: bool = True) -> bool:
        return (not self._queue and not self._busy and not self._jobs
                and (not timers or all(k in self._background for k in self._timers)))

    def run_off_worker(self, compute: Callable[[], Any], then: Callable[[Any], Any], *, long: bool = False) -> None:
        """Run ``compute()`` on a separate thread, without any lock, then
        ``then(result)`` back on the worker (in order with the events). For
        views that take a while (metrics, the graph picture), so that an edit
        is shown at once and they follow a moment later.

        ``long`` jobs (a workspace sampling: seconds, on a user's request, with
        progress of their own) run on a thread of their own, so the views of
        the edits made meanwhile are not held up behind them, and
        :meth:`wait_idle` does not wait for them (their result, once queued,
        it does)."""
        from concurrent.futures import ThreadPoolExecutor

        with self._cond:
            if self._stopped:
                return
            if long:
                if self._long_pool is None:
                    self._long_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="designer-long")
                pool = self._long_pool
            else:
                if self._job_pool is None:
                    self._job_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="designer-views")
                pool = self._job_pool
                self._jobs += 1

        def job():
            # Let the edit's own messages go out first: viser serialises and
            # sends them on its event loop, which this (pure-Python) work would
            # otherwise slow down through the GIL.
            time.sleep(JOB_START_DELAY_S)
            try:
                result = compute()
            except Exception as e:  # noqa: BLE001 - handed on
                result = e
            self.submit(PageEvent("task", -1, run=lambda: then(result), acknowledge=False))
            if not long:
                with self._cond:
                    self._jobs -= 1
                    self._cond.notify_all()

        pool.submit(job)

    def idle(self) -> bool:
        with self._cond:
            return self._idle()

    def wait_idle(self, timeout: float = 10.0, *, timers: bool = True) -> bool:
        """Block until every event queued so far, every computation off the
        worker, and (with ``timers``) every scheduled task but background
        ones, has been handled."""
        with self._cond:
            return self._cond.wait_for(lambda: self._idle(timers) or self._stopped, timeout)

    def _due(self) -> list[Callable[[], Any]]:
        now = time.monotonic()
        due = [k for k, (t, _fn) in self._timers.items() if t <= now]
        for k in due:
            self._background.discard(k)
        return [self._timers.pop(k)[1] for k in due]

    def _take(self) -> tuple[list[PageEvent], list[Callable[[], Any]]] | None:
        """Wait for queued events (taken all at once) or due tasks; None once stopped."""
        with self._cond:
            while True:
                if self._stopped:
                    return None
                batch = self._fair_batch()
                if batch:
                    # Taken events are no longer pending: the handler applies them now.
                    for ev in batch:
                        if ev.kind in ("slider", "drag"):
                            k = (ev.client_id, ev.key)
                            n = self._pending.get(k, 0) - 1
                            if n > 0:
                                self._pending[k] = n
                            else:
                                self._pending.pop(k, None)
                    self._busy = True
                    return batch, []
                due = self._due()
                if due:
                    self._busy = True
                    return [], due
                wait = min((t for t, _ in self._timers.values()), default=None)
                self._cond.wait(None if wait is None else max(0.0, wait - time.monotonic()))

    def _fair_batch(self) -> list[PageEvent]:
        """Take, in arrival order, every queued event but: at most one action
        of each page, none that is still being prepared, and nothing of a
        page after one of its events that waits (its order is kept)."""
        if not self._queue:
            return []
        batch: list[PageEvent] = []
        keep: deque[PageEvent] = deque()
        held: set[int] = set()  # pages whose remaining events wait for the next round
        for ev in self._queue:
            cid = ev.client_id
            if cid in held or not ev.ready:
                held.add(cid)
                keep.append(ev)
                continue
            batch.append(ev)
            if self._newest.get(cid) is ev:
                del self._newest[cid]  # taken: a later move of the page is queued anew
            if ev.kind in ("slider", "drag"):
                n = self._waiting_moves.get(cid, 0) - 1
                if n > 0:
                    self._waiting_moves[cid] = n
                else:
                    self._waiting_moves.pop(cid, None)
            if ev.kind == "action" and cid >= 0:
                held.add(cid)
                n = self._waiting_actions.get(cid, 0) - 1
                if n > 0:
                    self._waiting_actions[cid] = n
                else:
                    self._waiting_actions.pop(cid, None)
        self._queue = keep
        return batch

    def _loop(self) -> None:
        while True:
            taken = self._take()
            if taken is None:
                return
            batch, due = taken
            try:
                if batch:
                    self._handle(batch)
                for fn in due:
                    fn()
            except Exception:  # the worker must survive any bug in a handler
                traceback.print_exc()
            finally:
                with self._cond:
                    self.handled += len(batch)
                    self._busy = False
                    self._cond.notify_all()

    def stop(self, timeout: float = 5.0) -> None:
        with self._cond:
            self._stopped = True
            self._queue.clear()
            self._waiting_actions.clear()
            self._waiting_moves.clear()
            self._newest.clear()
            self._cond.notify_all()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout)


def merge_slider_runs(batch: Sequence[PageEvent]) -> list[list[PageEvent]]:
    """Split a batch into runs: each non-slider event alone, consecutive
    slider events together (applied as one edit, the newest value of each
    slider winning), and consecutive drags of one handle by one page as the
    newest of them (acknowledged for all)."""
    runs: list[list[PageEvent]] = []
    for ev in batch:
        last = runs[-1] if runs else None
        if ev.kind == "slider" and last and last[0].kind == "slider":
            last.append(ev)
        elif ev.kind == "drag" and last and last[-1].kind == "drag" and \
                (last[-1].client_id, last[-1].key) == (ev.client_id, ev.key):
            last.append(ev)  # only the newest is applied
        else:
            runs.append([ev])
    return runs
