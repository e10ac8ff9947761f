"""Open a file that holds a design: a design file or an AIM JSON file (full or bare)."""

from __future__ import annotations

from pathlib import Path

from ..model import Catalog, Design, FileFormatError
from ._aim_file import design_from_aim_data
from ._design_file import AIM_FORMAT, DESIGN_FORMAT, _load_json, parse_design_document


def load(path_or_text: str | Path | bytes, source: str | None = None, catalog: Catalog | None = None) -> Design:
    """Load a design file or an AIM JSON file (full or bare) into a Design."""
    data, source = _load_json(path_or_text, source)
    if not isinstance(data, dict):
        raise FileFormatError(f"{source}: expected a JSON object at the top level, got {type(data).__name__}")
    fmt = data.get("format")
    if fmt == DESIGN_FORMAT:
        return parse_design_document(data, source, catalog)
    if fmt == AIM_FORMAT:
        return design_from_aim_data(data, source, catalog=catalog)
    raise FileFormatError(
        f"{source}: at format: expected {DESIGN_FORMAT!r} or {AIM_FORMAT!r}, " + (
            f"got {fmt!r}" if fmt is not None else "but the file has no format field")
    )
