"""Modular Designer: configurations of modular robots as kinematic graphs.

Layers (each imports only the ones above it):

- ``designer.core``: the pure model (catalog, design and edits, AIM, graph
  and metrics, kinematics, URDF); no viser.
- ``designer.session``: a design session (undo/redo, autosave); no viser.
- ``designer.app``: thin viser bindings (``designer serve``).
- ``designer.testing``: drive a running designer over its websocket, as a
  browser would, and read back what the page shows.
"""

__version__ = "0.1.0"
