"""Smoke test of an installed designer (a wheel or ``pip install .``), run with
the Python of the environment it is installed in, from any folder:

    /path/to/venv/bin/python scripts/smoke_install.py [--report FILE]

It checks what a new user sees first: the page on the embedded default design
shows its 8 link meshes, the examples are offered (fig3b_ring among them), the
JSON Schemas are there, ``designer export-urdf`` writes a URDF whose mesh files
exist, and ``designer --version`` / ``python -m designer --version`` answer.
It prints what it found (``--report FILE`` also writes it as one JSON object,
for tests/test_install.py) and exits non-zero on the first failure. It writes
nothing else outside a temporary folder.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path

DEFAULT_DESIGN_MESHES = 8  # the paper's Fig. 3(b) molecule: 4 robmat modules, 2 links each
SCHEMAS = ("aim.schema.json", "catalog.schema.json", "design.schema.json")


def check(ok: bool, what: str) -> None:
    if not ok:
        raise SystemExit(f"smoke test FAILED: {what}")


def run(cmd: list[str], cwd: Path) -> str:
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=120)
    check(p.returncode == 0, f"{' '.join(cmd)} exited {p.returncode}: {p.stderr.strip()}")
    return p.stdout.strip()


def main() -> dict:
    import designer
    from designer._resources import EXAMPLES_DIR, MESH_DIR, SCHEMAS_DIR
    from designer.testing import DesignerHarness

    report: dict = {
        "python": sys.executable,
        "prefix": sys.prefix,
        "cwd": os.getcwd(),
        "designer_file": designer.__file__,
        "version": designer.__version__,
        "dist_version": metadata.version("modular-designer"),
        "mesh_dir": str(MESH_DIR),
        "examples_dir": str(EXAMPLES_DIR),
        "schemas_dir": str(SCHEMAS_DIR),
    }
    check(report["version"] == report["dist_version"],
          f"designer.__version__ {report['version']} != installed distribution {report['dist_version']}")

    # The data folders.
    meshes = sorted(p.name for p in MESH_DIR.glob("*.stl"))
    check(bool(meshes), f"no meshes in {MESH_DIR}")
    schemas = sorted(p.name for p in SCHEMAS_DIR.glob("*.schema.json"))
    check(set(SCHEMAS) <= set(schemas), f"schemas missing in {SCHEMAS_DIR}: found {schemas}")
    for name in schemas:
        json.loads((SCHEMAS_DIR / name).read_text())
    report["mesh_files"] = meshes
    report["schemas"] = schemas

    # The page, served in-process on a free port, seen through a test client.
    with DesignerHarness(timeout=20.0) as h:
        page = h.page()

        def mesh_nodes():  # links drawn with their mesh (instances of the batched link meshes)
            found = page.mesh_instances()
            return found if len(found) >= DEFAULT_DESIGN_MESHES else None

        try:
            nodes = page.client.wait_for(mesh_nodes, timeout=20.0)
        except TimeoutError:
            nodes = page.mesh_instances()
        report["page_mesh_nodes"] = len(nodes)
        report["page_links"] = len(page.link_nodes())
        report["examples"] = h.app.example_names()
    check(report["page_mesh_nodes"] == DEFAULT_DESIGN_MESHES,
          f"the page shows {report['page_mesh_nodes']} meshes, expected {DEFAULT_DESIGN_MESHES} (mesh folder {MESH_DIR})")
    check("fig3b_ring" in report["examples"], f"the page offers examples {report['examples']}, no fig3b_ring")

    # The command line, as a user runs it.
    bindir = Path(sys.executable).parent
    exe = bindir / "designer"
    check(exe.is_file(), f"no designer command beside {sys.executable}")
    with tempfile.TemporaryDirectory(prefix="designer-smoke-") as tmp:
        tmp = Path(tmp)
        report["version_cli"] = run([str(exe), "--version"], tmp)
        report["version_module"] = run([sys.executable, "-m", "designer", "--version"], tmp)
        for v in (report["version_cli"], report["version_module"]):
            check(v == f"designer {report['version']}", f"--version printed {v!r}")

        (tmp / "out").mkdir()
        example = EXAMPLES_DIR / "fig3b_ring.json"
        run([str(exe), "export-urdf", str(example), "-o", "out/robot.urdf"], tmp)
        urdf = tmp / "out" / "robot.urdf"
        names = [m.get("filename") for m in ET.parse(urdf).iter("mesh")]
        check(bool(names), "the URDF names no meshes")
        missing = sorted({n for n in names if not (urdf.parent / n).resolve().is_file()})
        check(not missing, f"the URDF names meshes that do not exist (relative to {urdf.parent}): {missing}")
        report["urdf_meshes"] = len(names)
        report["urdf_mesh_example"] = names[0]
    return report


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="Smoke test of an installed designer.")
    ap.add_argument("--report", metavar="FILE", help="also write what was found as JSON")
    args = ap.parse_args()
    r = main()
    for k, v in r.items():
        print(f"{k}: {v}")
    if args.report:
        Path(args.report).write_text(json.dumps(r, indent=2))
    print("smoke test passed")
