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


# ------------------------------------------------ random poses (issue 18)
def six_chain():
    from pathlib import Path

    from designer.core import load

    return load(Path(__file__).resolve().parents[1] / "examples" / "fig4_six_chain.json")


def test_random_poses_are_collision_free_within_limits_and_say_how_many_draws():
    """Random pose on the six-module chain: without the check about half the
    draws interpenetrate (3 of 6 in the issue); every pose the session
    installs is free, within the limits, and says after how many draws."""
    from designer.physics import collisions

    s = Session(six_chain())
    lim = s.design.axis_limits()
    rng = np.random.default_rng(6)
    draws = []
    for _ in range(12):
        drawn = s.random_pose(rng)
        d = s.design
        assert collisions(d) == [], [c.describe(d) for c in collisions(d)]
        q = d.q_vector()
        assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
        assert drawn.design == d and drawn.collision_free
        assert drawn.describe() == f"random pose: collision-free at draw {drawn.draws}"
        draws.append(drawn.draws)
    assert max(draws) > 1  # some first draws did collide and were drawn again
    # Asked for, collisions are allowed: the first draw is kept, colliding or not.
    plain = [s.random_pose(rng, collision_free=False) for _ in range(12)]
    assert all(p.draws == 1 and not p.collision_free for p in plain)
    assert sum(bool(collisions(p.design)) for p in plain) >= 3
    assert s.random_pose(rng, collision_free=False).describe() == "random pose (collisions allowed)"


def test_a_random_pose_of_a_closed_chain_keeps_its_loop_closed():
    from designer.core import model_of
    from designer.geometry import tol
    from designer.physics import collisions

    # A triangle of three wrists closed at a connector (its 9 axes on the loop), an arm off it.
    d = Design().place("robmat").attach("robmat", 1, ("m1", 1)).attach("robmat", 1, ("m1", 4))
    d = d.connect(("m2", 4), ("m3", 4)).set_joint_values({"J1_q1": 0.2}).attach("robmat", 1, ("m3", 5))
    model = model_of(d)
    loops = [c for c in model.chords if not c.rigid]
    held = sorted({a for c in loops for a in c.axes})
    s = Session(d)
    for seed in range(4):
        drawn = s.random_pose(np.random.default_rng(seed))
        q = s.design.q_vector()
        assert np.linalg.norm(model.closure_residual(model.fk(q), loops)) <= 10 * tol.closure
        np.testing.assert_allclose(q[held], d.q_vector()[held], atol=1e-9)
        assert set(drawn.held) == {model.axis_names[a] for a in held} and collisions(s.design) == []
        assert not np.allclose(q, d.q_vector())


def test_a_design_with_no_free_pose_gives_up_after_the_bound_and_changes_nothing():
    """The root's base prism inside an obstacle: every pose collides. The
    session refuses after max_draws with a message naming the contact."""
    from designer.model import Obstacle
    from designer.motion._workspace import MAX_DRAWS, NoFreePoseError

    from .test_collision import ROD_THROUGH_L1

    d = fig4_chain(1).set_floor("auto").add_obstacle(Obstacle.model_validate(ROD_THROUGH_L1))
    s = Session(d)
    with pytest.raises(NoFreePoseError) as e:
        s.random_pose(np.random.default_rng(0), max_draws=40)
    assert str(e.value).startswith("no collision-free pose in 40 random draws (every axis uniform within its "
                                   "limits): at each, links interpenetrate each other, the floor or an obstacle "
                                   "(m1.base (L1) and obstacle 'rod', 40.0 mm deep at every pose: no joint moves "
                                   "one against the other). ")
    assert s.design == d and not s.can_undo()
    assert isinstance(e.value, EditError) and MAX_DRAWS == 500


def test_random_pose_on_the_page_is_collision_free_and_says_after_how_many_draws():
    from designer.physics import collisions
    from designer.testing import DesignerHarness

    with DesignerHarness(six_chain()) as h:
        page = h.page()
        for _ in range(3):
            before = h.session.design
            page.press("Random pose")
            h.settle()
            d = h.session.design
            assert d != before and collisions(d) == []
            assert page.messages()[-1].startswith("random pose: collision-free at draw ")
            assert "random pose: collision-free at draw " in page.status()
