"""``designer examples``: the example designs and task files that ship with the designer.

    designer examples                 list them: name, what it is, its title
    designer examples --copy DIR      copy them into DIR (tasks into DIR/tasks/), never over a file

An example's name stands for its file wherever a command takes a FILE
(``designer fk fig3b_ring``; ``_common.resolve_file``), so that a pip install
needs no clone: the files are package data (``designer/_data/examples`` in a
wheel, ``examples/`` in a clone; ``designer._resources``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..model._errors import DesignerError


def example_entries() -> list[tuple[str, str, Path]]:
    """(name, kind, path) of every example file: designs first, then task files (``tasks/NAME``)."""
    from .._resources import EXAMPLES_DIR
    from ..model._files import regular_files

    out = [(p.stem, "AIM" if p.stem.endswith("_aim") else "design", p) for p in regular_files(EXAMPLES_DIR)]
    out += [(f"tasks/{p.stem}", "task", p) for p in regular_files(EXAMPLES_DIR / "tasks")]
    return out


def _title(path: Path) -> str:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return ""
    if not isinstance(data, dict):
        return ""
    if data.get("format") == "modular-designer/aim" and not data.get("title"):
        return "a bare AIM JSON file (the matrix alone): designer import-aim builds its design"
    return str(data.get("title") or "")


def cmd_examples(a) -> int:
    entries = example_entries()
    if not a.copy:
        width = max(len(n) for n, _, _ in entries)
        for name, kind, path in entries:
            print(f"{name:<{width}}  {kind:<6}  {_title(path)}")
        first = next((n for n, kind, _ in entries if kind == "design"), "NAME")
        print(f"\n(a name stands for its file: designer fk {first}; copy them all: designer examples --copy DIR)")
        return 0
    from ..model._files import OutputFolder, read_regular
    from ..model._limits import limits

    target = OutputFolder(Path(a.copy), DesignerError)
    names = [("tasks/" if kind == "task" else "") + path.name for _, kind, path in entries]
    existing = [n for n in names if (Path(a.copy) / n).exists()]
    if existing:
        raise DesignerError(f"{a.copy}: {', '.join(existing[:5])}{' ...' if len(existing) > 5 else ''} exist(s) "
                            "already; nothing copied (choose another folder or remove them)")
    target.check(names)
    for name, (_, _, path) in zip(names, entries):
        target.write_bytes(name, read_regular(path, str(path), DesignerError, limits.file_bytes))
    print(f"copied {len(names)} example files into {a.copy}/ (designs, and search tasks in tasks/)")
    print(f"  designer fk {Path(a.copy) / names[0]}", file=sys.stderr)
    return 0


def register(sub) -> None:
    sp = sub.add_parser("examples", help="list the example designs and tasks, or copy them into a folder",
                        description="List the example designs and search tasks that ship with the designer, or "
                                    "copy them. Any command that takes a FILE also takes an example's name.",
                        epilog="examples:\n  designer examples\n  designer examples --copy my-examples\n"
                               "  designer fk fig3b_ring", formatter_class=_raw())
    sp.add_argument("--copy", metavar="DIR", help="copy every example into DIR (made if absent; tasks into DIR/tasks/); "
                                                  "refused if any would overwrite a file")
    sp.set_defaults(fn=cmd_examples)


def _raw():
    import argparse

    return argparse.RawDescriptionHelpFormatter
