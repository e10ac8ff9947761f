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

import copy
import dataclasses
import difflib
import inspect
import mimetypes
import re
import threading
import time
import uuid as _uuid_module
from typing import Any, Callable, Sequence

import msgspec.msgpack
import numpy as np
import websockets.exceptions
import zstandard
from websockets.sync.client import ClientConnection
from websockets.sync.client import connect as _ws_connect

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

class ConnectionRefused(ConnectionError):
    """The server refused the websocket (an HTTP status instead of the
    handshake, or a close before the scene arrived), with its reason."""

    def __init__(self, url: str, status: int | None, reason: str):
        super().__init__(f"{url}: the server refused the connection"
                         + (f" (HTTP {status})" if status is not None else "") + f": {reason}")
        self.url = url
        self.status = status
        self.reason = reason


_UPLOAD_CHUNK_SIZE = 512 * 1024
"""Chunk size the browser uses for file uploads (``UploadButton.tsx``)."""


# ---------------------------------------------------------------------------
# Wire format helpers.
# ---------------------------------------------------------------------------


def _viser_version() -> str:
    import viser

    return viser.__version__


def _resolve_binary_placeholders(
    obj: Any, frame: bytes, offsets: Sequence[int], lengths: Sequence[int]
) -> Any:
    """Replace ``{"__binary_index": i, "dtype": ...}`` placeholders by flat,
    read-only numpy arrays viewing ``frame`` (the same thing the browser's
    ``BinaryMessageDecode.ts`` does with typed arrays)."""
    if isinstance(obj, dict):
        if "__binary_index" in obj and "dtype" in obj:
            index = obj["__binary_index"]
            dtype = np.dtype(obj["dtype"])
            nbytes = lengths[index]
            return np.frombuffer(
                frame, dtype=dtype, count=nbytes // dtype.itemsize, offset=offsets[index]
            )
        for key, value in obj.items():
            if isinstance(value, (dict, list)):
                obj[key] = _resolve_binary_placeholders(value, frame, offsets, lengths)
        return obj
    if isinstance(obj, list):
        for i, value in enumerate(obj):
            if isinstance(value, (dict, list)):
                obj[i] = _resolve_binary_placeholders(value, frame, offsets, lengths)
        return obj
    return obj


def decode_frame(
    frame: bytes, decompressor: zstandard.ZstdDecompressor | None = None
) -> list[dict[str, Any]]:
    """Decode one server -> client websocket frame into its messages.

    Each message is a dict with a ``"type"`` key (the viser message class
    name) and the message's fields. Tuples arrive as lists; numpy arrays
    are returned as flat, read-only arrays of the transmitted dtype
    (reshape them yourself, e.g. ``props["vertices"].reshape(-1, 3)``).

    Args:
        frame: The raw bytes of one binary websocket frame.
        decompressor: Optional reusable ``zstandard.ZstdDecompressor``.

    Returns:
        The list of decoded messages, in the order the server sent them.
    """
    if len(frame) < 16:
        raise ValueError(f"viser frame too short ({len(frame)} bytes)")
    decompressed_size = int.from_bytes(frame[0:8], "little")
    compressed_size = int.from_bytes(frame[8:16], "little")
    if decompressor is None:
        decompressor = zstandard.ZstdDecompressor()
    inner = decompressor.decompress(
        frame[16 : 16 + compressed_size], max_output_size=decompressed_size
    )
    payload = msgspec.msgpack.decode(inner)
    messages: list[dict[str, Any]] = list(payload.get("messages", ()))
    lengths = list(payload.get("binaryBufferLengths") or ())
    if lengths:
        offsets = []
        offset = 16 + compressed_size
        for length in lengths:
            offset += (8 - offset % 8) % 8
            offsets.append(offset)
            offset += length
        if offset > len(frame):
            raise ValueError(
                f"viser frame truncated: buffers need {offset} bytes, got {len(frame)}"
            )
        for message in messages:
            _resolve_binary_placeholders(message, frame, offsets, lengths)
    return messages


