"""The commands on one design file: aim, import-aim, metrics, validate, fk, export-urdf, export-mjcf, workspace.

FILE is a design file or an AIM JSON file (bare or full).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..model._errors import DesignerError, FileFormatError
from ._common import _catalog, _load, _meshes, _positive_int, _with_q, resolve_file


def cmd_aim(a) -> int:
    from ..formats import aim_document, dumps
    from ..graph import build_aim

    d = _load(a.file, a.catalog)
    if a.json:
        sys.stdout.write(dumps(aim_document(d)))
    else:
        build_aim(d).write_text(sys.stdout)  # streamed: the text grows with the square of the design
        sys.stdout.write("\n")
    return 0


def cmd_import_aim(a) -> int:
    from ..formats import design_document, design_from_aim_data, dumps
    from ..formats._design_file import _load_json

    cat = _catalog(a.catalog)
    data, source = _load_json(resolve_file(a.aim))
    if not isinstance(data, dict):
        raise FileFormatError(f"{source}: expected a JSON object")
    if data.get("format") != "modular-designer/aim":
        fmt = data.get("format")
        raise FileFormatError(f"{source}: at format: expected 'modular-designer/aim' (an AIM JSON file), "
                              + (f"got {fmt!r}" if fmt is not None else "but the file has no format field"))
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
    from ..model._files import OutputFolder

    out = Path(a.output)  # its folder is made if absent, as for every -o (export-urdf, workspace, ...)
    OutputFolder(out.parent, DesignerError).write_text(out.name, dumps(design_document(d)))
    print(f"wrote {a.output}: {len(d.modules)} modules, {len(d.connections)} connections")
    return 0


def cmd_metrics(a) -> int:
    from ..graph import metrics

    print(json.dumps(metrics(_load(a.file, a.catalog)), indent=2))
    return 0


def cmd_validate(a) -> int:
    from ..graph import graph_counts
    from ..model import model_of

    d = _load(a.file, a.catalog)
    try:  # the page would refuse a design whose meshes it cannot read
        library = _meshes(a.catalog)
        library.check_types([d.catalog[t] for t in sorted({m.type for m in d.modules})])
        library.check_environment(d.environment)
    except DesignerError as e:
        raise DesignerError(f"{a.file}: {e}") from None
    model_of(d)  # it compiles: every link hangs from a root (the page compiles it to show it)
    m = graph_counts(d)
    print(f"{a.file}: valid design: {m['modules']} modules, {m['links']} links, {m['joints']} joints, "
          f"{m['loops']} loop(s), {m['molecules']} molecule(s)")
    return 0


def cmd_fk(a) -> int:
    import numpy as np

    from ..model import model_of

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
    from ..model._files import OutputFolder
    from ..model._meshes import MAX_MESH_BYTES

    d = _load(a.file, a.catalog)
    out = Path(a.output)
    target = OutputFolder(out.parent, DesignerError)  # new files only: no link followed, none written through
    copied: list[Path] = []
    chosen: dict[str, Path] = {}
    if a.mesh_dir:
        _check_mesh_dir(d, a.mesh_dir, out)
        res, extra = export(d, mesh_dir=a.mesh_dir)
    else:
        library = _meshes(a.catalog)

        def filename(name: str) -> str:
            try:
                chosen[name] = library.path(name)
            except DesignerError as e:
                raise DesignerError(f"{a.file}: {e} (pass --mesh-dir DIR to name the meshes' folder yourself)") from None
            return f"meshes/{name}"

        res, extra = export(d, mesh_filename=filename)
    target.check([out.name, *(f"meshes/{name}" for name in chosen), *extra])  # a link at any: nothing written
    for name, src in sorted(chosen.items()):
        copied.append(target.copy_from(f"meshes/{name}", src, DesignerError, MAX_MESH_BYTES))
    target.write_text(out.name, res.xml)
    print(f"wrote {a.output}" + (f" and {len(copied)} meshes in {out.parent / 'meshes'}/" if copied else ""))
    for name, (text, what) in extra.items():
        target.write_text(name, text)
        print(f"wrote {out.parent / name} ({what})")
    return d, res


def _needed_meshes(d) -> list[str]:
    """The mesh files an export of ``d`` names: its module types' link meshes and mesh collision
    shapes, and its obstacles' meshes."""
    names: set[str] = set()
    for t in {m.type for m in d.modules}:
        for link in d.catalog[t].links:
            if link.mesh:
                names.add(link.mesh)
            if isinstance(link.collision, tuple):
                names.update(s.file for s in link.collision if getattr(s, "type", None) == "mesh")
    names.update(mesh for _, mesh in d.env.mesh_files)
    return sorted(names)


