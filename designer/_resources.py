"""Where the designer's data folders are: meshes, examples, JSON Schemas.

In the repository they sit at the top level (``static_meshes/``,
``examples/``, ``schemas/``) and an editable install uses them there; a wheel
carries copies inside the package (``designer/_data/<name>/``, mapped at
build time, see ``pyproject.toml``). Everything that needs one of these
folders asks here, so both kinds of install find the same files.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """The folder ``name`` (``static_meshes``, ``examples`` or ``schemas``):
    the wheel's packaged copy if there is one, else the repository's."""
    packaged = _PACKAGE / "_data" / name
    if packaged.is_dir():
        return packaged
    return _PACKAGE.parent / name


MESH_DIR = data_dir("static_meshes")
EXAMPLES_DIR = data_dir("examples")
SCHEMAS_DIR = data_dir("schemas")

__all__ = ["EXAMPLES_DIR", "MESH_DIR", "SCHEMAS_DIR", "data_dir"]
