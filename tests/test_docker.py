"""The Docker image (issue 25.12), as far as it can be checked without a Docker daemon: the
Dockerfile's instructions, its health check run against real HTTP servers, and the CPU count the
Explore tab's workers come from."""

from __future__ import annotations

import http.server
import json
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from designer import usable_cpus

ROOT = Path(__file__).resolve().parent.parent


def instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) of the Dockerfile, continuation lines joined, comments left out."""
    out, cur = [], ""
    for line in (ROOT / "Dockerfile").read_text().splitlines():
        if not cur and (not line.strip() or line.lstrip().startswith("#")):
            continue
        cur += line.rstrip("\\").rstrip() + " " if line.endswith("\\") else line
        if not line.endswith("\\"):
            word, _, rest = cur.strip().partition(" ")
            out.append((word.upper(), rest.strip()))
            cur = ""
    return out


def test_the_designer_runs_as_a_user_of_its_own_who_owns_data():
    ins = instructions()
    users = [i for i, (w, _) in enumerate(ins) if w == "USER"]
    assert users, "no USER: the image runs as root"
    user = ins[users[-1]][1]
    assert user not in ("root", "0")
    cmd = max(i for i, (w, _) in enumerate(ins) if w == "CMD")
    assert users[-1] < cmd
    runs = " ".join(a for w, a in ins if w == "RUN")
    assert "useradd" in runs and f"chown {user}:{user} /data" in runs


def test_the_numba_cache_is_built_into_the_image_as_that_user():
    ins = instructions()
    user_at = max(i for i, (w, _) in enumerate(ins) if w == "USER")
    env = [a for w, a in ins[user_at:] if w == "ENV"]
    assert any(a.startswith("NUMBA_CACHE_DIR=/home/") for a in env)
    assert any(w == "RUN" and "designer fk" in a for w, a in ins[user_at:])


def test_the_header_gives_the_address_with_its_token():
    head = [line for line in (ROOT / "Dockerfile").read_text().splitlines() if line.startswith("#")][:8]
    text = "\n".join(head)
    assert "http://localhost:8080/?token=$TOKEN" in text and "MODULAR_DESIGNER_TOKEN" in text


def health_code(port: int) -> str:
    (args,) = [a for w, a in instructions() if w == "HEALTHCHECK"]
    cmd = json.loads(args[args.index("CMD") + 3:].strip())
    assert cmd[:2] == ["python", "-c"], "the health check must need nothing but Python (no curl in the slim image)"
    return cmd[2].replace("8080", str(port))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def serve(status: int):
    class H(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802
            self.send_response(status)
            self.end_headers()

        def log_message(self, *a):
            pass

    srv = http.server.HTTPServer(("127.0.0.1", 0), H)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv


@pytest.mark.parametrize("status, healthy", [(200, True), (403, True), (500, False)])
def test_the_health_check_passes_while_the_server_answers(status, healthy):
    srv = serve(status)
    try:
        r = subprocess.run([sys.executable, "-c", health_code(srv.server_address[1])], timeout=30)
    finally:
        srv.shutdown()
    assert (r.returncode == 0) == healthy


def test_the_health_check_fails_when_nothing_listens():
    r = subprocess.run([sys.executable, "-c", health_code(free_port())], timeout=30)
    assert r.returncode == 1


# ------------------------------------------------------------ CPUs
def cgroup(tmp_path, files: dict[str, str], proc: str = "0::/\n") -> dict:
    for rel, text in files.items():
        p = tmp_path / "cg" / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    (tmp_path / "cgroup").write_text(proc)
    return {"cgroup_root": str(tmp_path / "cg"), "proc_cgroup": str(tmp_path / "cgroup")}


@pytest.mark.parametrize("files, proc, affinity, want", [
    ({}, "0::/\n", set(range(64)), 64),  # no cgroup files: the affinity
    ({"cpu.max": "max 100000\n"}, "0::/\n", set(range(8)), 8),  # no quota
    ({"cpu.max": "150000 100000\n"}, "0::/\n", set(range(64)), 2),  # docker run --cpus 1.5
    ({"cpu.max": "50000 100000\n"}, "0::/\n", set(range(64)), 1),  # half a CPU: still one worker's worth
    ({"cpu.max": "800000 100000\n"}, "0::/\n", {0, 1}, 2),  # --cpuset-cpus 0,1 under a larger quota
    ({"docker/abc/cpu.max": "200000 100000\n", "cpu.max": "max 100000\n"}, "0::/docker/abc\n", set(range(16)), 2),
    ({"cpu/docker/x/cpu.cfs_quota_us": "300000\n", "cpu/docker/x/cpu.cfs_period_us": "100000\n"},
     "4:cpu,cpuacct:/docker/x\n", set(range(16)), 3),  # cgroup v1
    ({"cpu.cfs_quota_us": "-1\n", "cpu.cfs_period_us": "100000\n"}, "1:cpu:/\n", set(range(4)), 4),  # v1, no quota
    ({"cpu.max": "garbage\n"}, "0::/\n", set(range(4)), 4),
])
def test_usable_cpus_counts_the_containers_limits(tmp_path, files, proc, affinity, want):
    assert usable_cpus(affinity=affinity, **cgroup(tmp_path, files, proc)) == want


def test_usable_cpus_on_this_machine_is_within_its_affinity():
    import os

    assert 1 <= usable_cpus() <= len(os.sched_getaffinity(0))


def test_the_search_counts_the_usable_cpus_not_the_hosts(monkeypatch):
    """The page's and the CLI's search size their local cluster from the CPUs a container
    allows (a container given 2 of 64 CPUs started 63 workers)."""
    import designer
    from designer.app._explorer import Explorer
    from designer.explore import _search

    monkeypatch.setattr(designer, "usable_cpus", lambda: 2)
    assert _search.cpu_count() == 2
    monkeypatch.setattr(_search.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert _search.spare_cores() == 1  # one core is the search's own process
    assert Explorer(lambda: None, None).workers is None  # the search decides, from the above
    assert Explorer(lambda: None, None, workers=3).workers == 3
