"""Issue 19, the search's overheads (what a worker and the search's own process spend beside the evaluation):

- the local workers run without Dask's statistical profiler and with slow health ticks (both took CPU from
  the evaluation);
- a search in this process asks whether a core is spare at most every SPARE_EVERY_S (it read the cgroup's
  files after every candidate);
- docking transforms are kept per (type, port, type, port, twist): the compiled models are the ones
  computed without the cache, and the cache hands out copies.
"""

from __future__ import annotations

import time

import numpy as np

from designer.core import builtin_catalog
from designer.explore import _search, candidates, parse_task, search
from designer.explore._task import task_catalog
from designer.model import _loops

from .test_search import SMALL


def _config(dask_worker=None):
    import dask

    return (dask.config.get("distributed.worker.profile.enabled"), dask.config.get("distributed.admin.tick.interval"),
            dask.config.get("distributed.admin.system-monitor.disk"))


def test_local_workers_run_without_the_profiler_and_with_slow_ticks():
    cluster = _search._Cluster(1, None)
    try:
        got = list(cluster.client.run(_config).values())
    finally:
        cluster.close()
    assert got == [(False, "500ms", False)]


def test_a_search_here_asks_for_a_spare_core_at_most_every_half_second(tmp_path, monkeypatch):
    calls = []

    def spare():
        calls.append(time.monotonic())
        return 0.0  # never a core spare: the search stays here and keeps asking

    monkeypatch.setattr(_search, "spare_cores", spare)
    monkeypatch.setattr(_search, "LOCAL_LIMIT_S", 0.0)  # every candidate is "long enough" for workers
    t0 = time.monotonic()
    result = search(parse_task(SMALL | {"exhaustive": True}, "t"), builtin_catalog(), tmp_path / "r.jsonl",
                    progress=False)
    elapsed = time.monotonic() - t0
    assert result.evaluated == 37 and result.workers_used == 0
    assert 1 <= len(calls) <= 2 + elapsed / _search.SPARE_EVERY_S
    assert all(b - a >= _search.SPARE_EVERY_S for a, b in zip(calls, calls[1:]))


def _compiled(design):
    m = _loops.compile_design(design)
    return m.pre, m.post, m.screws, m.qidx, m.parent, [c.T_A_B for c in m.chords]


def test_cached_docking_transforms_give_the_models_computed_without_them(monkeypatch):
    task = parse_task(SMALL, "t")
    designs = [c["_design"] for c in candidates(task, task_catalog(task, "t"))]
    cached = [_compiled(d) for d in designs]
    assert _loops._DOCKED  # the cache was used
    monkeypatch.setattr(_loops, "_DOCKED", _Forgetful())
    for d, got in zip(designs, cached):
        want = _compiled(d)
        for a, b in zip(got[:5], want[:5]):
            assert np.array_equal(a, b)
        assert all(np.array_equal(a, b) for a, b in zip(got[5], want[5]))


def test_a_cached_docking_transform_is_handed_out_as_a_copy():
    task = parse_task(SMALL, "t")
    d = next(c["_design"] for c in candidates(task, task_catalog(task, "t")) if c["modules"] == 2)
    first = _loops.connector_transform(d, 0, d.connections[0].a.module)
    first[:] = 0.0
    again = _loops.connector_transform(d, 0, d.connections[0].a.module)
    assert again[3, 3] == 1.0 and np.isclose(abs(np.linalg.det(again[:3, :3])), 1.0)


class _Forgetful(dict):
    """A cache that keeps nothing: every transform computed anew."""

    def __setitem__(self, key, value):
        pass


def test_a_batch_comes_back_as_one_pickle_of_its_records_and_the_workers_cpu_seconds():
    from designer.explore._evaluate import evaluate, evaluate_batch, unpack_batch
    from designer.explore._search import _wire

    task = parse_task(SMALL, "t")
    cat = task_catalog(task, "t")
    cands = candidates(task, cat)[30:37]
    td = task.model_dump(mode="json")
    packed = evaluate_batch([_wire(c) for c in cands], {"task": td, "catalog": cat})
    assert isinstance(packed, bytes)
    records, seconds = unpack_batch(packed)
    assert seconds > 0.0
    want = [evaluate(c, td, catalog=cat) for c in cands]
    for w in want:
        del w["design"]
    assert records == want