def _to_wire(value: Any) -> Any:
    """Convert a Python value into something msgpack can encode the way the
    browser would send it (numpy arrays/scalars to lists/numbers)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_to_wire(v) for v in value]
    if isinstance(value, dict):
        return {k: _to_wire(v) for k, v in value.items()}
    return value


# ---------------------------------------------------------------------------
# Small rotation helpers (viser convention: quaternions are (w, x, y, z)).
# ---------------------------------------------------------------------------


def _wxyz_to_matrix(wxyz: Sequence[float]) -> np.ndarray:
    w, x, y, z = (float(v) for v in wxyz)
    norm = np.sqrt(w * w + x * x + y * y + z * z)
    if norm == 0.0:
        return np.eye(3)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _matrix_to_wxyz(R: np.ndarray) -> tuple[float, float, float, float]:
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s
    q = np.array([w, x, y, z])
    q /= np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def look_at_wxyz(
    position: Sequence[float],
    look_at: Sequence[float],
    up_direction: Sequence[float] = (0.0, 0.0, 1.0),
) -> tuple[float, float, float, float]:
    """Orientation (wxyz) of a camera at ``position`` looking at ``look_at``.

    Uses viser's camera convention (OpenCV: +X right, +Y down, +Z forward),
    i.e. the quaternion of ``T_world_camera`` that ``ViewerCameraMessage``
    carries.
    """
    p = np.asarray(position, dtype=float)
    forward = np.asarray(look_at, dtype=float) - p
    if np.linalg.norm(forward) < 1e-12:
        forward = np.array([0.0, 0.0, -1.0])
    forward /= np.linalg.norm(forward)
    up = np.asarray(up_direction, dtype=float)
    down = -up + np.dot(up, forward) * forward
    if np.linalg.norm(down) < 1e-9:  # up is parallel to the view direction.
        helper = np.array([1.0, 0.0, 0.0]) if abs(forward[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        down = np.cross(forward, helper)
    down /= np.linalg.norm(down)
    right = np.cross(down, forward)
    return _matrix_to_wxyz(np.stack([right, down, forward], axis=1))


def _pose_matrix(wxyz: Sequence[float], position: Sequence[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _wxyz_to_matrix(wxyz)
    T[:3, 3] = np.asarray(position, dtype=float)
    return T


def _parent_name(name: str) -> str:
    return name.rsplit("/", 1)[0] if "/" in name else ""


def _ancestor_chain(name: str) -> list[str]:
    """``"/a/b/c"`` -> ``["/a", "/a/b", "/a/b/c"]`` (root excluded)."""
    parts = [p for p in name.split("/") if p]
    return ["/" + "/".join(parts[: i + 1]) for i in range(len(parts))]


def _camel_to_snake(text: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", text).lower()


# ---------------------------------------------------------------------------
# Mirrored state.
# ---------------------------------------------------------------------------


@dataclasses.dataclass
class SceneNode:
    """One scene node as the browser would display it.

    Poses are *local* (relative to the parent node in the ``/a/b/c`` name
    tree); use :meth:`ViserTestClient.world_transform` for world poses.
    """

    name: str
    """Scene-tree name, e.g. ``"/design/m3/base"``."""
    type: str
    """Message type that created the node, e.g. ``"FrameMessage"``,
    ``"BoxMessage"``, ``"MeshMessage"``, ``"GlbMessage"``."""
    props: dict[str, Any]
    """Node properties (after any ``SceneNodeUpdateMessage``). Numpy arrays
    (mesh vertices, point positions...) are flat arrays of their wire dtype."""
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Local position."""
    wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    """Local orientation quaternion (w, x, y, z)."""
    visible: bool = True
    """The node's own visibility flag (see also
    :meth:`ViserTestClient.is_visible`, which includes ancestors)."""
    owner: str = ""
    """``""`` for ``server.scene`` nodes, a client id for ``client.scene``."""
    virtual: bool = False
    """True for intermediate frames the server created implicitly (adding
    ``/a/b/c`` without ``/a/b`` creates a virtual ``/a/b``)."""
    click_bindings: tuple[dict[str, Any], ...] = ()
    """``({"button": "left", "modifier": None}, ...)``; non-empty when the
    node has ``on_click`` callbacks."""
    drag_bindings: tuple[dict[str, Any], ...] = ()
    """Drag input bindings (non-empty when the node has drag callbacks)."""

    @property
    def clickable(self) -> bool:
        """Whether a browser would send clicks on this node."""
        return len(self.click_bindings) > 0

    @property
    def local_transform(self) -> np.ndarray:
        """4x4 homogeneous transform of the node relative to its parent."""
        return _pose_matrix(self.wxyz, self.position)

    def _snapshot(self) -> SceneNode:
        out = copy.copy(self)
        out.props = dict(self.props)
        return out


