"""The web designer: thin viser bindings over ``designer.session.Session``."""

from ._app import DesignerApp, serve
from ._panel import ClientPanel, Selection
from ._scene import SceneView

__all__ = ["ClientPanel", "DesignerApp", "SceneView", "Selection", "serve"]
