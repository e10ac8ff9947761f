"""What a tab needs of the page it sits in: the protocol ``ClientPanel`` meets.

A tab (Surroundings, Pose, Explore) is given its page and uses only these;
it never imports the panel that builds it.
"""

from __future__ import annotations

from typing import Any, Callable, Protocol

import viser


class Page(Protocol):
    """One browser's panel, as its tabs see it."""

    app: Any  # the DesignerApp: session, events, explorer, meshes
    client: viser.ClientHandle

    def message(self, text: str, *, error: bool = False, warning: bool = False) -> None:
        """A notification and the status line (error: refused; warning: something around an edit)."""

    def on(self, handle, fn: Callable[[], None], method: str = "on_click") -> None:
        """Run ``fn()`` on the app's event worker when the browser uses ``handle``."""

    def run(self, fn: Callable[[], Any], done: str | None = None) -> bool:
        """Run an edit; a refusal becomes a message. True if it was made."""

    def download(self, name: str, producer: Callable[[], str]) -> None:
        """Send the producer's text to this browser as file ``name``."""
