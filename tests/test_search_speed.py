"""Issue 19 (search parts), 24 item 7 and 25 item 1: a faster search with the same results, and its defects.

- the compiled IK takes the numpy solver's steps; the new evaluation gives the old results (same candidates
  reaching every target, same top 10), and each prune is checked against the search without it;
- resume leaves the top folder an uninterrupted run leaves; two searches on one output: the second is
  refused and names the first; records keyed by what decides them (title, objective, exhaustive do not);
- Ctrl-C at any moment, with SIGINT inherited ignored, stops the command with one line; the page's Stop
  takes effect at the largest IK settings; left-over search folders are removed at start;
- `"modules": {"robmat": 0}` names the file and the field; ranks show enough digits and say the tie rule.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from designer.core import builtin_catalog
from designer.explore import _evaluate as E
from designer.explore import candidates, evaluate, parse_task, rank_key, search
from designer.explore._task import task_catalog
from designer.model import DesignerError

from .test_search import EXAMPLE, ROOT, SMALL  # the same task files as the search tests
from .waiting import wait_until

POSE = SMALL | {"targets": [{"name": "p", "tolerance": 0.005, "angle_tolerance": 0.1, "pose": [  # 5 reach it
    [-0.42015926573737183, -0.2116583119315369, 0.8824210731874691, -0.052945],
    [-0.21165831193153709, -0.9227387136457771, -0.32210871663093665, -0.030673],
    [0.8824210731874688, -0.3221087166309367, 0.342897979383149, -0.080574], [0.0, 0.0, 0.0, 1.0]]}]}


def _records(task_dict) -> dict:
    task = parse_task(task_dict, "t")
    td = task.model_dump(mode="json")
    return {c["hash"]: evaluate(c, td) for c in candidates(task, task_catalog(task, "t"))}


def _same_results(a: dict, b: dict, objective=("modules", "manipulability", "torque_margin")):
    """The issue's measure: the same candidates reach every target, and the same top 10 of those (the
    order of candidates that reach fewer targets rests on the residual where IK stalled, which rounding
    moves)."""
    assert a.keys() == b.keys()
    fa = {h for h, r in a.items() if r["score"]["feasible"]}
    assert fa == {h for h, r in b.items() if r["score"]["feasible"]}
    ta = [r["hash"] for r in sorted((a[h] for h in fa), key=lambda r: rank_key(r, objective))[:10]]
    tb = [r["hash"] for r in sorted((b[h] for h in fa), key=lambda r: rank_key(r, objective))[:10]]
    assert ta == tb


# ------------------------------------------------------------ same results, faster
def test_the_compiled_ik_takes_the_numpy_solvers_steps():
    from designer.formats import parse_design_document
    from designer.model import model_of
    from designer.motion import _ik

    task = parse_task(SMALL | {"modules": {"robmat": 3}}, "t")
    cat = task_catalog(task, "t")
    rng = np.random.default_rng(7)
    converged = 0
    for c in candidates(task, cat)[37::60]:
        m = model_of(parse_design_document(c["design"], "c", cat))
        link = m.n_links - 1
        free, chords = _ik.moving_axes(m, link)
        for pose in (False, True):
            q0 = rng.uniform(m.limits[:, 0], m.limits[:, 1])
            T = m.fk(rng.uniform(m.limits[:, 0], m.limits[:, 1]))[link]
            R, p = (T[:3, :3], T[:3, 3]) if pose else (None, np.array([0.15, 0.05, 0.2]))
            kw = dict(position_only=not pose, max_iter=150, tol_pos=1e-4, tol_rot=1e-3, damping=1e-3,
                      closure_weight=1.0)
            a = _ik._solve_once(m, q0, link, R, p, free, chords, **kw)
            b = _ik._solve_once_numpy(m, q0, link, R, p, free, chords, **kw)
            assert a[6] == b[6], (c["hash"], pose)  # converged or not, alike
            if b[6]:
                converged += 1
                np.testing.assert_allclose(a[0], b[0], atol=1e-7)
                assert abs(a[4] - b[4]) <= 1  # iterations: the same, up to rounding at the last step
    assert converged >= 10


@pytest.mark.parametrize("task", [SMALL, POSE], ids=["points", "pose"])
def test_the_evaluation_gives_the_results_of_the_numpy_solver(monkeypatch, task):
    fast = _records(task)
    from designer.motion import _ik

    class NumpyOnly(_ik.TreeSolver):  # the search's lean entry off: solve_ik with the numpy loop
        usable = property(lambda self: False, lambda self, v: None)

    monkeypatch.setattr(_ik, "TreeSolver", NumpyOnly)
    monkeypatch.setattr(_ik, "_solve_once", _ik._solve_once_numpy)
    slow = _records(task)
    if task is SMALL:
        _same_results(fast, slow)
    for h in fast:
        assert [t["reached"] for t in fast[h]["targets"]] == [t["reached"] for t in slow[h]["targets"]]
        for a, b in zip(fast[h]["targets"], slow[h]["targets"]):
            if a["reached"]:  # the same solution (a pose target's manipulability here is ~1e-11: noise)
                assert a["attempts"] == b["attempts"] and a["link"] == b["link"]
                np.testing.assert_allclose([a["q"][k] for k in a["q"]], [b["q"][k] for k in a["q"]], atol=1e-7)
                assert abs(a["manipulability"] - b["manipulability"]) <= 1e-9 + 1e-6 * b["manipulability"]
    assert sum(r["score"]["feasible"] for r in fast.values()) >= 1


def test_random_starts_are_the_draws_of_one_uniform_call_per_start():
    rng = np.random.default_rng(3)
    for _ in range(50):
        n = int(rng.integers(1, 25))
        lo, hi = -rng.uniform(0, 4, n), rng.uniform(0, 4, n)
        seed = (int(rng.integers(0, 2**63)), int(rng.integers(0, 64)), int(rng.integers(0, 99)))
        g = np.random.default_rng(list(seed))
        expected = np.array([g.uniform(lo, hi) for _ in range(7)])
        assert np.array_equal(E.random_starts(*seed, lo, hi, 7), expected)


def test_the_reach_bound_prune_changes_no_result(monkeypatch):
    pruned = _records(SMALL | {"modules": {"robmat": 2}})
    assert any("reaches at most" in t["why"] for r in pruned.values() for t in r["targets"])
    monkeypatch.setattr(E, "reach_bound", lambda model, link: (np.zeros(3), np.inf))
    unpruned = _records(SMALL | {"modules": {"robmat": 2}})
    _same_results(pruned, unpruned)
    for h, r in pruned.items():
        assert [t["reached"] for t in r["targets"]] == [t["reached"] for t in unpruned[h]["targets"]]


def test_end_effector_links_are_the_metrics_end_effectors():
    from designer.core import load
    from designer.graph import metrics

    task = parse_task(SMALL | {"modules": {"robmat": 2, "tool": 1}, "max_modules": 3}, "t")
    cands = candidates(task, task_catalog(task, "t"))
    designs = [c["_design"] for c in cands[::7]] + [load(ROOT / "examples" / f"{n}.json")
                                                   for n in ("fig3b_ring", "fig4_two_chain")]
    assert any(m.type == "tool" for d in designs for m in d.modules)
    for d in designs:
        assert E.end_effector_links(d) == metrics(d, pattern_budget=0)["end_effectors"]


def test_in_process_and_on_workers_the_records_are_the_same(tmp_path):
    task = parse_task(SMALL, "t")
    here = search(task, builtin_catalog(), tmp_path / "here.jsonl", progress=False)
    dask = search(task, builtin_catalog(), tmp_path / "dask.jsonl", workers=2, progress=False)
    assert here.workers_used == 0 and dask.workers_used == 2
    keyed = [{r["hash"]: r for r in map(json.loads, (tmp_path / f).read_text().splitlines())}
             for f in ("here.jsonl", "dask.jsonl")]
    assert keyed[0] == keyed[1] and len(keyed[0]) == 37


# ------------------------------------------------------------ resume, lock, identity
def _stop_after(n):
    seen = [0]

    def progress(p):
        seen[0] += p.record is not None

    return progress, (lambda: seen[0] >= n)


def test_a_resumed_search_leaves_what_an_uninterrupted_one_leaves(tmp_path):
    task = parse_task(SMALL, "t")
    full = search(task, builtin_catalog(), tmp_path / "full.jsonl", progress=False)
    progress, stop = _stop_after(12)
    part = search(task, builtin_catalog(), tmp_path / "part.jsonl", progress=False, on_progress=progress,
                  should_stop=stop)
    assert part.interrupted and 12 <= part.evaluated < 37
    first = sorted(p.name for p in (tmp_path / "part_top").iterdir())
    again = search(task, builtin_catalog(), tmp_path / "part.jsonl", progress=False)
    assert not again.interrupted and again.resumed == part.evaluated
    names = sorted(p.name for p in (tmp_path / "part_top").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "full_top").iterdir())
    assert set(first) != set(names)  # the stopped run's top was another: its files are gone
    keyed = [{r["hash"]: r for r in map(json.loads, (tmp_path / f).read_text().splitlines())}
             for f in ("full.jsonl", "part.jsonl")]
    assert keyed[0] == keyed[1]
    assert [r["hash"] for r in full.top] == [r["hash"] for r in again.top]


def test_a_second_search_on_the_same_output_is_refused_naming_the_first(tmp_path):
    from designer.explore._search import _OutputLock

    out = tmp_path / "cc.jsonl"
    out.write_text("")
    lock = _OutputLock(out)
    try:
        with pytest.raises(DesignerError, match=rf"another search is writing to it \(process {os.getpid()}"):
            search(parse_task(SMALL, "t"), builtin_catalog(), out, progress=False)
        good = tmp_path / "small.json"
        good.write_text(json.dumps(SMALL))
        p = subprocess.run([sys.executable, "-m", "designer.cli", "search", good, "-o", out, "--no-progress"],
                           capture_output=True, text=True)
        assert p.returncode == 2 and f"process {os.getpid()}" in p.stderr and "Traceback" not in p.stderr
        assert out.read_text() == ""
    finally:
        lock.close()
    res = search(parse_task(SMALL, "t"), builtin_catalog(), out, progress=False)
    assert res.evaluated == 37 and len(out.read_text().splitlines()) == 37
    assert not (tmp_path / "cc.jsonl.lock").exists()


def test_title_objective_and_exhaustive_do_not_change_the_tasks_identity(tmp_path):
    base = SMALL | {"modules": {"robmat": 3}, "exhaustive": False, "ik": {"seeds": 2}}
    out = tmp_path / "r.jsonl"
    first = search(parse_task(base, "t"), builtin_catalog(), out, top=1, progress=False)
    assert first.stopped_after == 2 and first.evaluated == 37  # the hint: set "exhaustive" to go on
    on = search(parse_task(base | {"exhaustive": True, "title": "another title", "notes": "x"}, "t"),
                builtin_catalog(), out, top=1, progress=False)
    assert on.resumed == 37 and on.evaluated == on.candidates - 37 and on.stopped_after is None
    objective = ["manipulability", "modules"]
    again = search(parse_task(base | {"exhaustive": True, "objective": objective}, "t"), builtin_catalog(), out,
                   top=3, progress=False)
    assert again.evaluated == 0 and again.resumed == again.candidates
    assert [r["hash"] for r in again.records] == [r["hash"] for r in sorted(again.records,
                                                                              key=lambda r: rank_key(r, objective))]
    assert again.records != on.records  # re-ranked
    with pytest.raises(DesignerError, match="another task"):  # a field that decides a record
        search(parse_task(base | {"ik": {"seeds": 3}}, "t"), builtin_catalog(), out, progress=False)


def test_no_module_allowed_names_the_file_and_the_field(tmp_path):
    bad = tmp_path / "zero.json"
    bad.write_text(json.dumps(SMALL | {"modules": {"robmat": 0}}))
    p = subprocess.run([sys.executable, "-m", "designer.cli", "search", bad, "-o", tmp_path / "r.jsonl"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and str(bad) in p.stderr and "at modules" in p.stderr, p.stderr
    assert not (tmp_path / "r.jsonl").exists()


# ------------------------------------------------------------ Ctrl-C, Stop, folders
def _ignoring_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a shell's background job starts it


@pytest.mark.parametrize("when", ["while the workers start", "while they evaluate"])
def test_ctrl_c_at_any_moment_stops_the_search_with_one_line(tmp_path, when):
    out = tmp_path / "r.jsonl"
    task = tmp_path / "slow.json"
    task.write_text(json.dumps(json.loads(EXAMPLE.read_text()) | {"ik": {"seeds": 40, "max_iter": 2000}}))
    p = subprocess.Popen([sys.executable, "-m", "designer.cli", "search", task, "-o", out, "--workers", "1",
                          "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=_ignoring_sigint, start_new_session=True)
    try:
        if when == "while the workers start":
            wait_until(lambda: out.exists(), 120, "the search did not open its output")
        else:
            wait_until(lambda: out.exists() and len(out.read_text().splitlines()) >= 40, 300, "no 40 results")
        os.killpg(p.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130, stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert stderr.startswith("interrupted"), stderr
    summary = json.loads(stdout)
    assert len(out.read_text().splitlines()) == summary["evaluated"] < summary["candidates"]


LOST_CTRL_C = """
import gc, os, signal, sys
from designer.cli._explore import _take_ctrl_c
ev = _take_ctrl_c()
def cb(phase, info):
    if phase == "start":
        gc.callbacks.remove(cb)
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10000):  # the handler runs here, inside the callback: Python drops what it raises
            pass
