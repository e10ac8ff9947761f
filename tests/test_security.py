"""Serving safely: mesh names from files stay inside trusted folders, and only
the designer's own page (or a program with the access token) can connect."""

import http.client
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from designer._resources import MESH_DIR
from designer.app import AccessPolicy
from designer.core import CatalogError, DesignerError, builtin_catalog
from designer.examples import fig4_chain
from designer.model import MeshLibrary
from designer.session import Session
from designer.testing import ConnectionRefused, DesignerHarness, ViserTestClient

ROOT = Path(__file__).resolve().parent.parent


def design_with_mesh(mesh: str) -> bytes:
    """A two-module design whose embedded module type names ``mesh``."""
    t = builtin_catalog()["tool"].model_dump(mode="json")
    t["name"] = "probe"
    t["links"][0]["mesh"] = mesh
    doc = json.loads(Session(fig4_chain(1)).design_json())
    doc["modules"].append({"id": "p1", "type": "probe"})
    doc["connections"].append({"a": {"module": "m2", "port": 1}, "b": {"module": "p1", "port": 1}, "twist": 0})
    doc["catalog"] = [t]
    return json.dumps(doc).encode()


# ------------------------------------------------------------------ meshes
@pytest.mark.parametrize("name", ["../../x/secret.stl", "/etc/secret.stl", "..\\secret.stl", "a/../../secret.stl"])
def test_mesh_paths_that_leave_the_folder_are_refused_and_change_nothing(tmp_path, name):
    s = Session(fig4_chain(1))
    before = s.design
    with pytest.raises(DesignerError) as e:
        s.load_bytes(design_with_mesh(name), "evil.json")
    assert "trusted mesh folder" in str(e.value) and s.design == before and not s.can_undo()


