"""A headless, browser-like client for viser servers.

:class:`ViserTestClient` speaks viser's websocket protocol exactly as the
browser page does, so a test can drive a running app (click buttons, move
sliders, upload files, click scene nodes) and check what a user would see
(scene nodes and their poses, GUI elements and their values, notifications,
markdown, file downloads) without starting a browser.

Example::

    import viser
    from designer.testing import ViserTestClient

    server = viser.ViserServer(host="127.0.0.1", port=0)
    server.gui.add_button("Add frame").on_click(
        lambda event: server.scene.add_frame("/new", position=(1.0, 0.0, 0.0))
    )
    try:
        with ViserTestClient.connect(server) as client:
            client.click_button("Add frame")
            client.wait_for(lambda: client.has_scene_node("/new"))
            assert client.world_position("/new") == pytest.approx([1, 0, 0])
    finally:
        server.stop()

Wire protocol (viser 1.1.1), as implemented here:

* The websocket must request the subprotocol ``viser-v<viser version>``;
  the server closes connections of another version with code 1002.
* Server -> client: each binary frame is a 16-byte header (two
  little-endian uint64: decompressed and compressed size of the metadata),
  the zstd-compressed msgpack metadata ``{"messages": [...],
  "timestampSec": ..., "binaryBufferLengths": [...]}``, then the raw numpy
  buffers, each starting at an 8-byte aligned offset (counted from the
  start of the frame). Inside the messages every numpy array is replaced
  by a placeholder ``{"__binary_index": i, "dtype": "<f4"}``; arrays arrive
  *flat* (the shape is not transmitted). Python ``bytes`` fields (GLB data,
  file transfer parts, images) are ordinary msgpack binary values.
* Client -> server: one plain (uncompressed) msgpack map per binary frame,
  with a ``"type"`` field naming the message class in ``viser._messages``.
* A connection only counts as a client (``server.get_clients()``, GUI and
  click callbacks) after it sent its first ``ViewerCameraMessage``; earlier
  GUI and click messages are silently dropped by the server.
* On connect the server replays the whole current state and then sends a
  ``ReplayDoneMessage``.
"""

from __future__ import annotations

import inspect
import threading
import time
from typing import Any, Callable, Sequence

import msgspec.msgpack
import numpy as np
import websockets.exceptions
import zstandard
from websockets.sync.client import ClientConnection
from websockets.sync.client import connect as _ws_connect

from ._gui_mirror import GuiMirror
from ._mirror import (
    ByteMark,
    FileDownload,
    GuiElement,
    Notification,
    SceneNode,
    _SceneEntry,
    look_at_wxyz,
)
from ._scene_mirror import SceneMirror
from ._wire import (
    _GUI_COMPONENT_TYPES,
    _SCENE_NODE_TYPES,
    ConnectionRefused,
    _to_wire,
    _viser_version,
    decode_frame,
)

__all__ = [
    "ConnectionRefused",
    "ViserTestClient",
    "SceneNode",
    "GuiElement",
    "Notification",
    "FileDownload",
    "ByteMark",
    "decode_frame",
    "look_at_wxyz",
]


