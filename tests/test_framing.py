"""The page cannot be framed by another site, and loads nothing from elsewhere (issue 24, item 5).

Every HTTP answer carries ``Content-Security-Policy`` (``frame-ancestors
'self'`` plus the ``--allow-origin`` origins, and sources limited to the page
itself) and ``X-Frame-Options: SAMEORIGIN``. In Chromium a page of another
origin that frames the designer gets nothing and opens no connection, while
the designer's own page still works under the policy.
"""

from __future__ import annotations

import http.server
import os
import shutil
import tempfile
import threading

import pytest

from designer.app import AccessPolicy
from designer.testing import DesignerHarness
from designer.testing._browser import CHROMIUM, CHROMIUM_ARGS, light_page_url

from .test_security import raw_request
from .waiting import wait_until

SLOW = 180_000  # ms


def _csp(headers: dict) -> dict[str, str]:
    value = headers.get("Content-Security-Policy", "")
    return {d.split()[0]: " ".join(d.split()[1:]) for d in (p.strip() for p in value.split(";")) if d}


def test_every_http_answer_says_who_may_frame_it_and_what_it_may_load():
    with DesignerHarness() as h:
        for path, want in (("/", 200), ("/no-such-file", 404)):
            status, headers, _ = raw_request(h.port, path)
            assert status == want
            csp = _csp(headers)
            assert csp["frame-ancestors"] == "'self'" and headers["X-Frame-Options"] == "SAMEORIGIN", headers
            assert csp["default-src"] == "'self'" and csp["object-src"] == "'none'"
            assert "http:" not in csp["img-src"] and "*" not in headers["Content-Security-Policy"]
        # a refusal carries them too
        status, headers, _ = raw_request(h.port, headers={"Host": "evil.example.com"})
        assert status == 403 and _csp(headers)["frame-ancestors"] == "'self'"
    proxy = "https://designer.example.com"
    with DesignerHarness(access=AccessPolicy(allowed_origins=frozenset({proxy}))) as h:
        _, headers, _ = raw_request(h.port, "/")
        assert _csp(headers)["frame-ancestors"] == f"'self' {proxy}"


class _Framer(http.server.BaseHTTPRequestHandler):
    target = ""

    def do_GET(self):  # noqa: N802 - http.server's name
        body = f'<html><body><iframe id="f" src="{self.target}" width="800" height="600"></iframe></body></html>'
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body.encode())

    def log_message(self, *args):
        pass


@pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no chromium at {CHROMIUM}")
def test_a_page_of_another_origin_cannot_frame_the_designer_and_its_own_page_works():
    sync_api = pytest.importorskip("playwright.sync_api")
    with DesignerHarness() as h:
        handler = type("Framer", (_Framer,), {"target": h.url})
        framer = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)  # another origin: another port
        threading.Thread(target=framer.serve_forever, daemon=True).start()
        user_data = tempfile.mkdtemp(prefix="designer-chromium-")
        console: list[str] = []
        try:
            with sync_api.sync_playwright() as pw:
                ctx = pw.chromium.launch_persistent_context(user_data, executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                                            headless=True, viewport={"width": 1000, "height": 700})
                try:
                    ctx.set_default_timeout(SLOW)
                    page = ctx.new_page()
                    page.on("console", lambda m: console.append(m.text))
                    page.goto(f"http://127.0.0.1:{framer.server_address[1]}/")
                    # Either the browser refuses the frame (it says so, and the frame shows its error page)
                    # or the framed designer connects: wait for one of the two, then it must be the first.
                    def framed():
                        return [f for f in page.frames if f != page.main_frame]

                    def refused():
                        return any("frame-ancestors" in c or "Refused to display" in c for c in console) or any(
                            f.url.startswith("chrome-error") for f in framed())

                    wait_until(lambda: refused() or h.app.panel_count > 0, 120,
                               "the framing page neither showed nor refused its frame")
                    h.settle()
                    assert h.app.panel_count == 0, "a page of another origin framed the designer and connected"
                    assert refused()
                    for f in framed():
                        try:
                            has_viser = f.evaluate("() => !!window.__viserMutable")
                        except Exception:  # noqa: BLE001 - a blocked frame cannot be evaluated: it is an error page
                            has_viser = False
                        assert not has_viser, "the designer ran inside another origin's frame"
                    # The designer's own page works under the policy: it connects and shows the design.
                    console.clear()
                    own = ctx.new_page()
                    own.on("console", lambda m: console.append(m.text))
                    own.goto(light_page_url(h.url))
                    ref = h.page()
                    links = ref.link_nodes()
                    own.wait_for_function("(names) => window.__viserMutable && "
                                          "names.every(n => window.__viserMutable.nodeRefFromName[n])", arg=links)
                    wait_until(lambda: h.app.panel_count >= 2, 60, "the designer's own page did not connect")
                    blocked = [c for c in console if "Content Security Policy" in c]
                    assert not blocked, blocked
                finally:
                    ctx.close()
        finally:
            framer.shutdown()
            shutil.rmtree(user_data, ignore_errors=True)


def test_a_request_with_two_host_or_origin_headers_is_refused_not_an_error():
    """(issue 24, item 7) Duplicate headers answered 500 (websockets' Headers.get raises on them)."""
    import http.client

    with DesignerHarness() as h:
        for name, values in (("Host", [f"127.0.0.1:{h.port}", "evil.example.com"]),
                             ("Origin", [f"http://127.0.0.1:{h.port}", "http://evil.example.com"])):
            c = http.client.HTTPConnection("127.0.0.1", h.port, timeout=30)
            c.putrequest("GET", "/", skip_host=True, skip_accept_encoding=True)
            if name != "Host":
                c.putheader("Host", f"127.0.0.1:{h.port}")
            for v in values:
                c.putheader(name, v)
            c.endheaders()
            r = c.getresponse()
            body = r.read().decode()
            c.close()
            assert r.status == 403 and f"more than one {name} header" in body, (r.status, body)
