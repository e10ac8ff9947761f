"""The design and its parts: catalog, module types, shapes, meshes, surroundings, limits, errors, the Design.

May import designer.geometry and designer.kinematics (its edits check loops with them).
"""

from typing import TYPE_CHECKING

from .. import _lazy_facade

if TYPE_CHECKING:  # the names below are imported on first use (designer._lazy_facade), so that a command
    # loads only what it uses (issue 19); these lines say where each comes from
    from ._catalog import (
        Catalog,
        CatalogFile,
        ModuleType,
        builtin_catalog,
        load_catalog_file,
        parse_module_type,
    )
    from ._design import Design, Layout
    from ._environment import (
        Environment,
        Floor,
        Obstacle,
        ObstacleRef,
        new_design_environment,
    )
    from ._errors import (
        CatalogError,
        DesignerError,
        EditError,
        FileFormatError,
        LoopClosureError,
    )
    from ._limits import limits
    from ._loops import compile_design, forward_kinematics_design, model_of
    from ._meshes import MeshLibrary, default_mesh_library
    from ._parts import Connection, JointRef, LinkRef, Module, PortRef

__all__ = [
    "Catalog", "CatalogError", "CatalogFile", "Connection", "Design", "DesignerError", "EditError", "Environment",
    "FileFormatError", "Floor", "JointRef", "Layout", "LinkRef", "LoopClosureError", "MeshLibrary", "Module",
    "ModuleType", "Obstacle", "ObstacleRef", "PortRef", "builtin_catalog", "compile_design",
    "default_mesh_library", "forward_kinematics_design", "limits", "load_catalog_file", "model_of",
    "new_design_environment", "parse_module_type"
]
__getattr__, __dir__ = _lazy_facade(__name__, {
    "._catalog": ("Catalog", "CatalogFile", "ModuleType", "builtin_catalog", "load_catalog_file", "parse_module_type",),
    "._design": ("Design", "Layout",),
    "._environment": ("Environment", "Floor", "Obstacle", "ObstacleRef", "new_design_environment",),
    "._errors": ("CatalogError", "DesignerError", "EditError", "FileFormatError", "LoopClosureError",),
    "._limits": ("limits",),
    "._loops": ("compile_design", "forward_kinematics_design", "model_of",),
    "._meshes": ("MeshLibrary", "default_mesh_library",),
    "._parts": ("Connection", "JointRef", "LinkRef", "Module", "PortRef",),
})