gc.callbacks.append(cb)
gc.collect()
print("seen" if ev.is_set() else "lost")
"""


def test_a_ctrl_c_that_lands_in_a_gc_callback_is_still_seen_and_prints_nothing():
    """Python discards an exception raised in a garbage-collector callback (Dask's client has one): the
    search failed a Ctrl-C test by finishing with exit 0 and an 'Exception ignored' traceback. The handler
    also sets an event, which the search polls (should_stop), and the dropped exception is not printed."""
    r = subprocess.run([sys.executable, "-c", LOST_CTRL_C], capture_output=True, text=True, timeout=120,
                       cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0 and r.stdout.strip() == "seen", (r.stdout, r.stderr)
    assert r.stderr == "", r.stderr


@pytest.mark.parametrize("where", ["_Evaluator", "_ends_with_newline"])
def test_ctrl_c_during_the_set_up_still_ends_in_an_interrupted_result(tmp_path, monkeypatch, where):
    """A Ctrl-C between reading the earlier results and the first evaluation (a window the suite hit once
    in a background run: the command printed no summary) ends like any other: interrupted, records kept."""
    from designer.explore import _search as S

    out = tmp_path / "r.jsonl"
    first = search(parse_task(SMALL, "t"), builtin_catalog(), out, top=1, progress=False, max_candidates=10_000)
    out.write_text(out.read_text().rstrip("\n"))  # so that the set-up looks at the end of the file

    def ctrl_c(*_a, **_k):
        raise KeyboardInterrupt

    monkeypatch.setattr(S, where, ctrl_c)
    res = search(parse_task(SMALL | {"exhaustive": True}, "t"), builtin_catalog(), out, top=1, progress=False)
    assert res.interrupted and res.evaluated == 0 and res.workers_used == 0
    assert {r["hash"] for r in res.records} == {r["hash"] for r in first.records}  # kept, ranked


def test_the_pages_stop_takes_effect_at_the_largest_ik_settings():
    from designer.app._explorer import Explorer

    ex = Explorer(builtin_catalog, None, workers=1)
    try:
        # A target every arm's reach bound allows but none reaches (below the base): each of the 1,657
        # candidates tries all 256 IK starts. (A target beyond the bound, as this test had, is pruned before
        # any IK: the whole search took a second, and the Stop could come after its end.)
        task = SMALL | {"modules": {"robmat": 3}, "ik": {"seeds": 256, "max_iter": 10000},
                        "targets": [{"name": "below", "position": [0.0, 0.0, -0.05], "tolerance": 0.0001}]}
        ex._set_task(parse_task(task, "t"), "t")
        ex.start()
        wait_until(lambda: ex.state().phase == "evaluating" and ex.state().evaluated >= 1, 300,
                   lambda: f"not evaluating: {ex.state()}")
        assert ex.stop()
        assert ex.wait(30), "the search did not stop"
        st = ex.state()
        assert not st.running and "Stopped" in st.message, st.message
    finally:
        ex.close()


def test_left_over_search_folders_are_removed_and_ones_in_use_kept(tmp_path):
    from designer.app._explorer import FOLDER_PREFIX, remove_stale_folders

    def folder(name, locked=None, age=0.0):
        d = tmp_path / (FOLDER_PREFIX + name)
        d.mkdir()
        (d / "search-1.jsonl").write_text("{}\n")
        if locked is not None:
            (d / ".in-use").write_text("")
        t = time.time() - age
        for p in d.iterdir():
            os.utime(p, (t, t))
        os.utime(d, (t, t))
        return d

    killed = folder("killed", locked=False)
    running = folder("running", locked=True)
    holder = open(running / ".in-use")
    fcntl.flock(holder.fileno(), fcntl.LOCK_EX)
    old = folder("older-designer", age=7200)
    fresh = folder("older-designer-fresh", age=10)
    other = tmp_path / "not-ours"
    other.mkdir()
    try:
        removed = remove_stale_folders(str(tmp_path))
    finally:
        holder.close()
    assert sorted(removed) == sorted([killed, old])
    assert not killed.exists() and not old.exists() and running.is_dir() and fresh.is_dir() and other.is_dir()


def test_ranks_show_enough_digits_and_say_the_tie_rule():
    from designer.app._explore_tab import results_markdown
    from designer.app._explorer import TIE_RULE, distinct_digits

    assert distinct_digits([0.012341, 0.012347, 0.012347, 0.5], 3) == 4  # 0.01234, 0.01235
    assert distinct_digits([None, 0.25, None], 2) == 2

    class St:
        task = parse_task(SMALL, "t")
        output, running = None, False
        results = tuple({"hash": f"{k:016x}", "types": {"robmat": 2}, "modules": 2,
                         "score": {"feasible": True, "reached": 2, "min_manipulability": 0.0123 + k * 1e-6,
                                   "torque_margin": 0.5}} for k in range(3))

    class Ex:
        def result_metrics(self, rec):
            return {"dof": 6}

    md = str(results_markdown(Ex(), St())).replace("\\.", ".")  # cells escape the markdown
    assert "0.012301" in md and "0.012302" in md and TIE_RULE.split(":")[0] in md


def test_each_command_gets_its_own_ctrl_c_and_the_hook_is_wrapped_once():
    """A library caller running two commands: the first one's Ctrl-C does not stop the second."""
    import signal as _signal

    from designer.cli import _explore

    saved_handler, saved_hook = _signal.getsignal(_signal.SIGINT), sys.unraisablehook
    try:
        first = _explore._take_ctrl_c()
        first.set()  # as the handler does on a Ctrl-C
        hook = sys.unraisablehook
        second = _explore._take_ctrl_c()
        assert second is not first and not second.is_set()
        assert sys.unraisablehook is hook  # not wrapped again
    finally:
        _signal.signal(_signal.SIGINT, saved_handler)
        sys.unraisablehook = saved_hook
