"""The pure core of Modular Designer: catalog, design, AIM, graph, kinematics.

Nothing here imports viser (a test keeps it so).
"""

from ._aim import AIM, aim_document, build_aim, design_from_aim_data, paper_fig3b_aim
from ._canonical import (
    CanonicalForm,
    SameResult,
    canonical_design,
    canonical_form,
    canonical_hash,
    same_robot,
)
from ._catalog import (
    Catalog,
    CatalogFile,
    ModuleType,
    builtin_catalog,
    load_catalog_file,
    parse_module_type,
)
from ._collision import CollisionModel, Contact, collision_model_of, collisions
from ._design import Connection, Design, JointRef, Layout, LinkRef, Module, PortRef
from ._edits import CollisionError, attach_checked, connect_checked
from ._enumerate import EnumeratedRobot, count_robots, enumerate_robots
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
from ._graph import kinematic_graph, metrics, module_graph, repeated_pattern
from ._ik import IKResult, solve_ik
from ._io import design_document, design_to_dict, dumps, load
from ._jacobian import (
    body_jacobian,
    link_manipulability,
    manipulability,
    point_jacobian,
    space_jacobian,
)
from ._kinematics import (
    KinematicModel,
    compile_design,
    forward_kinematics_design,
    model_of,
    solve_closure,
)
from ._meshes import MeshLibrary, default_mesh_library
from ._mjcf import MjcfExport, MjcfExportError, export_mjcf
from ._statics import (
    gravity_torques,
    load_ratios,
    statics_summary,
    total_mass,
    worst_load,
)
from ._symmetry import Symmetry, symmetry_group
from ._timor import convert_timor, import_timor, improv_catalog
from ._tolerance import Tolerance, tol
from ._urdf import CutConnection, UrdfExport, export_urdf
from ._workspace import Workspace, sample_workspace, write_ply

__all__ = [
    "AIM", "Catalog", "CatalogError", "CatalogFile", "Connection", "Design", "DesignerError", "EditError",
    "FileFormatError", "JointRef", "KinematicModel", "Layout", "LinkRef", "LoopClosureError", "Module",
    "ModuleType", "PortRef", "Tolerance", "aim_document", "build_aim", "builtin_catalog", "compile_design",
    "design_document", "design_from_aim_data", "design_to_dict", "dumps", "forward_kinematics_design",
    "kinematic_graph", "load", "load_catalog_file", "metrics", "model_of", "module_graph", "paper_fig3b_aim",
    "parse_module_type", "repeated_pattern", "solve_closure", "tol",
    "body_jacobian", "link_manipulability", "manipulability", "point_jacobian", "space_jacobian",
    "IKResult", "solve_ik", "Workspace", "sample_workspace", "write_ply", "CutConnection", "UrdfExport", "export_urdf",
    "MjcfExport", "MjcfExportError", "export_mjcf",
    "gravity_torques", "load_ratios", "statics_summary", "total_mass", "worst_load",
    "CanonicalForm", "SameResult", "canonical_design", "canonical_form", "canonical_hash", "same_robot",
    "EnumeratedRobot", "count_robots", "enumerate_robots", "Symmetry", "symmetry_group",
    "CollisionModel", "Contact", "collision_model_of", "collisions", "CollisionError", "attach_checked",
    "connect_checked", "Environment", "Floor", "Obstacle", "ObstacleRef", "new_design_environment",
    "MeshLibrary", "default_mesh_library", "convert_timor", "import_timor", "improv_catalog",
]
