"""``designer serve``: check the options, open the design, start, print where.

Everything that can be wrong with the options is found before the server
starts and reported in one line (exit status 2): a port out of range, a host
name that does not resolve or an address this machine does not have, an
``--examples`` folder that is not there, an ``--autosave`` path that is a
directory or a file the designer did not write, a catalog whose meshes
cannot be read. The server binds loopback unless told otherwise, and
requires an access token on loopback too (like Jupyter): any local user or
process could otherwise connect and edit. The token is random and printed in
the one address the designer prints at start, unless given in
``MODULAR_DESIGNER_TOKEN``, a ``--token-file`` or ``--token`` (which other
users see in ``ps``); ``--no-token`` turns it off, on loopback only (a
single-user machine).
"""

from __future__ import annotations

import errno
import os
import signal
import socket
import threading
from pathlib import Path

from .._autosave import AutosaveFile
from .._resources import EXAMPLES_DIR
from ..examples import default_design
from ..formats import load
from ..model import DesignerError, default_mesh_library, load_catalog_file
from ..model._files import regular_files
from ..session import DEFAULT_AUTOSAVE, Session
from ._app import DesignerApp
from ._guard import AccessPolicy, is_loopback_host, new_token, normalize_origin

TOKEN_ENV = "MODULAR_DESIGNER_TOKEN"


def check_address(host: str, port: int) -> list[tuple]:
    """Resolve ``host`` and check this machine can listen there; DesignerError if not."""
    if not 0 <= port <= 65535:
        raise DesignerError(f"--port {port}: a port is a number from 1 to 65535 (or 0 for any free port)")
    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
    except socket.gaierror as e:
        raise DesignerError(f"--host {host}: cannot resolve this name ({e.strerror})") from None
    if not infos:
        raise DesignerError(f"--host {host}: the name has no addresses")
    family, _type, _proto, _name, sockaddr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind((sockaddr[0], 0) + tuple(sockaddr[2:]))
        except OSError as e:
            if e.errno == errno.EADDRNOTAVAIL:
                raise DesignerError(f"--host {host}: {sockaddr[0]} is not an address of this machine") from None
            raise DesignerError(f"--host {host}: cannot listen there ({e.strerror})") from None
    if port and port < 1024:
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((sockaddr[0], port) + tuple(sockaddr[2:]))
            except PermissionError:
                raise DesignerError(f"--port {port}: ports below 1024 need administrator rights; "
                                    "choose a port from 1024 up") from None
            except OSError:
                pass  # busy: viser moves on to the next port, and we say so
    return infos


def listening_urls(host: str, port: int, token: str | None) -> tuple[str, list[str]]:
    """A line saying where the server listens, and the addresses to open
    (the first is the one ``serve`` prints: on every address, this
    machine's name, which other machines can reach)."""
    q = f"?token={token}" if token else ""
    if host in ("0.0.0.0", "::", ""):
        what = "every IPv4 address" if host == "0.0.0.0" else "every address"
        urls = [f"http://127.0.0.1:{port}/{q}"]
        name = socket.gethostname()
        if name and not is_loopback_host(name):
            urls.insert(0, f"http://{name}:{port}/{q}")
        return f"listening on {host or '::'}:{port} ({what} of this machine)", urls
    shown = f"[{host}]" if ":" in host else host
    return f"listening on {shown}:{port}", [f"http://{shown}:{port}/{q}"]


def read_token_file(path: str) -> str:
    """The token in a file (its first line, without surrounding blanks); DesignerError naming the file if not."""
    from ..model._files import read_regular

    try:
        text = read_regular(Path(path).expanduser(), f"--token-file {path}", DesignerError, 4096,
                            "a token file").decode("utf-8")
    except UnicodeDecodeError:
        raise DesignerError(f"--token-file {path}: not UTF-8 text") from None
    except OSError as e:
        raise DesignerError(f"--token-file {path}: cannot read it ({e.strerror or e})") from None
    token = text.strip().splitlines()[0].strip() if text.strip() else ""
    if not token:
        raise DesignerError(f"--token-file {path}: the file is empty (write the token on its first line)")
    return token


def choose_token(host: str, token: str | None, token_file: str | None, no_token: bool,
                 env=os.environ) -> str | None:
    """The access token the server requires (None: none), from ``--token``,
    ``--token-file``, ``$MODULAR_DESIGNER_TOKEN`` (in that order), else a
    random one; ``--no-token`` only on loopback, and alone."""
    if no_token:
        if token or token_file:
            raise DesignerError("--no-token: give either --no-token or a token (--token, --token-file), not both")
        if not is_loopback_host(host):
            raise DesignerError(f"--no-token: only for --host 127.0.0.1 (this machine); listening on {host} "
                                "requires an access token")
        return None
    given = token or (read_token_file(token_file) if token_file else None) or env.get(TOKEN_ENV) or None
    if given is not None and len(given) < 8:
        where = "--token" if token else "--token-file" if token_file else f"${TOKEN_ENV}"
        raise DesignerError(f"{where}: use at least 8 characters (or leave it out to get a random one)")
    if given is not None and any(c.isspace() or ord(c) < 32 for c in given):
        raise DesignerError("the access token must not hold spaces or control characters")
    return given or new_token()


STOP_GRACE_S = 5.0
"""After SIGTERM or Ctrl-C the designer saves the design at once, then has
this long to stop its pages and a running search; a second signal, or the
end of the grace, ends the process there and then."""


