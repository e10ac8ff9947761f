"""The exploration subcommands of ``designer``: same, canonical, enumerate, search.

    designer same A B                       exit 0 same robot, 1 not (says the first difference), 2 bad input
    designer canonical FILE [-o OUT.json]   the canonical design and its hash
    designer enumerate --types T1[,T2...] --max-modules N [--twists 0|all] [--collision-free]
                       [--root-types T1[,T2...]] [--count] [--unrooted] [--no-metrics] [-o OUT.jsonl]
                       [--workers N | --scheduler ADDRESS] [--progress | --no-progress]
    designer search TASK.json [-o results.jsonl] [--top K] [--workers N | --scheduler ADDRESS]

``register(sub, add)`` is called by ``designer.cli.build_parser``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..model import DesignerError
from ._common import _catalog as cli_catalog
from ._common import _load, _positive_int


def _catalog(path):
    from ..model import builtin_catalog

    return cli_catalog(path) or builtin_catalog()


def cmd_same(a) -> int:
    from ..explore import same_robot

    da, db = _load(a.a, a.catalog), _load(a.b, a.catalog)
    res = same_robot(da, db)
    print(res.message)
    for note in res.notes:
        print(f"note: {note}")
    if not res.same:
        print(f"A {a.a}: {res.hash_a}\nB {a.b}: {res.hash_b}")
    return 0 if res.same else 1


def cmd_canonical(a) -> int:
    from ..explore import canonical_design, canonical_form
    from ..formats import design_document, dumps

    d = _load(a.file, a.catalog)
    form = canonical_form(d)
    cd = canonical_design(d, form)
    doc = design_document(cd, title=f"canonical form {form.hash}")
    out = {"hash": form.hash, "unrooted_hash": canonical_form(d, rooted=False).hash,
           "roots": [ids[0] for ids in form.ids], "design": doc}
    if a.output:
        from ..model._files import OutputFolder

        OutputFolder(Path(a.output).parent, DesignerError).write_text(Path(a.output).name, dumps(doc))
        out["written"] = a.output
    print(json.dumps(out, indent=2))
    return 0


def _twists(text: str) -> str:
    if text not in ("0", "all"):
        raise argparse.ArgumentTypeError(f"expected 0 or all, got {text!r}")
    return text


def _count(text: str) -> int:

    return _positive_int(text)


def _type_list(text: str | None, what: str, cat, within=None) -> list[str]:
    names = [t.strip() for t in (text or "").split(",") if t.strip()]
    if not names:
        raise DesignerError(f"{what}: give at least one module type")
    for t in names:
        if t not in cat:
            raise DesignerError(f"{what}: unknown module type {t!r} (catalog: {', '.join(cat.names)})")
        if within is not None and t not in within:
            raise DesignerError(f"{what}: {t!r} is not one of --types ({', '.join(within)})")
    return names


_HOOKED = False  # sys.unraisablehook wrapped (once per process)


def _take_ctrl_c():
    """Ctrl-C stops this command whatever SIGINT handling it inherited: a shell's background job (``cmd &``),
    nohup and some CI runners start it with SIGINT ignored, and Python keeps an ignored SIGINT. The long
    commands (enumerate, search) install a handler that raises KeyboardInterrupt, as Python's own does, and
    also sets the returned event: a KeyboardInterrupt raised while the main thread runs a garbage-collector
    callback or a finaliser (Dask's client has one of each) is discarded by Python, so the command checks the
    event as well (the search's ``should_stop``) and still stops. That lost exception is not printed either:
    one Ctrl-C, one line."""
    import signal
    import threading

    global _HOOKED
    event = threading.Event()  # each command its own: an earlier command's Ctrl-C does not stop this one
    if threading.current_thread() is not threading.main_thread():
        return event

    def handler(_signum, _frame):
        event.set()
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    if not _HOOKED:  # once per process, however many commands a library caller runs
        _HOOKED = True
        default_hook = sys.unraisablehook

        def unraisable(info):
            if isinstance(info.exc_value, KeyboardInterrupt):
                return  # Python dropped it (a gc callback, a __del__); the handler's event carries it
            default_hook(info)

        sys.unraisablehook = unraisable
    return event


def cmd_enumerate(a) -> int:
    """``designer enumerate``: the command around ``designer.explore._enumerate_run.run_enumeration``; Ctrl-C
    stops it whatever it inherited (``_take_ctrl_c``), keeping the finished parts for a rerun."""
    _take_ctrl_c()
    try:
        return _enumerate_command(a)
    except KeyboardInterrupt:  # outside the run's own handling (while it loads the catalog, say)
        print("interrupted before any robot was written", file=sys.stderr)
        return 130


def _enumerate_command(a) -> int:
    from ..explore._enumerate_run import EnumerationJob, run_enumeration

    cat = _catalog(a.catalog)
    types = _type_list(a.types, "--types", cat)
    roots = _type_list(a.root_types, "--root-types", cat, types) if a.root_types is not None else None
    job = EnumerationJob(tuple(types), a.max_modules, twists=a.twists, collision_free=a.collision_free,
                         rooted=not a.unrooted, root_types=tuple(roots) if roots else None, metrics=not a.no_metrics)
    progress = True if a.progress else (False if a.no_progress else None)
    res = run_enumeration(cat, job, a.output, count_only=a.count, workers=a.workers, scheduler=a.scheduler,
                          progress=progress)
    total = sum(res.counts.values())
    if res.interrupted:
        if a.count:
            print(f"interrupted: counted {total} robots in {res.parts_done} of {res.parts} parts "
                  f"({res.seconds:.2f} s); nothing written", file=sys.stderr)
        elif a.output:
            where = f"{a.output} (merged)" if res.merged else f"{res.parts_dir}/"
            print(f"interrupted: {res.written} robots written to {where} in {res.parts_done} of {res.parts} parts "
                  f"({res.seconds:.2f} s); run the same command again to resume", file=sys.stderr)
        else:
            print(f"interrupted: 0 robots written (standard output gets every robot, ordered by hash, at the end; "
                  f"{total} were listed in {res.seconds:.2f} s); use -o FILE to resume after an interruption",
                  file=sys.stderr)
        return 130
    if a.count:
        print(json.dumps({"counts": {str(n): c for n, c in sorted(res.counts.items())}}))
        print(f"{total} robots in {res.seconds:.2f} s", file=sys.stderr)
        return 0
    if a.output:
        resumed = f" ({res.parts_resumed} of {res.parts} parts from an earlier run)" if res.parts_resumed else ""
        print(f"wrote {res.written} robots to {a.output} in {res.seconds:.2f} s{resumed}", file=sys.stderr)
    return 0


def cmd_search(a) -> int:
    """``designer search``: the command around ``designer.explore.search``.

    Ctrl-C stops it whatever SIGINT handling it inherited (``_take_ctrl_c``): the records found are kept
    and one line says so."""
    ctrl_c = _take_ctrl_c()
    try:
        return _search_command(a, ctrl_c.is_set)
    except KeyboardInterrupt:
        print(f"interrupted: what was evaluated is in {a.output}; rerun the same command to resume", file=sys.stderr)
        return 130


def _search_command(a, ctrl_c=None) -> int:
    from ..explore import load_task, search

    task, source = load_task(a.task)
    progress = True if a.progress else (False if a.no_progress else None)
    res = search(task, cli_catalog(a.catalog), a.output, top=a.top, workers=a.workers, scheduler=a.scheduler,
                 progress=progress, top_dir=a.top_dir, source=source, should_stop=ctrl_c)
    feasible = sum(1 for r in res.records if r["score"]["feasible"])
    summary = {
        "task": task.title or a.task,
        "candidates": res.candidates,
        "evaluated": res.evaluated,
        "resumed": res.resumed,
        "reach_every_target": feasible,
        "seconds": round(res.seconds, 2),
        "candidates_per_s": round(res.rate, 2),
        "workers": res.workers_used or "none: evaluated in this process",
        "output": a.output,
        "top": res.top_files,
    }
    if res.stopped_after is not None:
        summary["stopped"] = (f"after {res.stopped_after} modules: {a.top} candidates of that size or fewer reach "
                              "every target, so no larger one can rank above them (set \"exhaustive\" to go on)")
    if res.interrupted:
        summary["interrupted"] = "stopped by Ctrl-C; everything evaluated is in the output: rerun to resume"
    print(json.dumps(summary, indent=2))
    if res.interrupted:
        if not res.candidates:
            print("interrupted while listing the candidates: nothing was evaluated", file=sys.stderr)
        else:
            print(f"interrupted: {res.evaluated} candidates evaluated by this run are in {a.output} "
                  f"({res.evaluated + res.resumed} of {res.candidates} in all); rerun the same command to resume",
                  file=sys.stderr)
        return 130
    if not feasible:
        print("no candidate reaches every target", file=sys.stderr)
        return 1
    return 0


def register(sub, add) -> None:
    """Add the exploration subcommands to ``designer``'s parser (``add`` is
    designer.cli's helper: a subparser with FILE and --catalog)."""
    sp = add("same", cmd_same, "exit 0 if two designs are the same robot (relabelled modules, module symmetries), "
             "1 if not, naming the first difference", file=False)
    sp.add_argument("a", metavar="A", help="design file or AIM JSON file")
    sp.add_argument("b", metavar="B", help="design file or AIM JSON file")
    sp = add("canonical", cmd_canonical, "print the canonical design and its hash (same robot, same hash)")
    sp.add_argument("-o", "--output", metavar="OUT.json", help="also write the canonical design file")
    sp = add("enumerate", cmd_enumerate, "list every non-isomorphic tree assembly of 1 to N modules, each once",
             file=False)
    sp.add_argument("--types", required=True, metavar="T1[,T2...]", help="module types to draw from")
    sp.add_argument("--max-modules", type=_count, required=True, metavar="N",
                    help="largest robot, in modules (every size from 1 to N is listed)")
    sp.add_argument("--twists", type=_twists, default="all", help="0: only twist 0; all (default): each type's twists")
    sp.add_argument("--collision-free", action="store_true", help="drop assemblies that interpenetrate at home pose")
    sp.add_argument("--root-types", metavar="T1[,T2...]",
                    help="types the root (the module welded to the ground) may have, like a task's root_types "
                         "(default: any of --types)")
    sp.add_argument("--count", action="store_true", help='print only {"counts": {"1": c1, ...}}')
    sp.add_argument("--unrooted", action="store_true",
                    help="count free assemblies (by default the root, the module welded to the ground, is part of the robot)")
    sp.add_argument("--no-metrics", action="store_true",
                    help="leave the graph metrics out of each line (they cost about 3 ms a robot)")
    sp.add_argument("-o", "--output", metavar="OUT.jsonl",
                    help="write the JSON lines (ordered by hash) here instead of standard output; an interrupted "
                         "run keeps its finished parts in OUT.jsonl.parts/ and the same command resumes")
    g = sp.add_mutually_exclusive_group()
    g.add_argument("--workers", type=_count, metavar="N",
                   help="split the enumeration into subtrees on N local Dask worker processes (default: this process)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="split it on a running Dask cluster (tcp://host:8786)")
    g = sp.add_mutually_exclusive_group()
    g.add_argument("--progress", action="store_true", help="always show progress (default: on a terminal)")
    g.add_argument("--no-progress", action="store_true", help="never show progress")
    sp = add("search", cmd_search, "search the enumerated designs for the best robot for a task (on Dask)", file=False)
    sp.add_argument("task", metavar="TASK.json", help="task file (schemas/task.schema.json)")
    sp.add_argument("-o", "--output", default="results.jsonl", metavar="results.jsonl",
                    help="one JSON line per candidate; an existing file is resumed (default results.jsonl)")
    sp.add_argument("--top", type=_count, default=3, metavar="K", help="write the best K as design files (default 3)")
    sp.add_argument("--top-dir", metavar="DIR", help="folder for the top designs (default: OUTPUT's name + '_top')")
    g = sp.add_mutually_exclusive_group()
    g.add_argument("--workers", type=_count, metavar="N",
                   help="evaluate on a local Dask cluster of N worker processes (default: in this process, and on "
                        "one worker per core too when the task would take more than a few seconds)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="use a running Dask cluster (tcp://host:8786)")
    sp.add_argument("--progress", action="store_true", help="always show the progress bar")
    sp.add_argument("--no-progress", action="store_true", help="never show the progress bar")
