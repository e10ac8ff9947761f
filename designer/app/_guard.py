"""Who may open the designer: Host, Origin and access-token checks at the
opening HTTP/websocket handshake.

A web page the user happens to visit can open a websocket to
``ws://127.0.0.1:8080`` (browsers allow cross-origin websockets); a page on
a rebinding domain can even make its own host name resolve to 127.0.0.1.
So every request is checked before viser sees it:

- **Host** (DNS rebinding): without a token, the ``Host`` header must name
  a loopback address (``localhost``, ``127.0.0.1``, ``[::1]``) or the host
  of an ``--allow-origin``.
- **Origin** (cross-site websockets): a browser always sends ``Origin`` on
  a websocket handshake; it must be the page as served (same scheme-less
  host and port as ``Host``) or one of the ``--allow-origin`` values (a
  reverse proxy's public address). Programs that send no ``Origin`` (the
  test harness, scripts) are not web pages and pass this check.
- **Token** (required whenever the server listens beyond loopback, or
  when one is given): taken from ``?token=`` in the URL, an
  ``Authorization: Bearer`` header, or the cookie the server sets when the
  page is opened with ``?token=`` (the browser then carries it on the
  websocket handshake, like Jupyter's login).

Refusals are plain HTTP 403 responses that say why, so nothing of the
design reaches a refused client.

Every HTTP answer (the page itself, refusals, redirects) also carries
``security_headers()``: the page may be framed only by itself (and the
``--allow-origin`` origins): ``Content-Security-Policy: frame-ancestors``
and ``X-Frame-Options``, so another site cannot frame the designer
invisibly and drive it; and a Content-Security-Policy that viser's client
works under (one self-contained page: its own scripts, inline styles,
``new Function`` for plots, blob workers, its websocket) which loads
nothing from anywhere else, so even markup that slipped into a page could
neither fetch nor send anything.

viser 1.1.1 offers no hook into its handshake, so the check wraps the
``process_request`` function viser hands to ``websockets``' ``serve``: a
proxy for the ``websockets`` name inside ``viser.infra._infra`` (and only
there) substitutes a ``serve`` that puts :meth:`AccessPolicy.check` in front
of viser's own handler. The proxy is installed once and only applies to
servers created inside :func:`guarded_server`; the pinned viser version and
``tests/test_security.py`` keep it honest.

Two more hooks into viser 1.1.1, installed with it: its message consumer
is replaced by :func:`_guarded_consumer` (a malformed websocket message
closes that connection with one log line, at most one every 10 s, instead
of websockets' traceback per connection), and ``rich.print`` skips viser's
start banner (addresses without the token) and "Server stopped" line.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
import threading
import urllib.parse
import weakref
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

import websockets.asyncio.server
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
TOKEN_PARAM = "token"


def new_token() -> str:
    """A fresh random access token (URL-safe, 32 characters)."""
    return secrets.token_urlsafe(24)


def is_loopback_host(host: str) -> bool:
    """True for names and addresses that only this machine can reach."""
    h = host.strip("[]").lower()
    if h in LOOPBACK_NAMES or h.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def normalize_origin(origin: str) -> str:
    """``scheme://host[:port]`` in lower case, the default port dropped.

    Raises ValueError for anything that is not an http(s) origin."""
    u = urllib.parse.urlsplit(origin.strip())
    if u.scheme not in ("http", "https") or not u.hostname or u.path not in ("", "/") or u.query or u.fragment:
        raise ValueError(f"{origin!r} is not an origin (expected scheme://host[:port], e.g. https://designer.example.com)")
    try:
        port = u.port
    except ValueError:
        raise ValueError(f"{origin!r} has an invalid port") from None
    default = {"http": 80, "https": 443}[u.scheme]
    host = f"[{u.hostname}]" if ":" in u.hostname else u.hostname
    return f"{u.scheme}://{host}" + (f":{port}" if port not in (None, default) else "")


def _split_host_header(value: str) -> tuple[str, int | None]:
    u = urllib.parse.urlsplit("//" + value.strip())
    try:
        return (u.hostname or "").lower(), u.port
    except ValueError:
        return (u.hostname or "").lower(), -1


@dataclass
class AccessPolicy:
    """What a request needs to be let through (see the module docstring).

    ``token`` None means no token is needed, which is only allowed while the
    server listens on loopback (``serve`` enforces that)."""

    token: str | None = None
    allowed_origins: frozenset[str] = frozenset()
    port: Callable[[], int] = field(default=lambda: 0, repr=False)
    refusals: int = 0  # how many requests were refused (for tests and logs)
    routes: Callable[[Request], Response | None] | None = field(default=None, repr=False)
    """Pages of the designer's own (the docs, app/_linking.py), asked after the check, before viser's files."""
    uploads_refused: int = 0  # uploads stopped while arriving (over the file limit or the per-page bound)
    _server: Any = field(default=None, repr=False)
    _tell: Callable[[int, str], Any] | None = field(default=None, repr=False)

    def bind_uploads(self, server: Any, tell: Callable[[int, str], Any]) -> None:
        """Uploads refused while arriving (see :func:`_guarded_consumer`) are
        forgotten by ``server`` (a ViserServer) and ``tell(client_id, why)``
        says so to the page."""
        self._server, self._tell = server, tell

    def upload_refused(self, connection: Any, transfer: str, why: str) -> None:
        self.uploads_refused += 1
        server = self._server
        if server is None:
            return
        live = getattr(getattr(server, "_websock_server", None), "_live_connections", {}) or {}
        cid = next((c for c, conn in list(live.items()) if conn is connection), None)
        # viser 1.1.1 keeps an upload's parts in the GUI API of its button (the
        # server's, or the page's own for a page's button) until the last arrives.
        guis = [getattr(server, "gui", None)]
        client = server.get_clients().get(cid) if cid is not None else None
        if client is not None:
            guis.append(client.gui)
        for gui in guis:
            states = getattr(gui, "_current_file_upload_states", None)
            if isinstance(states, dict):
                states.pop(transfer, None)
        if cid is not None and self._tell is not None:
            self._tell(int(cid), why)

    @property
    def cookie_name(self) -> str:
        # Cookies do not separate ports: name them by port so two designers
        # on one machine keep their own tokens.
        return f"modular-designer-token-{self.port()}"

    # ----------------------------------------------------------------
    def _token_of(self, request: Request) -> str | None:
        query = urllib.parse.parse_qs(urllib.parse.urlsplit(request.path).query)
        if query.get(TOKEN_PARAM):
            return query[TOKEN_PARAM][0]
        auth = request.headers.get("Authorization", "")
        if auth.lower().startswith("bearer "):
            return auth[7:].strip()
        for cookie in request.headers.get_all("Cookie"):
            for part in cookie.split(";"):
                name, _, value = part.strip().partition("=")
                if name == self.cookie_name:
                    return value
        return None

    def _token_ok(self, given: str | None) -> bool:
        return self.token is None or (given is not None and hmac.compare_digest(given.encode(), self.token.encode()))

    def security_headers(self) -> dict[str, str]:
        """Headers for every HTTP answer: who may frame the page, what it may load."""
        ancestors = " ".join(["'self'", *sorted(self.allowed_origins)])
        csp = ("default-src 'self'; script-src 'self' 'unsafe-inline' 'unsafe-eval' blob:; "
               "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self' data:; "
               "connect-src 'self' ws: wss: data: blob:; worker-src 'self' blob:; media-src 'self' data: blob:; "
               f"object-src 'none'; base-uri 'none'; form-action 'none'; frame-ancestors {ancestors}")
        return {"Content-Security-Policy": csp, "X-Frame-Options": "SAMEORIGIN",
                "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer"}

    def with_security_headers(self, response: Response) -> Response:
        for k, v in self.security_headers().items():
            if k not in response.headers:
                response.headers[k] = v
        return response

    def _refuse(self, connection: Any, why: str) -> Response:
        self.refusals += 1
        body = f"Modular Designer refused this connection: {why}\n"
        return Response(403, "Forbidden", Headers({"Content-Type": "text/plain; charset=utf-8",
                                                   "Content-Length": str(len(body.encode())),
                                                   "Cache-Control": "no-store"}), body.encode())

    def check(self, connection: Any, request: Request) -> Response | None:
        """None to let the request through, else the refusal to send."""
        headers = request.headers
        for name in ("Host", "Origin", "Authorization", "Upgrade"):
            if len(headers.get_all(name)) > 1:  # which one would count? (headers.get would raise: a 500)
                return self._refuse(connection, f"the request has more than one {name} header")
        host_header = headers.get("Host", "")
        host, host_port = _split_host_header(host_header)
        allowed_hosts = {urllib.parse.urlsplit(o).hostname for o in self.allowed_origins}
        if self.token is None and not (is_loopback_host(host) or host in allowed_hosts):
            return self._refuse(connection, f"the Host header {host_header!r} is not this designer's address "
                                            "(open it at http://127.0.0.1:<port>/ or pass --allow-origin)")
        websocket = headers.get("Upgrade", "").lower() == "websocket"
        origin = headers.get("Origin")
        if websocket and origin is not None:
            try:
                o = normalize_origin(origin)
            except ValueError:
                return self._refuse(connection, f"Origin {origin!r} is not allowed")
            u = urllib.parse.urlsplit(o)
            default = {"http": 80, "https": 443}[u.scheme]
            same = u.hostname == host.strip("[]") and (u.port or default) == (host_port or default)
            if not (same or o in self.allowed_origins):
                return self._refuse(connection, f"Origin {origin!r} is not allowed (the designer accepts its own "
                                                "page, and the origins given with --allow-origin)")
        given = self._token_of(request)
        if not self._token_ok(given):
            what = "a wrong access token" if given else "no access token"
            return self._refuse(connection, f"{what}; open the address the designer printed at start "
                                            f"(it ends in ?{TOKEN_PARAM}=...)")
        if self.token is not None and not websocket:
            query = urllib.parse.parse_qs(urllib.parse.urlsplit(request.path).query)
            if query.get(TOKEN_PARAM):
                # Opened with ?token=: keep it in a cookie (sent along with the
                # page's websocket) and drop it from the address bar.
                path = urllib.parse.urlsplit(request.path).path or "/"
                cookie = f"{self.cookie_name}={self.token}; Path=/; HttpOnly; SameSite=Strict"
                return Response(302, "Found", Headers({"Location": path, "Set-Cookie": cookie,
                                                       "Content-Length": "0", "Cache-Control": "no-store"}), b"")
        return None


# ------------------------------------------------------------ installation
_construct_lock = threading.Lock()
_pending: AccessPolicy | None = None
_installed = False


class _Proxy:
    """Stands in for a module: some attributes replaced, the rest delegated."""

    def __init__(self, real: Any, **overrides: Any):
        self._real = real
        self.__dict__.update(overrides)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)


def _guarded_serve(handler, *args, process_request=None, **kwargs):
    policy = _pending

    if policy is None:
        return websockets.asyncio.server.serve(handler, *args, process_request=process_request, **kwargs)

    def check_then_serve(connection, request):
        refusal = policy.check(connection, request)
        if refusal is not None:
            return policy.with_security_headers(refusal)
        _policy_of[connection] = policy  # its uploads are bounded by the consumer (_guarded_consumer)
        response = policy.routes(request) if policy.routes is not None else None
        if response is None and process_request is not None:
            response = process_request(connection, request)
        return None if response is None else policy.with_security_headers(response)

    # A frame is at most a little more than an upload part (viser's page sends
    # 512 KiB parts), not viser's 50 MiB: what one connection makes the server
    # buffer before the consumer sees it stays small.
    kwargs["max_size"] = min(kwargs.get("max_size") or MAX_FRAME_BYTES, MAX_FRAME_BYTES)
    return websockets.asyncio.server.serve(handler, *args, process_request=check_then_serve, **kwargs)


def _is_viser_banner(objects: tuple) -> bool:
    """viser's start banner (a rich Panel of its HTTP and websocket addresses,
    without the token) and its "(viser) Server stopped" line."""
    from rich.panel import Panel

    return any(isinstance(o, Panel) or (isinstance(o, str) and "Server stopped" in o) for o in objects)


def _quiet_viser_banner() -> None:
    """viser 1.1.1 prints its banner in ``ViserServer.__init__`` and "Server
    stopped" when it stops, whatever ``verbose`` says; the designer prints
    its own address (with the token) instead. ``rich.print`` is wrapped so
    that these two, and only when viser's own code prints them, are dropped;
    everything else (viser's other messages, anyone else's) is printed."""
    import sys

    import rich

    real = rich.print
    if getattr(real, "_designer_quiet", False):
        return

    def print_(*objects, **kwargs):
        caller = sys._getframe(1).f_globals.get("__name__", "")
        if caller.split(".")[0] == "viser" and _is_viser_banner(objects):
            return None
        return real(*objects, **kwargs)

    print_._designer_quiet = True  # type: ignore[attr-defined]
    print_.__wrapped__ = real  # type: ignore[attr-defined]
    rich.print = print_


MALFORMED_LOG_EVERY_S = 10.0
"""At most one line per this many seconds about malformed websocket messages."""


class _MalformedLog:
    """One line about a malformed websocket message (not viser's traceback
    per connection), at most every ``MALFORMED_LOG_EVERY_S``, saying how
    many more there were meanwhile."""

    def __init__(self):
        self.lock = threading.Lock()
        self.last = -float("inf")
        self.quiet = 0
        self.count = 0

    def __call__(self, peer: Any, what: str) -> None:
        import logging
        import time

        with self.lock:
            self.count += 1
            now = time.monotonic()
            if now - self.last < MALFORMED_LOG_EVERY_S:
                self.quiet += 1
                return
            more = f" ({self.quiet} more since the last such line)" if self.quiet else ""
            self.last, self.quiet = now, 0
        logging.getLogger("designer.app").warning(
            "designer: closed a connection from %s that sent a malformed message (%s)%s", peer, what, more)


malformed_log = _MalformedLog()


MAX_MESSAGES_PER_S = 400.0
"""Messages one connection may send per second (a burst of as many), read
further only as they fall due: a page dragging a slider and the camera sends
about 120 a second; a page that floods is slowed down on its own socket
(TCP pushes back on its sender) instead of taking viser's event loop, and
through the GIL the event worker, from every other page."""


class _Pace:
    """A token bucket: ``wait()`` is how long to wait before the next message."""

    def __init__(self, rate: float):
        import time

        self.rate = rate
        self.tokens = rate
        self.t = time.monotonic()

    def wait(self) -> float:
        import time

        now = time.monotonic()
        self.tokens = min(self.rate, self.tokens + (now - self.t) * self.rate)
        self.t = now
        self.tokens -= 1.0
        return 0.0 if self.tokens >= 0.0 else -self.tokens / self.rate


MAX_FRAME_BYTES = 2 * 1024 * 1024
"""Largest websocket frame a page may send (viser's page sends uploads in
512 KiB parts; every other message is small)."""
MAX_UPLOAD_IN_FLIGHT_BYTES = 2 * 16 * 1024 * 1024
"""Bytes of unfinished uploads one connection may have announced at once:
two files at the size limit (``limits.file_bytes``)."""

_policy_of: "weakref.WeakKeyDictionary[Any, AccessPolicy]" = weakref.WeakKeyDictionary()


class _Uploads:
    """One connection's uploads as they arrive: each announced size within
    ``limits.file_bytes``, no upload sending more than it announced, at most
    ``MAX_UPLOAD_IN_FLIGHT_BYTES`` announced and unfinished at once.
    ``admit(message)`` says whether viser may have the message; a refusal
    (the reason) is given once per upload, whose later parts are dropped."""

    def __init__(self):
        self.open: dict[str, list] = {}  # transfer -> [announced bytes, bytes passed on, file name]
        self.refused: set[str] = set()
        self.in_flight = 0

    def admit(self, message: Any) -> tuple[bool, str | None, str | None]:
        """(pass it on, the transfer refused now or None, why)."""
        from ..model._limits import limits

        kind = type(message).__name__
        if kind == "FileTransferStartUpload":
            t, size, name = message.transfer_uuid, int(message.size_bytes), str(message.filename)[:80]
            if size > limits.file_bytes:
                self.refused.add(t)
                return False, t, (f"{name}: the file is {size} bytes; at most {limits.file_bytes} bytes are read "
                                  "(docs/limits.md), so the upload was stopped")
            if self.in_flight + size > MAX_UPLOAD_IN_FLIGHT_BYTES:
                self.refused.add(t)
                return False, t, (f"{name}: this page is sending other uploads ({self.in_flight} bytes so far "
                                  f"announced, at most {MAX_UPLOAD_IN_FLIGHT_BYTES} at once); wait for them to finish")
            self.open[t] = [size, 0, name]
            self.in_flight += size
            return True, None, None
        if kind == "FileTransferPart":
            t = message.transfer_uuid
            if t in self.refused:
                return False, None, None
            entry = self.open.get(t)
            if entry is None:
                return False, None, None  # no upload of this page announced it
            entry[1] += len(message.content)
            if entry[1] > entry[0]:
                self._close(t)
                self.refused.add(t)
                return False, t, (f"{entry[2]}: the upload sent more than the {entry[0]} bytes it announced, so "
                                  "it was stopped")
            if entry[1] == entry[0]:
                self._close(t)  # complete: viser assembles it now
            return True, None, None
        return True, None, None

    def _close(self, t: str) -> None:
        entry = self.open.pop(t, None)
        if entry is not None:
            self.in_flight -= entry[0]


async def _guarded_consumer(websocket, handle_message, message_class) -> None:
    """viser's ``_message_consumer`` (receive, deserialize, hand on), but a
    frame that is not one of viser's messages (a text frame, bytes that are
    not msgpack, an unknown type, missing fields) closes that connection
    with one line in the log instead of a traceback from websockets; and a
    connection is read at most ``MAX_MESSAGES_PER_S`` messages a second."""
    import asyncio

    pace = _Pace(MAX_MESSAGES_PER_S)
    uploads = _Uploads()
    while True:
        delay = pace.wait()
        if delay > 0.0:
            await asyncio.sleep(delay)
        raw = await websocket.recv()
        try:
            if not isinstance(raw, bytes):
                raise TypeError("a text frame; viser speaks binary msgpack")
            message = message_class.deserialize(raw)
        except Exception as e:  # noqa: BLE001 - whatever the peer sent, it is refused the same way
            text = " ".join(str(e).split())[:160]
            malformed_log(getattr(websocket, "remote_address", None), f"{type(e).__name__}: {text}" if text
                          else type(e).__name__)
            await websocket.close(1003 if isinstance(raw, str) else 1007, "malformed message")
            await websocket.recv()  # raises ConnectionClosed: viser's handler ends the connection as usual
            return
        ok, refused, why = uploads.admit(message)
        if refused is not None:
            policy = _policy_of.get(websocket)
            if policy is not None:  # after viser's tasks for the messages passed on so far (its start)
                asyncio.get_running_loop().call_soon(policy.upload_refused, websocket, refused, why)
        if ok:
            handle_message(message)


def _install() -> None:
    global _installed
    if _installed:
        return
    _quiet_viser_banner()
    from viser.infra import _infra

    _infra._message_consumer = _guarded_consumer

    real = _infra.websockets
    asyncio_proxy = _Proxy(real.asyncio, server=_Proxy(real.asyncio.server, serve=_guarded_serve))
    _infra.websockets = _Proxy(real, asyncio=asyncio_proxy)
    _installed = True


@contextmanager
def guarded_server(policy: AccessPolicy) -> Iterator[None]:
    """Viser servers constructed inside this block check every request with
    ``policy`` from their first connection on (viser binds its socket inside
    ``ViserServer.__init__``, so the policy is in place before it listens)."""
    global _pending
    with _construct_lock:
        _install()
        _pending = policy
        try:
            yield
        finally:
            _pending = None
