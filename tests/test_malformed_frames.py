"""A malformed websocket message closes its connection with one line in the
log, not a traceback (issue 24, item 7)."""

from __future__ import annotations

import asyncio
import logging

import msgspec
import viser
import websockets

from designer.app import _guard
from designer.testing import DesignerHarness


async def _send(port: int, frame) -> tuple[int | None, str]:
    """Send one frame on a fresh connection; the close code and reason the server answered with."""
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"]) as ws:
        await ws.send(frame)
        try:
            async with asyncio.timeout(30):
                while True:
                    await ws.recv()
        except websockets.exceptions.ConnectionClosed as e:
            return (e.rcvd.code if e.rcvd else None), (e.rcvd.reason if e.rcvd else "")


def test_malformed_messages_close_their_connection_with_one_log_line(capfd, caplog, monkeypatch):
    monkeypatch.setattr(_guard.malformed_log, "last", -float("inf"))
    monkeypatch.setattr(_guard.malformed_log, "quiet", 0)
    frames = [b"\xc1 not msgpack", b"\xc1 not msgpack", "a text frame",
              msgspec.msgpack.encode({"type": "NoSuchMessage"}),
              msgspec.msgpack.encode({"type": "GuiUpdateMessage"}),  # a known type without its fields
              msgspec.msgpack.encode([1, 2, 3])]
    with caplog.at_level(logging.WARNING, logger="designer.app"), DesignerHarness() as h:
        page = h.page()
        before = _guard.malformed_log.count
        codes = [asyncio.run(_send(h.port, f)) for f in frames]
        assert codes[2] == (1003, "malformed message")
        assert all(c == (1007, "malformed message") for i, c in enumerate(codes) if i != 2), codes
        assert _guard.malformed_log.count - before == len(frames)
        assert page.metrics()["modules"] >= 1  # the other page goes on
    lines = [r.getMessage() for r in caplog.records if "malformed message" in r.getMessage()]
    assert len(lines) == 1 and "DecodeError" in lines[0], lines  # one line (the rest within 10 s: counted)
    out = capfd.readouterr()
    assert "Traceback" not in out.out + out.err and "connection handler failed" not in out.out + out.err
