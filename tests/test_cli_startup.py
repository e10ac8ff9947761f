"""Commands start at once (issue 19): each imports only what it uses, and a cold numba cache is announced.

Timings are in bench/bench_cli.py; these tests check which libraries a command loads.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("numpy", "networkx", "pydantic", "scipy", "trimesh", "numba", "dask", "distributed", "fcl", "coal",
         "viser", "tqdm")

PROBE = """
import contextlib, io, json, sys
from designer.cli import main
args = json.loads(sys.argv[1])
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        rc = main(args)
    except SystemExit as e:
        rc = e.code
loaded = sorted({m.split('.')[0] for m in sys.modules} & set(json.loads(sys.argv[2])))
print(json.dumps({"rc": rc, "loaded": loaded}))
"""


def loaded_by(args: list[str], env: dict | None = None) -> dict:
    r = subprocess.run([sys.executable, "-c", PROBE, json.dumps(args), json.dumps(HEAVY)], cwd=ROOT, text=True,
                       capture_output=True, env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_version_and_help_load_no_library():
    assert loaded_by(["--version"]) == {"rc": 0, "loaded": []}
    assert loaded_by(["--help"]) == {"rc": 0, "loaded": []}
    assert loaded_by(["fk", "--help"])["loaded"] == []


def test_aim_reads_a_design_without_networkx_numba_or_meshes():
    got = loaded_by(["aim", "examples/fig3b_ring.json"])
    assert got["rc"] == 0
    assert not {"networkx", "numba", "scipy", "trimesh", "dask", "fcl", "coal", "viser"} & set(got["loaded"])


def test_fk_loads_numba_but_no_graph_mesh_or_dask_library():
    got = loaded_by(["fk", "examples/fig3b_ring.json"])
    assert got["rc"] == 0 and "numba" in got["loaded"]
    assert not {"networkx", "trimesh", "dask", "fcl", "coal", "viser"} & set(got["loaded"])


@pytest.mark.parametrize("package", ["designer.model", "designer.formats", "designer.graph", "designer.motion",
                                     "designer.physics", "designer.kinematics", "designer.explore", "designer.core"])
def test_every_public_name_of_a_lazy_facade_resolves(package):
    mod = importlib.import_module(package)
    for name in mod.__all__:
        assert getattr(mod, name) is vars(mod)[name]  # resolved once, then a plain attribute
    assert set(mod.__all__) <= set(dir(mod))
    with pytest.raises(AttributeError):
        mod.no_such_name  # noqa: B018
    with pytest.raises(AttributeError):
        mod._no_such_submodule  # noqa: B018


def test_a_private_submodule_is_reached_through_its_package():
    import designer.model

    assert designer.model._catalog is importlib.import_module("designer.model._catalog")


def test_a_cold_numba_cache_is_announced_once(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(tmp_path)}
    cmd = [sys.executable, "-m", "designer", "fk", "examples/fig3b_ring.json"]
    first = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    assert first.stderr.count("compiling kernels, once") == 1
    second = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0 and "compiling" not in second.stderr
    assert json.loads(second.stdout) == json.loads(first.stdout)
    aim = subprocess.run([sys.executable, "-m", "designer", "aim", "examples/fig3b_ring.json"], cwd=ROOT,
                         env={**env, "NUMBA_CACHE_DIR": str(tmp_path / "empty")}, capture_output=True, text=True)
    assert aim.returncode == 0 and "compiling" not in aim.stderr  # aim runs no kernel
