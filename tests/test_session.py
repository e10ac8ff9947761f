"""The Session: undo/redo, coalesced drags, autosave and restore, failures."""

import json

import numpy as np
import pytest

from designer.core import Design, DesignerError, EditError
from designer.examples import default_design, fig4_chain
from designer.session import Session


def test_undo_redo_and_refused_edit_changes_nothing():
    s = Session(fig4_chain(1))
    seen = []
    s.subscribe(lambda ch: seen.append(ch.description))
    s.attach("tool", 1, ("m2", 1))
    assert len(s.design.modules) == 3
    with pytest.raises(EditError):
        s.attach("tool", 1, ("m2", 1))  # port now used
    assert len(s.design.modules) == 3 and seen == ["attach tool port 1 to m2:1"]
    s.undo()
    assert len(s.design.modules) == 2 and s.can_redo()
    s.redo()
    assert len(s.design.modules) == 3
    with pytest.raises(EditError, match="nothing to redo"):
        s.redo()


def test_a_drag_is_one_undo_step_and_reset_is_its_own():
    s = Session(fig4_chain(1))
    for v in np.linspace(0.0, 0.5, 6)[1:]:
        s.set_joint_values({"J1_q1": float(v)})
    s.reset_pose()
    s.undo()  # undo the reset: back to the end of the drag
    assert np.isclose(s.design.q_vector()[0], 0.5)
    s.undo()  # undo the whole drag
    assert np.isclose(s.design.q_vector()[0], 0.0)


def test_autosave_and_restore(tmp_path):
    path = tmp_path / "a.json"
    s = Session(fig4_chain(2), autosave=path)
    s.attach("tool", 1, ("m4", 1))
    s.flush()  # written by the saver thread, off the edit path
    assert len(json.loads(path.read_text())["modules"]) == 5
    s.set_joint_values({"J1_q1": 0.25})
    s.flush()
    r = Session.restore_or(default_design, autosave=path, log=lambda *_: None)
    assert r.design == s.design


def test_an_autosave_that_cannot_be_read_now_is_kept_in_the_history(tmp_path):
    path = tmp_path / "a.json"
    doc = json.loads(Session(fig4_chain(1)).design_json())
    doc["modules"][1]["type"] = "gone_type"  # say its catalog file was not given this time
    path.write_text(json.dumps(doc))
    msgs = []
    s = Session.restore_or(default_design, autosave=path, log=msgs.append)
    assert s.design == default_design()
    kept = list((tmp_path / "a.json.history").glob("a-*.json"))
    assert len(kept) == 1 and json.loads(kept[0].read_text()) == doc and "kept a copy as" in msgs[0]


def test_a_file_the_designer_did_not_write_is_never_touched(tmp_path):
    path = tmp_path / "a.json"
    path.write_text("{broken")
    with pytest.raises(DesignerError, match="not a Modular Designer design"):
        Session.restore_or(default_design, autosave=path, log=lambda *_: None)
    assert path.read_text() == "{broken" and sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def test_failing_autosave_keeps_the_edit_and_warns(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    s = Session(fig4_chain(1), autosave=blocker / "autosave.json")  # parent is a file: cannot save
    warned, seen = [], []
    s.on_warning(warned.append)
    s.subscribe(lambda ch: seen.append(ch))
    s.attach("tool", 1, ("m2", 1))
    s.flush()  # the file is written off the edit path
    assert len(s.design.modules) == 3 and len(seen) == 1
    assert warned and "autosave" in warned[0]


def test_a_failing_view_does_not_stop_the_others():
    s = Session(fig4_chain(1))
    seen = []
    s.subscribe(lambda ch: 1 / 0)
    s.subscribe(lambda ch: seen.append(ch))
    s.attach("tool", 1, ("m2", 1))
    assert len(seen) == 1 and "ZeroDivisionError" in s.warnings[0]


def test_reopening_with_another_catalog_is_a_change(tmp_path):
    from designer.core import builtin_catalog

    s = Session(Design())
    other = Design(catalog=builtin_catalog().with_types([]))
    s.replace(other, "open")
    assert s.design.catalog is other.catalog and s.can_undo()


def test_moves_of_other_axes_or_after_a_pause_are_separate_steps():
    s = Session(fig4_chain(1))
    s.set_joint_values({"J1_q1": 0.1})
    s.set_joint_values({"J1_q1": 0.2})  # same drag
    s.set_joint_values({"J3_q1": 0.3})  # another slider: a new step
    s.drag_gap = 0.0
    s.set_joint_values({"J3_q1": 0.4})  # after a pause: a new step
    s.undo()
    assert np.isclose(s.design.q_vector()[3], 0.3)
    s.undo()
    assert np.isclose(s.design.q_vector()[3], 0.0) and np.isclose(s.design.q_vector()[0], 0.2)
    s.undo()
    assert np.allclose(s.design.q_vector(), 0.0)
