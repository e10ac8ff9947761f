"""Examples for pip users (issue 25.4), and a usage example in every command's --help (25.6)."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest

from designer._resources import EXAMPLES_DIR
from designer.cli import USAGE, build_parser, main

ROOT = Path(__file__).resolve().parent.parent


def test_examples_lists_every_design_and_task(capsys):
    assert main(["examples"]) == 0
    out = capsys.readouterr().out
    names = [line.split()[0] for line in out.splitlines() if line.strip() and not line.startswith("(")]
    want = sorted(p.stem for p in EXAMPLES_DIR.glob("*.json")) + sorted(
        f"tasks/{p.stem}" for p in (EXAMPLES_DIR / "tasks").glob("*.json"))
    assert names == want and "fig3b_ring" in names and "tasks/reach_three" in names


def test_copy_writes_every_example_and_never_overwrites(tmp_path, capsys):
    dest = tmp_path / "new" / "ex"
    assert main(["examples", "--copy", str(dest)]) == 0
    for p in [*EXAMPLES_DIR.glob("*.json"), *(EXAMPLES_DIR / "tasks").glob("*.json")]:
        assert (dest / p.relative_to(EXAMPLES_DIR)).read_bytes() == p.read_bytes()
    (dest / "fig3b_ring.json").write_text("mine")
    before = {p: p.read_bytes() for p in dest.rglob("*.json")}
    assert main(["examples", "--copy", str(dest)]) == 2
    assert "nothing copied" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in dest.rglob("*.json")} == before


def test_an_examples_name_stands_for_its_file_anywhere(tmp_path, monkeypatch, capsys):
    assert main(["fk", str(ROOT / "examples" / "fig3b_ring.json")]) == 0
    by_path = json.loads(capsys.readouterr().out)
    monkeypatch.chdir(tmp_path)  # no examples/ folder here, as after a pip install
    for name in ("fig3b_ring", "fig3b_ring.json"):
        assert main(["fk", name]) == 0
        assert json.loads(capsys.readouterr().out) == by_path
    assert main(["import-aim", "fig3b_bare_aim", "-o", "ring.json"]) == 0
    assert (tmp_path / "ring.json").is_file()
    assert main(["validate", "fig4_six_chain"]) == 0
    assert "valid design" in capsys.readouterr().out


def test_a_file_of_that_name_wins_and_an_unknown_name_says_where_to_look(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "fig3b_ring").write_text((ROOT / "examples" / "fig4_two_chain.json").read_text())
    assert main(["validate", "fig3b_ring"]) == 0
    assert "2 modules" in capsys.readouterr().out  # the local file, not the example
    assert main(["validate", "no_such_example"]) == 2
    err = capsys.readouterr().err
    assert "no_such_example: cannot read" in err and "designer examples lists them" in err
    assert main(["validate", "../fig3b_ring"]) == 2  # a path is never taken for a name


def _commands():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sub.choices


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_command_shows_a_usage_example_that_parses(name, capsys):
    sp = _commands()[name]
    assert sp.epilog and sp.epilog.startswith("example"), f"{name} --help has no usage example"
    assert name in USAGE
    for line in USAGE[name]:
        for part in line.split("#")[0].split("&&"):
            words = shlex.split(part.split(">")[0])
            if words[:1] != ["designer"]:
                continue
            build_parser().parse_args(words[1:])  # argparse exits (status 2) on a wrong example


def test_every_option_has_help_text():
    parser = build_parser()
    missing = []

    def walk(p, prefix):
        for act in p._actions:
            if act.help is None and act.dest not in ("help", "version"):
                missing.append(f"{prefix} {'/'.join(act.option_strings) or act.dest}")
            for child_name, child in (getattr(act, "choices", None) or {}).items():
                if hasattr(child, "_actions"):
                    walk(child, f"{prefix} {child_name}")

    walk(parser, "designer")
    assert not missing, "options without help text:\n" + "\n".join(missing)
