"""The new user's path, end to end: the wheel in a fresh venv, and the
README's Start block pasted as is.

Both work on a copy of the repository's files (``git ls-files``: tracked
ones as they are in the working tree, and new ones .gitignore does not hide)
in a temporary folder, make fresh virtual
environments there (dependencies from the package registry, through pip's
usual cache), and remove everything when done. They take a minute or so each;
``-m "not install"`` deselects them locally, but they run by default and in
``.ci/run``.
"""

from __future__ import annotations

import json
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.request
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.install

ROOT = Path(__file__).resolve().parent.parent
DATA_FOLDERS = ("static_meshes", "examples", "schemas")


# ------------------------------------------------------------------ helpers
def tracked_files() -> list[str]:
    """The repository's files as a commit of the working tree would have them:
    tracked files, plus new ones not yet added that .gitignore does not hide
    (on a clean clone, as in CI, exactly the tracked files)."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs the git repository (the tests copy its tracked files)")
    out = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         check=True, capture_output=True).stdout
    return [f for f in out.decode().split("\0") if f and (ROOT / f).is_file()]


def copy_tracked(dest: Path) -> list[str]:
    files = tracked_files()
    for f in files:
        (dest / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dest / f)
    return files


def clean_env(**extra: str) -> dict[str, str]:
    """The environment a new user's shell has: no virtual environment active,
    nothing on PYTHONPATH."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    if os.environ.get("VIRTUAL_ENV"):
        venv_bin = str(Path(os.environ["VIRTUAL_ENV"]) / "bin")
        env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p != venv_bin)
    env.update(extra)
    return env


def run(cmd: list, cwd: Path, timeout: float = 300, env: dict | None = None) -> str:
    """Run ``cmd`` in its own process group; on a timeout the whole group is killed."""
    p = subprocess.Popen([str(c) for c in cmd], cwd=cwd, env=env or clean_env(), stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, _ = p.communicate()
        pytest.fail(f"{' '.join(map(str, cmd))} took more than {timeout} s:\n{out[-3000:]}")
    assert p.returncode == 0, f"{' '.join(map(str, cmd))} exited {p.returncode}:\n{out[-3000:]}"
    return out


@pytest.fixture
def scratch(tmp_path):
    """tmp_path, removed afterwards (the venvs in it are a few hundred MB)."""
    yield tmp_path
    shutil.rmtree(tmp_path, ignore_errors=True)


def is_inside(path: str | Path, folder: Path) -> bool:
    return Path(path).resolve().is_relative_to(folder.resolve())


# ------------------------------------------------------------------ the wheel
def test_wheel_in_a_fresh_venv_shows_meshes_examples_and_exports_urdf(scratch):
    t0 = time.monotonic()
    src = scratch / "src"
    files = copy_tracked(src)
    wheels = scratch / "wheels"
    run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", src, "-w", wheels], cwd=scratch)
    (whl,) = wheels.glob("modular_designer-*.whl")

    # Every tracked file of the package and of the data folders is in it, the
    # data folders inside the package; nothing else at the top of the wheel.
    names = set(zipfile.ZipFile(whl).namelist())
    want = {f for f in files if f.startswith("designer/")}
    want |= {f"designer/_data/{f}" for f in files if f.split("/")[0] in DATA_FOLDERS}
    assert not want - names, f"missing from the wheel: {sorted(want - names)}"
    assert any(n.startswith("designer/model/catalog/") and n.endswith(".json") for n in names)
    top = {n.split("/")[0] for n in names} - {"designer"}
    assert len(top) == 1 and top.pop().endswith(".dist-info"), sorted({n.split("/")[0] for n in names})

    # A fresh venv (no system site-packages), the wheel and its dependencies.
    venv = scratch / "venv"
    run([sys.executable, "-m", "venv", venv], cwd=scratch)
    py = venv / "bin" / "python"
    run([py, "-m", "pip", "install", "-q", whl], cwd=scratch, timeout=900)  # about 1 GB of dependencies

    # The smoke script, from a folder outside the repository.
    here = scratch / "elsewhere"
    here.mkdir()
    shutil.copy(ROOT / "scripts" / "smoke_install.py", here)
    out = run([py, "smoke_install.py", "--report", "report.json"], cwd=here, timeout=180)
    assert "smoke test passed" in out
    r = json.loads((here / "report.json").read_text())

    assert not is_inside(r["cwd"], ROOT) and is_inside(r["cwd"], scratch)
    assert is_inside(r["prefix"], venv)
    assert is_inside(r["designer_file"], venv) and not is_inside(r["designer_file"], ROOT), r["designer_file"]
    for key, name in (("mesh_dir", "static_meshes"), ("examples_dir", "examples"), ("schemas_dir", "schemas")):
        assert is_inside(r[key], venv) and r[key].endswith(f"designer/_data/{name}"), (key, r[key])
    assert r["page_mesh_nodes"] == 8
    assert "fig3b_ring" in r["examples"]
    assert r["urdf_meshes"] > 0
    assert r["version_cli"] == r["version_module"] == f"designer {r['dist_version']}"
    print(f"wheel test: {time.monotonic() - t0:.0f} s")


# ------------------------------------------------------------------ the README
def start_section() -> str:
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"^## Start\n(.*?)^## ", readme, re.S | re.M)
    assert m, "README.md has no '## Start' section"
    return m.group(1)


