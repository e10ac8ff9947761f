"""The access token on loopback too, one printed address, and the harness for
users' own module sets (issue 24 item 6 and the token part of item 7;
issue 25 items 10 and 11).

`designer serve` requires a token on loopback (random, printed in the one
address it prints; or from $MODULAR_DESIGNER_TOKEN, --token-file, --token);
`--no-token` turns it off, on loopback only. viser's own banner and
"(viser) Server stopped" are not printed. DesignerHarness takes a catalog
file and mesh folders, and attaches to a running `designer serve`.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from designer.app._serve import choose_token
from designer.model import DesignerError
from designer.testing import ConnectionRefused, DesignerHarness, ViserTestClient

from .test_serve import serve_fails

ROOT = Path(__file__).resolve().parent.parent


class Serve:
    """`designer serve ARGS` as a subprocess: every line it prints until it stops."""

    def __init__(self, tmp_path: Path, *args: str, env: dict | None = None):
        self.p = subprocess.Popen([sys.executable, "-m", "designer", "serve", "--port", "0",
                                   "--autosave", str(tmp_path / "a.json"), *args],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  env=dict(os.environ, PYTHONUNBUFFERED="1", **(env or {})))
        self.lines: list[str] = []
        deadline = time.monotonic() + 180  # a loaded machine starts Python and viser slowly
        while time.monotonic() < deadline:
            line = self.p.stdout.readline()
            if not line:
                break
            self.lines.append(line.rstrip("\n"))
            if line.startswith("autosave:"):
                break
        urls = re.findall(r"https?://\S+", self.text)
        assert len(urls) == 1, self.text  # one address
        self.url = urls[0]
        self.port = int(re.search(r":(\d+)/", self.url).group(1))

    @property
    def text(self) -> str:
        return "\n".join(self.lines)

    def stop(self) -> str:
        self.p.terminate()
        out, _ = self.p.communicate(timeout=60)
        self.lines += out.splitlines()
        return self.text

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait(10)


def _no_viser_banner(text: str) -> None:
    assert "Websocket" not in text and "viser" not in text.lower() and "╭" not in text, text


def test_loopback_needs_the_printed_token_and_viser_prints_nothing(tmp_path):
    with Serve(tmp_path) as s:
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+/\?token=[A-Za-z0-9_-]{32}", s.url), s.url
        assert [l for l in s.lines if "running at" in l] == [f"Modular Designer is running at {s.url}"]
        _no_viser_banner(s.text)
        with pytest.raises(ConnectionRefused, match="no access token"):
            ViserTestClient.connect(s.port, timeout=60)
        with pytest.raises(ConnectionRefused, match="a wrong access token"):
            ViserTestClient.connect(f"ws://127.0.0.1:{s.port}/?token=not-the-token", timeout=60)
        with ViserTestClient.connect(s.url, timeout=60) as c:
            c.wait_for(lambda: c.gui_by_label("Attach"), timeout=120)
        text = s.stop()
    assert "stopped; the design is saved" in text
    _no_viser_banner(text)  # no "(viser) Server stopped" either


def test_no_token_is_explicit_and_loopback_only(tmp_path):
    with Serve(tmp_path, "--no-token") as s:
        assert s.url == f"http://127.0.0.1:{s.port}/" and "no access token: --no-token" in s.text, s.text
        with ViserTestClient.connect(s.port, timeout=60) as c:
            c.wait_for(lambda: c.gui_by_label("Attach"), timeout=120)
    a = str(tmp_path / "b.json")
    assert "--no-token: only for --host 127.0.0.1" in serve_fails("--no-token", "--host", "0.0.0.0", "--autosave", a)
    assert "not both" in serve_fails("--no-token", "--token", "0123456789", "--autosave", a)
    assert "--token-file" in serve_fails("--token-file", str(tmp_path / "missing"), "--autosave", a)
    (tmp_path / "empty").write_text("\n")
    assert "the file is empty" in serve_fails("--token-file", str(tmp_path / "empty"), "--autosave", a)


def test_where_the_token_comes_from(tmp_path):
    f = tmp_path / "token"
    f.write_text("  from-the-file-123  \nsecond line\n")
    env = {"MODULAR_DESIGNER_TOKEN": "from-the-environment"}
    assert choose_token("127.0.0.1", "from-the-option", str(f), False, env) == "from-the-option"
    assert choose_token("127.0.0.1", None, str(f), False, env) == "from-the-file-123"
    assert choose_token("127.0.0.1", None, None, False, env) == "from-the-environment"
    fresh = {choose_token("127.0.0.1", None, None, False, {}) for _ in range(3)}
    assert len(fresh) == 3 and all(len(t) == 32 for t in fresh)  # random, and required on loopback
    assert choose_token("localhost", None, None, True, env) is None
    with pytest.raises(DesignerError, match="at least 8"):
        choose_token("127.0.0.1", None, None, False, {"MODULAR_DESIGNER_TOKEN": "short"})
    with pytest.raises(DesignerError, match="only for --host"):
        choose_token("0.0.0.0", None, None, True, {})


def test_the_help_says_where_to_put_the_token():
    p = subprocess.run([sys.executable, "-m", "designer", "serve", "--help"], capture_output=True, text=True,
                       timeout=120)
    text = " ".join(p.stdout.split())
    assert "MODULAR_DESIGNER_TOKEN" in text and "--token-file" in text and "ps" in text and "--no-token" in text


def test_harness_attaches_to_a_running_serve_by_url_and_token(tmp_path):
    token = "attach-test-token-42"
    with Serve(tmp_path, env={"MODULAR_DESIGNER_TOKEN": token}) as s:
        assert s.url.endswith(f"?token={token}")
        h = DesignerHarness.attach(s.url, timeout=120)
        try:
            page = h.page()
            page.open_example("fig4_two_chain")
            page.click_port("m2", 5)  # (the example stands on a floor: m2:1 points into it)
            page.attach("tool", 1)
            assert page.metrics()["modules"] == 3
            with pytest.raises(RuntimeError, match="running elsewhere"):
                h.session  # noqa: B018 - it says what it cannot do
        finally:
            h.close()
        bare = DesignerHarness.attach(f"http://127.0.0.1:{s.port}", token=token, timeout=120)
        try:
            assert bare.page().metrics()["modules"] == 3  # the same designer
        finally:
            bare.close()
        with pytest.raises(ConnectionRefused, match="no access token"):
            DesignerHarness.attach(f"http://127.0.0.1:{s.port}/", timeout=60).page()
        s.stop()
    saved = json.loads((tmp_path / "a.json").read_text())
    assert len(saved["modules"]) == 3


def _my_module_set(tmp_path: Path) -> tuple[Path, Path]:
    """A catalog file of one type (hinge) whose link mesh lives in another folder."""
    meshes = tmp_path / "my_meshes"
    meshes.mkdir()
    stl = next(ROOT.glob("designer/catalogs/improv/generated/STLfiles/convexDecompose/*.stl"))
    shutil.copy(stl, meshes / "hinge_arm.stl")
    data = json.loads((ROOT / "tests" / "data" / "hinge_catalog.json").read_text())
    for t in data["types"]:
        t["name"] = "myhinge"
        for link in t["links"]:
            link["mesh"] = "hinge_arm.stl"
    folder = tmp_path / "catalog"
    folder.mkdir()
    cat = folder / "mine.json"
    cat.write_text(json.dumps(data))
    return cat, meshes


def test_harness_takes_a_catalog_file_and_mesh_folders(tmp_path, capfd):
    cat, meshes = _my_module_set(tmp_path)
    with pytest.raises(DesignerError, match="hinge_arm.stl"):
        DesignerHarness(catalog_file=cat)  # its mesh is in no folder the harness was given
    design = {"format": "modular-designer/design", "version": 1, "modules": [{"id": "h1", "type": "myhinge"}],
              "connections": [], "catalog": None}
    design.pop("catalog")
    path = tmp_path / "d.json"
    path.write_text(json.dumps(design))
    with DesignerHarness(path, catalog_file=cat, mesh_dirs=[meshes], token=True) as h:
        assert h.token and h.url.endswith(f"?token={h.token}")
        page = h.page()  # presents the harness's token itself
        assert page.metrics()["modules"] == 1
        assert h.session.design.modules[0].type == "myhinge"
        assert "myhinge" in page.client.gui_by_label("Module type", type="dropdown").props.get("options", ())
        with pytest.raises(ConnectionRefused, match="no access token"):
            ViserTestClient.connect(h.port, timeout=60)
    out = capfd.readouterr()
    _no_viser_banner(out.out + out.err)
