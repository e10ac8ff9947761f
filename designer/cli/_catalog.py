"""``designer catalog ...``: commands that make catalog files.

    designer catalog import-timor modules.json -o catalog.json [--mesh-dir DIR] [--prefix P]

``import-timor`` converts a Timor/CoBRA module set (timor-python's
``modules.json``) into a catalog file of module types, copies the meshes it
names beside the catalog (under the set's own relative names; the meshes it
makes, under ``generated/``), and prints what could not be represented
(docs/timor.md). Bad input exits with status 2, as every
command.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def cmd_import_timor(a) -> int:
    from ..formats import import_timor
    from ..model import CatalogError, load_catalog_file

    src = Path(a.modules)
    out = Path(a.output)
    if out.suffix.lower() != ".json":
        raise CatalogError(f"-o {a.output}: the catalog is a JSON file (name it *.json)")
    prefix = a.prefix if a.prefix is not None else set_prefix(src)
    res = import_timor(src, mesh_dir=a.mesh_dir, prefix=prefix)
    if not res.document["types"]:
        raise CatalogError(f"{src}: no module could be imported" + "".join(f"\n  {s}" for s in res.skipped))
    written = res.write(out)
    load_catalog_file(out)  # what we wrote reads back as a catalog
    print(f"wrote {out}: {len(res.document['types'])} module types"
          + (f" and {len(written)} meshes beside it" if written else ""))
    for t in res.document["types"]:
        ports = ", ".join(f"{n} = {cid}" for n, cid in res.ports[t["name"]].items())
        print(f"  {t['name']}: {_count(len(t['links']), 'link')}, {_count(len(t['joints']), 'joint')}, ports {ports}")
    if a.prefix is None and prefix:
        print(f"note: every type name starts with {prefix!r}, from the set's folder name {src.resolve().parent.name!r}, "
              "so that they do not read like AIM labels (L1, base); --prefix P picks another, --prefix '' none",
              file=sys.stderr)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    for skip in res.skipped:
        print(f"skipped: {skip}", file=sys.stderr)
    return 0


def set_prefix(modules_json: Path) -> str:
    """The default --prefix: the module set's folder name, lower case, as a word and ``_``
    (``IMPROV/modules.json`` -> ``improv_``); "" when the folder gives no name."""
    import re

    name = re.sub(r"[^a-z0-9]+", "_", modules_json.resolve().parent.name.lower()).strip("_")
    return f"{name}_" if name else ""


def _count(n: int, word: str) -> str:
    """``1 link``, ``0 joints``, ``2 links``."""
    return f"{n} {word}" + ("" if n == 1 else "s")


def register(sub) -> None:
    """The ``catalog`` command group, added to the CLI's subparsers."""
    p = sub.add_parser("catalog", help="make catalog files (module types)", description="Make catalog files.")
    cmds = p.add_subparsers(dest="catalog_command", required=True, metavar="COMMAND", help="one of:")
    sp = cmds.add_parser("import-timor", help="convert a Timor/CoBRA module set (modules.json) into a catalog file",
                         description="Convert a Timor/CoBRA module set (timor-python's modules.json) into a catalog "
                                     "file; its meshes are copied beside it (the ones the import makes, under generated/).",
                         epilog="example (docs/timor.md: where to get a modules.json):\n"
                                "  designer catalog import-timor modules.json -o improv/catalog.json --prefix improv_",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.add_argument("modules", metavar="modules.json", help="the module set: timor-python's modules.json "
                                                          "(docs/timor.md says where to get one)")
    sp.add_argument("-o", "--output", required=True, metavar="catalog.json",
                    help="catalog file to write (its folder is made if absent; the meshes go beside it)")
    sp.add_argument("--mesh-dir", metavar="DIR", help="folder the set's mesh file names are relative to (Timor's "
                                                       "package dir; default: the folder of modules.json)")
    sp.add_argument("--prefix", default=None, help="text put before every type name (default: the set's folder name "
                                                  "and _, e.g. improv_ for IMPROV/modules.json; '' for none)")
    sp.set_defaults(fn=cmd_import_timor)
