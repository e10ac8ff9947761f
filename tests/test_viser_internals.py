"""What the designer relies on in viser 1.1.1's internals (see the pin in pyproject.toml)."""

from __future__ import annotations

import pytest

from designer.app._panel import _write_value
from designer.testing import DesignerHarness


def _panel_and_slider(h):
    panel = next(iter(h.app._panels.values()))
    key, handle = next(iter(panel._sliders.items()))
    return panel, key, handle


def test_a_slider_value_written_by_the_server_reaches_the_page_without_calling_callbacks():
    with DesignerHarness() as h:
        page = h.page()
        panel, key, handle = _panel_and_slider(h)
        calls = []
        handle.on_update(lambda ev: calls.append(ev))
        with h.session.lock:
            _write_value(handle, 12.5)
        h.settle()
        assert calls == [] and handle.value == 12.5
        assert page.client.gui_value(handle.label) == 12.5
        # an unchanged value is not sent again, unless forced (a page may show another value)
        buf = panel.client._websock_connection.get_message_buffer()
        before = buf.message_counter
        _write_value(handle, 12.5)
        assert buf.message_counter == before
        _write_value(handle, 12.5, force=True)
        assert buf.message_counter == before + 1
        h.settle()


def test_no_value_is_sent_for_a_removed_slider():
    with DesignerHarness() as h:
        h.page()
        panel, key, handle = _panel_and_slider(h)
        buf = panel.client._websock_connection.get_message_buffer()
        with h.session.lock:
            panel._sliders.pop(key)
            handle.remove()
            before = buf.message_counter
            _write_value(handle, 30.0)
        assert buf.message_counter == before


def test_a_view_that_raises_during_a_refresh_leaves_no_atomic_block_open(monkeypatch):
    with DesignerHarness() as h:
        h.page()
        panel = next(iter(h.app._panels.values()))
        buf = panel.client._websock_connection.get_message_buffer()

        def boom(**kw):
            raise RuntimeError("boom")

        monkeypatch.setattr(panel.posing_tab, "show", boom)
        with pytest.raises(RuntimeError):
            panel.refresh(structure=True)
        assert buf.atomic_counter == 0