def commands(block: str) -> list[str]:
    return [line.split(" #")[0].strip() for line in block.splitlines()
            if line.strip() and not line.strip().startswith("#")]


def test_readme_start_block_works_pasted_as_is(scratch):
    t0 = time.monotonic()
    blocks = re.findall(r"```bash\n(.*?)```", start_section(), re.S)
    assert len(blocks) >= 2, "the Start section should have the start block and the test command"
    start_block, test_block = blocks[0], blocks[1]
    start_cmds, (test_cmd,) = commands(start_block), commands(test_block)
    assert "serve" in start_cmds[-1], start_cmds

    # .ci/run runs exactly the README's install, then its test command.
    ci = [c for c in commands((ROOT / ".ci" / "run").read_text())
          if not c.startswith(("set ", "cd "))]
    assert ci == start_cmds[:-1] + [test_cmd], ci

    repo = scratch / "repo"
    copy_tracked(repo)
    (scratch / "start.sh").write_text(start_block)
    state = scratch / "state"  # the designer's autosave goes here, not into the user's own
    p = subprocess.Popen(["bash", "-e", str(scratch / "start.sh")], cwd=repo, env=clean_env(XDG_STATE_HOME=str(state)),
                         stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    lines: queue.Queue = queue.Queue()
    seen: list[str] = []
    reader = threading.Thread(target=lambda: [lines.put(l) for l in p.stdout] + [lines.put(None)], daemon=True)
    reader.start()
    try:
        url = autosave = None
        # The Start block installs everything into a fresh venv first (about 1.5 GB from
        # the package registries): 2-3 min on an idle machine, 7 at load 10-15.
        deadline = time.monotonic() + 900
        while url is None or autosave is None:  # 'autosave: PATH' follows 'running at URL'
            try:
                line = lines.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                pytest.fail("no 'running at http://...' within 900 s:\n" + "".join(seen[-60:]))
            if line is None:
                pytest.fail(f"the Start block ended (exit {p.wait()}) before the designer ran:\n" + "".join(seen[-60:]))
            seen.append(line)
            if m := re.search(r"running at (http://\S+)", line):
                url = m.group(1)
            if m := re.match(r"autosave: (\S+)", line):
                autosave = m.group(1)
        install_s = time.monotonic() - t0
        assert is_inside(autosave, state), autosave
        # The address carries the access token: the designer answers it with its cookie and a
        # redirect to the page, as a browser would follow it (designer/app/_guard.py).
        browser = urllib.request.build_opener(urllib.request.HTTPCookieProcessor())
        with browser.open(url, timeout=10) as resp:
            assert resp.status == 200
            page = resp.read().decode("utf-8", "replace")
        assert "<html" in page.lower(), page[:300]
        # serve installs its SIGTERM handler before it prints those lines
        # (designer/app/_serve.py), so the stop below is the graceful one.
    finally:
        # Stop the block as Ctrl-C would stop a pasted one: signal its process
        # group, then wait until every process holding its output is gone (the
        # designer stops gracefully, saving its autosave); kill what stays.
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        deadline = time.monotonic() + 20
        try:
            while (line := lines.get(timeout=max(0.1, deadline - time.monotonic()))) is not None:
                seen.append(line)
        except queue.Empty:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        p.wait(timeout=10)
        reader.join(timeout=10)
    out = "".join(seen)
    assert "stopped; the design is saved in" in out, out[-2000:]

    # The test command names an interpreter that now exists and has pytest.
    exe, *args = test_cmd.split()
    assert args[:2] == ["-m", "pytest"], test_cmd
    assert (repo / exe).is_file(), f"{exe} does not exist after the Start block"
    out = run([repo / exe, "-m", "pytest", "--version"], cwd=repo, timeout=60)
    assert "pytest" in out
    print(f"README test: install {install_s:.0f} s, all {time.monotonic() - t0:.0f} s")
