"""Options that were accepted but wrong, and words that confused (issue 25.5, 25.6, 25.7)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from designer.cli import main

ROOT = Path(__file__).resolve().parent.parent
RING = str(ROOT / "examples" / "fig3b_ring.json")
IMPROV = ROOT / "tests" / "data" / "timor" / "IMPROV" / "modules.json"


# ----------------------------------------------------------------- 25.5 options
@pytest.mark.parametrize("command, out", [("export-urdf", "x.urdf"), ("export-mjcf", "x.xml")])
def test_a_mesh_dir_that_does_not_hold_the_meshes_is_refused_and_nothing_written(tmp_path, capsys, command, out):
    assert main([command, RING, "-o", str(tmp_path / out), "--mesh-dir", "/nonexistent"]) == 2
    assert "--mesh-dir /nonexistent: no such folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main([command, RING, "-o", str(tmp_path / out), "--mesh-dir", "empty"]) == 2
    err = capsys.readouterr().err
    assert "robmat_base.stl" in err and "nothing written" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]
    for stl in (ROOT / "static_meshes").glob("robmat_*.stl"):  # a folder that holds them: accepted
        (tmp_path / "empty" / stl.name).write_bytes(stl.read_bytes())
    assert main([command, RING, "-o", str(tmp_path / out), "--mesh-dir", "empty"]) == 0
    assert 'empty/robmat_base.stl"' in (tmp_path / out).read_text()


@pytest.mark.parametrize("address", ["nonsense", "tcp://host", "http://host:8786", "tcp://host:0", "tcp://h:70000",
                                     "tcp://host:8786/path"])
def test_serve_refuses_a_scheduler_address_that_is_none(capsys, address):
    with pytest.raises(SystemExit) as e:
        main(["serve", "--scheduler", address])
    assert e.value.code == 2
    assert "expected a Dask scheduler's address such as tcp://host:8786" in capsys.readouterr().err


def test_serve_takes_a_scheduler_address(monkeypatch):
    from designer.cli import build_parser

    for address in ("tcp://10.0.0.5:8786", "tls://sched.example.com:8786", "localhost:8786", "tcp://[::1]:8786"):
        assert build_parser().parse_args(["serve", "--scheduler", address]).scheduler == address


def test_a_refused_export_onto_a_folder_leaves_nothing_behind(tmp_path, capsys):
    (tmp_path / "existing").mkdir()
    assert main(["export-urdf", RING, "-o", str(tmp_path / "existing")]) == 2
    assert "existing: is a folder" in capsys.readouterr().err
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == ["existing"]


@pytest.mark.parametrize("args, name", [
    (["import-aim", "fig3b_bare_aim"], "ring.json"),
    (["canonical", RING], "canonical.json"),
    (["export-urdf", RING], "ring.urdf"),
    (["workspace", RING, "--samples", "50", "--no-progress"], "cloud.ply"),
])
def test_every_output_makes_its_folder(tmp_path, capsys, args, name):
    out = tmp_path / "missing" / "dir" / name
    assert main([*args, "-o", str(out)]) == 0, capsys.readouterr().err
    assert out.is_file()


# ----------------------------------------------------------------- 25.6 words
def test_a_file_without_format_says_so_instead_of_none(tmp_path, capsys):
    p = tmp_path / "nof.json"
    p.write_text('{"modules": []}')
    for args in (["validate", str(p)], ["import-aim", str(p), "-o", str(tmp_path / "o.json")]):
        assert main(args) == 2
        err = capsys.readouterr().err
        assert "the file has no format field" in err and "None" not in err


@pytest.mark.parametrize("catalog, words", [
    ('{"types": [1]}', "at types.0: expected an object, got a number (1)"),
    ('{"types": [{"name": "x", "links": "no", "joints": [], "ports": []}]}',
     "at types.0.links: expected an array, got a string ('no')"),
    ('{"types": [{"name": "x", "links": []}]}', "at types.0.ports: missing: this field is required"),
    ('{"types": [{"name": "x", "links": [], "joints": [], "ports": [], "colour": 1}]}', "at types.0.colour: unknown field"),
])
def test_catalog_errors_speak_of_the_file_not_of_pydantic(tmp_path, capsys, catalog, words):
    p = tmp_path / "cat.json"
    p.write_text(catalog)
    assert main(["validate", RING, "--catalog", str(p)]) == 2
    err = capsys.readouterr().err
    assert words in err
    for leak in ("Input should", "valid dictionary", "instance of", "ModuleType", "Field required", "Extra inputs"):
        assert leak not in err


def test_broken_json_is_said_one_way_everywhere(tmp_path, capsys):
    p = tmp_path / "bad.json"
    p.write_text("[1")
    said = []
    for args in (["validate", str(p)], ["validate", RING, "--catalog", str(p)],
                 ["catalog", "import-timor", str(p), "-o", str(tmp_path / "c.json")]):
        assert main(args) == 2
        said.append(capsys.readouterr().err)
    assert all(f"{p}: not valid JSON" in e for e in said), said


def test_a_bad_q_entry_is_named(tmp_path, capsys):
    q = tmp_path / "q.json"
    q.write_text('{"J1_q1": 0.1, "J1_q2": "half"}')
    assert main(["fk", RING, "--q", str(q)]) == 2
    assert 'at J1_q2: expected a number (radians), got "half"' in capsys.readouterr().err


# ----------------------------------------------------------------- 25.7 and the Timor summary
def test_timor_types_get_the_sets_name_and_counts_read_as_english(tmp_path, capsys):
    out = tmp_path / "c" / "catalog.json"
    assert main(["catalog", "import-timor", str(IMPROV), "-o", str(out)]) == 0
    io = capsys.readouterr()
    names = [t["name"] for t in json.loads(out.read_text())["types"]]
    assert names and all(n.startswith("improv_") for n in names)
    assert "improv_base: 1 link, 0 joints" in io.out and "1 links" not in io.out
    assert "--prefix '' none" in io.err
    out2 = tmp_path / "d" / "catalog.json"
    assert main(["catalog", "import-timor", str(IMPROV), "-o", str(out2), "--prefix", ""]) == 0
    assert "base" in [t["name"] for t in json.loads(out2.read_text())["types"]]
