"""The designer's public names in one place: a face over the packages that hold them (docs/architecture.md).

May import designer.geometry, .kinematics, .model, .physics, .motion, .graph, .formats and .explore, and
nothing of the page: ``from designer.core import X`` keeps working, and nothing here imports viser.
"""

from typing import TYPE_CHECKING

from .. import _lazy_facade

if TYPE_CHECKING:  # the names below are imported on first use (designer._lazy_facade), so that a command
    # loads only what it uses (issue 19); these lines say where each comes from
    from ..explore import (
        CanonicalForm,
        EnumeratedRobot,
        SameResult,
        Symmetry,
        canonical_design,
        canonical_form,
        canonical_hash,
        count_robots,
        enumerate_robots,
        same_robot,
        symmetry_group,
    )
    from ..formats import (
        CutConnection,
        MjcfExport,
        MjcfExportError,
        UrdfExport,
        aim_document,
        convert_timor,
        design_document,
        design_from_aim_data,
        design_to_dict,
        dumps,
        export_mjcf,
        export_urdf,
        import_timor,
        improv_catalog,
        load,
        paper_fig3b_aim,
    )
    from ..geometry import (
        Tolerance,
        _se3,  # noqa: F401 - the module, as designer.core._se3 was
        tol,
    )
    from ..graph import (
        AIM,
        build_aim,
        kinematic_graph,
        metrics,
        module_graph,
        repeated_pattern,
    )
    from ..kinematics import (
        KinematicModel,
        body_jacobian,
        link_manipulability,
        manipulability,
        point_jacobian,
        solve_closure,
        space_jacobian,
    )
    from ..model import (
        Catalog,
        CatalogError,
        CatalogFile,
        Connection,
        Design,
        DesignerError,
        EditError,
        Environment,
        FileFormatError,
        Floor,
        JointRef,
        Layout,
        LinkRef,
        LoopClosureError,
        MeshLibrary,
        Module,
        ModuleType,
        Obstacle,
        ObstacleRef,
        PortRef,
        builtin_catalog,
        compile_design,
        default_mesh_library,
        forward_kinematics_design,
        load_catalog_file,
        model_of,
        new_design_environment,
        parse_module_type,
    )
    from ..motion import IKResult, Workspace, sample_workspace, solve_ik, write_ply
    from ..physics import (
        CollisionError,
        CollisionModel,
        Contact,
        attach_checked,
        collision_model_of,
        collisions,
        connect_checked,
        gravity_torques,
        load_ratios,
        statics_summary,
        total_mass,
        worst_load,
    )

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
__getattr__, __dir__ = _lazy_facade(__name__, {
    "..explore": ("CanonicalForm", "EnumeratedRobot", "SameResult", "Symmetry", "canonical_design", "canonical_form", "canonical_hash", "count_robots", "enumerate_robots", "same_robot", "symmetry_group",),
    "..formats": ("CutConnection", "MjcfExport", "MjcfExportError", "UrdfExport", "aim_document", "convert_timor", "design_document", "design_from_aim_data", "design_to_dict", "dumps", "export_mjcf", "export_urdf", "import_timor", "improv_catalog", "load", "paper_fig3b_aim",),
    "..geometry": ("Tolerance", "_se3", "tol",),
    "..graph": ("AIM", "build_aim", "kinematic_graph", "metrics", "module_graph", "repeated_pattern",),
    "..kinematics": ("KinematicModel", "body_jacobian", "link_manipulability", "manipulability", "point_jacobian", "solve_closure", "space_jacobian",),
    "..model": ("Catalog", "CatalogError", "CatalogFile", "Connection", "Design", "DesignerError", "EditError", "Environment", "FileFormatError", "Floor", "JointRef", "Layout", "LinkRef", "LoopClosureError", "MeshLibrary", "Module", "ModuleType", "Obstacle", "ObstacleRef", "PortRef", "builtin_catalog", "compile_design", "default_mesh_library", "forward_kinematics_design", "load_catalog_file", "model_of", "new_design_environment", "parse_module_type",),
    "..motion": ("IKResult", "Workspace", "sample_workspace", "solve_ik", "write_ply",),
    "..physics": ("CollisionError", "CollisionModel", "Contact", "attach_checked", "collision_model_of", "collisions", "connect_checked", "gravity_torques", "load_ratios", "statics_summary", "total_mass", "worst_load",),
})