def _check_mesh_dir(d, mesh_dir: str, out: Path) -> None:
    """--mesh-dir must name a folder that holds the meshes (a relative one: from the output's
    folder, as the readers of URDF and MJCF resolve it); else nothing is written."""
    absolute = Path(mesh_dir).is_absolute()
    folder = Path(mesh_dir) if absolute else out.parent / mesh_dir
    if not folder.is_dir():
        where = str(folder) if absolute else f"{folder}, taken from the output's folder"
        raise DesignerError(f"--mesh-dir {mesh_dir}: no such folder ({where}); nothing written (leave --mesh-dir out to copy the meshes beside the output)")
    missing = [n for n in _needed_meshes(d) if not (folder / n).is_file()]
    if missing:
        raise DesignerError(f"--mesh-dir {mesh_dir}: {len(missing)} mesh(es) the export names are not in {folder}: "
                            f"{', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}; nothing written (leave "
                            "--mesh-dir out to copy the meshes beside the output)")


def cmd_export_urdf(a) -> int:
    from ..formats import export_environment_urdf, export_urdf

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
    from ..formats import export_mjcf

    library = _meshes(a.catalog)
    _d, res = _export_with_meshes(a, lambda d, **mesh: (export_mjcf(d, meshes=library, **mesh), {}))
    for cut in res.cut_connections:
        print(f"note: {cut.describe().replace('; cut', '; kept as a weld equality')}", file=sys.stderr)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    return 0


def _samples(text: str) -> int:
    """--samples: a whole number from 1 to MAX_WORKSPACE_SAMPLES (docs/limits.md), refused before any work."""
    import argparse

    from ..motion._workspace import MAX_WORKSPACE_SAMPLES

    n = _positive_int(text)
    if n > MAX_WORKSPACE_SAMPLES:
        raise argparse.ArgumentTypeError(f"at most {MAX_WORKSPACE_SAMPLES:,} samples (docs/limits.md), got {n:,}")
    return n


def cmd_workspace(a) -> int:
    import numpy as np

    from ..model import model_of
    from ..motion._workspace import PlyWriter, sample_workspace

    d = _load(a.file, a.catalog)
    model = model_of(d)
    if a.tool:
        if a.tool not in model.labels:
            raise DesignerError(f"--tool {a.tool}: no such link (links: {', '.join(sorted(model.labels, key=lambda s: int(s[1:])))})")
        link = model.labels.index(a.tool)
    else:
        from ..graph import metrics as _m

        ee = _m(d, pattern_budget=0)["end_effectors"]
        if not ee:
            raise DesignerError("the design has no end-effector; pass --tool LINK")
        link = model.labels.index(ee[-1])
    progress = None
    bar = None
    if a.progress or (a.samples >= 20000 and sys.stderr.isatty() and not a.no_progress):
        from tqdm import tqdm

        bar = tqdm(total=a.samples, unit="samples", file=sys.stderr)
        progress = lambda done, total: bar.update(done - bar.n)
    cm = None
    if not a.allow_collisions:  # collision-free by default (--collision-free, the old switch, says the same)
        from ..physics import collision_model_of

        cm = collision_model_of(d, _meshes(a.catalog))
    ply = PlyWriter(a.output) if a.output else None
    try:  # the points stream into the PLY file; only the hull's vertices stay in memory
        ws = sample_workspace(model, link, a.samples, rng=np.random.default_rng(a.seed), q_base=d.q_vector(),
                              progress=progress, collision_model=cm, keep_points=False,
                              on_points=None if ply is None else ply.add)
    except BaseException:
        if ply is not None:
            ply.abort()
        raise
    finally:
        if bar is not None:
            bar.close()
    summary = {"link": model.labels[link], **ws.summary()}
    summary["collisions"] = _collision_words(d, cm)
    if cm is not None and not ws.n_points:
        print(f"note: at every one of the {ws.n_samples} samples links interpenetrate (each other, the floor or an "
              "obstacle): no collision-free pose was found; --allow-collisions keeps them", file=sys.stderr)
    if ply is not None:
        ply.close()
        summary["ply"] = a.output
    print(json.dumps(summary, indent=2))
    return 0


