"""The ``designer`` command line: one module per command group, sharing ``_common``.

    designer aim FILE [--json]
    designer import-aim AIM.json -o DESIGN.json [--module-type NAME]
    designer metrics FILE
    designer validate FILE
    designer fk FILE [--q VALUES.json]
    designer export-urdf FILE -o OUT.urdf
    designer export-mjcf FILE -o OUT.xml
    designer check FILE [--q VALUES.json]
    designer move FILE (--to Q.json | --target NAME=x,y,z ...) [--from Q0.json] [-o motion.json]
    designer workspace FILE --samples N [--tool LINK] [-o cloud.ply]
    designer serve [--host H] [--port P] [--design FILE] [--autosave PATH] [--token T] [--allow-origin O]
                   [--explore-workers N | --scheduler ADDRESS]
    designer catalog import-timor modules.json -o catalog.json
    designer same A B | canonical FILE | enumerate ... | search TASK.json
    designer examples [--copy DIR]
    designer plan A B [-o plan.json] | plan --from-empty B | instructions FILE -o build.html

FILE is a design file or an AIM JSON file (bare or full), or an example's
name (``designer fk fig3b_ring``; ``designer examples`` lists them). Bad input prints
what is wrong and where, never a traceback, and exits with status 2.

May import every package below it; nothing imports it but ``designer.__main__``.
"""

from __future__ import annotations

import argparse
import sys

from ..model._errors import DesignerError
from . import _catalog, _design, _examples, _explore, _motion, _physics, _plan, _serve

# One usage example (or a few) per command, shown at the end of its --help (issue 25).
USAGE = {
    "aim": ["designer aim fig3b_ring", "designer aim my_design.json --json > my_design.aim.json"],
    "import-aim": ["designer import-aim fig3b_bare_aim -o ring.json",
                   "designer import-aim paper.aim.json -o paper.json --module-type robmat_seed"],
    "metrics": ["designer metrics fig4_six_chain"],
    "validate": ["designer validate my_design.json && echo ok"],
    "fk": ["designer fk fig3b_ring", "designer fk fig3b_ring --q pose.json    # pose.json: {\"J1_q2\": 0.5}"],
    "export-urdf": ["designer export-urdf fig3b_ring -o out/ring.urdf    # meshes copied into out/meshes/"],
    "export-mjcf": ["designer export-mjcf fig4_two_chain -o out/chain.xml"],
    "workspace": ["designer workspace fig3b_ring --samples 20000 -o cloud.ply"],
    "serve": ["designer serve", "designer serve --design my_design.json --port 8081",
              "designer serve --host 0.0.0.0 --token SECRET --explore-workers 2"],
    "check": ["designer check fig4_six_chain", "designer check fig3b_ring --random --seed 1"],
    "catalog": ["designer catalog import-timor modules.json -o improv/catalog.json --prefix improv_"],
    "same": ["designer same fig3b_ring ring_copy.json"],
    "canonical": ["designer canonical fig3b_ring -o ring_canonical.json"],
    "enumerate": ["designer enumerate --types robmat --max-modules 2 --count",
                  "designer enumerate --types robmat,tool --max-modules 3 -o robots.jsonl"],
    "search": ["designer examples --copy ex && designer search ex/tasks/reach_three.json -o results.jsonl"],
    "move": ["designer move fig4_four_chain --to pose.json -o motion.json --simulate    # pose.json: {\"J1_q2\": 0.5}"],
    "plan": ["designer plan fig4_two_chain fig4_four_chain -o plan.json", "designer plan --from-empty fig3b_ring"],
    "instructions": ["designer instructions fig5_platforms -o build.html"],
    "examples": ["designer examples", "designer examples --copy my-examples", "designer fk fig3b_ring"],
}


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    p = argparse.ArgumentParser(prog="designer", description="Modular Designer: modular robot configurations, AIM, "
                                "kinematics.", epilog="examples:\n  designer examples\n  designer fk fig3b_ring\n"
                                "  designer serve\n\n'designer COMMAND --help' shows each command's options",
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", help="one of:")

    def add(name, fn, help_, file=True):
        sp = sub.add_parser(name, help=help_, description=help_)
        if file:
            sp.add_argument("file", metavar="FILE", help="design file or AIM JSON file, or an example's name "
                                                         "(designer examples)")
        sp.add_argument("--catalog", help="extra catalog file (module types) to load")
        sp.set_defaults(fn=fn)
        return sp

    _design.register(add)  # aim, import-aim, metrics, validate, fk, export-urdf, export-mjcf, workspace
    _serve.register(add)  # serve
    _catalog.register(sub)  # catalog import-timor
    _physics.register(add)  # check
    _explore.register(sub, add)  # same, canonical, enumerate, search
    _motion.register(add)  # move
    _plan.register(add)  # plan, instructions
    _examples.register(sub)  # examples
    for name, sp in sub.choices.items():
        if name in USAGE and not sp.epilog:
            sp.epilog = "example" + ("s" if len(USAGE[name]) > 1 else "") + ":\n" + "\n".join(
                f"  {line}" for line in USAGE[name])
            sp.formatter_class = argparse.RawDescriptionHelpFormatter
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from ._common import interpret_if_one_shot, say_if_compiling

        if argv is None:  # this process is the command (not a caller's library call): it may choose how
            interpret_if_one_shot(args)  # its kernels run, before anything has loaded them
        say_if_compiling(args.command)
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
