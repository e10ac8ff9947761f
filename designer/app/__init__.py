"""The web designer: thin viser bindings over ``designer.session.Session``."""

from ._app import DesignerApp
from ._guard import AccessPolicy
from ._panel import ClientPanel, Selection
from ._scene import SceneView
from ._serve import serve

__all__ = ["AccessPolicy", "ClientPanel", "DesignerApp", "SceneView", "Selection", "serve"]
