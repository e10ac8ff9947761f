"""What every command shares: loading a file, the module types and mesh folders, a pose file, numbers.

Every command module imports this one; this one imports none of them.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..model._errors import DesignerError, FileFormatError


def _catalog(catalog_path: str | None):
    """The built-in catalog plus a user's file, saying which built-ins it replaces."""
    if not catalog_path:
        return None
    from ..model import builtin_catalog, load_catalog_file

    cat = load_catalog_file(catalog_path)
    builtin = builtin_catalog()
    for name in builtin.names:
        if cat[name] is not builtin[name]:
            print(f"note: {catalog_path} replaces the built-in module type {name!r}", file=sys.stderr)
    return cat


def _meshes(catalog_path: str | None):
    """The mesh folders the designer trusts: its own, and a --catalog file's."""
    from ..model import default_mesh_library

    return default_mesh_library([Path(catalog_path).resolve().parent] if catalog_path else [])


def resolve_file(text: str) -> Path:
    """The file a FILE argument names: the path itself when it exists, else an example's file when
    ``text`` is an example's name (``fig3b_ring``, ``fig3b_ring.json``, ``tasks/reach_three``;
    ``designer examples`` lists them), else the path (whose reading then says it is missing)."""
    p = Path(text)
    if p.exists() or not text or text.startswith(("/", ".", "~")):
        return p
    from .._resources import EXAMPLES_DIR

    stem = text[:-5] if text.endswith(".json") else text
    parts = stem.split("/")
    if len(parts) == 1 or (len(parts) == 2 and parts[0] == "tasks"):
        candidate = EXAMPLES_DIR.joinpath(*parts[:-1], f"{parts[-1]}.json")
        if all(part and part not in (".", "..") for part in parts) and candidate.is_file():
            return candidate
    return p


def _load(path: str, catalog_path: str | None = None):
    from ..formats import load

    p = resolve_file(path)
    try:
        return load(p, catalog=_catalog(catalog_path))
    except FileFormatError as e:
        if p.exists() or "/" in path:
            raise
        raise FileFormatError(f"{e} (nor is it an example's name: designer examples lists them)") from None


def _with_q(d, path: str):
    """The design at the joint values of a --q file ({axis name: radians})."""
    from ..formats._design_file import _load_json

    data, source = _load_json(Path(path))
    if not isinstance(data, dict):
        raise FileFormatError(f"{source}: expected a JSON object mapping joint-axis names to radians")
    for name, v in data.items():
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            raise FileFormatError(f"{source}: at {name}: expected a number (radians), got {json.dumps(v)[:40]}")
    try:
        return d.set_joint_values(data)
    except DesignerError as e:
        raise DesignerError(f"{source}: {e}") from None


SCHEDULER_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss")


def scheduler_address(text: str) -> str:
    """--scheduler: a Dask scheduler's address, ``[tcp|tls|ucx|ws|wss://]HOST:PORT``, checked when
    the command line is read (before, ``serve --scheduler nonsense`` started as if it were one)."""
    import re

    m = re.fullmatch(r"(?:(?P<scheme>[a-z]+)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(?P<port>\d{1,5})", text)
    if m is None or (m["scheme"] or "tcp") not in SCHEDULER_SCHEMES or not 0 < int(m["port"]) < 65536:
        raise argparse.ArgumentTypeError(f"expected a Dask scheduler's address such as tcp://host:8786 "
                                         f"(scheme {', '.join(SCHEDULER_SCHEMES)}; a port from 1 to 65535), "
                                         f"got {text!r}")
    return text


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


# Commands that run the compiled FK kernels (designer/kinematics/_kernels.py) in this process.
KERNEL_COMMANDS = frozenset({"fk", "check", "workspace", "same", "canonical", "enumerate", "search"})


def kernels_cold() -> bool:
    """Whether numba's cache holds no compiled FK kernel yet, so that the first FK call of this
    process compiles it (seconds; later processes load it). False when that cannot be told."""
    import os

    try:
        from ..kinematics import _kernels

        return not os.path.exists(_kernels.walk._cache._cache_file._index_path)
    except Exception:  # another numba's internals, or no cache at all: say nothing rather than guess
        return False


# Commands that evaluate a few poses: numba's import and cache load (half a second) would be most of
# their time, so they run the kernels' source as plain Python (designer/kinematics/_kernel_mode.py) on
# designs of up to ONE_SHOT_LINKS links. Measured with designer check: 2x faster at 8 links (0.59 against
# 1.24 s), a little faster at 3,000 (a chain of 1,500 modules: 2.2 against 2.4 s), slower at 8,192 (3.4
# against 2.9 s).
ONE_SHOT_COMMANDS = frozenset({"fk", "check"})
ONE_SHOT_LINKS = 4000


def interpret_if_one_shot(args) -> bool:
    """Run the kernels as plain Python when ``args`` is a one-shot command (``check --random`` is
    not: it may draw hundreds of poses) and this process has not loaded the compiled ones."""
    if args.command not in ONE_SHOT_COMMANDS or getattr(args, "random", False) \
            or "designer.kinematics._kernels" in sys.modules:
        return False
    from ..kinematics._kernel_mode import interpret_kernels

    interpret_kernels(up_to_links=ONE_SHOT_LINKS)
    return True


def say_if_compiling(command: str, stream=None) -> bool:
    """Print ``compiling kernels, once`` to stderr when ``command`` is about to compile them."""
    from ..kinematics import _kernel_mode

    if command not in KERNEL_COMMANDS or _kernel_mode.interpreted():
        return False
    if _kernel_mode.pending():  # said, if need be, once the design's size has chosen compiled kernels
        _kernel_mode.when_compiled(lambda: _say_if_cold(stream))
        return False
    return _say_if_cold(stream)


def _say_if_cold(stream=None) -> bool:
    if not kernels_cold():
        return False
    print("compiling kernels, once (numba; later runs reuse them) ...", file=stream or sys.stderr, flush=True)
    return True
