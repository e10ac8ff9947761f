"""The web designer: thin viser bindings over ``designer.session.Session`` (the app, one panel per page, its tabs, the scene).

May import everything below the page (session, core packages, explore); nothing below imports it. Tabs get
their page as ``_page.Page`` and never import the panel; all markdown and HTML goes through ``_markup``.
"""

from ._app import DesignerApp
from ._guard import AccessPolicy
from ._panel import ClientPanel, Selection
from ._scene import SceneView
from ._serve import serve

__all__ = ["AccessPolicy", "ClientPanel", "DesignerApp", "SceneView", "Selection", "serve"]
