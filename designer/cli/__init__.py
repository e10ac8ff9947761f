"""The ``designer`` command line: one module per command group, sharing ``_common``.

    designer aim FILE [--json]
    designer import-aim AIM.json -o DESIGN.json [--module-type NAME]
    designer metrics FILE
    designer validate FILE
    designer fk FILE [--q VALUES.json]
    designer export-urdf FILE -o OUT.urdf
    designer export-mjcf FILE -o OUT.xml
    designer check FILE [--q VALUES.json]
    designer workspace FILE --samples N [--tool LINK] [-o cloud.ply]
    designer serve [--host H] [--port P] [--design FILE] [--autosave PATH] [--token T] [--allow-origin O]
                   [--explore-workers N | --scheduler ADDRESS]
    designer catalog import-timor modules.json -o catalog.json
    designer same A B | canonical FILE | enumerate ... | search TASK.json
    designer plan A B [-o plan.json] | plan --from-empty B | instructions FILE -o build.html

FILE is a design file or an AIM JSON file (bare or full). Bad input prints
what is wrong and where, never a traceback, and exits with status 2.

May import every package below it; nothing imports it but ``designer.__main__``.
"""

from __future__ import annotations

import argparse
import sys

from ..model import DesignerError
from . import _catalog, _design, _explore, _physics, _plan, _serve


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    p = argparse.ArgumentParser(prog="designer", description="Modular Designer: modular robot configurations, AIM, kinematics.")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    def add(name, fn, help_, file=True):
        sp = sub.add_parser(name, help=help_, description=help_)
        if file:
            sp.add_argument("file", metavar="FILE", help="design file or AIM JSON file")
        sp.add_argument("--catalog", help="extra catalog file (module types) to load")
        sp.set_defaults(fn=fn)
        return sp

    _design.register(add)  # aim, import-aim, metrics, validate, fk, export-urdf, export-mjcf, workspace
    _serve.register(add)  # serve
    _catalog.register(sub)  # catalog import-timor
    _physics.register(add)  # check
    _explore.register(sub, add)  # same, canonical, enumerate, search
    _plan.register(add)  # plan, instructions
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except DesignerError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. head, which stopped reading
        sys.stderr.close()
        return 0
    except OSError as e:
        where = f"{e.filename}: " if e.filename else ""
        print(f"error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
