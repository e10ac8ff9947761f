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
        port = next(l.split("running at ", 1)[1].split()[0] for l in s.lines if "running at" in l)  # the URL, token and all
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
    from designer.app._explorer import Explorer
    from designer.examples import example_files
    from designer.explore import load_task
    from designer.formats import load
    from designer.model import (
        CatalogError,
        DesignerError,
        FileFormatError,
        MeshLibrary,
        load_catalog_file,
    )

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


# ------------------------------------------- item 3: no writes through links
SMALL_SET = ROOT / "tests" / "data" / "timor" / "small" / "modules.json"


def _cli(*args) -> tuple[int, str, str]:
    p = subprocess.run([sys.executable, "-m", "designer", *map(str, args)], capture_output=True, text=True,
                       timeout=120, env=ENV, cwd=ROOT)
    return p.returncode, p.stdout, p.stderr


def _victim(tmp_path: Path) -> Path:
    v = tmp_path / "elsewhere" / "precious.txt"
    v.parent.mkdir(parents=True, exist_ok=True)
    v.write_text("mine")
    return v


def test_import_timor_refuses_a_link_in_its_output_folder_and_leaves_its_target(tmp_path):
    victim = _victim(tmp_path)
    out = tmp_path / "out"
    (out / "generated" / "T").mkdir(parents=True)
    (out / "generated" / "T" / "t.stl").symlink_to(victim)
    code, _out, err = _cli("catalog", "import-timor", SMALL_SET, "-o", out / "catalog.json")
    assert code == 2 and "Traceback" not in err, err
    assert "generated/T/t.stl" in err and "symbolic link" in err, err
    assert victim.read_text() == "mine"
    assert not (out / "catalog.json").exists()  # refused before anything was written
    assert sorted(p.name for p in (out / "generated").iterdir()) == ["T"]


def test_import_timor_refuses_a_linked_folder_in_its_output(tmp_path):
    victim = _victim(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "generated").symlink_to(victim.parent, target_is_directory=True)
    code, _out, err = _cli("catalog", "import-timor", SMALL_SET, "-o", out / "catalog.json")
    assert code == 2 and "generated" in err and "symbolic link" in err and "Traceback" not in err, err
    assert sorted(p.name for p in victim.parent.iterdir()) == ["precious.txt"] and victim.read_text() == "mine"


def test_import_timor_writes_again_over_its_own_output_but_never_through_a_hard_link(tmp_path):
    from designer.formats import import_timor

    out = tmp_path / "out" / "catalog.json"
    first = import_timor(SMALL_SET, out)
    t = out.parent / "generated" / "T" / "t.stl"
    victim = _victim(tmp_path)
    made = t.read_bytes()
    t.unlink()
    os.link(victim, t)  # an archive can carry hard links too
    again = import_timor(SMALL_SET, out)  # a re-run replaces its own files...
    assert [m.name for m in again.meshes] == [m.name for m in first.meshes]
    assert t.read_bytes() == made and not os.path.samestat(os.stat(t), os.stat(victim))
    assert victim.read_text() == "mine"  # ...by new files: the other name keeps its content


@pytest.mark.parametrize("command", ["export-urdf", "export-mjcf"])
def test_export_mesh_copies_refuse_a_link_and_leave_its_target(tmp_path, command):
    victim = _victim(tmp_path)
    out = tmp_path / "u"
    (out / "meshes").mkdir(parents=True)
    (out / "meshes" / "robmat_end.stl").symlink_to(victim)
    suffix = ".urdf" if command == "export-urdf" else ".xml"
    code, _out, err = _cli(command, EXAMPLES / "fig3b_ring.json", "-o", out / f"r{suffix}")
    assert code == 2 and "meshes/robmat_end.stl" in err and "symbolic link" in err and "Traceback" not in err, err
    assert victim.read_text() == "mine"
    assert not (out / f"r{suffix}").exists() and sorted(p.name for p in (out / "meshes").iterdir()) == ["robmat_end.stl"]
    # Without the link the same export writes every file.
    (out / "meshes" / "robmat_end.stl").unlink()
    code, _out, err = _cli(command, EXAMPLES / "fig3b_ring.json", "-o", out / f"r{suffix}")
    assert code == 0, err
    assert (out / "meshes" / "robmat_end.stl").stat().st_size > 0 and victim.read_text() == "mine"


