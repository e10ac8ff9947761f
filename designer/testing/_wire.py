"""viser's websocket protocol as the browser page speaks it: frames, binary placeholders, message types.

See ``_client`` for the protocol in full.
"""

from __future__ import annotations

from typing import Any, Sequence

import msgspec.msgpack
import numpy as np
import zstandard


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
