"""The ``designer`` command line.

    designer aim FILE [--json]
    designer import-aim AIM.json -o DESIGN.json [--module-type NAME]
    designer metrics FILE
    designer validate FILE
    designer fk FILE [--q VALUES.json]
    designer export-urdf FILE -o OUT.urdf
    designer export-mjcf FILE -o OUT.xml
    designer check FILE [--q VALUES.json | --random [--seed S]]
    designer workspace FILE --samples N [--tool LINK] [-o cloud.ply] [--allow-collisions]
    designer serve [--host H] [--port P] [--design FILE] [--autosave PATH] [--token T] [--allow-origin O]
                   [--explore-workers N | --scheduler ADDRESS]

FILE is a design file or an AIM JSON file (bare or full). Bad input prints
what is wrong and where, never a traceback, and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .core import (
    DesignerError,
    aim_document,
    build_aim,
    design_document,
    dumps,
    load,
    metrics,
)
from .core._aim import design_from_aim_data
from .core._errors import FileFormatError
from .core._io import _load_json


def _catalog(catalog_path: str | None):
    """The built-in catalog plus a user's file, saying which built-ins it replaces."""
    if not catalog_path:
        return None
    from .core import builtin_catalog, load_catalog_file

    cat = load_catalog_file(catalog_path)
    builtin = builtin_catalog()
    for name in builtin.names:
        if cat[name] is not builtin[name]:
            print(f"note: {catalog_path} replaces the built-in module type {name!r}", file=sys.stderr)
    return cat


def _meshes(catalog_path: str | None):
    """The mesh folders the designer trusts: its own, and a --catalog file's."""
    from .core._meshes import default_mesh_library

    return default_mesh_library([Path(catalog_path).resolve().parent] if catalog_path else [])


def _load(path: str, catalog_path: str | None = None):
    return load(Path(path), catalog=_catalog(catalog_path))


def cmd_aim(a) -> int:
    d = _load(a.file, a.catalog)
    if a.json:
        sys.stdout.write(dumps(aim_document(d)))
    else:
        print(build_aim(d).to_text())
    return 0


def cmd_import_aim(a) -> int:
    cat = _catalog(a.catalog)
    data, source = _load_json(Path(a.aim))
    if not isinstance(data, dict):
        raise FileFormatError(f"{source}: expected a JSON object")
    if data.get("format") != "modular-designer/aim":
        raise FileFormatError(f"{source}: at format: expected 'modular-designer/aim' (an AIM JSON file), "
                              f"got {data.get('format')!r}")
    named = a.module_type is not None  # a type the user asked for is used, or the import is refused
    module_type = a.module_type or "robmat"
    d = design_from_aim_data(data, source, module_type=module_type, catalog=cat, strict_module_type=named)
    if named and data.get("design") is not None:
        print(f"note: --module-type {module_type} is not used: {source} has a design section, which gives the "
              "module types", file=sys.stderr)
    elif named:
        other = [f"{m.id} ({m.type})" for m in d.modules if m.type != module_type]
        if other:
            print(f"note: --module-type {module_type} cannot form every module of {source}; of other types: "
                  f"{', '.join(other[:10])}{f' and {len(other) - 10} more' if len(other) > 10 else ''}",
                  file=sys.stderr)
    Path(a.output).write_text(dumps(design_document(d)))
    print(f"wrote {a.output}: {len(d.modules)} modules, {len(d.connections)} connections")
    return 0


def cmd_metrics(a) -> int:
    print(json.dumps(metrics(_load(a.file, a.catalog)), indent=2))
    return 0


def cmd_validate(a) -> int:
    d = _load(a.file, a.catalog)
    try:  # the page would refuse a design whose meshes it cannot read
        library = _meshes(a.catalog)
        library.check_types([d.catalog[t] for t in sorted({m.type for m in d.modules})])
        library.check_environment(d.environment)
    except DesignerError as e:
        raise DesignerError(f"{a.file}: {e}") from None
    m = metrics(d, pattern_budget=0)
    print(f"{a.file}: valid design: {m['modules']} modules, {m['links']} links, {m['joints']} joints, "
          f"{m['loops']} loop(s), {m['molecules']} molecule(s)")
    return 0


def _with_q(d, path: str):
    """The design at the joint values of a --q file ({axis name: radians})."""
    data, source = _load_json(Path(path))
    if not isinstance(data, dict) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                             for v in data.values()):
        raise FileFormatError(f"{source}: expected a JSON object mapping joint-axis names to radians")
    try:
        return d.set_joint_values(data)
    except DesignerError as e:
        raise DesignerError(f"{source}: {e}") from None


