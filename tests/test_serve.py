"""`designer serve`: bad options end at once with a reason; the autosave keeps
earlier work and never touches what the designer did not write."""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from designer.testing import ViserTestClient

from .waiting import wait_until

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONUNBUFFERED="1")


def serve_fails(*args: str) -> str:
    """Run `designer serve ARGS`; it must exit 2 within 15 s with one error line."""
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "designer", "serve", *args], capture_output=True, text=True,
                       timeout=15, env=ENV)
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert time.monotonic() - t0 < 15
    lines = [l for l in p.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in p.stderr + p.stdout, p.stderr
    return lines[0]


class Served:
    """`designer serve ARGS` running until the block ends; its printed lines."""

    def __init__(self, *args: str):
        self.p = subprocess.Popen([sys.executable, "-m", "designer", "serve", *args], stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True, env=ENV)
        self.lines: list[str] = []
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            line = self.p.stdout.readline()
            if not line:
                break
            self.lines.append(line.rstrip("\n"))
            if line.startswith("autosave:"):
                break
        # "running at http://127.0.0.1:PORT/?token=..." (the token is required on loopback too)
        self.url = next((m.group(1) for l in self.lines if (m := re.search(r"running at (http://\S+)", l))), None)
        self.port = int(re.search(r":(\d+)/", self.url).group(1)) if self.url else None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.p.terminate()
        self.p.wait(10)

    @property
    def text(self) -> str:
        return "\n".join(self.lines)


@pytest.mark.parametrize("args, reason", [
    (("--port", "99999"), "--port 99999: a port is a number from 1 to 65535"),
    (("--port", "-1"), "a port is a number"),
    (("--host", "10.99.99.99"), "10.99.99.99 is not an address of this machine"),
    (("--host", "nosuchhost.invalid"), "--host nosuchhost.invalid: cannot resolve this name"),
    (("--examples", "/nonexistent"), "--examples /nonexistent: no such folder"),
    (("--allow-origin", "evil"), "--allow-origin: 'evil' is not an origin"),
    (("--token", "short"), "at least 8 characters"),
])
def test_bad_serve_options_exit_2_at_once_with_the_reason(args, reason, tmp_path):
    assert reason in serve_fails(*args, "--autosave", str(tmp_path / "a.json"))


def test_port_0_means_any_free_port_and_prints_it(tmp_path):
    with Served("--port", "0", "--autosave", str(tmp_path / "a.json")) as s:
        assert s.port and s.port > 0 and "busy" not in s.text, s.text
        with ViserTestClient.connect(s.url) as c:
            c.wait_for(lambda: c.gui_by_label("Attach"))


def test_an_autosave_path_that_is_a_directory_is_refused_and_left_alone(tmp_path):
    d = tmp_path / "work"
    d.mkdir()
    (d / "notes.txt").write_text("mine")
    assert "is a directory" in serve_fails("--autosave", str(d))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"] and (d / "notes.txt").read_text() == "mine"


def test_an_autosave_path_that_is_someone_elses_file_is_refused_and_left_alone(tmp_path):
    f = tmp_path / "thesis.json"
    f.write_text('{"chapter": 1}')
    assert "is not a Modular Designer design" in serve_fails("--autosave", str(f))
    assert f.read_text() == '{"chapter": 1}' and sorted(p.name for p in tmp_path.iterdir()) == ["thesis.json"]


def test_opening_designs_in_a_row_keeps_every_earlier_autosave_and_cleans_temp_files(tmp_path):
    autosave = tmp_path / "autosave.json"
    (tmp_path / ".autosave.json.k1ll3d.tmp").write_text("{half a file")  # left by a killed designer
    opened = []
    for name in ("fig4_two_chain", "fig4_four_chain", "fig4_six_chain"):
        with Served("--port", "0", "--autosave", str(autosave), "--design", str(ROOT / "examples" / f"{name}.json")) as s:
            assert s.port, s.text
            opened.append(len(json.loads((ROOT / "examples" / f"{name}.json").read_text())["modules"]))
            if len(opened) > 1:
                assert "the previous autosave is kept as" in s.text
            else:
                assert "removed .autosave.json.k1ll3d.tmp" in s.text
        start = int(time.time())  # history copies are stamped to the second: wait for the next one
        wait_until(lambda: int(time.time()) > start, 5, "the clock did not move on", poll=0.01)
    assert not list(tmp_path.glob(".autosave.json.*.tmp"))
    history = sorted((tmp_path / "autosave.json.history").glob("autosave-*.json"))
    kept = [len(json.loads(p.read_text())["modules"]) for p in history]
    assert kept == opened[:-1]  # both earlier designs are still there
    assert len(json.loads(autosave.read_text())["modules"]) == opened[-1]


def test_a_bad_design_file_changes_nothing(tmp_path):
    autosave = tmp_path / "autosave.json"
    autosave.write_text((ROOT / "examples" / "fig4_two_chain.json").read_text())
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "modular-designer/design", "version": 1, "modules": [{"id": "a", "type": "nope"}]}')
    assert "unknown module type 'nope'" in serve_fails("--design", str(bad), "--autosave", str(autosave))
    assert autosave.read_text() == (ROOT / "examples" / "fig4_two_chain.json").read_text()
    assert not (tmp_path / "autosave.json.history").exists()
