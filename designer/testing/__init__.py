"""Testing utilities for Modular Designer (and any viser app).

May import designer.app and everything below it (the harness starts a designer); the wire protocol
(``_wire``), the mirrored scene and GUI (``_mirror``, ``_scene_mirror``, ``_gui_mirror``) and the client
(``_client``) import nothing of the designer.

:class:`DesignerHarness` starts a designer in-process on a free port and
:meth:`DesignerHarness.page` opens a browser-like connection to it; a
:class:`DesignerPage` clicks ports, attaches modules, moves sliders,
uploads and downloads files, and reads back what the page shows (scene
nodes and poses, the AIM table, the metrics, messages)::

    from designer.testing import DesignerHarness

    with DesignerHarness() as h:
        page = h.page()
        page.click_port("m1", 5)
        page.attach("tool", port=1)
        assert page.metrics()["modules"] == 5

``DesignerHarness("design.json", catalog_file="my_set/catalog.json",
mesh_dirs=["meshes/"], token=True)`` runs your own module set (and requires
a token, which its pages present); ``DesignerHarness.attach(url)`` drives a
``designer serve`` that already runs (the address it printed, token and
all). viser's banner and "(viser) Server stopped" are not printed.

:class:`ViserTestClient` underneath speaks viser's websocket protocol as the
browser page does, for any viser app::

    from designer.testing import ViserTestClient

    with ViserTestClient.connect(server) as client:
        client.click_button("Add module")
        client.wait_for(lambda: client.has_scene_node("/design/m1"))
"""

from ._client import (
    ByteMark,
    ConnectionRefused,
    FileDownload,
    GuiElement,
    Notification,
    SceneNode,
    ViserTestClient,
    decode_frame,
    look_at_wxyz,
)
from ._harness import (
    DesignerHarness,
    DesignerPage,
    PageAim,
    PageRefused,
    parse_aim_markdown,
    parse_metrics_markdown,
)

__all__ = [
    "DesignerHarness",
    "DesignerPage",
    "PageAim",
    "PageRefused",
    "parse_aim_markdown",
    "parse_metrics_markdown",
    "ByteMark",
    "ConnectionRefused",
    "FileDownload",
    "GuiElement",
    "Notification",
    "SceneNode",
    "ViserTestClient",
    "decode_frame",
    "look_at_wxyz",
]
