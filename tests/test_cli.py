"""The command line: names other programs rely on, and no tracebacks on bad input."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from designer.cli import main
from designer.core import load

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"


def run(*args, cwd=None):
    p = subprocess.run([sys.executable, "-m", "designer.cli", *map(str, args)], capture_output=True, text=True, cwd=cwd)
    return p.returncode, p.stdout, p.stderr


def test_aim_prints_the_paper_layout(capsys):
    assert main(["aim", str(EX / "fig3b_ring.json")]) == 0
    out = capsys.readouterr().out
    assert "AIM =" in out and out.splitlines()[0].split() == [f"J{i}" for i in range(1, 9)]


def test_aim_json_and_import_aim_round_trip(tmp_path, capsys):
    assert main(["aim", str(EX / "fig5_platforms.json"), "--json"]) == 0
    aim = tmp_path / "a.json"
    aim.write_text(capsys.readouterr().out)
    out = tmp_path / "d.json"
    assert main(["import-aim", str(aim), "-o", str(out)]) == 0
    assert load(out) == load(EX / "fig5_platforms.json")


def test_import_bare_aim_with_module_type(tmp_path):
    out = tmp_path / "ring.json"
    code, _, err = run("import-aim", EX / "fig3b_bare_aim.json", "-o", out, "--module-type", "robmat_seed")
    assert code == 0, err
    d = load(out)
    assert {m.type for m in d.modules} == {"robmat_seed"} and len(d.connections) == 4


def test_metrics_is_one_json_object(capsys):
    assert main(["metrics", str(EX / "fig4_six_chain.json")]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["modules"] == 6 and m["repeated_pattern"]["copies"] == 3


@pytest.mark.parametrize("content, where", [
    ("{nope", "not valid JSON"),
    ('{"format": "modular-designer/design", "version": 1, "modules": [{"id": "a"}]}', "at modules.0.type"),
    ('{"format": "modular-designer/design", "version": 1, "modules": [{"id": "a", "type": "robmat"}, '
     '{"id": "b", "type": "robmat"}], "connections": [{"a": {"module": "a", "port": 4}, "b": {"module": "b", "port": 9}}]}',
     "at connections.0: module type robmat has no port 9"),
    ('[1, 2]', "expected a JSON object"),
    ('{"format": "modular-designer/design", "version": 1, "modules": [{"id": "a", "type": "robmat"}], '
     '"joint_values": {"a": [0, 0, 100]}}', "at joint_values.a.2: 100.0 rad is not within the axis limits"),
    ('{"format": "modular-designer/design", "version": 1, "modules": [{"id": "a", "type": "robmat"}], '
     '"roots": [{"module": "a", "T_world_root": [[1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}]}',
     "at roots.0.T_world_root.0"),
    ('{"format": "modular-designer/design", "version": 1, "modules": [{"id": "a", "type": "robmat"}], '
     '"roots": [{"module": "a", "T_world_root": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}]}',
     "at roots.0.T_world_root: not a rigid transform"),
    ('{"format": "modular-designer/design", "version": 1, "modules": [{"id": "m1/base", "type": "robmat"}]}',
     "at modules.0.id"),
    ('{"format": "modular-designer/design", "version": 1, "modules": [{"id": "a", "type": "robmat"}, '
     '{"id": "b", "type": "robmat"}], "connections": [{"a": {"module": "a", "port": 4}, "b": {"module": "b", "port": 1}, '
     '"twist": "1"}]}', "at connections.0.twist"),
])
def test_validate_names_what_is_wrong_without_traceback(tmp_path, content, where):
    f = tmp_path / "bad.json"
    f.write_text(content)
    code, out, err = run("validate", f)
    assert code == 2 and where in err and str(f) in err and "Traceback" not in err


def test_more_bad_input_without_traceback(tmp_path):
    binary = tmp_path / "bin.json"
    binary.write_bytes(bytes(range(128, 256)))
    code, _, err = run("validate", binary)
    assert code == 2 and "not UTF-8" in err and "Traceback" not in err
    code, _, err = run("workspace", EX / "fig4_two_chain.json", "--samples", "-3")
    assert code == 2 and "must be at least 1" in err and "Traceback" not in err
    code, _, err = run("import-aim", EX / "fig4_two_chain.json", "-o", tmp_path / "x.json")
    assert code == 2 and "an AIM JSON file" in err
    cat = tmp_path / "cat.json"
    t = json.loads((ROOT / "designer" / "model" / "catalog" / "tool.json").read_text())
    t["name"], t["parameters"]["w"] = "zero", "1/0"
    cat.write_text(json.dumps(t))
    code, _, err = run("validate", EX / "fig4_two_chain.json", "--catalog", cat)
    assert code == 2 and "cannot evaluate '1/0'" in err and "Traceback" not in err


def test_validate_ok_and_missing_file(tmp_path):
    code, out, _ = run("validate", EX / "fig3b_ring.json")
    assert code == 0 and "valid design" in out
    code, _, err = run("metrics", tmp_path / "missing.json")
    assert code == 2 and "cannot read" in err and "Traceback" not in err


def test_fk_with_q_file(tmp_path, capsys):
    q = tmp_path / "q.json"
    q.write_text(json.dumps({"J1_q1": 0.3}))
    assert main(["fk", str(EX / "fig4_two_chain.json"), "--q", str(q)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["axes"]["J1_q1"] == 0.3
    L2 = next(l for l in out["links"] if l["label"] == "L2")
    assert L2["module"] == "m1" and L2["role"] == "end" and np.asarray(L2["T_world_link"]).shape == (4, 4)
    q.write_text(json.dumps({"J9_q1": 0.3}))
    code, _, err = run("fk", EX / "fig4_two_chain.json", "--q", q)
    assert code == 2 and "unknown joint axis 'J9_q1'" in err


def test_export_urdf_and_workspace(tmp_path):
    out = tmp_path / "ring.urdf"
    code, _, err = run("export-urdf", EX / "fig3b_ring.json", "-o", out)
    assert code == 0 and "<robot" in out.read_text() and "cut" in err.lower()
    import yourdfpy

    u = yourdfpy.URDF.load(str(out), load_meshes=True)  # mesh paths resolve from wherever the file is
    assert len(u.scene.geometry) > 0
    ply = tmp_path / "c.ply"
    code, stdout, err = run("workspace", EX / "fig4_two_chain.json", "--samples", "500", "-o", ply)
    assert code == 0, err
    s = json.loads(stdout)
    assert s["link"] == "L3" and ply.exists()


def test_core_imports_no_viser():
    """The pure core (and the session) must not pull in the web layer."""
    code = ("import sys, designer.core, designer.session, designer.examples, designer.cli; "
            "bad = [m for m in sys.modules if m == 'viser' or m.startswith('viser.')]; "
            "assert not bad, bad")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
    for path in (ROOT / "designer" / "core").rglob("*.py"):
        text = path.read_text()
        assert "import viser" not in text and "from viser" not in text, path


def test_check_at_a_random_pose_is_collision_free_and_says_how_many_draws(tmp_path, capsys):
    from designer.core import design_document, dumps
    from designer.model import Obstacle

    from .test_collision import ROD_THROUGH_L1

    six = str(EX / "fig4_six_chain.json")
    seen = []
    for seed in range(6):
        assert main(["check", six, "--random", "--seed", str(seed)]) in (0, 1)  # 1: a servo overloaded
        report = json.loads(capsys.readouterr().out)
        assert report["collisions"] == [] and report["random"]["collision_free"]
        assert report["random"]["seed"] == seed and report["random"]["draws"] >= 1
        seen.append(report["random"]["draws"])
    assert max(seen) > 1
    main(["check", six, "--random", "--seed", "0", "--allow-collisions"])
    assert json.loads(capsys.readouterr().out)["random"]["draws"] == 1
    # Every pose collides (a rod through the root's base prism): a message after the bound, status 2.
    d = load(EX / "fig4_two_chain.json").set_floor("auto").add_obstacle(Obstacle.model_validate(ROD_THROUGH_L1))
    src = tmp_path / "rod.json"
    src.write_text(dumps(design_document(d)))
    assert main(["check", str(src), "--random", "--max-draws", "30"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: no collision-free pose in 30 random draws") and "obstacle 'rod'" in err


def test_workspace_samples_are_collision_free_by_default(capsys):
    six = str(EX / "fig4_six_chain.json")
    assert main(["workspace", six, "--samples", "300"]) == 0
    free = json.loads(capsys.readouterr().out)
    assert free["n_colliding"] > 0 and free["n_points"] + free["n_colliding"] == 300
    assert main(["workspace", six, "--samples", "300", "--allow-collisions"]) == 0
    every = json.loads(capsys.readouterr().out)
    assert every["n_colliding"] is None and every["n_points"] == 300
