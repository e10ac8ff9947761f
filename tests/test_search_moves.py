"""A task's moves (issue 20, part 5): the search plans each move between the poses that reach its
targets and ranks candidates by whether the moves are feasible, then by their peak torque fraction."""

from __future__ import annotations

import json

import pytest

from designer.core import FileFormatError
from designer.explore import candidates, evaluate, parse_task
from designer.explore._evaluate import rank_key
from designer.explore._task import task_catalog

from .test_search import SMALL

MOVES = SMALL | {"moves": [["a", "b"]]}


def test_moves_name_targets():
    assert parse_task(MOVES, "t").moves == [["a", "b"]]
    with pytest.raises(FileFormatError, match="no target named 'c'"):
        parse_task(SMALL | {"moves": [["a", "c"]]}, "t")
    with pytest.raises(FileFormatError, match="to itself"):
        parse_task(SMALL | {"moves": [["a", "a"]]}, "t")


def test_the_search_plans_the_moves_and_ranks_by_them():
    task = parse_task(MOVES, "t")
    td = task.model_dump(mode="json")
    recs = [evaluate(c, td) for c in candidates(task, task_catalog(task, "t"))]
    reaching = [r for r in recs if r["score"]["feasible"]]
    assert reaching
    for r in recs:
        (m,) = r["moves"]
        assert (m["from"], m["to"]) == ("a", "b")
        if not r["score"]["feasible"]:
            assert not m["feasible"] and m["message"].startswith("not planned")
    good = [r for r in reaching if r["moves"][0]["feasible"]]
    assert good, [r["moves"] for r in reaching]
    for r in good:
        assert r["score"]["moves_failed"] == 0 and 0.0 < r["score"]["move_peak_fraction"] <= 1.0
        assert r["moves"][0]["duration_s"] > 0
    # A candidate whose move fails ranks after one whose move is feasible, whatever the objective says.
    best = min(good, key=lambda r: rank_key(r, task.objective))
    failed = json.loads(json.dumps(best))
    failed["score"]["moves_failed"] = 1
    failed["hash"] = "0" * len(best["hash"])  # would win the last tie-break
    assert rank_key(best, task.objective) < rank_key(failed, task.objective)
    # Among feasible moves the smaller peak torque fraction wins a tie of the objective.
    lighter = json.loads(json.dumps(best))
    lighter["score"]["move_peak_fraction"] = best["score"]["move_peak_fraction"] / 2
    lighter["hash"] = "f" * len(best["hash"])
    assert rank_key(lighter, task.objective) < rank_key(best, task.objective)
    # Without moves in the task, records carry none and rank as before.
    plain = evaluate(candidates(parse_task(SMALL, "t"), task_catalog(task, "t"))[0], parse_task(SMALL, "t")
                     .model_dump(mode="json"))
    assert "moves" not in plain and plain["score"]["moves_failed"] is None
