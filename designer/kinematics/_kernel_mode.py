"""How this process runs the kinematics kernels: compiled by numba (the
default), or their Python source run as it is by the interpreter.

A command that evaluates a handful of poses (``designer fk``, ``designer
check``) spends most of its time importing numba and loading the machine
code from its cache (half a second), not in the kernels: it asks for
``interpret_kernels()`` before the kernels are first used, and runs the
same source, line for line, without numba. The results agree with the
compiled kernels to rounding: the compiled code fuses multiply-adds
(``fastmath={"contract"}``), the interpreter does not (a few ulp).
"""

from __future__ import annotations

import sys

_interpreted = False

__all__ = ["interpret_kernels", "interpreted"]


def interpret_kernels() -> None:
    """Run this process's kernels as plain Python (call it before their first
    use). A RuntimeError once the compiled kernels are loaded: a process
    runs one kind."""
    global _interpreted
    loaded = sys.modules.get("designer.kinematics._kernels")
    if loaded is not None and not loaded.INTERPRETED:
        raise RuntimeError("the compiled kernels are loaded already; interpret_kernels() must come first")
    _interpreted = True


def interpreted() -> bool:
    return _interpreted