def _collision_words(d, cm) -> str:
    """What the workspace's points exclude, in words: the floor applies unless --allow-collisions."""
    if cm is not None:
        floor = f"the floor (z = {cm.floor_z:g} m)" if cm.floor_z is not None else "no floor (the design has none)"
        obstacles = len(d.env.obstacles)
        return (f"dropped (n_colliding): samples at which links interpenetrate each other, {floor} or one of "
                f"{obstacles} obstacle(s); --allow-collisions keeps them")
    return ("kept: samples at which links interpenetrate each other, reach below the floor or into an obstacle "
            "count as reachable (--allow-collisions)")


def register(add) -> None:
    """Add these commands (``add``: a subparser with FILE and --catalog)."""
    sp = add("aim", cmd_aim, "print the AIM as the paper prints it, or as AIM JSON")
    sp.add_argument("--json", action="store_true", help="print AIM JSON")
    sp = add("import-aim", cmd_import_aim, "rebuild a design from an AIM JSON file (bare or full)", file=False)
    sp.add_argument("aim", metavar="AIM.json", help="AIM JSON file (bare or full), or an example's name")
    sp.add_argument("-o", "--output", required=True, metavar="DESIGN.json",
                    help="design file to write (its folder is made if absent)")
    sp.add_argument("--module-type", default=None, metavar="NAME",
                    help="catalog type for a bare AIM's modules; refused if it can form none of them (default: "
                         "robmat where it fits, other types elsewhere)")
    add("metrics", cmd_metrics, "graph-complexity metrics as one JSON object")
    add("validate", cmd_validate, "check a file; exit 0 if it holds a valid design")
    sp = add("fk", cmd_fk, "forward kinematics: every link's pose T_world_link as JSON")
    sp.add_argument("--q", metavar="VALUES.json", help="JSON object mapping joint-axis names (J3_q2) to radians")
    sp = add("export-urdf", cmd_export_urdf, "export the design as URDF (loops cut at a connector)")
    sp.add_argument("-o", "--output", required=True, metavar="OUT.urdf",
                    help="URDF file to write (its folder is made if absent; environment.urdf beside it)")
    sp.add_argument("--mesh-dir", metavar="DIR",
                    help="folder the URDF names for its meshes, copying nothing: it must hold them (a relative DIR "
                         "is taken from OUT's folder; default: the meshes are copied into meshes/ beside OUT)")
    sp = add("export-mjcf", cmd_export_mjcf, "export the design as MJCF for MuJoCo (loops kept as weld equalities)")
    sp.add_argument("-o", "--output", required=True, metavar="OUT.xml",
                    help="MJCF file to write (its folder is made if absent)")
    sp.add_argument("--mesh-dir", metavar="DIR",
                    help="folder the MJCF names for its meshes, copying nothing: it must hold them (a relative DIR "
                         "is taken from OUT's folder; default: the meshes are copied into meshes/ beside OUT)")
    sp = add("workspace", cmd_workspace, "sample the reachable positions of an end-effector")
    sp.add_argument("--samples", type=_samples, required=True, metavar="N",
                    help="joint-space samples to draw, uniform within the limits (1 to 10,000,000; memory stays "
                         "bounded whatever N)")
    sp.add_argument("--tool", metavar="LINK", help="link label (default: the last end-effector)")
    sp.add_argument("-o", "--output", metavar="cloud.ply", help="also write the reachable points as an ASCII PLY "
                                                                "point cloud (written as they come)")
    sp.add_argument("--seed", type=int, default=0, help="seed of the sampling (default 0: the same points each run)")
    bars = sp.add_mutually_exclusive_group()
    bars.add_argument("--progress", action="store_true", help="always show a progress bar (default: on a terminal "
                                                             "from 20,000 samples)")
    bars.add_argument("--no-progress", action="store_true", help="never show a progress bar")
    which = sp.add_mutually_exclusive_group()
    which.add_argument("--collision-free", action="store_true",
                       help="drop samples at which links interpenetrate, reported as n_colliding (the default)")
    which.add_argument("--allow-collisions", action="store_true",
                       help="keep the samples at which links interpenetrate (n_colliding: null)")
