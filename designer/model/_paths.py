"""File names that come from files: what a catalog or design may name.

Shared by the catalog (mesh and collision file fields), the mesh library
(which resolves them inside trusted folders) and the Timor import.
"""

from __future__ import annotations

import unicodedata


def _plain_relative(name: str) -> bool:
    """A relative file name, or a relative path inside a folder: no absolute
    path, drive, '..' or '.' or empty segment, backslash, colon, control
    character; at most 255 characters."""
    if not 0 < len(name) <= 255 or "\\" in name or ":" in name or name.startswith("/"):
        return False
    if any(unicodedata.category(c) == "Cc" for c in name):
        return False
    return all(seg not in ("", ".", "..") for seg in name.split("/"))