def test_a_file_outside_the_trusted_folders_is_refused_as_if_it_did_not_exist(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copy(MESH_DIR / "tool.stl", outside / "secret.stl")
    trusted = tmp_path / "trusted"
    trusted.mkdir()
    (trusted / "link.stl").symlink_to(outside / "secret.stl")  # a symlink out of the folder does not count
    lib = MeshLibrary([trusted])
    messages = []
    for name in ("link.stl", "nonexistent.stl"):
        with pytest.raises(CatalogError) as e:
            lib.path(name)
        messages.append(str(e.value).replace(name, "NAME"))
    assert messages[0] == messages[1]  # existence outside does not leak
    # Through a session: the same refusal whether or not the file exists, and no path in it.
    s = Session(fig4_chain(1), meshes=MeshLibrary([MESH_DIR]))
    texts = []
    for name in ("secret.stl", "nothing_here.stl"):
        with pytest.raises(DesignerError) as e:
            s.load_bytes(design_with_mesh(name), "probe.json")
        texts.append(str(e.value).replace(name, "NAME"))
        assert str(tmp_path) not in str(e.value)
    assert texts[0] == texts[1]


def test_a_non_mesh_file_in_a_trusted_folder_is_refused_before_it_is_installed(tmp_path):
    folder = tmp_path / "meshes"
    folder.mkdir()
    (folder / "broken.stl").write_bytes(b"solid x\nthis is not an stl\n")
    s = Session(fig4_chain(1), meshes=MeshLibrary([MESH_DIR, folder]))
    before = s.design
    with pytest.raises(DesignerError, match="cannot be read as a mesh"):
        s.load_bytes(design_with_mesh("broken.stl"), "b.json")
    assert s.design == before and not s.can_undo()
    # A mesh that is there and readable opens.
    shutil.copy(MESH_DIR / "tool.stl", folder / "probe.stl")
    s.load_bytes(design_with_mesh("probe.stl"), "ok.json")
    assert len(s.design.modules) == 3


def test_the_page_refuses_an_escaping_mesh_and_sends_nothing(tmp_path):
    secret = tmp_path / "secret.stl"
    shutil.copy(MESH_DIR / "tool.stl", secret)
    with DesignerHarness() as h:
        page, other = h.page(), h.page()
        before = h.session.design
        mark = other.client.mark()
        why = page.upload("evil.json", design_with_mesh(os.path.relpath(secret, MESH_DIR)), expect_refusal=True)
        assert "trusted mesh folder" in why
        why = page.upload("evil2.json", design_with_mesh(str(secret)), expect_refusal=True)
        assert "trusted mesh folder" in why
        h.settle()
        assert h.session.design == before
        sent = other.client.messages_since(mark)
        assert not [m for m in sent if "Mesh" in m.get("type", "")]  # no mesh went to any browser
        assert not other.client.all_notifications  # and no warning naming a path was broadcast


# ------------------------------------------------------------- connections
def raw_request(port: int, path: str = "/", headers: dict | None = None, websocket: bool = False):
    """An HTTP request with exactly these headers (Host included): status, headers, body."""
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    c.putrequest("GET", path, skip_host=True, skip_accept_encoding=True)
    hdrs = dict(headers or {})
    hdrs.setdefault("Host", f"127.0.0.1:{port}")
    if websocket:
        hdrs.update({"Upgrade": "websocket", "Connection": "Upgrade", "Sec-WebSocket-Version": "13",
                     "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==", "Sec-WebSocket-Protocol": "viser-v1.1.1"})
    for k, v in hdrs.items():
        c.putheader(k, v)
    c.endheaders()
    r = c.getresponse()
    body = r.read() if r.status != 101 else b""
    out = r.status, dict(r.getheaders()), body
    c.close()
    return out


def test_a_page_from_another_origin_is_refused_and_sees_nothing():
    with DesignerHarness() as h:
        before = h.session.design
        with pytest.raises(ConnectionRefused) as e:
            ViserTestClient.connect(h.port, origin="http://evil.example.com")
        assert e.value.status == 403 and "Origin 'http://evil.example.com' is not allowed" in e.value.reason
        h.settle()
        assert h.app.panel_count == 0 and h.session.design == before
        # The designer's own page, under either loopback name, is welcome.
        for origin in (f"http://127.0.0.1:{h.port}", f"http://localhost:{h.port}"):
            status, _, _ = raw_request(h.port, headers={"Origin": origin,
                                                        "Host": origin.split("//")[1]}, websocket=True)
            assert status == 101
        page = h.page(origin=f"http://127.0.0.1:{h.port}")
        assert page.metrics()["modules"] == 4


def test_dns_rebinding_is_refused_by_the_host_check():
    with DesignerHarness() as h:
        # A rebinding page: its own name, resolved to 127.0.0.1, same-origin in the browser's eyes.
        evil = {"Host": f"evil.example.com:{h.port}", "Origin": f"http://evil.example.com:{h.port}"}
        status, _, body = raw_request(h.port, headers=evil, websocket=True)
        assert status == 403 and b"Host header" in body
        status, _, _ = raw_request(h.port, headers={"Host": f"evil.example.com:{h.port}"})
        assert status == 403  # not even the page


def test_allow_origin_lets_a_reverse_proxy_in():
    access = AccessPolicy(allowed_origins=frozenset({"https://designer.example.com"}))
    with DesignerHarness(access=access) as h:
        status, _, _ = raw_request(h.port, websocket=True, headers={"Origin": "https://designer.example.com",
                                                                    "Host": "designer.example.com"})
        assert status == 101
        with pytest.raises(ConnectionRefused):
            ViserTestClient.connect(h.port, origin="https://other.example.com")


def test_a_token_is_required_when_set_and_a_browser_keeps_it_in_a_cookie():
    token = "correct-horse-battery"
    with DesignerHarness(access=AccessPolicy(token=token)) as h:
        for url, reason in ((f"ws://127.0.0.1:{h.port}", "no access token"),
                            (f"ws://127.0.0.1:{h.port}/?token=wrong-token", "a wrong access token")):
            with pytest.raises(ConnectionRefused, match=reason):
                ViserTestClient.connect(url)
        status, _, body = raw_request(h.port, "/")
        assert status == 403 and b"?token=" in body  # the page says how to get in
        # The printed address: the page answers with a cookie and drops the token from the address bar.
        status, headers, _ = raw_request(h.port, f"/?token={token}")
        assert status == 302 and headers["Location"] == "/"
        cookie = headers["Set-Cookie"].split(";")[0]
        assert token in cookie and "HttpOnly" in headers["Set-Cookie"] and "SameSite=Strict" in headers["Set-Cookie"]
        status, _, body = raw_request(h.port, "/", headers={"Cookie": cookie})
        assert status == 200 and b"<html" in body[:200].lower()
        origin = {"Origin": f"http://127.0.0.1:{h.port}", "Cookie": cookie}
        assert raw_request(h.port, headers=origin, websocket=True)[0] == 101  # the page's own websocket
        page = h.page(token=token)
        assert page.metrics()["modules"] == 4
        bearer = ViserTestClient.connect(h.port, headers={"Authorization": f"Bearer {token}"})
        bearer.close()
        assert h.app.access.refusals >= 3


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_serving_beyond_loopback_prints_the_real_address_and_requires_the_token(tmp_path):
    port = _free_port()
    cmd = [sys.executable, "-m", "designer", "serve", "--host", "0.0.0.0", "--port", str(port),
           "--autosave", str(tmp_path / "a.json")]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        lines = []
        deadline = time.monotonic() + 180  # a loaded machine starts Python and viser slowly
        while time.monotonic() < deadline:
            line = p.stdout.readline()
            lines.append(line)
            if line.startswith("autosave:") or not line:
                break
        text = "".join(lines)
        assert f"listening on 0.0.0.0:{port}" in text, text
        # One address, with its token: this machine's name (other machines reach it), else 127.0.0.1.
        urls = [w for l in lines for w in l.split() if w.startswith("http://")]
        assert len(urls) == 1 and f":{port}/?token=" in urls[0], text
        url = urls[0]
        token = url.split("token=")[1]
        assert len(token) >= 24
        with pytest.raises(ConnectionRefused, match="no access token"):
            ViserTestClient.connect(port)
        with ViserTestClient.connect(f"ws://127.0.0.1:{port}/?token={token}") as c:
            c.wait_for(lambda: c.gui_by_label("Attach"), timeout=120)
    finally:
        p.terminate()
        p.wait(60)


def test_the_command_line_resolves_meshes_in_trusted_folders_only(tmp_path):
    from designer.cli import main

    # A catalog file's own folder is trusted: its mesh is found there, for URDF and validate.
    folder = tmp_path / "my_types"
    folder.mkdir()
    shutil.copy(MESH_DIR / "tool.stl", folder / "probe.stl")
    t = builtin_catalog()["tool"].model_dump(mode="json")
    t["name"], t["links"][0]["mesh"] = "probe", "probe.stl"
    (folder / "catalog.json").write_text(json.dumps(t))
    design = json.loads(design_with_mesh("probe.stl"))
    del design["catalog"]
    (tmp_path / "d.json").write_text(json.dumps(design))
    out = tmp_path / "out" / "robot.urdf"
    out.parent.mkdir()
    assert main(["export-urdf", str(tmp_path / "d.json"), "--catalog", str(folder / "catalog.json"), "-o", str(out)]) == 0
    names = [line.split('filename="')[1].split('"')[0] for line in out.read_text().splitlines() if 'filename="' in line]
    assert names and all((out.parent / n).is_file() for n in names)  # copied beside the URDF: it travels
    assert (out.parent / "meshes" / "probe.stl").read_bytes() == (folder / "probe.stl").read_bytes()
    assert "meshes/probe.stl" in names
    assert main(["validate", str(tmp_path / "d.json"), "--catalog", str(folder / "catalog.json")]) == 0
    # Without that catalog, a design naming a mesh nobody trusts is not valid for the page.
    (tmp_path / "e.json").write_text(design_with_mesh("probe.stl").decode())
    assert main(["validate", str(tmp_path / "e.json")]) == 2
    assert main(["export-urdf", str(tmp_path / "e.json"), "-o", str(out)]) == 2


def test_a_mesh_collision_shape_outside_the_trusted_folders_is_refused_too(tmp_path):
    t = builtin_catalog()["tool"].model_dump(mode="json")
    t["name"] = "probe"
    t["links"][0]["collision"] = [{"type": "mesh", "file": "nowhere.stl"}]
    doc = json.loads(Session(fig4_chain(1)).design_json())
    doc["modules"].append({"id": "p1", "type": "probe"})
    doc["connections"].append({"a": {"module": "m2", "port": 1}, "b": {"module": "p1", "port": 1}, "twist": 0})
    doc["catalog"] = [t]
    s = Session(fig4_chain(1))
    with pytest.raises(DesignerError, match="trusted mesh folders"):
        s.load_bytes(json.dumps(doc).encode(), "c.json")
    assert not s.can_undo()