def cmd_fk(a) -> int:
    from .core import model_of

    d = _load(a.file, a.catalog)
    if a.q:
        d = _with_q(d, a.q)
    model = model_of(d)
    poses = model.fk(d.q_vector())
    out = {
        "axes": dict(zip(model.axis_names, map(float, d.q_vector()))),
        "links": [],
    }
    for i in sorted(range(model.n_links), key=lambda i: int(model.labels[i][1:])):
        l = model.links[i]
        t = d.type_of(l.module)
        out["links"].append({
            "label": model.labels[i],
            "module": l.module,
            "role": t.links[l.index].name,
            "T_world_link": np.round(poses[i], 12).tolist(),
        })
    print(json.dumps(out, indent=2))
    return 0


def _export_with_meshes(a, export):
    """Run ``export(design, mesh_dir=... | mesh_filename=...)`` for ``a.file``
    (it returns the result, whose ``xml`` goes to ``a.output``, and other
    files to write beside it by name) and write them. Without --mesh-dir the
    meshes travel with the files: each is copied beside them (meshes/) from
    where it lies in the trusted folders. Returns the design and the result."""
    d = _load(a.file, a.catalog)
    out = Path(a.output)
    copied: list[Path] = []
    if a.mesh_dir:
        res, extra = export(d, mesh_dir=a.mesh_dir)
    else:
        import shutil

        library = _meshes(a.catalog)
        folder = out.resolve().parent / "meshes"
        chosen: dict[str, Path] = {}

        def filename(name: str) -> str:
            try:
                chosen[name] = library.path(name)
            except DesignerError as e:
                raise DesignerError(f"{a.file}: {e} (pass --mesh-dir DIR to name the meshes' folder yourself)") from None
            return f"meshes/{name}"

        res, extra = export(d, mesh_filename=filename)
        for name, src in sorted(chosen.items()):
            dst = folder / name
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
            copied.append(dst)
    out.write_text(res.xml)
    print(f"wrote {a.output}" + (f" and {len(copied)} meshes in {out.parent / 'meshes'}/" if copied else ""))
    for name, (text, what) in extra.items():
        (out.parent / name).write_text(text)
        print(f"wrote {out.parent / name} ({what})")
    return d, res


def cmd_export_urdf(a) -> int:
    from .core._urdf import export_environment_urdf, export_urdf

    env_notes: list[str] = []

    def export(d, **mesh):
        res = export_urdf(d, **mesh)
        env = export_environment_urdf(d, **mesh)  # the floor and obstacles: a URDF of their own
        if env is None:
            return res, {}
        env_notes.extend(env[1])
        return res, {"environment.urdf": (env[0], "the floor and obstacles")}

    _d, res = _export_with_meshes(a, export)
    for n in env_notes:
        print(f"note: {n}", file=sys.stderr)
    for cut in res.cut_connections:
        print(f"note: {cut}", file=sys.stderr)
    return 0


def cmd_export_mjcf(a) -> int:
    from .core._mjcf import export_mjcf

    library = _meshes(a.catalog)
    _d, res = _export_with_meshes(a, lambda d, **mesh: (export_mjcf(d, meshes=library, **mesh), {}))
    for cut in res.cut_connections:
        print(f"note: {cut.describe().replace('; cut', '; kept as a weld equality')}", file=sys.stderr)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    return 0


def cmd_workspace(a) -> int:
    from .core import model_of
    from .core._workspace import sample_workspace, write_ply

    d = _load(a.file, a.catalog)
    model = model_of(d)
    if a.tool:
        if a.tool not in model.labels:
            raise DesignerError(f"--tool {a.tool}: no such link (links: {', '.join(sorted(model.labels, key=lambda s: int(s[1:])))})")
        link = model.labels.index(a.tool)
    else:
        from .core import metrics as _m

        ee = _m(d, pattern_budget=0)["end_effectors"]
        if not ee:
            raise DesignerError("the design has no end-effector; pass --tool LINK")
        link = model.labels.index(ee[-1])
    progress = None
    bar = None
    if a.samples >= 20000 and sys.stderr.isatty() or a.progress:
        from tqdm import tqdm

        bar = tqdm(total=a.samples, unit="samples", file=sys.stderr)
        progress = lambda done, total: bar.update(done - bar.n)
    cm = None
    if not a.allow_collisions:  # collision-free by default (--collision-free, the old switch, says the same)
        from .core._collision import collision_model_of

        cm = collision_model_of(d, _meshes(a.catalog))
    ws = sample_workspace(model, link, a.samples, rng=np.random.default_rng(a.seed), q_base=d.q_vector(),
                          progress=progress, collision_model=cm)
    if bar is not None:
        bar.close()
    summary = {"link": model.labels[link], **ws.summary()}
    if cm is not None and not ws.n_points:
        print(f"note: at every one of the {ws.n_samples} samples links interpenetrate (each other, the floor or an "
              "obstacle): no collision-free pose was found; --allow-collisions keeps them", file=sys.stderr)
    if a.output:
        write_ply(ws.points, a.output)
        summary["ply"] = a.output
    print(json.dumps(summary, indent=2))
    return 0