class ViserTestClient(SceneMirror, GuiMirror):
    """A synchronous, thread-safe, browser-like client for a viser server.

    Create one with :meth:`connect` (preferably as a context manager). A
    background thread receives every frame the server sends and applies it
    to a *mirror* of what a browser tab would show:

    * scene nodes by name (:meth:`scene_node`, :meth:`scene_names`,
      :meth:`world_transform`),
    * GUI elements (:meth:`gui_by_label`, :meth:`gui`, :meth:`gui_elements`),
    * notifications, markdown contents, file downloads,
    * every raw message plus byte counters (:attr:`messages`,
      :attr:`bytes_received`, :meth:`mark`, :meth:`bytes_since`).

    Actions (:meth:`click_button`, :meth:`set_gui_value`,
    :meth:`upload_file`, :meth:`click_scene_node`, :meth:`set_camera`,
    :meth:`trigger_command`) send exactly the messages the browser sends.
    They return as soon as the message is sent: the server handles them
    asynchronously (callbacks run on its thread pool), so follow them with
    :meth:`wait_for` on the effect you expect.

    All accessors return snapshots (copies), so they are safe to call from
    any thread and never change under your feet.
    """

    DEFAULT_TIMEOUT = 60.0

    def __init__(
        self,
        url: str,
        *,
        timeout: float = DEFAULT_TIMEOUT,
        camera_position: Sequence[float] = (3.0, 3.0, 3.0),
        camera_look_at: Sequence[float] = (0.0, 0.0, 0.0),
        camera_up: Sequence[float] = (0.0, 0.0, 1.0),
        image_size: tuple[int, int] = (640, 480),
        fov: float = float(np.deg2rad(50.0)),
        keep_messages: bool = True,
        strict: bool = True,
        origin: str | None = None,
        headers: dict[str, str] | None = None,
    ) -> None:
        """Prefer :meth:`connect`, which takes the same arguments."""
        self.url = url
        self._keep_messages = keep_messages
        self._strict = strict
        self._cond = threading.Condition(threading.RLock())
        self._send_lock = threading.Lock()
        self._decompressor = zstandard.ZstdDecompressor()

        # Mirrored state (guarded by self._cond).
        self._scene: dict[str, _SceneEntry] = {}
        self._pending_pose: dict[str, dict[str, Any]] = {}
        self._root_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
        self._gui: dict[str, GuiElement] = {}
        self._modals: dict[str, dict[str, Any]] = {}
        self._commands: dict[str, dict[str, Any]] = {}
        self._notifications: dict[str, Notification] = {}
        self._downloads: dict[str, FileDownload] = {}
        self._upload_acks: dict[str, tuple[int, int]] = {}
        self._messages: list[dict[str, Any]] = []
        self._messages_received = 0
        self._bytes_received = 0
        self._frames_received = 0
        self._last_frame_time = time.monotonic()
        self._replay_done = False
        self._closed = False
        self._close_reason: str | None = None
        self._errors: list[BaseException] = []

        self._camera: dict[str, Any] = {}
        self._camera_defaults = dict(
            position=camera_position,
            look_at=camera_look_at,
            up=camera_up,
            image_size=image_size,
            fov=fov,
        )

        try:
            self._ws: ClientConnection = _ws_connect(
                url,
                subprotocols=[f"viser-v{_viser_version()}"],  # type: ignore[list-item]
                max_size=None,
                compression=None,
                proxy=None,
                open_timeout=timeout,
                origin=origin,  # type: ignore[arg-type]
                additional_headers=headers,
            )
        except websockets.exceptions.InvalidStatus as e:
            body = (e.response.body or b"").decode("utf-8", "replace").strip()
            raise ConnectionRefused(url, e.response.status_code, body or e.response.reason_phrase) from None
        self._thread = threading.Thread(
            target=self._receive_loop, name=f"ViserTestClient({url})", daemon=True
        )
        self._thread.start()

        try:
            # A browser sends its camera as soon as the canvas exists; this
            # is what makes the server treat the connection as a client.
            self.set_camera(
                position=camera_position,
                look_at=camera_look_at,
                up=camera_up,
                fov=fov,
                image_size=image_size,
            )
            self.wait_for(
                lambda: self._replay_done or self._closed,
                timeout=timeout,
                message="ReplayDoneMessage (end of initial scene replay)",
            )
            if not self._replay_done:
                raise ConnectionRefused(url, None, self._close_reason or "closed before the scene arrived")
        except BaseException:
            self.close()
            raise

    @classmethod
    def connect(
        cls,
        target: Any,
        *,
        timeout: float = DEFAULT_TIMEOUT,
        camera_position: Sequence[float] = (3.0, 3.0, 3.0),
        camera_look_at: Sequence[float] = (0.0, 0.0, 0.0),
        camera_up: Sequence[float] = (0.0, 0.0, 1.0),
        image_size: tuple[int, int] = (640, 480),
        fov: float = float(np.deg2rad(50.0)),
        keep_messages: bool = True,
        strict: bool = True,
        origin: str | None = None,
        headers: dict[str, str] | None = None,
    ) -> ViserTestClient:
        """Connect to a viser server like a freshly opened browser tab.

        Opens the websocket, sends the initial ``ViewerCameraMessage`` (so
        the server registers the connection as a client and runs its
        ``on_client_connect`` callbacks) and blocks until the initial scene
        replay (``ReplayDoneMessage``) has arrived.

        Args:
            target: A port number (``8080``, host 127.0.0.1), a URL
                (``"ws://host:port"``, ``"http://host:port/"``,
                ``"host:port"``), or a ``viser.ViserServer``.
            timeout: Seconds to wait for the connection and the replay.
            camera_position: Initial viewer camera position (world frame).
            camera_look_at: Point the initial camera looks at.
            camera_up: Camera up direction.
            image_size: ``(width, height)`` of the simulated canvas.
            fov: Vertical field of view, radians.
            keep_messages: Keep every received message in :attr:`messages`
                (set False for long benchmarks to save memory; counters
                still work).
            strict: If True, an error while mirroring a message is raised
                by the next :meth:`wait_for`; if False it is only recorded
                in :attr:`errors`.
            origin: The ``Origin`` header to send, as a browser page at that
                origin would (default: none, like a program).
            headers: Extra handshake headers (``Authorization``, ``Cookie``...).
                An access token may also be given in the URL (``?token=...``).

        Raises:
            ConnectionRefused: The server refused the handshake (with its
                reason) or closed before the initial scene arrived.

        Returns:
            The connected client. Use it as a context manager or call
            :meth:`close`.
        """
        return cls(
            cls._url_from_target(target),
            timeout=timeout,
            camera_position=camera_position,
            camera_look_at=camera_look_at,
            camera_up=camera_up,
            image_size=image_size,
            fov=fov,
            keep_messages=keep_messages,
            strict=strict,
            origin=origin,
            headers=headers,
        )

    @staticmethod
    def _url_from_target(target: Any) -> str:
        if hasattr(target, "get_port") and hasattr(target, "get_host"):
            host = target.get_host()
            if host in ("0.0.0.0", "::", ""):
                host = "127.0.0.1"
            return f"ws://{host}:{target.get_port()}"
        if isinstance(target, int):
            return f"ws://127.0.0.1:{target}"
        if isinstance(target, str):
            if target.isdigit():
                return f"ws://127.0.0.1:{target}"
            for prefix, replacement in (("http://", "ws://"), ("https://", "wss://")):
                if target.startswith(prefix):
                    return replacement + target[len(prefix) :]
            if target.startswith(("ws://", "wss://")):
                return target
            return "ws://" + target
        raise TypeError(f"Cannot connect to {target!r}: expected a port, URL or ViserServer.")

    def close(self) -> None:
        """Close the websocket (like closing the browser tab). Idempotent."""
        try:
            self._ws.close()
        except Exception:
            pass
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def __enter__(self) -> ViserTestClient:
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        with self._cond:
            return (
                f"<ViserTestClient {self.url} nodes={len(self._scene)} "
                f"gui={len(self._gui)} bytes={self._bytes_received}"
                f"{' closed' if self._closed else ''}>"
            )

    @property
    def closed(self) -> bool:
        """True once the connection is closed (by us or by the server)."""
        with self._cond:
            return self._closed

    @property
    def close_reason(self) -> str | None:
        """Why the server closed the connection, if it did."""
        with self._cond:
            return self._close_reason

    @property
    def errors(self) -> list[BaseException]:
        """Exceptions raised while mirroring received messages."""
        with self._cond:
            return list(self._errors)

    def _receive_loop(self) -> None:
        try:
            while True:
                frame = self._ws.recv()
                if isinstance(frame, str):
                    frame = frame.encode()
                try:
                    messages = decode_frame(frame, self._decompressor)
                except Exception as exc:
                    with self._cond:
                        self._errors.append(exc)
                        self._bytes_received += len(frame)
                        self._frames_received += 1
                        self._cond.notify_all()
                    continue
                with self._cond:
                    self._bytes_received += len(frame)
                    self._frames_received += 1
                    self._last_frame_time = time.monotonic()
                    for message in messages:
                        self._messages_received += 1
                        if self._keep_messages:
                            self._messages.append(message)
                        try:
                            self._apply(message)
                        except Exception as exc:
                            exc.add_note(f"while applying {message.get('type')}: {message!r:.500}")
                            self._errors.append(exc)
                    self._cond.notify_all()
        except websockets.exceptions.ConnectionClosed as exc:
            reason = None
            if exc.rcvd is not None:
                reason = f"{exc.rcvd.code} {exc.rcvd.reason}".strip()
            with self._cond:
                self._close_reason = reason
        except Exception as exc:  # pragma: no cover - unexpected transport error.
            with self._cond:
                self._errors.append(exc)
                self._close_reason = repr(exc)
        finally:
            with self._cond:
                self._closed = True
                self._cond.notify_all()

    def _apply(self, m: dict[str, Any]) -> None:
        t = m.get("type", "")
        if t in _SCENE_NODE_TYPES or (
            t not in _GUI_COMPONENT_TYPES and "name" in m and "props" in m and "virtual" in m
        ):
            self._add_scene_node(m)
        elif t in _GUI_COMPONENT_TYPES or (
            "uuid" in m and "props" in m and "container_uuid" in m
        ):
            self._gui[m["uuid"]] = GuiElement(
                uuid=m["uuid"],
                type=t,
                container_uuid=m.get("container_uuid"),
                props=dict(m.get("props") or {}),
                value=m.get("value"),
            )
        elif t == "SetPositionMessage":
            self._update_node(m["name"], m.get("owner", ""), position=tuple(m["position"]))
        elif t == "SetOrientationMessage":
            if m["name"] == "":
                self._root_wxyz = tuple(m["wxyz"])  # type: ignore[assignment]
            else:
                self._update_node(m["name"], m.get("owner", ""), wxyz=tuple(m["wxyz"]))
        elif t == "SetSceneNodeVisibilityMessage":
            self._update_node(m["name"], m.get("owner", ""), visible=bool(m["visible"]))
        elif t == "SetSceneNodeClickBindingsMessage":
            self._update_node(
                m["name"], m.get("owner", ""), click_bindings=tuple(m.get("bindings") or ())
            )
        elif t == "SetSceneNodeDragBindingsMessage":
            self._update_node(
                m["name"], m.get("owner", ""), drag_bindings=tuple(m.get("bindings") or ())
            )
        elif t == "SceneNodeUpdateMessage":
            self._update_node(m["name"], m.get("owner", ""), props=m.get("updates") or {})
        elif t == "RemoveSceneNodeMessage":
            self._remove_scene_subtree(m["name"], m.get("owner", ""))
        elif t == "GuiUpdateMessage":
            element = self._gui.get(m["uuid"])
            if element is not None:
                for key, value in (m.get("updates") or {}).items():
                    if key == "value":
                        element.value = value
                    elif key in element.props:
                        element.props[key] = value
        elif t == "GuiRemoveMessage":
            self._gui.pop(m["uuid"], None)
        elif t == "ResetGuiMessage":
            self._gui.clear()
        elif t == "GuiModalMessage":
            self._modals[m["uuid"]] = {"title": m.get("title"), "order": m.get("order")}
        elif t == "GuiCloseModalMessage":
            self._modals.pop(m["uuid"], None)
        elif t == "RegisterCommandMessage":
            self._commands[m["uuid"]] = dict(m.get("props") or {})
        elif t == "CommandUpdateMessage":
            if m["uuid"] in self._commands:
                self._commands[m["uuid"]].update(m.get("updates") or {})
        elif t == "RemoveCommandMessage":
            self._commands.pop(m["uuid"], None)
        elif t in ("NotificationShowMessage", "NotificationUpdateMessage"):
            props = m.get("props") or {}
            self._notifications[m["uuid"]] = Notification(
                uuid=m["uuid"],
                title=props.get("title", ""),
                body=props.get("body", ""),
                color=props.get("color"),
                loading=bool(props.get("loading", False)),
                with_close_button=bool(props.get("with_close_button", True)),
                auto_close_seconds=props.get("auto_close_seconds"),
            )
        elif t == "RemoveNotificationMessage":
            if m["uuid"] in self._notifications:
                self._notifications[m["uuid"]].removed = True
        elif t == "FileTransferStartDownload":
            self._downloads[m["transfer_uuid"]] = FileDownload(
                transfer_uuid=m["transfer_uuid"],
                filename=m["filename"],
                mime_type=m.get("mime_type", ""),
                size_bytes=int(m["size_bytes"]),
                save_immediately=bool(m.get("save_immediately", False)),
            )
        elif t == "FileTransferPart":
            download = self._downloads.get(m["transfer_uuid"])
            if download is not None:
                if m["part_index"] != len(download.parts):
                    raise ValueError(
                        f"download {download.filename!r}: part {m['part_index']} arrived "
                        f"out of order (expected {len(download.parts)})"
                    )
                download.parts.append(bytes(m["content"]))
        elif t == "FileTransferPartAck":
            self._upload_acks[m["transfer_uuid"]] = (
                int(m["transferred_bytes"]),
                int(m["total_bytes"]),
            )
        elif t == "ReplayDoneMessage":
            self._replay_done = True

    def wait_for(
        self,
        predicate: Callable[..., Any],
        timeout: float = 30.0,
        message: str | None = None,
    ) -> Any:
        """Block until ``predicate`` returns something truthy; return it.

        The predicate is re-evaluated every time a frame arrives, while the
        mirror is locked (so it sees a consistent state; keep it quick). It
        may take no argument or the client as its only argument. A
        ``LookupError`` (``KeyError``, missing label...) raised by the
        predicate counts as "not yet".

        Example::

            client.click_button("Add module")
            client.wait_for(lambda: client.has_scene_node("/design/m1"))
            slider = client.wait_for(lambda c: c.gui_by_label("Joint 1"))

        Args:
            predicate: Callable evaluated on the mirrored state.
            timeout: Seconds before giving up.
            message: Description of what is awaited, for the error message.

        Returns:
            The predicate's (truthy) return value.

        Raises:
            TimeoutError: The predicate was not satisfied in time.
            ConnectionError: The connection closed before it was satisfied.
            RuntimeError: Mirroring a received message failed (strict mode).
        """
        try:
            takes_client = len(inspect.signature(predicate).parameters) >= 1
        except (TypeError, ValueError):
            takes_client = False
        deadline = time.monotonic() + timeout
        last_lookup_error: LookupError | None = None
        with self._cond:
            while True:
                self._raise_errors()
                try:
                    result = predicate(self) if takes_client else predicate()
                except LookupError as exc:
                    last_lookup_error = exc
                    result = None
                if result:
                    return result
                if self._closed:
                    raise ConnectionError(
                        f"connection closed ({self._close_reason or 'no reason'}) while "
                        f"waiting for {message or predicate}"
                    ) from last_lookup_error
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(
                        f"timed out after {timeout:.1f}s waiting for {message or predicate}"
                    ) from last_lookup_error
                self._cond.wait(remaining)

    def _raise_errors(self) -> None:
        if self._strict and self._errors:
            error = self._errors[0]
            raise RuntimeError(
                f"ViserTestClient failed to mirror a server message: {error!r}"
            ) from error

    def wait_idle(self, quiet: float = 0.2, timeout: float = 30.0) -> None:
        """Block until no frame has arrived for ``quiet`` seconds.

        Useful after an action whose effect you cannot name in advance
        (e.g. "whatever the server sends in response to this click"), or to
        let ``on_client_connect`` callbacks finish. Prefer :meth:`wait_for`
        when you know what to expect: it is faster and not timing-based.

        Raises:
            TimeoutError: The server kept sending for ``timeout`` seconds.
        """
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                self._raise_errors()
                now = time.monotonic()
                idle_for = now - self._last_frame_time
                if idle_for >= quiet or self._closed:
                    return
                if now >= deadline:
                    raise TimeoutError(f"server did not go quiet for {quiet}s within {timeout}s")
                self._cond.wait(min(quiet - idle_for, deadline - now))

    @property
    def messages(self) -> list[dict[str, Any]]:
        """Every decoded message received so far (if ``keep_messages``)."""
        with self._cond:
            return list(self._messages)

    def messages_of_type(self, type: str) -> list[dict[str, Any]]:
        """Received messages whose ``"type"`` is ``type``."""
        with self._cond:
            return [m for m in self._messages if m.get("type") == type]

    @property
    def bytes_received(self) -> int:
        """Total websocket payload bytes received (including the replay)."""
        with self._cond:
            return self._bytes_received

    @property
    def frames_received(self) -> int:
        """Number of websocket frames received."""
        with self._cond:
            return self._frames_received

    @property
    def messages_received(self) -> int:
        """Number of messages received (also counted if not kept)."""
        with self._cond:
            return self._messages_received

    def mark(self) -> ByteMark:
        """Remember the current position in the received stream.

        Example::

            mark = client.mark()
            client.set_gui_value("Joint 1", 0.5)
            client.wait_for(...)
            print(client.bytes_since(mark), "bytes for one slider move")
        """
        with self._cond:
            return ByteMark(
                self._bytes_received,
                self._frames_received,
                self._messages_received,
                time.monotonic(),
            )

    def bytes_since(self, mark: ByteMark) -> int:
        """Bytes received since ``mark``."""
        with self._cond:
            return self._bytes_received - mark.bytes_received

    def frames_since(self, mark: ByteMark) -> int:
        """Frames received since ``mark``."""
        with self._cond:
            return self._frames_received - mark.frames_received

    def messages_since(self, mark: ByteMark) -> list[dict[str, Any]]:
        """Messages received since ``mark`` (needs ``keep_messages``)."""
        with self._cond:
            skip = mark.messages_received - (self._messages_received - len(self._messages))
            return list(self._messages[max(skip, 0) :])

    def send_message(self, message: dict[str, Any]) -> None:
        """Send a raw client -> server message (a dict with ``"type"``).

        Escape hatch for messages without a dedicated helper; the fields
        must match the dataclass of that name in ``viser._messages``.
        """
        if "type" not in message:
            raise ValueError("message needs a 'type' field")
        data = msgspec.msgpack.encode(_to_wire(message))
        with self._send_lock:
            if self._closed:  # Plain read: never take the mirror lock here.
                raise ConnectionError(f"connection closed ({self._close_reason})")
            self._ws.send(data)

    def set_camera(
        self,
        position: Sequence[float] | None = None,
        look_at: Sequence[float] | None = None,
        up: Sequence[float] | None = None,
        *,
        wxyz: Sequence[float] | None = None,
        fov: float | None = None,
        image_size: tuple[int, int] | None = None,
        near: float = 0.01,
        far: float = 1000.0,
    ) -> None:
        """Move the simulated viewer camera (sends ``ViewerCameraMessage``,
        as the browser does when the user orbits). Unspecified fields keep
        their previous values. ``wxyz`` (OpenCV camera convention) defaults
        to looking from ``position`` at ``look_at``."""
        previous = self._camera or {
            "position": tuple(self._camera_defaults["position"]),
            "look_at": tuple(self._camera_defaults["look_at"]),
            "up_direction": tuple(self._camera_defaults["up"]),
            "fov": self._camera_defaults["fov"],
            "image_width": self._camera_defaults["image_size"][0],
            "image_height": self._camera_defaults["image_size"][1],
        }
        position = tuple(float(v) for v in (position if position is not None else previous["position"]))
        look_at = tuple(float(v) for v in (look_at if look_at is not None else previous["look_at"]))
        up = tuple(float(v) for v in (up if up is not None else previous["up_direction"]))
        width, height = image_size or (previous["image_width"], previous["image_height"])
        camera = {
            "type": "ViewerCameraMessage",
            "wxyz": tuple(float(v) for v in wxyz) if wxyz is not None else look_at_wxyz(position, look_at, up),
            "position": position,
            "fov": float(fov if fov is not None else previous["fov"]),
            "near": float(near),
            "far": float(far),
            "image_height": int(height),
            "image_width": int(width),
            "look_at": look_at,
            "up_direction": up,
        }
        self._camera = camera
        self.send_message(camera)

    @property
    def camera(self) -> dict[str, Any]:
        """The last ``ViewerCameraMessage`` this client sent."""
        return dict(self._camera)
