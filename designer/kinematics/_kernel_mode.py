"""How this process runs the kinematics kernels: compiled by numba (the
default), or their Python source run as it is by the interpreter.

A command that evaluates a handful of poses (``designer fk``, ``designer
check``) spends most of its time importing numba and loading the machine
code from its cache (half a second), not in the kernels: it asks for
``interpret_kernels(up_to_links=N)`` before the kernels are first used:
if the first model they run has at most N links, they run the same
source, line for line, without numba; a larger design (whose walks would
take the interpreter longer than numba's start) gets them compiled. The
results agree with the compiled kernels to rounding: the compiled code
fuses multiply-adds (``fastmath={"contract"}``), the interpreter does not
(a few ulp).
"""

from __future__ import annotations

import sys

_interpreted = False
_up_to: int | None = None  # decided at the first use: interpreted if that model has at most this many links
_if_compiled: list = []  # called when the decision falls to compiled (the CLI's "compiling kernels, once")

__all__ = ["decide", "interpret_kernels", "interpreted", "pending", "when_compiled"]


def interpret_kernels(up_to_links: int | None = None) -> None:
    """Run this process's kernels as plain Python (call it before their first
    use); with ``up_to_links``, only if the first model they run has at most
    that many links. A RuntimeError once the compiled kernels are loaded: a
    process runs one kind."""
    global _interpreted, _up_to
    loaded = sys.modules.get("designer.kinematics._kernels")
    if loaded is not None and not loaded.INTERPRETED:
        raise RuntimeError("the compiled kernels are loaded already; interpret_kernels() must come first")
    if up_to_links is None:
        _interpreted, _up_to = True, None
    else:
        _up_to = up_to_links


def pending() -> bool:
    """Whether the choice waits for the first model's size."""
    return _up_to is not None


def when_compiled(fn) -> None:
    """Call ``fn()`` if the pending choice falls to the compiled kernels (just before they load)."""
    _if_compiled.append(fn)


def decide(n_links: int | None) -> None:
    """Called once, just before the kernels are imported, with the size of the model they run first."""
    global _interpreted, _up_to
    if _up_to is not None:
        loaded = sys.modules.get("designer.kinematics._kernels")
        if loaded is not None:  # something imported the kernels directly (the IK kernel does): they decide
            _interpreted = loaded.INTERPRETED
        else:
            _interpreted = n_links is not None and n_links <= _up_to
        _up_to = None
        calls = list(_if_compiled)
        _if_compiled.clear()
        if not _interpreted:
            for fn in calls:
                fn()


def interpreted() -> bool:
    return _interpreted
