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


def _lazy_facade(package: str, sources: dict[str, tuple[str, ...]]):
    """``(__getattr__, __dir__)`` for a package facade (PEP 562) whose public names are
    imported on first use: ``sources`` maps a module (relative to ``package``) to the names
    it gives. ``import designer.model`` then costs nothing, and ``designer --version`` or
    ``designer aim`` load only the modules they use (issue 19). A private name the map does
    not hold is tried as a submodule (``designer.model._catalog``), as an eager import made it
    an attribute before."""
    import importlib
    import sys

    where = {name: mod for mod, names in sources.items() for name in names}

    def __getattr__(name: str):
        mod = where.get(name)
        if mod is None:
            if name.startswith("_") and not name.startswith("__"):
                try:
                    return importlib.import_module(f"{package}.{name}")
                except ModuleNotFoundError as e:
                    if e.name != f"{package}.{name}":
                        raise
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(mod, package), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__
