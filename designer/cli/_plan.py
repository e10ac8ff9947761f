"""``designer plan`` and ``designer instructions``: reconfiguration plans and build instructions.

    designer plan A.json B.json [-o plan.json]      the fewest steps turning A into B
    designer plan --from-empty B.json [-o plan.json] an assembly plan
    designer instructions FILE -o build.html        printable step-by-step build instructions

``plan`` prints the plan as JSON (schemas/plan.schema.json), or with ``-o``
writes it there and prints one line per step. Exit 0 plan found, 1 no
feasible plan (the failure names the step and why), 2 bad input.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..model import DesignerError
from ._common import _load, _meshes


def cmd_plan(a) -> int:
    from ..explore._plan import plan, plan_document

    files = a.files
    if a.from_empty:
        if len(files) != 1:
            raise DesignerError(f"plan --from-empty takes one design file (the target), got {len(files)}")
        A, src, dst = None, None, files[0]
    else:
        if len(files) != 2:
            raise DesignerError(f"plan takes two design files, A and B (or --from-empty B), got {len(files)}")
        src, dst = files
        A = _load(src, a.catalog)
    B = _load(dst, a.catalog)
    p = plan(A, B, meshes=_meshes(a.catalog))
    doc = plan_document(p, src, dst)
    text = json.dumps(doc, indent=2, allow_nan=False)
    if a.output:
        Path(a.output).write_text(text + "\n")
        for i, s in enumerate(p.steps, 1):
            print(f"{i:3d}. {s.describe()}" + (f" ({s.note})" if s.note else ""))
        if p.feasible:
            print(f"{p.length} step{'s' if p.length != 1 else ''} ({p.kept_connectors} connectors kept), "
                  f"written to {a.output}")
    else:
        sys.stdout.write(text + "\n")
    if not p.feasible:
        f = p.failure or {}
        print(f"no feasible plan: step {f.get('step')} ({f.get('action', '?')}): {f.get('reason')}", file=sys.stderr)
        return 1
    return 0


def cmd_instructions(a) -> int:
    from ..explore._plan import plan
    from ..formats._instructions import write_instructions

    d = _load(a.file, a.catalog)
    meshes = _meshes(a.catalog)
    p = plan(None, d, meshes=meshes)
    if not p.feasible:
        f = p.failure or {}
        print(f"no feasible assembly order: step {f.get('step')} ({f.get('action', '?')}): {f.get('reason')}",
              file=sys.stderr)
        return 1
    write_instructions(Path(a.output), d, [s.design for s in p.steps], [s.as_dict() for s in p.steps],
                       title=Path(a.file).name, meshes=meshes, size=(a.width, a.height))
    print(f"{p.length} steps written to {a.output}")
    return 0


def register(add) -> None:
    from ._common import _positive_int

    sp = add("plan", cmd_plan, "the fewest detach/attach/connect steps turning design A into design B (or, with "
                               "--from-empty, building B), each state joined to the root, collision-free and within "
                               "torque limits; exit 0 plan found, 1 no feasible plan, 2 bad input", file=False)
    sp.add_argument("files", nargs="+", metavar="FILE", help="A.json B.json, or B.json with --from-empty")
    sp.add_argument("--from-empty", action="store_true", help="plan the assembly of B from nothing")
    sp.add_argument("-o", "--output", metavar="plan.json", help="write the plan here (default: print it)")
    sp = add("instructions", cmd_instructions, "write printable build instructions (one self-contained HTML file: "
                                               "bill of materials, one pictured step per placement, attach or "
                                               "connect)")
    sp.add_argument("-o", "--output", required=True, metavar="build.html",
                    help="the HTML file to write (one self-contained file: pictures inline, works offline)")
    sp.add_argument("--width", type=_positive_int, default=480, help="picture width in pixels (default 480)")
    sp.add_argument("--height", type=_positive_int, default=360, help="picture height in pixels (default 360)")