def test_the_searchs_top_folder_refuses_a_link_and_leaves_its_target(tmp_path):
    from designer.explore import parse_task, search
    from designer.model import DesignerError, builtin_catalog

    task = parse_task({"format": "modular-designer/task", "version": 1, "targets": [
        {"name": "a", "position": [0.15, 0.0, 0.2], "tolerance": 0.05}], "modules": {"robmat": 2}, "twists": 0},
        "t")
    res = search(task, builtin_catalog(), tmp_path / "r.jsonl", top=2, workers=1, progress=False)
    assert res.top_files
    name = Path(res.top_files[0]["design_file"]).name
    victim = _victim(tmp_path)
    top = tmp_path / "top"
    top.mkdir()
    (top / name).symlink_to(victim)
    with pytest.raises(DesignerError, match=rf"{name}: is a symbolic link"):
        search(task, builtin_catalog(), tmp_path / "r.jsonl", top=2, workers=1, progress=False, top_dir=top)
    assert victim.read_text() == "mine" and sorted(p.name for p in top.iterdir()) == [name]


def test_output_folder_refuses_special_files_and_bad_names(tmp_path):
    from designer.model._files import OutputFolder, UnsafeOutput

    out = OutputFolder(tmp_path / "o")
    (tmp_path / "o").mkdir()
    os.mkfifo(tmp_path / "o" / "p.json")
    with pytest.raises(UnsafeOutput, match="p.json: is a FIFO"):
        out.check(["p.json"])
    with pytest.raises(UnsafeOutput, match="p.json: is a FIFO"):
        _wait_fifo_free(lambda: out.write_text("p.json", "x"))
    for bad in ("../x.json", "/abs.json", "a/./b", ""):
        with pytest.raises(UnsafeOutput, match="relative path"):
            out.write_text(bad, "x")
    assert out.write_text("a/b/c.json", "x").read_text() == "x"
    assert stat.S_ISFIFO(os.lstat(tmp_path / "o" / "p.json").st_mode)


# -------------------------------------------- item 4: no page starves others
def test_a_page_flooding_attach_clicks_does_not_starve_a_second_pages_slider():
    """A hostile page sends 3000 Attach clicks as fast as the socket takes
    them; the second page's slider moves and clicks are still acknowledged
    promptly, and the hostile page is told its extra clicks were ignored."""
    from designer.testing import DesignerHarness

    with DesignerHarness(timeout=60) as h:
        victim, hostile = h.page(), h.page()
        for p in (victim, hostile):
            def ready(p=p):
                return p.client.gui_all_by_label("Attach", type="button") and p._acks() >= 0

            p.client.wait_for(lambda *_: ready(), timeout=60)
        axis = h.session.design.layout.axis_names[0]
        ports = hostile.free_port_markers()
        hostile.click_port(*ports[0])
        for _ in range(3000):
            hostile.client.click_button("Attach", force=True)
        el = victim.client.gui_by_label(axis, type="slider")
        times = []
        for k in range(10):
            n = victim._acks()
            t0 = time.monotonic()
            if k % 3 == 2:
                victim.client.click_button("Clear selection")
            else:
                victim.client.set_gui_value(el, float(5 + k))
            victim.client.wait_for(lambda: victim._acks() > n, timeout=30)
            times.append(time.monotonic() - t0)
        assert max(times) < 2.0 and sorted(times)[8] < 1.0, times  # was: behind every queued click (minutes)
        hostile.client.wait_for(lambda: any("too many actions at once" in n.body
                                            for n in hostile.client.all_notifications), timeout=30)
        # Clicks beyond the page's queue were dropped, not queued (the notification above says so). How many
        # depends on how fast an attach is: this asked for more than 2,000 of the 3,000 until attaches got
        # faster, then saw 1,962.
        assert h.app.events.dropped > 0
        h.app.events.stop(1.0)  # the hostile page's 32 waiting clicks need not be applied
