"""Edits that also judge physics: a floor above ``Design`` and the kinematics.

``Design.attach`` and ``Design.connect`` check what the design model itself
says (ports, genders, twists, loops); the editor (the ``Session``, the page)
also refuses an edit that makes modules interpenetrate at the current pose,
naming the pair, the depth and the connector twists that would not collide.
Files are read through the plain ``Design`` edits, so a file whose stored
pose collides still opens (and its collisions are reported).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable

from ..model import Design, EditError, PortRef
from ._collision import (
    Contact,
    collisions,
    link_name,
    new_contacts,
    new_module_contacts,
)

if TYPE_CHECKING:
    from ..model import MeshLibrary


class CollisionError(EditError):
    """An edit would make links interpenetrate; ``contacts`` says which."""

    def __init__(self, message: str, contacts: list[Contact], free_twists: list[int]):
        super().__init__(message)
        self.contacts = contacts
        self.free_twists = free_twists


def _refuse_new_collisions(before: Design, after: Design, what: str, retry: Callable[[int], Design] | None,
                           twists: tuple[int, ...], twist: int, meshes: "MeshLibrary | None",
                           new_module: str | None = None) -> Design:
    """``after``, unless it has contacts ``before`` did not; then CollisionError
    naming them and the twists (``retry(k)``) that would not collide. With
    ``new_module`` (an attach: nothing else moved), only that module's
    contacts are looked for."""
    if new_module is not None:
        def found(d: Design) -> list[Contact]:
            return new_module_contacts(before, d, new_module, meshes)
    else:
        old = collisions(before, meshes=meshes)

        def found(d: Design) -> list[Contact]:
            return new_contacts(old, collisions(d, meshes=meshes))
    new = found(after)
    if not new:
        return after
    free: list[int] = []
    if retry is not None:
        for k in twists:
            if k == twist:
                continue
            try:
                trial = retry(k)
            except EditError:
                continue
            if not found(trial):
                free.append(k)
    worst = new[0]
    more = f" (and {len(new) - 1} more pair{'s' if len(new) > 2 else ''})" if len(new) > 1 else ""
    if free:
        hint = f"twist {free[0]} would not collide" if len(free) == 1 else \
            f"twists {', '.join(map(str, free))} would not collide"
    elif retry is not None:
        hint = "no other twist of this connector avoids it"
    else:
        hint = ""
    pair = worst.pair(after) if new_module is None else " and ".join(_name(after, r, new_module) for r in (worst.a, worst.b))
    raise CollisionError(f"{what} would make {pair} interpenetrate by {worst.depth_m * 1000:.1f} mm{more}"
                         + (f"; {hint}" if hint else ""), new, free)


def _name(design: Design, ref, new_module: str) -> str:
    """A link as the user can find it: the module being attached is not in
    the design yet, so its link is 'the new module's <link>', not its future id and label."""
    if getattr(ref, "module", None) == new_module:
        return f"the new module's {design.type_of(new_module).links[ref.index].name}"
    return link_name(design, ref)


def attach_checked(design: Design, type_name: str, port: int, to: PortRef | tuple[str, int], *, twist: int = 0,
                   module_id: str | None = None, meshes: "MeshLibrary | None" = None) -> Design:
    """``design.attach(...)``, refused if the new module interpenetrates anything."""
    to = PortRef.of(to)
    after = design.attach(type_name, port, to, twist=twist, module_id=module_id)
    mid = after.modules[-1].id
    allowed = tuple(k for k in (0, 1, 2, 3) if k in design.catalog[type_name].twists
                    and k in design.type_of(to.module).twists)
    return _refuse_new_collisions(
        design, after, f"attach {type_name} port {port} to {to} (twist {twist})",
        lambda k: design.attach(type_name, port, to, twist=k, module_id=mid), allowed, twist, meshes, new_module=mid)


def connect_checked(design: Design, a: PortRef | tuple[str, int], b: PortRef | tuple[str, int], *, twist: int = 0,
                    meshes: "MeshLibrary | None" = None) -> Design:
    """``design.connect(...)``, refused if closing it makes links interpenetrate
    (a loop through joints moves them to close)."""
    a, b = PortRef.of(a), PortRef.of(b)
    after = design.connect(a, b, twist=twist)
    allowed = tuple(k for k in (0, 1, 2, 3) if k in design.type_of(a.module).twists
                    and k in design.type_of(b.module).twists)
    return _refuse_new_collisions(design, after, f"connect {a} to {b} (twist {twist})",
                                  lambda k: design.connect(a, b, twist=k), allowed, twist, meshes)


__all__ = ["CollisionError", "attach_checked", "connect_checked"]
