"""What a test client mirrors of a page: scene nodes, GUI elements, notifications, downloads; pose helpers."""

from __future__ import annotations

import copy
import dataclasses
import re
from typing import Any, Sequence

import numpy as np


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
