"""One place for the sizes the core reads from a file (see docs/limits.md).

Every input is checked against these before any expensive work, so a file
can neither crash the reader (deep nesting, giant numbers) nor hold the
server for long (everything after the checks is linear in the file, up to a
few numerical loop closures). Messages name the limit and the value found.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Limits:
    """Input limits. Real designs are a few hundred modules, files < 10 deep.

    Attributes:
        file_bytes: largest design, AIM or catalog file (bytes, read by stat
            before reading, or the length of an upload).
        json_depth: deepest nesting of JSON arrays and objects.
        number_chars: longest number literal in a JSON file (characters).
        modules: modules in one design.
        connections: connections in one design.
        joint_loops: loops through joints in one design.
        solve_loops, solve_modules: a file whose joint values leave loops
            through joints open is solved on reading (as the editor solves a
            new loop) only up to this many such loops and modules; larger
            files must give joint values that close them.
        module_id_chars: longest module id.
        catalog_types: module types in one catalog file or design section.
        links_per_type, ports_per_type, parameters_per_type: per module type.
        port_number: largest port number (port numbers are 1..port_number).
        expression_chars: longest arithmetic expression in a catalog file.
        expression_nodes: most syntax-tree nodes in one expression.
        expression_depth: deepest nesting of one expression's syntax tree.
        exponent: largest |b| in ``a ** b``.
        aim_links, aim_joints: rows and columns of an AIM matrix.
        aim_entries: entries of an AIM matrix (rows x columns).
        twist_trials: twist assignments a bare AIM import tries.
        hint_connections: a refused rigid loop is explained in full (which
            other connector's twist would close it) up to this many
            connections; larger designs get the short message.
    """

    file_bytes: int = 16 * 1024 * 1024
    json_depth: int = 64
    number_chars: int = 100
    modules: int = 4096
    connections: int = 8192
    joint_loops: int = 64
    solve_loops: int = 4
    solve_modules: int = 256
    module_id_chars: int = 64
    catalog_types: int = 256
    links_per_type: int = 32
    ports_per_type: int = 64
    parameters_per_type: int = 64
    port_number: int = 999
    expression_chars: int = 200
    expression_nodes: int = 64
    expression_depth: int = 16
    exponent: float = 64.0
    aim_links: int = 8192
    aim_joints: int = 8192
    aim_entries: int = 1 << 20
    twist_trials: int = 20000
    hint_connections: int = 128


limits = Limits()


# ------------------------------------------------------------ reading JSON
# A JSON string: the quote, then (possessively: no backtracking) anything but
# a quote or backslash, or an escaped character, then the closing quote.
_JSON_STRING = re.compile(r'"(?:[^"\\]++|\\.)*+"', re.S)
_CHUNK = 1 << 20


def json_depth(text: str) -> int:
    """How deep arrays and objects nest in ``text``: one linear scan, no
    recursion (``json.loads`` recurses once per level)."""
    b = np.frombuffer(_JSON_STRING.sub("", text).encode("utf-8", errors="replace"), dtype=np.uint8)
    deepest = level = 0
    for start in range(0, b.size, _CHUNK):
        c = b[start:start + _CHUNK]
        step = ((c == 0x5B) | (c == 0x7B)).astype(np.int32) - ((c == 0x5D) | (c == 0x7D))
        if step.any():
            run = np.cumsum(step) + level
            deepest, level = max(deepest, int(run.max())), int(run[-1])
    return deepest


def _parse_int(s: str) -> int:
    digits = len(s.lstrip("-"))
    if digits > limits.number_chars:
        raise ValueError(f"a whole number of {digits} digits (at most {limits.number_chars} are read)")
    return int(s)


def _parse_float(s: str) -> float:
    if len(s) > limits.number_chars:
        raise ValueError(f"a number written with {len(s)} characters (at most {limits.number_chars} are read)")
    x = float(s)
    if not math.isfinite(x):
        raise ValueError(f"the number {s} is too large")
    return x


def _parse_constant(s: str):
    raise ValueError(f"{s} is not a number (JSON has no NaN or Infinity)")


def parse_json(text: str, source: str, error: type[Exception], not_json: str = "not valid JSON") -> Any:
    """``json.loads`` within the limits: depth checked first, numbers
    bounded, NaN/Infinity refused; every problem raised as ``error``
    (``not_json`` starts the message of a syntax error)."""
    depth = json_depth(text)
    if depth > limits.json_depth:
        raise error(f"{source}: arrays and objects nested {depth} deep; at most {limits.json_depth} levels are read")
    try:
        return json.loads(text, parse_int=_parse_int, parse_float=_parse_float, parse_constant=_parse_constant)
    except json.JSONDecodeError as e:
        raise error(f"{source}: {not_json}: {e.msg} at line {e.lineno} column {e.colno}") from None
    except (ValueError, RecursionError, MemoryError) as e:
        raise error(f"{source}: {not_json}: {e}") from None


def check_size(n_bytes: int, source: str, error: type[Exception]) -> None:
    if n_bytes > limits.file_bytes:
        raise error(f"{source}: the file is {n_bytes} bytes; at most {limits.file_bytes} bytes are read")


def read_text(path: Path, source: str, error: type[Exception]) -> str:
    """A file's text, refused if it is not a regular file (a FIFO or device
    is never opened for blocking reads: ``_files.read_regular``), larger
    than ``limits.file_bytes`` (checked by fstat before reading, and by
    reading at most one byte more) or not UTF-8."""
    from ._files import read_regular

    data = read_regular(path, source, error, limits.file_bytes)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{source}: not UTF-8 text (byte {e.start}); expected a JSON file") from None
