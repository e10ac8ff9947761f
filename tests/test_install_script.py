"""scripts/install.sh (issue 25.8): numbered steps with the time so far, pip's own progress, and a
user install (the designer only) beside the developer one. Run here with a stand-in .venv whose pip
records what it is asked (the real installs: tests/test_install.py, and the README's figures)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def repo(tmp_path):
    (tmp_path / "scripts").mkdir()
    shutil.copy(ROOT / "scripts" / "install.sh", tmp_path / "scripts" / "install.sh")
    bin_ = tmp_path / ".venv" / "bin"
    bin_.mkdir(parents=True)
    log = tmp_path / "pip.log"
    (bin_ / "python").write_text(f"""#!/bin/sh
if [ "$1" = "-m" ] && [ "$2" = "pip" ]; then
  shift 2
  if [ "$1" = "--version" ]; then echo "pip 24"; exit 0; fi
  echo "$@" >> {log}
  echo "Requirement already satisfied: numpy in ./.venv"
  echo "Collecting viser==1.1.1"
  echo "Successfully installed modular-designer-0.1.0"
  exit 0
fi
exec {sys.executable} "$@"
""")
    (bin_ / "designer").write_text("#!/bin/sh\necho 'designer 0.1.0'\n")
    tools = tmp_path / "tools"
    tools.mkdir()
    (tools / "chromium").write_text("#!/bin/sh\nexit 0\n")  # never apt-get in a test
    for p in (bin_ / "python", bin_ / "designer", tools / "chromium"):
        p.chmod(0o755)
    return tmp_path


def install(repo: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PATH": f"{repo / 'tools'}{os.pathsep}{os.environ['PATH']}", "PYTHON": sys.executable}
    return subprocess.run(["bash", str(repo / "scripts" / "install.sh"), *args], cwd=repo, env=env,
                          capture_output=True, text=True, timeout=120)


def test_the_developer_install_numbers_its_steps_and_shows_pips_progress(repo):
    r = install(repo)
    assert r.returncode == 0, r.stderr
    steps = [line for line in r.stdout.splitlines() if line.startswith("[")]
    assert [s[:5] for s in steps] == ["[1/5]", "[2/5]", "[3/5]", "[4/5]", "[5/5]"] and all("s so far)" in s for s in steps)
    assert "chromium" in steps[2] and "EGL" in steps[3] and "test tools" in steps[4]
    assert "Collecting viser==1.1.1" in r.stdout and "Requirement already satisfied" not in r.stdout
    assert (repo / "pip.log").read_text().split("\n")[0] == "install --disable-pip-version-check -e .[test]"
    assert "python -m pytest" in r.stdout


def test_the_user_install_is_the_designer_only(repo):
    r = install(repo, "--user")
    assert r.returncode == 0, r.stderr
    steps = [line for line in r.stdout.splitlines() if line.startswith("[")]
    assert [s[:5] for s in steps] == ["[1/4]", "[2/4]", "[3/4]", "[4/4]"]
    assert "chromium" not in r.stdout and "pytest" not in r.stdout
    assert (repo / "pip.log").read_text().split("\n")[0] == "install --disable-pip-version-check ."
    assert "designer examples" in r.stdout


def test_a_wrong_option_is_refused_and_help_names_both(repo):
    r = install(repo, "--bogus")
    assert r.returncode == 2 and "unknown option --bogus" in r.stderr and not (repo / "pip.log").exists()
    h = install(repo, "--help")
    assert h.returncode == 0 and "--user" in h.stdout and "developer install" in h.stdout
