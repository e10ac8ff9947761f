"""The web designer: a viser server bound to a ``Session``.

``DesignerApp`` owns the server, the shared scene and one ``ClientPanel``
per connected browser; it subscribes to the session and pushes every change
to the page inside ``server.atomic()`` so a browser sees an edit at once.
"""

from __future__ import annotations

import signal
import threading
from pathlib import Path

import viser

from ..core import Design, load, load_catalog_file, model_of
from ..examples import EXAMPLES_DIR, default_design
from ..session import DEFAULT_AUTOSAVE, Change, Session
from ._panel import ClientPanel
from ._scene import MESH_DIR, SceneView


class DesignerApp:
    def __init__(
        self,
        session: Session | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        examples_dir: Path | None = EXAMPLES_DIR,
        mesh_dir: Path = MESH_DIR,
        label: str = "Modular Designer",
    ):
        self.session = session or Session(default_design())
        self.examples_dir = Path(examples_dir) if examples_dir else None
        self.server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
        self.server.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        self._panels: dict[int, ClientPanel] = {}
        self._lock = threading.RLock()
        self.scene = SceneView(self.server, mesh_dir=mesh_dir, on_port_click=self._port_clicked,
                               on_module_click=self._module_clicked)
        with self.session.lock:
            self.scene.sync(self.session.design, self.session.poses())
            self._unsubscribe = self.session.subscribe(self._on_change)
            self._unwarn = self.session.on_warning(self._on_warning)
        self.server.on_client_connect(self._client_connected)
        self.server.on_client_disconnect(self._client_disconnected)

    # ---------------------------------------------------------------
    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def host(self) -> str:
        return self.server.get_host()

    def session_model(self):
        return model_of(self.session.design)

    def example_names(self) -> list[str]:
        if not self.examples_dir or not self.examples_dir.is_dir():
            return []
        return [p.stem for p in sorted(self.examples_dir.glob("*.json"))]

    def open_example(self, name: str) -> Design:
        if name not in self.example_names():
            from ..core import FileFormatError

            raise FileFormatError(f"no example named {name!r} (examples: {', '.join(self.example_names()) or 'none'})")
        return self.session.load_path(self.examples_dir / f"{name}.json")

    def autosave_note(self) -> str:
        p = self.session.autosave_path
        return f"Autosave: `{p}` (every edit)" if p else "Autosave is off."

    def panel(self, client_id: int) -> ClientPanel | None:
        return self._panels.get(client_id)

    # ------------------------------------------------------- callbacks
    def _client_connected(self, client: viser.ClientHandle) -> None:
        with self.session.lock:
            client.camera.position = (0.32, -0.26, 0.24)
            client.camera.look_at = (0.12, 0.045, 0.03)
            self._panels[client.client_id] = ClientPanel(self, client)

    def _client_disconnected(self, client: viser.ClientHandle) -> None:
        self._panels.pop(client.client_id, None)

    def _port_clicked(self, event, module: str, port: int) -> None:
        p = self._panels.get(event.client.client_id) if event.client else None
        if p is not None:
            p.on_port_click(module, port)

    def _module_clicked(self, event, module: str) -> None:
        p = self._panels.get(event.client.client_id) if event.client else None
        if p is not None:
            p.on_module_click(module)

    def _on_change(self, change: Change) -> None:
        # Called with the session lock held, in the thread that made the edit.
        structure = change.kind != "pose"
        with self.server.atomic():
            if structure:
                self.scene.sync(change.design, self.session.poses())
            else:
                self.scene.set_poses(change.design, self.session.poses())
            moved = change.moved_axes()
            for panel in list(self._panels.values()):
                # Write only the sliders whose values changed (a slider a browser is
                # dragging must not be reset to an older value by someone else's
                # edit), and not the one the acting browser already shows.
                only = None if moved is None else set(moved)
                if only is not None and change.origin == panel.client.client_id:
                    only -= set(change.axes)
                panel.refresh(structure=structure, only_axes=only)

    def _on_warning(self, message: str) -> None:
        for panel in list(self._panels.values()):
            panel.message(message, error=True)

    def stop(self) -> None:
        self._unsubscribe()
        self._unwarn()
        self.session.flush()
        self.server.stop()


def _lock_autosave(path: Path):
    """One designer per autosave file: two writing the same file would each
    overwrite the other's work."""
    import fcntl

    from ..core import DesignerError

    path.parent.mkdir(parents=True, exist_ok=True)
    f = open(path.with_name(path.name + ".lock"), "w")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        raise DesignerError(f"another designer is already using the autosave file {path}; "
                            "stop it or pass --autosave PATH") from None
    return f


def serve(*, host: str = "127.0.0.1", port: int = 8080, design_file: str | None = None,
          autosave: str | None = None, catalog_file: str | None = None, examples_dir: str | None = None) -> int:
    """``designer serve``: start the designer and run until interrupted."""
    catalog = load_catalog_file(catalog_file) if catalog_file else None
    autosave_path = Path(autosave) if autosave else DEFAULT_AUTOSAVE
    lock = _lock_autosave(autosave_path)  # held until the process ends
    if design_file:
        design = load(Path(design_file), catalog=catalog)
        if autosave_path.exists():
            # Opening a file never destroys earlier work: keep the old autosave beside it.
            kept = autosave_path.with_suffix(".previous.json")
            autosave_path.replace(kept)
            print(f"the previous autosave is kept as {kept}")
        session = Session(design, catalog=catalog, autosave=autosave_path)
        session.save_now()
    else:
        session = Session.restore_or(default_design, autosave=autosave_path, catalog=catalog)
    app = DesignerApp(session, host=host, port=port, examples_dir=Path(examples_dir) if examples_dir else EXAMPLES_DIR)
    real = app.port
    if real != port:
        print(f"port {port} is busy; using {real}")
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    print(f"Modular Designer is running at http://{shown}:{real}/")
    print(f"autosave: {autosave_path}")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
        print("stopped; the design is saved in", autosave_path)
        lock.close()
    return 0
