"""Issue 19 (distributed enumeration) and issue 25 item 3 (progress, Ctrl-C, root types): ``designer enumerate``
split into subtrees, in this process or on Dask, written in hash order, resumable, locked."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from designer.core import builtin_catalog
from designer.explore import enumerate_robots
from designer.explore._enumerate_run import EnumerationJob, _Parts, run_enumeration
from designer.model import DesignerError

CAT = builtin_catalog()
ROOT = Path(__file__).resolve().parent.parent
JOB = EnumerationJob(("robmat", "tool"), 3, twists="0", metrics=False)


def lines_of(path) -> list[str]:
    return Path(path).read_text().splitlines()


def serial_hashes(job: EnumerationJob) -> list[str]:
    return sorted(r.hash for r in enumerate_robots(CAT, list(job.types), job.max_modules, twists=job.twists,
                                                    root_types=job.root_types))


def test_the_output_is_every_robot_once_in_hash_order(tmp_path):
    out = tmp_path / "r.jsonl"
    res = run_enumeration(CAT, JOB, out, progress=False)
    lines = lines_of(out)
    hashes = [json.loads(x)["hash"] for x in lines]
    assert hashes == serial_hashes(JOB)  # the serial set, sorted by hash
    assert res.written == len(lines) == 2256 and res.counts == {1: 2, 2: 49, 3: 2205} and res.merged
    assert not (tmp_path / "r.jsonl.parts").exists()  # the parts are merged and removed
    rec = json.loads(lines[0])
    assert set(rec) == {"hash", "modules", "design"}  # metrics=False


def test_one_and_two_dask_workers_write_the_same_bytes_as_this_process(tmp_path):
    run_enumeration(CAT, JOB, tmp_path / "serial.jsonl", progress=False)
    for n in (1, 2):
        res = run_enumeration(CAT, JOB, tmp_path / f"w{n}.jsonl", workers=n, progress=False)
        assert not res.interrupted
        assert (tmp_path / f"w{n}.jsonl").read_bytes() == (tmp_path / "serial.jsonl").read_bytes()
    counted = run_enumeration(CAT, JOB, count_only=True, workers=2, progress=False)
    assert counted.counts == {1: 2, 2: 49, 3: 2205} and counted.written == 0


def test_an_interrupted_run_resumes_and_ends_as_an_uninterrupted_one(tmp_path):
    whole = tmp_path / "whole.jsonl"
    run_enumeration(CAT, JOB, whole, progress=False)
    out = tmp_path / "r.jsonl"

    def stop_after_three(done, total):
        if done == 3:
            raise KeyboardInterrupt

    res = run_enumeration(CAT, JOB, out, progress=False, on_part=stop_after_three)
    assert res.interrupted and res.parts_done == 3 and not out.exists()
    parts = tmp_path / "r.jsonl.parts"
    stored = sum(len(lines_of(p)) for p in parts.glob("part-*.jsonl"))
    assert res.written == stored == sum(res.counts.values()) > 0  # what the message will say is on disk
    again = run_enumeration(CAT, JOB, out, progress=False)
    assert again.parts_resumed == 3 and len(again.computed) == again.parts - 3  # done parts not redone
    assert out.read_bytes() == whole.read_bytes()
    assert not parts.exists()


def test_the_parts_of_another_enumeration_are_refused_and_kept(tmp_path):
    out = tmp_path / "r.jsonl"
    run_enumeration(CAT, JOB, out, progress=False, on_part=lambda d, t: (_ for _ in ()).throw(KeyboardInterrupt))
    parts = tmp_path / "r.jsonl.parts"
    before = sorted(p.name for p in parts.iterdir())
    other = EnumerationJob(("robmat", "tool"), 3, twists="all", metrics=False)
    with pytest.raises(DesignerError, match="holds the parts of another enumeration"):
        run_enumeration(CAT, other, out, progress=False)
    assert sorted(p.name for p in parts.iterdir()) == before and not out.exists()


def test_a_second_run_on_the_same_output_is_refused(tmp_path):
    out = tmp_path / "r.jsonl"
    holder = _Parts(tmp_path / "r.jsonl.parts", {}, 1, keep=True)  # as a running enumeration holds it
    try:
        with pytest.raises(DesignerError, match=f"another enumeration is writing this output \\(pid {os.getpid()}\\)"):
            run_enumeration(CAT, JOB, out, progress=False)
    finally:
        holder.release()


# ------------------------------------------------------------------ CLI
def cli(*args, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "designer.cli", *map(str, args)], capture_output=True, text=True,
                          env=env, **kw)


def test_cli_root_types_progress_and_help(tmp_path):
    p = cli("enumerate", "--types", "robmat,tool", "--max-modules", "3", "--twists", "0", "--root-types", "tool",
            "--no-metrics", "-o", tmp_path / "t.jsonl", "--progress")
    assert p.returncode == 0, p.stderr
    got = [json.loads(x) for x in lines_of(tmp_path / "t.jsonl")]
    want = {r.hash for r in enumerate_robots(CAT, ["robmat", "tool"], 3, twists=0) if r.types[0] == "tool"}
    assert {x["hash"] for x in got} == want and len(got) == len(want)
    assert all(x["design"]["roots"][0]["module"] == "m1" and x["design"]["modules"][0]["type"] == "tool" for x in got)
    assert "enumerating" in p.stderr and "robots" in p.stderr and "part" in p.stderr  # the progress line
    assert f"wrote {len(want)} robots" in p.stderr
    p = cli("enumerate", "--types", "robmat", "--max-modules", "2", "--root-types", "tool", "--count")
    assert p.returncode == 2 and "--root-types: 'tool' is not one of --types (robmat)" in p.stderr
    p = cli("enumerate", "--help")
    for words in ("largest robot, in modules", "ordered by hash", "--root-types", "--workers", "--scheduler",
                  "resumes"):
        assert words in " ".join(p.stdout.split()), words


def test_cli_ctrl_c_says_how_many_robots_were_written_and_the_rerun_resumes(tmp_path):
    out = tmp_path / "r.jsonl"
    args = [sys.executable, "-m", "designer.cli", "enumerate", "--types", "robmat", "--max-modules", "4", "--twists",
            "0", "--no-metrics", "-o", str(out), "--no-progress"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # Started with SIGINT ignored, as a background job's child is: the command takes Ctrl-C itself.
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    parts = tmp_path / "r.jsonl.parts"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(parts.glob("*.done"))) < 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    stored = sum(len(lines_of(p)) for p in parts.glob("part-*.jsonl"))
    assert f"interrupted: {stored} robots written to {parts}/" in err and "again to resume" in err
    assert "Traceback" not in err
    p = cli("enumerate", *args[4:])
    assert p.returncode == 0, p.stderr
    assert "parts from an earlier run" in p.stderr
    assert len(lines_of(out)) == 83737


def test_a_robots_document_is_its_designs_document():
    from designer.core import design_document
    from designer.explore._enumerate_run import robot_document

    from .test_canonical import cube, test_catalog

    for cat, types, n in ((CAT, ["robmat", "tool", "platform"], 2), (CAT, ["robmat", "tool"], 3),
                          (test_catalog(cube()), ["cube"], 3)):
        for r in enumerate_robots(cat, types, n):
            assert robot_document(r, cat) == design_document(r.design(cat)), r


def test_a_scheduler_out_of_reach_is_named_and_leaves_nothing(tmp_path):
    p = cli("enumerate", "--types", "robmat", "--max-modules", "2", "-o", tmp_path / "r.jsonl", "--scheduler",
            "tcp://127.0.0.1:9")
    assert p.returncode == 2 and "--scheduler tcp://127.0.0.1:9: cannot reach the Dask scheduler" in p.stderr
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_on_dask_workers_stops_after_the_part_at_hand(tmp_path):
    out = tmp_path / "r.jsonl"

    def ctrl_c(done, total):
        if done == 2:
            os.kill(os.getpid(), signal.SIGINT)  # as a terminal's Ctrl-C: the loop's handler takes it

    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # as a terminal's Python has it
    try:
        res = run_enumeration(CAT, JOB, out, workers=1, progress=False, on_part=ctrl_c)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back
    finally:
        signal.signal(signal.SIGINT, before)  # a suite started as a background job ignores SIGINT
    assert res.interrupted and 2 <= res.parts_done < res.parts and not out.exists()
    again = run_enumeration(CAT, JOB, out, progress=False)
    assert again.parts_resumed == res.parts_done and [json.loads(x)["hash"] for x in lines_of(out)] == serial_hashes(JOB)


def test_progress_is_shown_on_a_terminal_by_default(tmp_path):
    import pty

    master, slave = pty.openpty()
    try:
        p = subprocess.run([sys.executable, "-m", "designer.cli", "enumerate", "--types", "robmat", "--max-modules",
                            "3", "--twists", "0", "--count"], stdout=subprocess.PIPE, stderr=slave, text=True,
                           env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=300)
        os.close(slave)
        seen = b""
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:
                break
            if not chunk:
                break
            seen += chunk
    finally:
        os.close(master)
    assert p.returncode == 0 and json.loads(p.stdout) == {"counts": {"1": 1, "2": 36, "3": 1620}}
    text = seen.decode(errors="replace")
    assert "enumerating" in text and "1,657 robots" in text
    q = cli("enumerate", "--types", "robmat", "--max-modules", "3", "--twists", "0", "--count")  # not a terminal
    assert "enumerating" not in q.stderr


def test_a_running_scheduler_gets_the_parts_and_the_bytes_are_the_same(tmp_path):
    from dask.distributed import LocalCluster

    lc = LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp://", host="127.0.0.1",
                      dashboard_address="127.0.0.1:0")
    try:
        res = run_enumeration(CAT, JOB, tmp_path / "s.jsonl", scheduler=lc.scheduler_address, progress=False)
    finally:
        lc.close()
    run_enumeration(CAT, JOB, tmp_path / "here.jsonl", progress=False)
    assert res.written == 2256 and (tmp_path / "s.jsonl").read_bytes() == (tmp_path / "here.jsonl").read_bytes()
