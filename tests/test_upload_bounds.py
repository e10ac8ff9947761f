"""Uploads are bounded while they arrive (issue 24, item 4): an upload
announced beyond the file limit is refused at its first message, one that
sends more than it announced is stopped there, a page may have at most
MAX_UPLOAD_IN_FLIGHT_BYTES of unfinished uploads, and no frame is larger
than MAX_FRAME_BYTES; viser keeps nothing of a refused upload."""

from __future__ import annotations

import json
import uuid

from designer.app._guard import MAX_FRAME_BYTES, MAX_UPLOAD_IN_FLIGHT_BYTES
from designer.model._limits import limits
from designer.testing import DesignerHarness

from .waiting import wait_until

PART = 512 * 1024


def _start(c, button, size: int, parts: int, name: str = "big.json") -> str:
    t = str(uuid.uuid4())
    c.send_message({"type": "FileTransferStartUpload", "source_component_uuid": button.uuid, "transfer_uuid": t,
                    "filename": name, "mime_type": "application/json", "size_bytes": size, "part_count": parts})
    return t


def _part(c, button, t: str, index: int, content: bytes) -> None:
    c.send_message({"type": "FileTransferPart", "source_component_uuid": button.uuid, "transfer_uuid": t,
                    "part_index": index, "content": content})


def _held(h) -> dict:
    """What viser holds of unfinished uploads: transfer -> bytes buffered."""
    guis = [h.app.server.gui, *(c.gui for c in h.app.server.get_clients().values())]  # a page's own buttons
    return {t: sum(len(p) for p in s["parts"].values())
            for g in guis for t, s in g._current_file_upload_states.items()}


def test_uploads_are_refused_while_they_arrive():
    with DesignerHarness() as h:
        page = h.page()
        c = page.client
        button = c.gui_by_label("Open file (design or AIM JSON)", type="upload_button")
        n = len(page._refusals())

        # Announced beyond the limit: refused at once, nothing kept, its parts dropped.
        big = _start(c, button, limits.file_bytes + 1, (limits.file_bytes + 1) // PART + 1)
        for i in range(4):
            _part(c, button, big, i, b"x" * PART)
        c.wait_for(lambda: len(page._refusals()) > n, timeout=60, message="the refusal")
        assert f"at most {limits.file_bytes} bytes are read" in page._refusals()[-1]
        h.settle(page)
        assert big not in _held(h) and big not in c._upload_acks

        # More bytes than announced: stopped at the part that goes past, and forgotten.
        n = len(page._refusals())
        liar = _start(c, button, 1000, 1, "liar.json")
        _part(c, button, liar, 0, b"y" * 2000)
        c.wait_for(lambda: len(page._refusals()) > n, timeout=60, message="the refusal")
        assert "sent more than the 1000 bytes it announced" in page._refusals()[-1]
        h.settle(page)
        assert liar not in _held(h)

        # Uploads that never finish: at most MAX_UPLOAD_IN_FLIGHT_BYTES announced at once.
        n = len(page._refusals())
        size = limits.file_bytes
        open_ = [_start(c, button, size, size // PART, f"slow{k}.json") for k in range(3)]
        for t in open_:
            for i in range(8):
                _part(c, button, t, i, b"z" * PART)
        c.wait_for(lambda: len(page._refusals()) > n, timeout=60, message="the refusal")
        assert "this page is sending other uploads" in page._refusals()[-1]
        h.settle(page)
        held = _held(h)
        assert open_[2] not in held and sum(held.values()) <= MAX_UPLOAD_IN_FLIGHT_BYTES
        assert set(held) == set(open_[:2])

        # Another page's valid upload still opens (the bound is per file and per page).
        doc = {"format": "modular-designer/design", "version": 1, "modules": [{"id": "a", "type": "robmat"}],
               "connections": []}
        other = h.page()
        other.upload("one.json", json.dumps(doc).encode())
        assert other.metrics()["modules"] == 1


def test_a_frame_larger_than_the_bound_closes_the_connection():
    with DesignerHarness() as h:
        other, page = h.page(), h.page()
        c = page.client
        button = c.gui_by_label("Open file (design or AIM JSON)", type="upload_button")
        t = _start(c, button, MAX_FRAME_BYTES + 10, 1)
        try:
            _part(c, button, t, 0, b"w" * (MAX_FRAME_BYTES + 10))
        except Exception:  # noqa: BLE001 - the socket may close under the sender
            pass
        c.wait_for(lambda: c.closed, timeout=60, message="the connection to close")
        assert "1009" in (c.close_reason or "") or "too big" in (c.close_reason or ""), c.close_reason
        # The server lets go of the page (and of what it held) when it sees the close, a moment later.
        wait_until(lambda: t not in _held(h), 60, "the refused upload's state to go")
        assert other.metrics()["modules"] >= 1  # the other page goes on