class _Signals:
    """SIGTERM and SIGINT (Ctrl-C) stop ``serve`` whatever it is doing.

    While it starts (reading files, checking meshes, building the app) a
    signal raises KeyboardInterrupt there, so the start is abandoned (nothing
    is written before the start ends); once it runs, a signal ends the wait
    loop and the designer stops gracefully (final autosave); a signal while
    it stops ends the process at once (the design was saved first)."""

    def __init__(self):
        self.stop = threading.Event()
        self.phase = "starting"
        self._old = {s: signal.signal(s, self._handle) for s in (signal.SIGTERM, signal.SIGINT)}

    def _handle(self, signum, _frame) -> None:
        if self.phase == "starting":
            raise KeyboardInterrupt
        if self.phase == "running":
            self.stop.set()
            return
        os._exit(128 + signum)  # a second signal while stopping

    def stopping(self, grace: float = STOP_GRACE_S) -> None:
        """The designer is stopping: give it ``grace`` seconds, then end the process."""
        self.phase = "stopping"
        t = threading.Timer(grace, lambda: os._exit(0))
        t.daemon = True
        t.start()

    def restore(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def serve(*, host: str = "127.0.0.1", port: int = 8080, design_file: str | None = None,
          autosave: str | None = None, catalog_file: str | None = None, examples_dir: str | None = None,
          token: str | None = None, allow_origins: list[str] | None = None, explore_workers: int | None = None,
          scheduler: str | None = None, token_file: str | None = None, no_token: bool = False) -> int:
    """Start the designer and run until interrupted (SIGINT/SIGTERM)."""
    signals = _Signals()
    try:
        return _serve(signals, host=host, port=port, design_file=design_file, autosave=autosave,
                      catalog_file=catalog_file, examples_dir=examples_dir, token=token, allow_origins=allow_origins,
                      explore_workers=explore_workers, scheduler=scheduler, token_file=token_file,
                      no_token=no_token)
    except KeyboardInterrupt:
        print("stopped while starting", flush=True)
        return 130
    finally:
        signals.restore()


def _serve(signals: _Signals, *, host: str, port: int, design_file: str | None, autosave: str | None,
           catalog_file: str | None, examples_dir: str | None, token: str | None, allow_origins: list[str] | None,
           explore_workers: int | None, scheduler: str | None, token_file: str | None = None,
           no_token: bool = False) -> int:
    check_address(host, port)
    token = choose_token(host, token, token_file, no_token)
    origins = []
    for o in allow_origins or []:
        try:
            origins.append(normalize_origin(o))
        except ValueError as e:
            raise DesignerError(f"--allow-origin: {e}") from None
    examples = Path(examples_dir).expanduser() if examples_dir else EXAMPLES_DIR
    if not examples.is_dir():
        raise DesignerError(f"--examples {examples}: no such folder")
    if examples_dir and not regular_files(examples):
        print(f"note: --examples {examples} holds no .json files; the Files tab offers none")

    catalog = None
    meshes = default_mesh_library()
    if catalog_file:
        catalog = load_catalog_file(catalog_file)
        meshes = meshes.with_folder(Path(catalog_file).expanduser().resolve().parent)
        try:
            meshes.check_types(catalog.types())
        except DesignerError as e:
            raise DesignerError(f"{catalog_file}: {e}") from None

    file = AutosaveFile(Path(autosave).expanduser() if autosave else DEFAULT_AUTOSAVE)
    file.check_usable()
    design = load(Path(design_file), catalog=catalog) if design_file else None  # bad file: nothing touched
    file.lock()  # held until the process ends
    try:
        for p in file.clean_temp_files():
            print(f"removed {p.name}, a temporary file left by an earlier designer that was killed")
        if design is not None:
            session = Session(design, catalog=catalog, autosave=file, meshes=meshes)
            session.check_meshes(design, design_file)
            kept = file.keep_in_history()  # opening a file never destroys earlier work
            if kept is not None:
                print(f"the previous autosave is kept as {kept} (the last {file.history} are kept)")
            session.save_now()
        else:
            session = Session.restore_or(default_design, autosave=file, catalog=catalog, meshes=meshes)
        access = AccessPolicy(token=token, allowed_origins=frozenset(origins))
        app = DesignerApp(session, host=host, port=port, examples_dir=examples, access=access,
                          explore_workers=explore_workers, explore_scheduler=scheduler)
        # Before anything is printed: a signal sent as soon as the address
        # appears must still stop the designer gracefully (final autosave).
        signals.phase = "running"
        try:
            real = app.port
            if port and real != port:
                print(f"port {port} is busy; using {real}")
            where, urls = listening_urls(host, real, token)
            # One address, with its token (viser's own banner is not printed: _guard).
            if is_loopback_host(host):
                print(f"Modular Designer is running at {urls[0]}" + ("" if token else " (no access token: --no-token)"))
            else:
                print(f"Modular Designer is running at {urls[0]} ({where})")
            print(f"autosave: {file.path} (earlier versions in {file.history_dir})", flush=True)
            while not signals.stop.wait(0.5):
                pass
        finally:
            signals.stopping()
            session.flush()  # the design is on disk before anything else stops
            app.stop()
            print("stopped; the design is saved in", file.path)
    finally:
        file.close()
    return 0
