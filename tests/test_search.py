"""Task search (issue 10): task files, evaluation checked by FK, Dask with 1 and 2 workers, resume, Ctrl-C."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from designer.core import builtin_catalog, load, model_of
from designer.explore import candidates, evaluate, parse_task, reach_bound, search
from designer.explore._task import task_catalog

from .waiting import default_signals, wait_until

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "tasks" / "reach_three.json"

SMALL = {
    "format": "modular-designer/task", "version": 1, "title": "two points for two modules",
    "targets": [{"name": "a", "position": [0.12, 0.0, 0.15], "tolerance": 0.003},
                {"name": "b", "position": [0.0, 0.1, 0.18], "tolerance": 0.003}],
    "obstacles": [{"name": "post", "size": [0.04, 0.04, 0.4],
                   "T_world": [[1, 0, 0, -0.2], [0, 1, 0, 0], [0, 0, 1, 0.2], [0, 0, 0, 1]]}],
    "modules": {"robmat": 2}, "twists": 0, "ik": {"seeds": 4}, "exhaustive": True,
}


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "designer.cli", *map(str, args)], capture_output=True, text=True, **kw)


def test_task_schema_is_published_and_the_example_follows_it():
    schema = json.loads((ROOT / "schemas" / "task.schema.json").read_text())
    example = json.loads(EXAMPLE.read_text())
    jsonschema.validate(example, schema)
    jsonschema.validate(SMALL, schema)
    task = parse_task(example, str(EXAMPLE))
    assert task.size == 3 and len(task.targets) == 3 and task.objective[0] == "modules"


def test_reach_bound_holds_at_random_poses():
    task = parse_task(SMALL | {"modules": {"robmat": 3}}, "t")
    cands = candidates(task, task_catalog(task, "t"))
    rng = np.random.default_rng(0)
    for c in cands[:: max(1, len(cands) // 40)]:
        d = load(json.dumps(c["design"]))
        m = model_of(d)
        Q = rng.uniform(m.limits[:, 0], m.limits[:, 1], size=(300, m.n_axes))
        poses = m.fk(Q)
        for link in range(m.n_links):
            anchor, B = reach_bound(m, link)
            far = np.linalg.norm(poses[:, link, :3, 3] - anchor, axis=1).max()
            assert far <= B + 1e-9, (c["hash"], link, far, B)


def test_a_target_counts_only_when_the_candidates_own_fk_reaches_it():
    task = parse_task(SMALL, "t")
    td = task.model_dump(mode="json")
    recs = [evaluate(c, td) for c in candidates(task, task_catalog(task, "t"))]
    assert any(r["score"]["feasible"] for r in recs) and not all(r["score"]["feasible"] for r in recs)
    for r in recs:
        d = load(json.dumps(r["design"]))
        m = model_of(d)
        for t, spec in zip(r["targets"], task.targets):
            if not t["reached"]:
                continue
            q = np.array([t["q"][n] for n in m.axis_names])
            assert np.all(q >= m.limits[:, 0] - 1e-9) and np.all(q <= m.limits[:, 1] + 1e-9)
            p = m.fk(q)[m.labels.index(t["link"])][:3, 3]
            assert np.linalg.norm(p - spec.point) <= spec.tolerance
    # One module cannot reach 0.19 m from its base: the bound says so without IK.
    one = next(r for r in recs if r["modules"] == 1)
    assert not one["score"]["reached"] and "reaches at most" in one["targets"][0]["why"]


def _keyed(path: Path) -> dict:
    return {r["hash"]: r for r in map(json.loads, path.read_text().splitlines())}


def test_results_do_not_depend_on_the_number_of_workers(tmp_path):
    task = parse_task(SMALL, "t")
    one = search(task, builtin_catalog(), tmp_path / "one.jsonl", top=3, workers=1, progress=False)
    two = search(task, builtin_catalog(), tmp_path / "two.jsonl", top=3, workers=2, progress=False)
    assert one.evaluated == two.evaluated == one.candidates == 37
    assert _keyed(tmp_path / "one.jsonl") == _keyed(tmp_path / "two.jsonl")
    assert [r["hash"] for r in one.top] == [r["hash"] for r in two.top]
    assert one.top[0]["score"]["feasible"] and one.top[0]["modules"] == 2
    for f in ("one_top", "two_top"):
        files = sorted(p.name for p in (tmp_path / f).iterdir())
        assert len([x for x in files if "_q_" not in x]) == 3


def test_rerun_resumes_and_ends_with_the_same_results(tmp_path):
    task = parse_task(SMALL, "t")
    full = tmp_path / "full.jsonl"
    search(task, builtin_catalog(), full, workers=1, progress=False)
    part = tmp_path / "part.jsonl"
    lines = full.read_text().splitlines()
    part.write_text("\n".join(lines[:10]) + "\n" + lines[10][: len(lines[10]) // 2])  # cut mid-line, as a kill would
    res = search(task, builtin_catalog(), part, workers=1, progress=False)
    assert res.resumed == 10 and res.evaluated == 27
    assert _keyed(part) == _keyed(full)
    other = parse_task(SMALL | {"ik": {"seeds": 5}}, "t")
    with pytest.raises(Exception, match="another task"):
        search(other, builtin_catalog(), part, workers=1, progress=False)


def test_cli_search_and_ctrl_c_stops_cleanly(tmp_path):
    out = tmp_path / "r.jsonl"
    # Started with SIGINT at its default whatever this suite inherited (a suite run as a
    # background job hands its children SIGINT ignored, and Python keeps that).
    p = subprocess.Popen([sys.executable, "-m", "designer.cli", "search", str(EXAMPLE), "-o", str(out), "--workers",
                          "1", "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=default_signals)
    wait_until(lambda: out.exists() and len(out.read_text().splitlines()) >= 60, 600,
               "the search wrote no 60 results", poll=0.2)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=300)
    assert p.returncode == 130, stderr
    summary = json.loads(stdout)
    assert "interrupted" in summary and summary["evaluated"] >= 60
    lines = out.read_text().splitlines()
    assert all(json.loads(x)["hash"] for x in lines) and len(lines) == summary["evaluated"]
    assert "Traceback" not in stderr


def test_cli_search_bad_input(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(SMALL | {"modules": {"nope": 2}}))
    p = run("search", bad, "-o", tmp_path / "r.jsonl")
    assert p.returncode == 2 and "unknown module type 'nope'" in p.stderr
    bad.write_text(json.dumps(SMALL | {"targets": []}))
    p = run("search", bad, "-o", tmp_path / "r.jsonl")
    assert p.returncode == 2 and "at targets" in p.stderr
    good = tmp_path / "small.json"
    good.write_text(json.dumps(SMALL))
    p = run("search", good, "-o", tmp_path / "r.jsonl", "--scheduler", "tcp://127.0.0.1:9")
    assert p.returncode == 2 and "cannot reach the Dask scheduler" in p.stderr


@pytest.mark.slow
def test_example_task_finds_a_three_module_arm_that_reaches_every_target_by_designer_fk(tmp_path):
    out = tmp_path / "r.jsonl"
    p = run("search", EXAMPLE, "-o", out, "--top", "1", "--workers", "2", "--no-progress", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    best = summary["top"][0]
    assert best["modules"] == 3 and best["score"]["feasible"]
    recs = _keyed(out)
    assert not any(r["score"]["feasible"] for r in recs.values() if r["modules"] < 3)
    assert sum(1 for r in recs.values() if r["modules"] < 3) == 37  # every smaller candidate was tried
    task = json.loads(EXAMPLE.read_text())
    rec = recs[best["hash"]]
    for t, spec in zip(rec["targets"], task["targets"]):
        fk = run("fk", tmp_path / best["design_file"], "--q", tmp_path / best["q_files"][t["target"]])
        assert fk.returncode == 0, fk.stderr
        link = next(x for x in json.loads(fk.stdout)["links"] if x["label"] == t["link"])
        p_world = np.array(link["T_world_link"])[:3, 3]
        assert np.linalg.norm(p_world - spec["position"]) <= spec["tolerance"]


def test_the_local_cluster_admits_only_this_process():
    """A Dask scheduler runs any function a client sends: the local cluster listens on loopback only, every
    one of its ports (scheduler, worker, nanny) wants a client certificate made for this cluster, and its
    HTTP servers (dashboard, worker pages: no authentication) serve nothing."""
    import socket
    import ssl
    import urllib.error
    import urllib.request

    from dask.distributed import Client
    from distributed.security import Security

    from designer.explore._search import _Cluster

    cluster = _Cluster(1, None)
    try:
        address = cluster.cluster.scheduler_address
        assert cluster.client.submit(sum, [1, 2]).result(timeout=30) == 3
        info = cluster.client.scheduler_info()
        ports = [address, *info["workers"], *(w["nanny"] for w in info["workers"].values())]
        assert len(ports) == 3
        for a in ports:
            assert a.startswith("tls://127.0.0.1:"), a
            host, port = a[len("tls://"):].rsplit(":", 1)
            ctx = ssl.create_default_context()
            ctx.check_hostname, ctx.verify_mode = False, ssl.CERT_NONE  # no client certificate
            # Refused: a TLS alert or the connection closed (a server that took us would answer or wait,
            # and the read would time out instead).
            with pytest.raises((ssl.SSLError, ConnectionError)):
                with socket.create_connection((host, int(port)), 5) as raw, ctx.wrap_socket(raw) as t:
                    t.settimeout(5)
                    t.sendall(b"x" * 16)
                    if not t.recv(16):
                        raise ConnectionError("closed")
        with pytest.raises(OSError):
            Client(address, timeout="3s", security=Security.temporary())  # a certificate of its own making
        # The HTTP servers (plain HTTP, no authentication) are closed once the cluster is up (issue 24).
        dash = cluster.cluster.dashboard_link
        assert dash.startswith("http://127.0.0.1:") and ":8787/" not in dash
        bases = [dash.rsplit("/", 1)[0]] + [f"http://127.0.0.1:{w['services']['dashboard']}"
                                            for w in info["workers"].values()]
        for base in bases:
            for path in ("/sitemap.json", "/json/identity.json", "/status"):
                with pytest.raises(urllib.error.URLError) as e:
                    urllib.request.urlopen(base + path, timeout=5)
                assert isinstance(e.value.reason, ConnectionRefusedError), (base, path, e.value)
    finally:
        cluster.close()
