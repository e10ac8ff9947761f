"""Errors the core raises. Each names what is wrong and where."""

from __future__ import annotations


class DesignerError(Exception):
    """Base class: a user-facing problem with an input or an edit."""


class CatalogError(DesignerError):
    """A module type or catalog file is malformed."""


class EditError(DesignerError):
    """An edit was refused; the design is unchanged."""


class LoopClosureError(EditError):
    """A connection would close a loop whose port frames do not meet."""

    def __init__(self, message: str, distance_m: float, angle_rad: float, closing_twists: list[int]):
        super().__init__(message)
        self.distance_m = distance_m
        self.angle_rad = angle_rad
        self.closing_twists = closing_twists


class FileFormatError(DesignerError):
    """A design or AIM file is malformed."""
