"""`designer check`: one JSON object other programs read, exit 0/1/2."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from designer.cli import main
from designer.core import load

ROOT = Path(__file__).resolve().parent.parent
KEYS = {"feasible", "collisions", "min_clearance_mm", "gravity_torques", "load_ratio", "mass_kg"}


def run(*args):
    p = subprocess.run([sys.executable, "-m", "designer", "check", *map(str, args)], capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


@pytest.mark.parametrize("path", sorted((ROOT / "examples").glob("*.json")), ids=lambda p: p.stem)
def test_check_works_on_every_example(path, capsys):
    rc = main(["check", str(path)])
    out = json.loads(capsys.readouterr().out)
    assert KEYS <= set(out)
    assert rc == (0 if out["feasible"] else 1)
    d = load(path)
    assert list(out["gravity_torques"]) == list(d.layout.axis_names) == list(out["load_ratio"])
    assert out["feasible"] == (not out["collisions"] and all(r is None or r <= 1 for r in out["load_ratio"].values()))


def test_check_reports_a_collision_at_a_given_pose_and_exits_1(tmp_path):
    q = tmp_path / "q.json"
    q.write_text(json.dumps({"J1_q2": float(np.radians(-75))}))
    bare = json.loads((ROOT / "examples" / "fig4_two_chain.json").read_text())
    bare.pop("environment", None)  # the links' own collision, without the floor the example stands on
    (tmp_path / "two.json").write_text(json.dumps(bare))
    rc, out, err = run(tmp_path / "two.json", "--q", q)
    r = json.loads(out)
    assert rc == 1 and not r["feasible"] and r["collisions"] == [
        {"a": {"module": "m1", "link": "base", "label": "L1"}, "b": {"module": "m2", "link": "end", "label": "L4"},
         "depth_mm": r["collisions"][0]["depth_mm"]}]
    assert 3.0 < r["collisions"][0]["depth_mm"] < 4.5 and r["pose"]["J1_q2"] == pytest.approx(np.radians(-75))


def test_an_arm_too_heavy_for_its_joints_is_not_feasible():
    rc, out, _ = run(ROOT / "examples" / "fig4_six_chain.json")
    r = json.loads(out)
    assert rc == 1 and not r["collisions"] and r["max_load_ratio"] > 1 and r["worst_axis"] in r["overloaded_axes"]
    assert r["mass_kg"] == pytest.approx(3.0)  # six modules of 0.5 kg


@pytest.mark.parametrize("args", [("nope.json",), (ROOT / "examples" / "fig4_two_chain.json", "--q", "nope.json")])
def test_bad_input_exits_2_with_a_reason(args):
    rc, out, err = run(*args)
    assert rc == 2 and err.startswith("error: ") and "Traceback" not in err and out == ""
