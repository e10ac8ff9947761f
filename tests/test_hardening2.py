"""Issue 22, items 2-4: no special file blocks the designer, no output is
written through a link, no page starves the others."""

from __future__ import annotations

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
ENV = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT))


# ------------------------------------------------ item 2: special files
def _examples_with_fifos(tmp_path: Path) -> Path:
    ex = tmp_path / "ex"
    (ex / "tasks").mkdir(parents=True)
    for p in EXAMPLES.glob("*.json"):
        shutil.copy(p, ex / p.name)
    for p in (EXAMPLES / "tasks").glob("*.json"):
        shutil.copy(p, ex / "tasks" / p.name)
    os.mkfifo(ex / "tasks" / "a_pipe.json")  # sorts first: the task the Explore tab opens at start
    os.mkfifo(ex / "aa_pipe.json")
    return ex


class _Serve:
    """`designer serve` as a subprocess with SIGINT and SIGTERM at their
    defaults (a new session: not in the test's process group)."""

    def __init__(self, *args: str):
        self.p = subprocess.Popen([sys.executable, "-m", "designer", "serve", "--port", "0", *args],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV,
                                  cwd=ROOT, start_new_session=True, restore_signals=True)
        self.lines: list[str] = []
        self.up = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.p.stdout:
            self.lines.append(line.rstrip("\n"))
            if line.startswith("autosave:"):
                self.up.set()

    def stop(self, sig=signal.SIGTERM, timeout: float = 8.0) -> float:
        """Send ``sig``; the seconds until the process ended (fails after ``timeout``)."""
        t0 = time.monotonic()
        self.p.send_signal(sig)
        try:
            self.p.wait(timeout)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait(10)
            pytest.fail(f"designer serve did not stop within {timeout:.0f} s of {sig.name}:\n" + "\n".join(self.lines))
        return time.monotonic() - t0

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait(10)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_fifos_in_the_examples_do_not_block_serve_and_a_signal_stops_it(tmp_path, sig):
    ex = _examples_with_fifos(tmp_path)
    s = _Serve("--examples", str(ex), "--autosave", str(tmp_path / "a.json"))
    try:
        assert s.up.wait(60), "designer serve did not come up with FIFOs in its examples:\n" + "\n".join(s.lines)
        port = next(int(l.rsplit(":", 1)[1].strip("/ ")) for l in s.lines if "running at" in l)
        from designer.testing import ViserTestClient

        with ViserTestClient.connect(port, timeout=30) as c:
            c.wait_for(lambda: c.gui_all_by_label("Task", type="dropdown"), timeout=30)
            offered = c.gui_by_label("Task", type="dropdown").props.get("options", ())
            assert "a_pipe" not in offered and offered, offered  # a FIFO is no task
        assert s.stop(sig) < 8
        assert "stopped; the design is saved" in "\n".join(s.lines)
        assert json.loads((tmp_path / "a.json").read_text())["format"] == "modular-designer/design"
    finally:
        s.kill()


def _wait_fifo_free(fn, timeout: float = 10.0):
    """Run ``fn`` on a thread; it must return (or raise) within ``timeout``
    (a read of a FIFO with no writer would block for ever)."""
    out: dict = {}

    def run():
        try:
            out["value"] = fn()
        except BaseException as e:  # noqa: BLE001 - handed back
            out["error"] = e

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(timeout)
    if t.is_alive():
        # Unblock the reader so the test process does not keep a stuck thread.
        pytest.fail(f"{fn} blocked on a special file")
    if "error" in out:
        raise out["error"]
    return out.get("value")


def test_every_reader_refuses_a_fifo_at_once_naming_it(tmp_path):
    from designer.formats import load
    from designer.model import CatalogError, DesignerError, FileFormatError, MeshLibrary, load_catalog_file
    from designer.explore import load_task
    from designer.examples import example_files
    from designer.app._explorer import Explorer

    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    mesh = tmp_path / "pipe.stl"
    os.mkfifo(mesh)
    for fn, err in ((lambda: load(fifo), FileFormatError), (lambda: load_catalog_file(fifo), CatalogError),
                    (lambda: load_task(fifo), DesignerError), (lambda: MeshLibrary([tmp_path]).load("pipe.stl"),
                                                               CatalogError)):
        with pytest.raises(err, match=r"FIFO|not in the designer's trusted") as e:
            _wait_fifo_free(fn)
        assert "pipe." in str(e.value)
    assert example_files(tmp_path) == []
    (tmp_path / "tasks").mkdir()
    os.mkfifo(tmp_path / "tasks" / "t.json")
    ex = Explorer(lambda: None, tmp_path / "tasks")
    assert ex.task_names() == []


def test_a_fifo_at_the_autosave_lock_or_history_does_not_block(tmp_path):
    from designer._autosave import AutosaveFile
    from designer.model import DesignerError

    a = AutosaveFile(tmp_path / "auto.json")
    os.mkfifo(tmp_path / "auto.json.lock")
    with pytest.raises(DesignerError, match="lock file .* not a regular file"):
        _wait_fifo_free(a.lock)
    os.mkfifo(tmp_path / "auto.json")
    assert _wait_fifo_free(a.is_design_file) is False
    with pytest.raises(DesignerError, match="not a regular file"):
        _wait_fifo_free(a.check_usable)
    assert _wait_fifo_free(a.keep_in_history) is None