@dataclasses.dataclass
class _SceneEntry:
    effective: SceneNode
    shadowed: SceneNode | None = None


def _variant_rank(node: SceneNode) -> int:
    # Display rule from the browser's SceneTreeState.ts:
    # real client > real broadcast > virtual client > virtual broadcast.
    return (0 if node.virtual else 2) + (1 if node.owner != "" else 0)


@dataclasses.dataclass
class GuiElement:
    """One GUI element (input, button, folder, markdown, ...)."""

    uuid: str
    """Element id (``handle.id`` on the server side)."""
    type: str
    """Message type, e.g. ``"GuiButtonMessage"``, ``"GuiSliderMessage"``."""
    container_uuid: str | None
    """Id of the containing folder/tab/modal (``"root"`` for top level)."""
    props: dict[str, Any]
    """Current properties (label, hint, visible, disabled, min, max, ...)."""
    value: Any = None
    """Current value for inputs (None for elements without a value). Tuples
    arrive as lists."""

    @property
    def kind(self) -> str:
        """Short snake-case type: ``"button"``, ``"slider"``,
        ``"upload_button"``, ``"markdown"``, ``"folder"``..."""
        name = self.type
        if name.startswith("Gui"):
            name = name[3:]
        if name.endswith("Message"):
            name = name[: -len("Message")]
        return _camel_to_snake(name)

    @property
    def label(self) -> str | None:
        """The element's label (None for elements without one)."""
        return self.props.get("label")

    @property
    def content(self) -> str | None:
        """Text content of markdown/HTML elements (None otherwise)."""
        if "_markdown" in self.props:
            return self.props["_markdown"]
        if self.type == "GuiHtmlMessage":
            return self.props.get("content")
        return None

    @property
    def visible(self) -> bool:
        return bool(self.props.get("visible", True))

    @property
    def disabled(self) -> bool:
        return bool(self.props.get("disabled", False))

    def _snapshot(self) -> GuiElement:
        out = copy.copy(self)
        out.props = dict(self.props)
        return out


@dataclasses.dataclass
class Notification:
    """A toast notification (``client.add_notification(...)``)."""

    uuid: str
    title: str
    body: str
    color: Any = None
    """A color name (``"red"``...), an RGB tuple as a list, or None."""
    loading: bool = False
    with_close_button: bool = True
    auto_close_seconds: float | None = None
    removed: bool = False
    """True once the server removed it (``handle.remove()``). Auto-close
    timers and the user's close button are not simulated."""


@dataclasses.dataclass
class FileDownload:
    """A file sent by ``client.send_file_download(...)``."""

    transfer_uuid: str
    filename: str
    mime_type: str
    size_bytes: int
    save_immediately: bool
    parts: list[bytes] = dataclasses.field(default_factory=list)

    @property
    def received_bytes(self) -> int:
        return sum(len(p) for p in self.parts)

    @property
    def complete(self) -> bool:
        """All announced bytes have arrived."""
        return self.received_bytes >= self.size_bytes

    @property
    def content(self) -> bytes:
        """The file contents received so far (all of it once complete)."""
        return b"".join(self.parts)


@dataclasses.dataclass(frozen=True)
class ByteMark:
    """A point in the received stream, from :meth:`ViserTestClient.mark`."""

    bytes_received: int
    frames_received: int
    messages_received: int
    time: float


# ---------------------------------------------------------------------------
# The client.
# ---------------------------------------------------------------------------


def _message_type_sets() -> tuple[frozenset[str], frozenset[str]]:
    """Names of scene-node and GUI-component creation messages."""
    try:
        from viser import _messages as vm

        scene = frozenset(c.__name__ for c in vm._CreateSceneNodeMessage.get_subclasses())
        gui = frozenset(c.__name__ for c in vm._CreateGuiComponentMessage.get_subclasses())
        return scene, gui
    except Exception:  # pragma: no cover - viser internals moved.
        return frozenset(), frozenset()


_SCENE_NODE_TYPES, _GUI_COMPONENT_TYPES = _message_type_sets()