def cmd_serve(a) -> int:
    from .app import serve

    return serve(host=a.host, port=a.port, design_file=a.design, autosave=a.autosave, catalog_file=a.catalog,
                 examples_dir=a.examples, token=a.token, allow_origins=a.allow_origin,
                 explore_workers=a.explore_workers, scheduler=a.scheduler)


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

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

    sp = add("aim", cmd_aim, "print the AIM as the paper prints it, or as AIM JSON")
    sp.add_argument("--json", action="store_true", help="print AIM JSON")
    sp = add("import-aim", cmd_import_aim, "rebuild a design from an AIM JSON file (bare or full)", file=False)
    sp.add_argument("aim", metavar="AIM.json")
    sp.add_argument("-o", "--output", required=True, metavar="DESIGN.json")
    sp.add_argument("--module-type", default=None, metavar="NAME",
                    help="catalog type for a bare AIM's modules; refused if it can form none of them (default: "
                         "robmat where it fits, other types elsewhere)")
    add("metrics", cmd_metrics, "graph-complexity metrics as one JSON object")
    add("validate", cmd_validate, "check a file; exit 0 if it holds a valid design")
    sp = add("fk", cmd_fk, "forward kinematics: every link's pose T_world_link as JSON")
    sp.add_argument("--q", metavar="VALUES.json", help="JSON object mapping joint-axis names (J3_q2) to radians")
    sp = add("export-urdf", cmd_export_urdf, "export the design as URDF (loops cut at a connector)")
    sp.add_argument("-o", "--output", required=True, metavar="OUT.urdf")
    sp.add_argument("--mesh-dir", help="folder the URDF names for its meshes, copying nothing (default: the meshes "
                                       "are copied into meshes/ beside OUT and named from there)")
    sp = add("export-mjcf", cmd_export_mjcf, "export the design as MJCF for MuJoCo (loops kept as weld equalities)")
    sp.add_argument("-o", "--output", required=True, metavar="OUT.xml")
    sp.add_argument("--mesh-dir", help="folder the MJCF names for its meshes, copying nothing (default: the meshes "
                                       "are copied into meshes/ beside OUT and named from there)")
    sp = add("workspace", cmd_workspace, "sample the reachable positions of an end-effector")
    sp.add_argument("--samples", type=_positive_int, required=True)
    sp.add_argument("--tool", metavar="LINK", help="link label (default: the last end-effector)")
    sp.add_argument("-o", "--output", metavar="cloud.ply")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--progress", action="store_true", help="always show a progress bar")
    which = sp.add_mutually_exclusive_group()
    which.add_argument("--collision-free", action="store_true",
                       help="drop samples at which links interpenetrate, reported as n_colliding (the default)")
    which.add_argument("--allow-collisions", action="store_true",
                       help="keep the samples at which links interpenetrate (n_colliding: null)")
    sp = add("serve", cmd_serve, "start the web designer", file=False)
    sp.add_argument("--host", default="127.0.0.1",
                    help="address to listen on (default 127.0.0.1, this machine only; 0.0.0.0 for every address, "
                         "which requires an access token)")
    sp.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 for any free port)")
    sp.add_argument("--token", help="access token the page must present (default: none on loopback, a random one "
                                    "printed at start otherwise; also read from $MODULAR_DESIGNER_TOKEN)")
    sp.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                    help="also accept pages from this origin, e.g. https://designer.example.com behind a reverse "
                         "proxy (repeatable)")
    sp.add_argument("--design", metavar="FILE", help="open this design instead of the embedded default")
    sp.add_argument("--autosave", metavar="PATH", help="autosave file (default: ~/.local/state/modular-designer/autosave.json)")
    sp.add_argument("--examples", metavar="DIR", help="folder of example designs to offer (its tasks/ folder: "
                                                     "the Explore tab's tasks)")
    sp.add_argument("--explore-workers", type=_positive_int, metavar="N",
                    help="worker processes of the Explore tab's searches (default: one less than the cores, at least 1)")
    sp.add_argument("--scheduler", metavar="ADDRESS",
                    help="run the Explore tab's searches on this Dask scheduler (tcp://host:8786) instead")
    # The commands of other issues register themselves (each module holds its own).
    from ._cli_catalog import add_catalog_commands
    from ._cli_explore import register as explore_commands
    from ._cli_physics import register as physics_commands

    add_catalog_commands(sub)  # designer catalog ...
    physics_commands(add)  # designer check, export-mjcf
    explore_commands(sub, add)  # designer same, canonical, enumerate, search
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


if __name__ == "__main__":
    sys.exit(main())
