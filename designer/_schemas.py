"""JSON Schemas of the file formats, generated from the pydantic models."""

from __future__ import annotations

from .explore._plan import PlanDocument
from .explore._task import TaskDocument
from .formats._aim_file import AimDocument
from .formats._design_file import DesignDocument
from .model import CatalogFile

SCHEMAS = {
    "aim.schema.json": (AimDocument, "Modular Designer AIM JSON",
                        "Assembly Incidence Matrix of a modular robot design (links x joints; port numbers for "
                        "connectors, -1/1 for internal joints) with an optional 'design' section that rebuilds "
                        "the design exactly. Without it the file is a bare AIM."),
    "design.schema.json": (DesignDocument, "Modular Designer design file",
                           "Modules, connections (port to port with a connector twist), roots with base poses "
                           "and joint values."),
    "catalog.schema.json": (CatalogFile, "Modular Designer catalog file", "Module types and the gender mating rule."),
    "task.schema.json": (TaskDocument, "Modular Designer task file",
                         "A search task (designer search): the base pose, target positions or poses with "
                         "tolerances, obstacles as boxes, the module types and how many of each may be used, "
                         "and the objective."),
    "plan.schema.json": (PlanDocument, "Modular Designer plan",
                         "A reconfiguration or assembly plan (designer plan): the steps (place, attach, connect, "
                         "disconnect, detach, remove), each with the module, its port, the port it docks to, the "
                         "twist, the genders and the pose to hold; whether the plan is feasible and why not."),
}


def json_schemas() -> dict[str, dict]:
    out = {}
    for name, (model, title, desc) in SCHEMAS.items():
        s = model.model_json_schema()
        s = {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": f"modular-designer/{name}",
             **s, "title": title, "description": desc}
        out[name] = s
    return out
