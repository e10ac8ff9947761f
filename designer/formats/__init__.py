"""Files in and out: design files, AIM JSON, URDF, MJCF, Timor module sets.

May import designer.geometry, .kinematics, .model, .physics and .graph; never the page or the CLI.
"""

from typing import TYPE_CHECKING

from .. import _lazy_facade

if TYPE_CHECKING:  # the names below are imported on first use (designer._lazy_facade), so that a command
    # loads only what it uses (issue 19); these lines say where each comes from
    from ._aim_file import aim_document, design_from_aim_data, paper_fig3b_aim
    from ._design_file import (
        design_document,
        design_to_dict,
        dumps,
        parse_design_document,
    )
    from ._load import load
    from ._mjcf import MjcfExport, MjcfExportError, export_mjcf
    from ._timor import convert_timor, import_timor, improv_catalog
    from ._urdf import CutConnection, UrdfExport, export_environment_urdf, export_urdf

__all__ = [
    "CutConnection", "MjcfExport", "MjcfExportError", "UrdfExport", "aim_document", "convert_timor",
    "design_document", "design_from_aim_data", "design_to_dict", "dumps", "export_environment_urdf",
    "export_mjcf", "export_urdf", "import_timor", "improv_catalog", "load", "paper_fig3b_aim",
    "parse_design_document"
]
__getattr__, __dir__ = _lazy_facade(__name__, {
    "._aim_file": ("aim_document", "design_from_aim_data", "paper_fig3b_aim",),
    "._design_file": ("design_document", "design_to_dict", "dumps", "parse_design_document",),
    "._load": ("load",),
    "._mjcf": ("MjcfExport", "MjcfExportError", "export_mjcf",),
    "._timor": ("convert_timor", "import_timor", "improv_catalog",),
    "._urdf": ("CutConnection", "UrdfExport", "export_environment_urdf", "export_urdf",),
})
