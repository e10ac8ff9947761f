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
loaded_names = json.loads(sys.argv[2])
sys.argv = ["designer", *args]  # main() reads them, as the designer command does
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        rc = main()
    except SystemExit as e:
        rc = e.code
loaded = sorted({m.split('.')[0] for m in sys.modules} & set(loaded_names))
print(json.dumps({"rc": rc, "loaded": loaded}))
"""


def run_probe(code: str, *args: str, env: dict | None = None):
    """Run ``code`` in a fresh interpreter at the repository; the JSON its last line prints."""
    r = subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, text=True, capture_output=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def loaded_by(args: list[str], env: dict | None = None) -> dict:
    return run_probe(PROBE, json.dumps(args), json.dumps(HEAVY), env=env)


def test_version_and_help_load_no_library():
    assert loaded_by(["--version"]) == {"rc": 0, "loaded": []}
    assert loaded_by(["--help"]) == {"rc": 0, "loaded": []}
    assert loaded_by(["fk", "--help"])["loaded"] == []


def test_aim_reads_a_design_without_networkx_numba_or_meshes():
    got = loaded_by(["aim", "examples/fig3b_ring.json"])
    assert got["rc"] == 0
    assert not {"networkx", "numba", "scipy", "trimesh", "dask", "fcl", "coal", "viser"} & set(got["loaded"])


def test_fk_runs_the_kernels_uncompiled_and_loads_no_graph_mesh_or_dask_library():
    got = loaded_by(["fk", "examples/fig3b_ring.json"])
    assert got["rc"] == 0 and "numba" not in got["loaded"]  # one pose: numba's start would be most of the run
    assert not {"networkx", "trimesh", "dask", "fcl", "coal", "viser", "scipy"} & set(got["loaded"])


def test_check_runs_the_kernels_uncompiled_but_check_random_compiles_them():
    got = loaded_by(["check", "examples/fig4_two_chain.json"])
    assert got["rc"] == 0 and "numba" not in got["loaded"] and "fcl" in got["loaded"]
    drawn = loaded_by(["check", "--random", "--seed", "3", "examples/fig4_two_chain.json"])
    assert drawn["rc"] in (0, 1) and "numba" in drawn["loaded"]  # hundreds of draws may follow


def test_validate_counts_the_graph_without_networkx():
    got = loaded_by(["validate", "examples/fig3b_ring.json"])
    assert got["rc"] == 0
    assert not {"networkx", "numba", "scipy", "dask", "viser"} & set(got["loaded"])


INTERPRETED_PROBE = """
import json, sys
import numpy as np
from designer.kinematics._kernel_mode import interpret_kernels
interpret_kernels()
from designer.formats import load
from designer.model import model_of
from designer.kinematics._jacobian import space_jacobian
import designer.kinematics._kernels as k
out = {}
for name in json.loads(sys.argv[1]):
    d = load("examples/" + name + ".json")
    m = model_of(d)
    Q = np.random.default_rng(7).uniform(-2, 2, (5, m.n_axes))
    out[name] = {"fk": m.fk(Q).tolist(), "J": [space_jacobian(m, q, m.n_links - 1).tolist() for q in Q]}
print(json.dumps({"interpreted": k.INTERPRETED, "numba": "numba" in sys.modules, "out": out}))
"""


def test_the_interpreted_kernels_give_the_compiled_ones_results():
    """The same source run by the interpreter (designer fk, designer check) and by numba: equal to
    rounding (the compiled code fuses multiply-adds)."""
    import numpy as np

    from designer.formats import load
    from designer.kinematics._jacobian import space_jacobian
    from designer.model import model_of

    names = ["fig3b_ring", "fig4_six_chain", "improv_arm", "fig5_platforms"]
    got = run_probe(INTERPRETED_PROBE, json.dumps(names))
    assert got["interpreted"] and not got["numba"]
    for name in names:
        m = model_of(load(ROOT / "examples" / f"{name}.json"))
        Q = np.random.default_rng(7).uniform(-2, 2, (5, m.n_axes))
        np.testing.assert_allclose(got["out"][name]["fk"], m.fk(Q), rtol=0, atol=1e-12)
        J = [space_jacobian(m, q, m.n_links - 1) for q in Q]
        np.testing.assert_allclose(got["out"][name]["J"], J, rtol=0, atol=1e-12)


def test_interpreting_after_the_compiled_kernels_loaded_is_refused():
    from designer.kinematics import _kernels  # noqa: F401 - loaded compiled in this test process
    from designer.kinematics._kernel_mode import interpret_kernels

    with pytest.raises(RuntimeError, match="compiled kernels are loaded"):
        interpret_kernels()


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
    cmd = [sys.executable, "-m", "designer", "workspace", "examples/fig4_two_chain.json", "--samples", "50", "--seed", "1",
           "--no-progress"]
    first = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    assert first.stderr.count("compiling kernels, once") == 1
    second = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0 and "compiling" not in second.stderr
    assert second.stdout == first.stdout
    aim = subprocess.run([sys.executable, "-m", "designer", "aim", "examples/fig3b_ring.json"], cwd=ROOT,
                         env={**env, "NUMBA_CACHE_DIR": str(tmp_path / "empty")}, capture_output=True, text=True)
    assert aim.returncode == 0 and "compiling" not in aim.stderr  # aim runs no kernel


SIZE_PROBE = """
import json, sys
from designer.kinematics._kernel_mode import interpret_kernels
interpret_kernels(up_to_links=int(sys.argv[1]))
from designer.formats import load
from designer.model import model_of
m = model_of(load("examples/fig4_six_chain.json"))
m.fk([0.0] * m.n_axes)
import designer.kinematics._kernels as k
print(json.dumps({"links": m.n_links, "interpreted": k.INTERPRETED, "numba": "numba" in sys.modules}))
"""


@pytest.mark.parametrize("up_to, interpreted", [(1000, True), (3, False)])
def test_a_one_shot_command_compiles_the_kernels_for_a_large_design(up_to, interpreted):
    """The choice waits for the first model's size: uncompiled up to the bound, compiled above it."""
    got = run_probe(SIZE_PROBE, str(up_to))
    assert got["links"] > 3
    assert got["interpreted"] is interpreted and got["numba"] is not interpreted


DIRECT_PROBE = """
import json, sys
from designer.kinematics import _kernel_mode
_kernel_mode.interpret_kernels(up_to_links=1000)
import designer.kinematics._kernels as k  # imported directly, as the IK kernel's module does: compiled
from designer.formats import load
from designer.model import model_of
m = model_of(load("examples/fig3b_ring.json"))
m.fk([0.0] * m.n_axes)  # the pending choice follows the kernels already loaded
print(json.dumps({"loaded": k.INTERPRETED, "mode": _kernel_mode.interpreted()}))
"""


def test_the_pending_choice_follows_kernels_imported_directly():
    assert run_probe(DIRECT_PROBE) == {"loaded": False, "mode": False}
