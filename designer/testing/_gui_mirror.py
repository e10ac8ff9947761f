"""The GUI half of ``ViserTestClient``: the mirrored panel, its values, notifications, downloads and actions."""

from __future__ import annotations

import copy
import difflib
import mimetypes
import uuid as _uuid_module
from typing import Any

from ._mirror import FileDownload, GuiElement, Notification
from ._wire import _UPLOAD_CHUNK_SIZE, _to_wire


class GuiMirror:
    """Mixin of ``ViserTestClient``: its GUI queries and GUI actions (state set up by the client)."""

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
        timeout: float = 30.0,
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

    def wait_for_download(self, filename: str | None = None, timeout: float = 30.0) -> FileDownload:
        """Wait until a download (optionally with this filename) is complete
        and return it. Already-completed downloads match too."""

        def find() -> FileDownload | None:
            for d in self._downloads.values():
                if d.complete and (filename is None or d.filename == filename):
                    return copy.deepcopy(d)
            return None

        return self.wait_for(find, timeout, message=f"download {filename or '(any)'}")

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
        timeout: float = 60.0,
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
