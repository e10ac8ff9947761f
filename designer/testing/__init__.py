"""Testing utilities for Modular Designer apps (and any viser app).

:class:`ViserTestClient` connects to a running viser server the way a
browser tab does, mirrors what the page would show, and performs user
actions (clicks, slider moves, uploads, scene clicks), so tests can drive
the app without a browser::

    from designer.testing import ViserTestClient

    with ViserTestClient.connect(server) as client:
        client.click_button("Add module")
        client.wait_for(lambda: client.has_scene_node("/design/m1"))
"""

from ._harness import DesignerHarness, DesignerPage, PageAim, parse_aim_markdown, parse_metrics_markdown
from ._client import (
    ByteMark,
    FileDownload,
    GuiElement,
    Notification,
    SceneNode,
    ViserTestClient,
    decode_frame,
    look_at_wxyz,
)

__all__ = [
    "DesignerHarness",
    "DesignerPage",
    "PageAim",
    "parse_aim_markdown",
    "parse_metrics_markdown",
    "ByteMark",
    "FileDownload",
    "GuiElement",
    "Notification",
    "SceneNode",
    "ViserTestClient",
    "decode_frame",
    "look_at_wxyz",
]
