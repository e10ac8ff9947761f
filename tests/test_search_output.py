"""designer search -o on a file it did not write (issue 25, item 5).

A last line cut short by a kill is dropped and redone; but a file whose only
content is a broken line that does not begin as a record (e.g. a lone "{")
is not one a search wrote, and is refused, unchanged.
"""

from __future__ import annotations

import json

import pytest

from designer.explore._search import RECORD_START, read_results
from designer.model import DesignerError


def _record(h: str, key: str = "k") -> str:
    return json.dumps({"hash": h, "task": key, "score": {}}, separators=(",", ":"))


@pytest.mark.parametrize("content", ["{", "{\n", "not a record", '{"a": 1'])
def test_a_file_holding_only_a_broken_line_not_begun_as_a_record_is_refused_unchanged(tmp_path, content):
    out = tmp_path / "r.jsonl"
    out.write_text(content)
    with pytest.raises(DesignerError, match="neither a search result nor one cut short"):
        read_results(out, "k")
    assert out.read_text() == content


def test_a_records_cut_last_line_is_dropped_and_the_rest_kept(tmp_path):
    out = tmp_path / "r.jsonl"
    whole = _record("a") + "\n" + _record("b") + "\n"
    out.write_text(whole + _record("c")[:7])  # a kill in the middle of writing 'c', even inside its key
    assert set(read_results(out, "k")) == {"a", "b"}
    assert out.read_text() == whole


def test_a_first_record_cut_by_a_kill_is_dropped(tmp_path):
    out = tmp_path / "r.jsonl"
    line = _record("a")
    assert line.encode().startswith(RECORD_START)
    out.write_text(line[: len(RECORD_START) + 3])
    assert read_results(out, "k") == {}
    assert out.read_text() == ""