class ViserTestClient:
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

    DEFAULT_TIMEOUT = 10.0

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

    # ------------------------------------------------------------------ setup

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

    # -------------------------------------------------------------- receiving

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
        # Everything else (camera, theme, panels, lights...) is kept only in
        # the raw message list.

    # Scene mirroring, following the browser's SceneTreeState.ts.

    def _add_scene_node(self, m: dict[str, Any]) -> None:
        name = m["name"]
        node = SceneNode(
            name=name,
            type=m["type"],
            props=dict(m.get("props") or {}),
            owner=m.get("owner", "") or "",
            virtual=bool(m.get("virtual", False)),
        )
        entry = self._scene.get(name)
        if entry is None:
            pending = self._pending_pose.pop(name, None)
            if pending:
                node.position = pending.get("position", node.position)
                node.wxyz = pending.get("wxyz", node.wxyz)
            self._scene[name] = _SceneEntry(node)
        elif entry.effective.owner == node.owner:
            # Same-scope replacement: pose, visibility and bindings carry over.
            current = entry.effective
            node.position, node.wxyz, node.visible = current.position, current.wxyz, current.visible
            node.click_bindings, node.drag_bindings = current.click_bindings, current.drag_bindings
            entry.effective = node
        elif _variant_rank(node) >= _variant_rank(entry.effective):
            # The other scope's variant is shadowed; the new one starts fresh.
            entry.shadowed = entry.effective
            entry.effective = node
        else:
            entry.shadowed = node

    def _update_node(self, name: str, owner: str, **updates: Any) -> None:
        entry = self._scene.get(name)
        if entry is None:
            # The browser keeps poses of not-yet-created nodes.
            if "position" in updates or "wxyz" in updates:
                pending = self._pending_pose.setdefault(name, {})
                pending.update({k: updates[k] for k in ("position", "wxyz") if k in updates})
            return
        if entry.effective.owner == owner:
            target = entry.effective
        elif entry.shadowed is not None and entry.shadowed.owner == owner:
            target = entry.shadowed
        else:
            return
        props = updates.pop("props", None)
        if props:
            target.props.update(props)
        for key, value in updates.items():
            setattr(target, key, value)

    def _children(self, name: str) -> list[str]:
        return [n for n in self._scene if n != name and _parent_name(n) == name]

    def _remove_scene_subtree(self, name: str, owner: str) -> None:
        if name not in self._scene:
            return
        names: list[str] = []

        def collect(n: str) -> None:
            names.append(n)
            for child in self._children(n):
                collect(child)

        collect(name)
        for n in names:
            entry = self._scene.get(n)
            if entry is None:
                continue
            if entry.effective.owner == owner:
                shadowed = entry.shadowed
                if shadowed is None:
                    del self._scene[n]
                    continue
                if shadowed.virtual:
                    # A promoted virtual anchor keeps the departing pose.
                    shadowed.position = entry.effective.position
                    shadowed.wxyz = entry.effective.wxyz
                    shadowed.visible = True
                self._scene[n] = _SceneEntry(shadowed)
            elif entry.shadowed is not None and entry.shadowed.owner == owner:
                entry.shadowed = None

    # ---------------------------------------------------------------- waiting

    def wait_for(
        self,
        predicate: Callable[..., Any],
        timeout: float = 5.0,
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

    def wait_idle(self, quiet: float = 0.2, timeout: float = 5.0) -> None:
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

    # ---------------------------------------------------------- scene lookups

    def has_scene_node(self, name: str) -> bool:
        """Whether a scene node called ``name`` is currently displayed."""
        with self._cond:
            return name in self._scene

    def scene_node(self, name: str) -> SceneNode:
        """Snapshot of the displayed scene node called ``name``.

        Raises:
            KeyError: No such node (the message lists similar names).
        """
        with self._cond:
            entry = self._scene.get(name)
            if entry is None:
                parent = _parent_name(name)
                siblings = sorted(n for n in self._scene if _parent_name(n) == parent)
                raise KeyError(
                    f"no scene node {name!r}; nodes under {parent or '/'!r}: {siblings[:30]}"
                    f"{' ...' if len(siblings) > 30 else ''}"
                )
            return entry.effective._snapshot()

    def scene_names(self, prefix: str = "/") -> list[str]:
        """Sorted names of displayed scene nodes in the subtree ``prefix``.

        ``scene_names("/design")`` returns ``"/design"`` and every
        ``"/design/..."`` node, but not ``"/designer"``. The default
        returns every node.
        """
        base = prefix.rstrip("/")
        with self._cond:
            if base == "":
                return sorted(self._scene)
            return sorted(n for n in self._scene if n == base or n.startswith(base + "/"))

    def scene_nodes(self, prefix: str = "/") -> list[SceneNode]:
        """Snapshots of the nodes returned by :meth:`scene_names`."""
        with self._cond:
            return [self._scene[n].effective._snapshot() for n in self.scene_names(prefix)]

    def world_transform(self, name: str) -> np.ndarray:
        """4x4 world pose of a scene node.

        Composes the local poses along the name tree (``/a``, ``/a/b``,
        ``/a/b/c``), exactly as the browser parents three.js objects. The
        result is in viser's world frame (the root's display rotation set
        by ``set_up_direction`` is not included). Node ``scale`` props only
        scale the node's own geometry and are not included either.

        Raises:
            KeyError: The node does not exist.
        """
        with self._cond:
            if name not in self._scene:
                self.scene_node(name)  # Raises a helpful KeyError.
            T = np.eye(4)
            for ancestor in _ancestor_chain(name):
                entry = self._scene.get(ancestor)
                if entry is not None:
                    T = T @ entry.effective.local_transform
            return T

    def world_position(self, name: str) -> np.ndarray:
        """World position (3,) of a scene node; see :meth:`world_transform`."""
        return self.world_transform(name)[:3, 3].copy()

    def world_wxyz(self, name: str) -> tuple[float, float, float, float]:
        """World orientation quaternion (w, x, y, z) of a scene node."""
        return _matrix_to_wxyz(self.world_transform(name)[:3, :3])

    def is_visible(self, name: str) -> bool:
        """Whether a node is shown: its own flag and all its ancestors'."""
        with self._cond:
            if name not in self._scene:
                self.scene_node(name)
            for ancestor in _ancestor_chain(name):
                entry = self._scene.get(ancestor)
                if entry is not None and not entry.effective.visible:
                    return False
            return True

    @property
    def root_wxyz(self) -> tuple[float, float, float, float]:
        """Orientation of the scene root (set by ``scene.set_up_direction``)."""
        with self._cond:
            return self._root_wxyz

    # ------------------------------------------------------------ GUI lookups

    def gui_elements(self, type: str | None = None) -> list[GuiElement]:
        """Snapshots of all GUI elements, in creation order.

        Args:
            type: Optional filter: a message type (``"GuiSliderMessage"``)
                or a short kind (``"slider"``, ``"button"``, ``"markdown"``).
        """
        with self._cond:
            return [
                e._snapshot()
                for e in self._gui.values()
                if type is None or type in (e.type, e.kind)
            ]

    def gui(self, uuid: str) -> GuiElement:
        """Snapshot of the GUI element with id ``uuid`` (``handle.id``)."""
        with self._cond:
            if uuid not in self._gui:
                raise KeyError(f"no GUI element with id {uuid!r}")
            return self._gui[uuid]._snapshot()

    def _descends_from(self, element: GuiElement, container_uuid: str) -> bool:
        seen = set()
        current: str | None = element.container_uuid
        while current is not None and current not in seen:
            if current == container_uuid:
                return True
            seen.add(current)
            parent = self._gui.get(current)
            current = parent.container_uuid if parent is not None else None
        return False

    def gui_all_by_label(
        self, label: str, *, type: str | None = None, folder: str | None = None
    ) -> list[GuiElement]:
        """All GUI elements whose label is ``label`` (creation order).

        Args:
            label: Exact label text.
            type: Optional type/kind filter (see :meth:`gui_elements`).
            folder: Only elements inside the folder (or tab group, modal...)
                with this label, at any depth.
        """
        with self._cond:
            candidates = [
                e
                for e in self._gui.values()
                if e.label == label and (type is None or type in (e.type, e.kind))
            ]
            if folder is not None:
                folders = [e.uuid for e in self._gui.values() if e.label == folder]
                candidates = [
                    e for e in candidates if any(self._descends_from(e, f) for f in folders)
                ]
            return [e._snapshot() for e in candidates]

    def gui_by_label(
        self, label: str, *, type: str | None = None, folder: str | None = None
    ) -> GuiElement:
        """The unique GUI element labelled ``label``.

        Args:
            label: Exact label text.
            type: Optional type/kind filter, e.g. ``"button"``.
            folder: Only search inside the folder with this label.

        Raises:
            KeyError: No element has this label (the message lists the
                available labels) or several do (narrow with ``type=`` or
                ``folder=``, or use :meth:`gui_all_by_label`).
        """
        with self._cond:
            matches = self.gui_all_by_label(label, type=type, folder=folder)
            if len(matches) == 1:
                return matches[0]
            if not matches:
                available = sorted({e.label for e in self._gui.values() if e.label})
                close = difflib.get_close_matches(label, available, n=8, cutoff=0.5)
                hint = (f"closest labels: {close}" if close else f"labels include {available[:8]}")
                raise KeyError(
                    f"no GUI element labelled {label!r}"
                    f"{f' of type {type!r}' if type else ''}"
                    f"{f' in folder {folder!r}' if folder else ''}; {hint} ({len(available)} labels in all)"
                )
            raise KeyError(
                f"{len(matches)} GUI elements are labelled {label!r}: "
                f"{[(e.kind, e.uuid) for e in matches]}; pass type=, folder= or an id"
            )

    def _resolve_gui(self, label_or_id: str | GuiElement, type: str | None = None) -> GuiElement:
        if isinstance(label_or_id, GuiElement):
            label_or_id = label_or_id.uuid
        with self._cond:
            if label_or_id in self._gui:
                return self._gui[label_or_id]._snapshot()
            return self.gui_by_label(label_or_id, type=type)

    def gui_value(self, label_or_id: str) -> Any:
        """Current value of a GUI input, by label or id."""
        return self._resolve_gui(label_or_id).value

    def markdown_contents(self) -> list[str]:
        """Source text of every markdown element, in creation order."""
        with self._cond:
            return [e.props["_markdown"] for e in self._gui.values() if "_markdown" in e.props]

    def gui_is_shown(self, label_or_id: str) -> bool:
        """Whether an element and all its containers are visible."""
        with self._cond:
            element = self._resolve_gui(label_or_id)
            return self._is_shown(element)

    def _is_shown(self, element: GuiElement) -> bool:
        seen = set()
        current: GuiElement | None = element
        while current is not None and current.uuid not in seen:
            if not current.visible:
                return False
            seen.add(current.uuid)
            current = self._gui.get(current.container_uuid or "")
        return True

    @property
    def modals(self) -> dict[str, str | None]:
        """Open modals: ``{uuid: title}``."""
        with self._cond:
            return {k: v.get("title") for k, v in self._modals.items()}

    @property
    def commands(self) -> dict[str, dict[str, Any]]:
        """Registered command-palette commands: ``{uuid: props}``."""
        with self._cond:
            return {k: dict(v) for k, v in self._commands.items()}

    # ------------------------------------------------ notifications/downloads

    @property
    def notifications(self) -> list[Notification]:
        """Notifications currently shown (not removed by the server)."""
        with self._cond:
            return [copy.copy(n) for n in self._notifications.values() if not n.removed]

    @property
    def all_notifications(self) -> list[Notification]:
        """Every notification received, including removed ones."""
        with self._cond:
            return [copy.copy(n) for n in self._notifications.values()]

    def wait_for_notification(
        self,
        title: str | None = None,
        *,
        body_contains: str | None = None,
        timeout: float = 5.0,
    ) -> Notification:
        """Wait for a notification matching ``title`` / ``body_contains``
        (substring) and return it. Already-received ones match too."""

        def find() -> Notification | None:
            for n in self._notifications.values():
                if (title is None or n.title == title) and (
                    body_contains is None or body_contains in n.body
                ):
                    return copy.copy(n)
            return None

        return self.wait_for(find, timeout, message=f"notification title={title!r}")

    @property
    def downloads(self) -> list[FileDownload]:
        """Completed file downloads, in the order they started."""
        with self._cond:
            return [copy.deepcopy(d) for d in self._downloads.values() if d.complete]

    def wait_for_download(self, filename: str | None = None, timeout: float = 5.0) -> FileDownload:
        """Wait until a download (optionally with this filename) is complete
        and return it. Already-completed downloads match too."""

        def find() -> FileDownload | None:
            for d in self._downloads.values():
                if d.complete and (filename is None or d.filename == filename):
                    return copy.deepcopy(d)
            return None

        return self.wait_for(find, timeout, message=f"download {filename or '(any)'}")

    # ------------------------------------------------------- raw / benchmarks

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

    # ---------------------------------------------------------------- actions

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

    def _check_interactive(self, element: GuiElement, force: bool) -> None:
        if force:
            return
        with self._cond:
            if element.disabled:
                raise RuntimeError(
                    f"GUI element {element.label or element.uuid!r} is disabled; a user "
                    "could not use it (pass force=True to send anyway)"
                )
            if not self._is_shown(element):
                raise RuntimeError(
                    f"GUI element {element.label or element.uuid!r} is hidden; a user "
                    "could not use it (pass force=True to send anyway)"
                )

    def set_gui_value(self, label_or_id: str | GuiElement, value: Any, *, force: bool = False) -> None:
        """Set an input's value as a user would (slider, number, text,
        checkbox, dropdown, vector, RGB, button group...).

        Sends ``GuiUpdateMessage {uuid, updates: {"value": value}}`` and
        updates the local mirror immediately, like the browser (the server
        echoes the change to *other* clients only). The server casts the
        value to the input's Python type and fires ``on_update`` callbacks
        if it changed. No client-side clamping or validation is done.

        Args:
            label_or_id: Element label (must be unique) or id.
            value: The new value (tuples/arrays are sent as lists).
            force: Send even if the element is disabled or hidden.
        """
        element = self._resolve_gui(label_or_id)
        if element.kind == "button":
            raise TypeError(f"{element.label!r} is a button: use click_button()")
        if element.kind == "upload_button":
            raise TypeError(f"{element.label!r} is an upload button: use upload_file()")
        self._check_interactive(element, force)
        wire_value = _to_wire(value)
        with self._cond:
            live = self._gui.get(element.uuid)
            if live is not None:
                live.value = wire_value
            self._cond.notify_all()
        self.send_message(
            {"type": "GuiUpdateMessage", "uuid": element.uuid, "updates": {"value": wire_value}}
        )

    def click_button(self, label_or_id: str | GuiElement, *, force: bool = False) -> None:
        """Click a GUI button (sends ``GuiUpdateMessage {value: True}`` like
        the browser); the server then runs its ``on_click`` callbacks.

        Args:
            label_or_id: Button label (must be unique among buttons) or id.
            force: Click even if the button is disabled or hidden.
        """
        if isinstance(label_or_id, str) and not self._has_gui_id(label_or_id):
            element = self.gui_by_label(label_or_id, type="button")
        else:
            element = self._resolve_gui(label_or_id)
        if element.kind != "button":
            raise TypeError(f"{element.label!r} is a {element.kind}, not a button")
        self._check_interactive(element, force)
        self.send_message(
            {"type": "GuiUpdateMessage", "uuid": element.uuid, "updates": {"value": True}}
        )

    def _has_gui_id(self, uuid: str) -> bool:
        with self._cond:
            return uuid in self._gui

    def upload_file(
        self,
        label_or_id: str | GuiElement,
        filename: str,
        content: bytes,
        *,
        mime_type: str | None = None,
        chunk_size: int = _UPLOAD_CHUNK_SIZE,
        wait: bool = True,
        timeout: float = 10.0,
        force: bool = False,
    ) -> str:
        """Upload a file through an upload button, like picking a file.

        Sends ``FileTransferStartUpload`` then one ``FileTransferPart`` per
        ``chunk_size`` bytes (512 KiB, as the browser). With ``wait=True``,
        blocks until the server acknowledged every byte
        (``FileTransferPartAck``); the button's ``on_upload`` callbacks then
        run on the server's thread pool, so wait for their effect too.

        Args:
            label_or_id: Upload button label or id.
            filename: File name reported to the server.
            content: File contents.
            mime_type: Defaults to a guess from ``filename`` (``""`` if
                unknown, as browsers do).
            chunk_size: Bytes per part.
            wait: Wait for the server's final acknowledgement.
            timeout: Seconds to wait for it.
            force: Upload even if the button is disabled or hidden.

        Returns:
            The transfer id.
        """
        if isinstance(label_or_id, str) and not self._has_gui_id(label_or_id):
            element = self.gui_by_label(label_or_id, type="upload_button")
        else:
            element = self._resolve_gui(label_or_id)
        if element.kind != "upload_button":
            raise TypeError(f"{element.label!r} is a {element.kind}, not an upload button")
        self._check_interactive(element, force)
        content = bytes(content)
        if mime_type is None:
            mime_type = mimetypes.guess_type(filename, strict=False)[0] or ""
        transfer_uuid = str(_uuid_module.uuid4())
        chunks = [content[i : i + chunk_size] for i in range(0, len(content), chunk_size)]
        self.send_message(
            {
                "type": "FileTransferStartUpload",
                "source_component_uuid": element.uuid,
                "transfer_uuid": transfer_uuid,
                "filename": filename,
                "mime_type": mime_type,
                "size_bytes": len(content),
                "part_count": len(chunks),
            }
        )
        for index, chunk in enumerate(chunks):
            self.send_message(
                {
                    "type": "FileTransferPart",
                    "source_component_uuid": element.uuid,
                    "transfer_uuid": transfer_uuid,
                    "part_index": index,
                    "content": chunk,
                }
            )
        if wait:
            total = len(content)
            self.wait_for(
                lambda: self._upload_acks.get(transfer_uuid, (-1, -1))[0] >= total,
                timeout,
                message=f"server acknowledgement of upload {filename!r}",
            )
        return transfer_uuid

    def click_scene_node(
        self,
        name: str,
        *,
        instance_index: int | None = None,
        ray_origin: Sequence[float] | None = None,
        ray_direction: Sequence[float] | None = None,
        screen_pos: Sequence[float] = (0.5, 0.5),
        modifier: str | None = None,
        force: bool = False,
    ) -> None:
        """Click a scene node (sends ``SceneNodeClickMessage``), firing its
        ``on_click`` callbacks on the server.

        Args:
            name: Scene node name.
            instance_index: Instance for batched nodes (batched axes/meshes).
            ray_origin: Defaults to the simulated camera position.
            ray_direction: Defaults to the unit vector from ``ray_origin``
                towards the node's world position.
            screen_pos: Normalized OpenCV image coordinates of the click.
            modifier: Held keys, e.g. ``"shift"`` or ``"cmd/ctrl"``.
            force: Send even if the node has no matching click binding or
                is hidden (a browser would not).
        """
        with self._cond:
            node = self.scene_node(name)
            if not force:
                if not any(
                    b.get("modifier") == modifier and b.get("button", "left") == "left"
                    for b in node.click_bindings
                ):
                    raise RuntimeError(
                        f"scene node {name!r} is not clickable with modifier={modifier!r} "
                        f"(bindings: {list(node.click_bindings)}); pass force=True to send anyway"
                    )
                if not self.is_visible(name):
                    raise RuntimeError(f"scene node {name!r} is hidden; pass force=True to click it")
            target = self.world_position(name)
        origin = np.asarray(
            ray_origin if ray_origin is not None else self._camera.get("position", (0.0, 0.0, 0.0)),
            dtype=float,
        )
        if ray_direction is None:
            direction = target - origin
            norm = np.linalg.norm(direction)
            direction = direction / norm if norm > 1e-12 else np.array([0.0, 0.0, -1.0])
        else:
            direction = np.asarray(ray_direction, dtype=float)
        self.send_message(
            {
                "type": "SceneNodeClickMessage",
                "name": name,
                "instance_index": instance_index,
                "ray_origin": origin.tolist(),
                "ray_direction": direction.tolist(),
                "screen_pos": [float(v) for v in screen_pos],
                "modifier": modifier,
                # The browser echoes the owner of the displayed variant so the
                # server dispatches to exactly one scope (server vs. client).
                "owner": node.owner,
            }
        )

    def trigger_command(self, label_or_id: str) -> None:
        """Run a command-palette command (sends ``CommandTriggerMessage``)."""
        with self._cond:
            if label_or_id in self._commands:
                uuid = label_or_id
            else:
                found = [k for k, v in self._commands.items() if v.get("label") == label_or_id]
                if len(found) != 1:
                    labels = sorted(str(v.get("label")) for v in self._commands.values())
                    raise KeyError(
                        f"{len(found)} commands labelled {label_or_id!r}; available: {labels}"
                    )
                uuid = found[0]
        self.send_message({"type": "CommandTriggerMessage", "uuid": uuid})

    def drag_transform_controls(
        self,
        name: str,
        targets: Sequence[tuple[Sequence[float], Sequence[float]]],
        *,
        owner: str | None = None,
    ) -> None:
        """Drag the transform controls (gizmo) ``name`` through ``targets``,
        each ``(wxyz, position)`` in its parent's frame, as the browser does:
        a drag-start message, one update per target, a drag-end message."""
        with self._cond:
            node = self.scene_node(name)
            own = node.owner if owner is None else owner
        self.send_message({"type": "TransformControlsDragStartMessage", "name": name, "owner": own})
        for wxyz, position in targets:
            self.send_message({"type": "TransformControlsUpdateMessage", "name": name,
                               "wxyz": tuple(float(x) for x in wxyz), "position": tuple(float(x) for x in position),
                               "owner": own})
        self.send_message({"type": "TransformControlsDragEndMessage", "name": name, "owner": own})
