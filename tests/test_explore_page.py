"""The Explore tab (issue 10, the page): a task loaded, edited or uploaded; its search in the
background with progress; the ranked results; opening one (undoable); 'same robot as' in Metrics."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from designer.app import _explorer
from designer.app._explore_tab import NO_CHOICE, label_hash
from designer.app._explorer import (
    edited_task,
    parse_modules_text,
    parse_targets_text,
    targets_text,
    task_fields,
)
from designer.core import (
    DesignerError,
    FileFormatError,
    design_document,
    dumps,
    load,
    model_of,
)
from designer.explore import canonical_hash, parse_task, rank_key
from designer.testing import DesignerHarness

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
REACH_THREE = json.loads((EXAMPLES / "tasks" / "reach_three.json").read_text())
TWO_TARGETS = "a 0.1 0.0 0.25 0.005\nb 0 0.12 0.2"


# ------------------------------------------------------------ the task fields
def test_fields_show_the_task_and_read_back_to_it():
    task = parse_task(REACH_THREE, "reach_three")
    assert edited_task(task, **task_fields(task)) is task  # untouched fields: the task itself, not a copy
    # a file's targets survive the page to the last digit, with names that look like numbers or exponents
    fine = dict(REACH_THREE, targets=[{"name": "e", "position": [0.123456, -1.23456789012e-3, 0.2]},
                                      {"name": "E2", "position": [1.23456, 0.0, 0.25], "tolerance": 0.0012345},
                                      {"name": "t_3.b-c", "position": [0.1, 0.2, 0.3]}])
    task = parse_task(fine, "fine")
    text = targets_text(task)
    assert parse_targets_text(text) == [dict(t, tolerance=t.get("tolerance", 0.005)) for t in fine["targets"]]
    # one field edited: only that field changes
    more = edited_task(task, **dict(task_fields(task), max_modules=2))
    assert more.max_modules == 2 and more.targets == task.targets and more.modules == task.modules
    # a task without max_modules shows the size it implies; once any field changes, that is the limit
    implied = parse_task({k: v for k, v in REACH_THREE.items() if k != "max_modules"}, "t")
    bigger = edited_task(implied, **dict(task_fields(implied), modules="robmat: 5"))
    assert bigger.size == task_fields(implied)["max_modules"] == 3
    assert parse_modules_text("robmat: 3, tool: 0-1") == {"robmat": 3, "tool": {"min": 0, "max": 1}}
    assert parse_targets_text("0.1 0 0.2\nfar 0.3, 0.1, 0.2 0.01\n\n") == [
        {"position": [0.1, 0.0, 0.2]}, {"name": "far", "position": [0.3, 0.1, 0.2], "tolerance": 0.01}]


@pytest.mark.parametrize("field, text, words", [
    ("modules", "robmat three", ["Modules", "item 1", "type: most"]),
    ("modules", "robmat: 2, robmat: 1", ["listed twice"]),
    ("modules", " , ", ["at least one"]),
    ("targets", "a 0.1 0.2", ["Targets", "line 1", "got 2 numbers"]),
    ("targets", "a 0.1 0.2 0.3\nb 0.1 x 0.3", ["line 2", "x y z"]),
    ("targets", "", ["at least one"]),
    ("targets", "1 0.1 0.2 0.3 0.004", ["line 1", "got 5 numbers"]),
])
def test_bad_fields_name_the_field_and_the_line(field, text, words):
    fn = parse_modules_text if field == "modules" else parse_targets_text
    with pytest.raises(FileFormatError) as e:
        fn(text)
    for w in words:
        assert w in str(e.value)


@pytest.mark.parametrize("name", ["tool tip", "a/b", "1st", "x,y", ""])
def test_a_task_file_with_a_target_name_the_page_cannot_show_is_refused_naming_it(name):
    bad = dict(REACH_THREE, targets=[{"name": name, "position": [0.1, 0.0, 0.2]}])
    with pytest.raises(FileFormatError) as e:
        parse_task(bad, "bad.json")
    assert "bad.json" in str(e.value) and "targets.0.name" in str(e.value)


# ------------------------------------------------------------ the page
def _target_positions(page) -> dict[str, np.ndarray]:
    c = page.client
    return {n.rsplit("/", 1)[1]: c.world_position(n) for n in c.scene_names("/explore_targets/")
            if n.count("/") == 2 and not n.endswith("_frame")}


def test_the_tab_offers_the_example_tasks_and_shows_the_targets_in_the_3d_view():
    with DesignerHarness() as h:
        page = h.page()
        assert "reach_three" in page.client.gui_by_label("Task", type="dropdown").props["options"]
        assert "Three points beyond a two-module arm (reach_three.json)" in page.explore_status()
        notes = " ".join(REACH_THREE["notes"].split())
        assert f"*{notes}*" in page.explore_status()  # the task's notes under its title
        f = page.task_fields()
        assert (f["modules"], int(f["max_modules"]), f["twists"], f["floor"]) == ("robmat: 3", 3, "0", True)
        assert f["targets"].splitlines()[0] == "front 0.2 0 0.25 0.003"
        shown = _target_positions(page)
        want = {t["name"]: t["position"] for t in REACH_THREE["targets"]}
        assert set(shown) == set(want)
        for name, p in want.items():
            np.testing.assert_allclose(shown[name], p, atol=1e-9)
        page.show_task_targets(False)
        other = h.page()  # the targets belong to the shared view: every page follows
        for p in (page, other):
            h.settle(p)
            assert not any(p.client.is_visible(f"/explore_targets/{n}") for n in want)
        assert other.client.gui_value("Show targets in the 3-D view") is False


def test_bad_fields_and_bad_task_files_are_refused_and_change_nothing(tmp_path):
    with DesignerHarness() as h:
        page = h.page()
        before = page.explore_status()
        page.edit_task(targets="front 0.2 0 0.25 0.003\nleft 0.1 zero 0.2")
        msg = page.start_search(expect_refusal=True)
        assert "Targets: line 2" in msg and "x y z" in msg
        page.edit_task(targets=targets_text(parse_task(REACH_THREE, "t")), modules="robmat: 3, wheel: 1")
        msg = page.start_search(expect_refusal=True)
        assert "unknown module type 'wheel'" in msg
        assert page.explore_status() == before and page.search_results() == []
        # task files: malformed, of another format, with a bad field
        bad = dict(REACH_THREE, targets=[{"name": "a", "position": [0.1, 0.2]}])
        for name, content, words in (
                ("broken.json", b"{\"format\": ", ["broken.json"]),
                ("design.json", dumps(design_document(load(EXAMPLES / "fig4_two_chain.json"))).encode(),
                 ["format", "modular-designer/task"]),
                ("bad.json", json.dumps(bad).encode(), ["targets.0.position", "3"])):
            msg = page.upload_task(name, content, expect_refusal=True)
            for w in words:
                assert w in msg, (w, msg)
            assert page.explore_status() == before
        # a good file, with a pose target: the position field cannot show it and is locked
        pose = dict(REACH_THREE, title="one pose", targets=[
            {"name": "p", "pose": [[1, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0.3], [0, 0, 0, 1]]}])
        page.upload_task("pose.json", json.dumps(pose).encode())
        assert "one pose (pose.json)" in page.explore_status()
        el = page.client.gui_by_label("Targets")
        assert el.props["disabled"] and el.value == "p 0.1 0 0.3 0.005"
        assert page.client.gui_value("Task") == "(pose.json)"
        assert set(_target_positions(page)) == {"p"} and page.client.has_scene_node("/explore_targets/p_frame")
        page.explore_task("reach_three")
        assert not page.client.gui_by_label("Targets").props["disabled"]


def test_a_search_ranks_results_and_one_opens_as_the_design_undoably():
    with DesignerHarness() as h:
        page, other = h.page(), h.page()
        old = h.app.session.design
        page.edit_task(modules="robmat: 2", max_modules=2, targets=TWO_TARGETS)
        page.start_search(timeout=180)
        status = page.explore_status()
        assert "edited in the page" in status and "Done: 37 candidates evaluated" in status
        h.settle()
        assert other.explore_status() == status  # every page shows the search
        rows = page.search_results()
        assert [r["rank"] for r in rows] == [str(k) for k in range(1, len(rows) + 1)] and len(rows) == 10
        st = h.app.explorer.state()
        assert [r["hash"] for r in rows] == [r["hash"][:8] for r in st.results[:10]]  # the hash's start (issue 17)
        assert list(st.results) == sorted(st.results, key=lambda r: rank_key(r, st.task.objective))
        reach_all = [r for r in rows if r["reached"] == "2/2"]
        assert reach_all and rows[:len(reach_all)] == reach_all  # those reaching every target come first
        manip = [float(r["min manipulability"]) for r in reach_all]
        assert manip == sorted(manip, reverse=True)
        assert all(r["modules"] == "2" and r["types"] == "2 robmat" and r["dof"] == "6" for r in rows)

        records = page.download_results()  # every record of the search, as the file on the server
        assert len(records) == 37 and {r["hash"][:8] for r in records} >= {r["hash"] for r in rows}
        assert any(f"`{st.output}`" in md for md in page.client.markdown_contents())  # named on the page
        page.open_result(1, "b")
        assert f"opened search result {rows[0]['hash'][:8]} (rank 1) at target b" in page.status()
        d = h.app.session.design
        assert canonical_hash(d)[:8] == rows[0]["hash"]
        rec = st.results[0]
        tb = next(t for t in rec["targets"] if t["target"] == "b")
        model = model_of(d)
        k = next(i for i, ref in enumerate(model.links) if d.layout.link_labels[ref] == tb["link"])
        ref = model.links[k]
        T = page.link_pose(ref.module, d.type_of(ref.module).links[ref.index].name)  # as the page draws it
        assert np.linalg.norm(T[:3, 3] - [0.0, 0.12, 0.2]) <= 0.005
        m = page.metrics()
        assert "search result rank 1" in m["same_robot_as"] and m["robot_hash"][:8] == rows[0]["hash"]
        assert d.environment is not None and d.environment.floor is not None  # the task's floor came with it
        page.press("Undo")
        assert h.app.session.design == old
        assert "search result" not in page.metrics()["same_robot_as"]


def test_the_page_stays_usable_while_a_search_runs_and_stop_keeps_what_was_found():
    with DesignerHarness() as h:
        page = h.page()
        page.start_search(wait=False)  # reach_three: 1657 candidates, about a minute
        page.client.wait_for(lambda: "reach every target so far" in page.explore_status(), timeout=120)
        assert "(reach_three.json)" in page.explore_status()  # untouched fields: the file's task, as it is
        assert page.client.gui_by_label("Start search").props["disabled"]
        # a result chosen while the ranks still move is the one that opens
        ex = h.app.explorer
        page.client.wait_for(lambda: len(ex.state().results) >= 8, timeout=120)
        h.settle()
        label = page.client.gui_by_label("Result", type="dropdown").props["options"][4]
        page.choose("Result", label)
        chosen = next(r["hash"] for r in ex.state().results if r["hash"].startswith(label_hash(label)))
        page.client.wait_for(lambda: ex.result(chosen)[1] != 5, timeout=120)  # better records came: its rank moved
        h.settle()
        assert label_hash(page.client.gui_value("Result")) == chosen[:8]
        page.press("Open result")
        assert canonical_hash(h.app.session.design) == chosen and chosen[:8] in page.status()
        page.press("Undo")
        with pytest.raises(DesignerError, match="stop it before changing the task"):
            ex.load_example_task("reach_three")  # what choosing a task in the dropdown does
        assert not page.client.gui_is_shown("Download results (JSON lines)")  # not while it runs
        # a page whose button was not disabled yet (a race) is refused by the server
        msg = page._do(lambda: page.client.click_button("Start search", force=True), "start", expect_refusal=True)
        assert "a search is running already" in msg
        msg = page.upload_task("t.json", json.dumps(REACH_THREE).encode(), expect_refusal=True)
        assert "stop it before changing the task" in msg
        axis = h.app.session.design.layout.axis_names[0]
        page.move_slider(axis, 20.0)  # edits go on meanwhile
        assert page.slider_degrees(axis) == pytest.approx(20.0)
        assert page.client.gui_is_shown("Stop search")
        page.stop_search()
        status = page.wait_search(120)
        assert "Stopped after" in status
        st = h.app.explorer.state()
        assert not st.running and 0 < st.evaluated < 1657
        assert len(page.search_results()) == min(10, st.evaluated)
        assert not page.client.gui_is_shown("Stop search")
        lines = Path(st.output).read_text().splitlines()
        assert len(lines) == st.evaluated  # every record evaluated is in the search's file


def test_a_task_with_too_many_candidates_is_refused_with_a_reason(monkeypatch):
    monkeypatch.setattr(_explorer, "MAX_CANDIDATES", 100)
    with DesignerHarness() as h:
        page = h.page()
        status = page.start_search(timeout=120) or page.explore_status()
        assert "The search could not run: the task has more than 100 candidates" in status
        assert "designer search" in status


def test_metrics_name_the_example_a_design_is_the_same_robot_as():
    data = json.loads((EXAMPLES / "fig4_two_chain.json").read_text())
    ids = {m["id"]: f"x{k}" for k, m in enumerate(reversed(data["modules"]))}
    renamed = json.loads(json.dumps(data))  # the same robot: modules renamed, connections reordered
    for m in renamed["modules"]:
        m["id"] = ids[m["id"]]
    for c in renamed["connections"]:
        c["a"]["module"], c["b"]["module"] = ids[c["a"]["module"]], ids[c["b"]["module"]]
    renamed["connections"].reverse()
    renamed["roots"] = [dict(r, module=ids[r["module"]]) for r in renamed["roots"]]
    renamed["joint_values"] = {ids[k]: v for k, v in renamed.get("joint_values", {}).items()}
    with DesignerHarness() as h:
        page = h.page()
        assert page.metrics()["same_robot_as"] == "example fig3b_bare_aim, example fig3b_ring"  # the default
        page.upload("renamed.json", json.dumps(renamed).encode())
        assert "example fig4_two_chain" in page.metrics()["same_robot_as"]
        page.click_port("x0", 5)  # (m2:5: the example stands on a floor, m2:1 points into it)
        page.attach("robmat", 1)  # one more module: another robot
        assert page.metrics()["same_robot_as"] == "none of the examples or search results"


@pytest.fixture
def endless_listing(monkeypatch):
    """The search's listing waits until it is told to stop (a long enumeration, deterministic)."""
    from designer.explore import _search

    def candidates(task, catalog, *, max_candidates=None, should_stop=None):
        while not should_stop():
            time.sleep(0.01)
        raise _search.SearchStopped

    monkeypatch.setattr(_search, "candidates", candidates)


@pytest.fixture
def listing(endless_listing):
    """A designer with a page on which a search has started and says it is listing."""
    with DesignerHarness() as h:
        page = h.page()
        page.start_search(wait=False)
        page.client.wait_for(lambda: "Listing the candidates" in page.explore_status(), timeout=30)
        yield h, page


def test_stop_while_listing_says_nothing_was_evaluated(listing):
    h, page = listing
    page.stop_search()
    status = page.wait_search(30)
    assert "Stopped while listing the candidates; nothing was evaluated." in status
    assert page.search_results() == [] and not h.app.explorer.state().running


def test_the_designer_stopping_during_a_search_ends_it_and_removes_its_folder(listing):
    h, page = listing
    folder = Path(h.app.explorer.state().output).parent
    thread = h.app.explorer._thread
    assert folder.is_dir()
    h.close()
    assert not thread.is_alive() and not folder.exists()


def test_a_page_is_told_when_another_page_replaces_the_task_it_was_editing():
    with DesignerHarness() as h:
        page, other = h.page(), h.page()
        page.edit_task(modules="robmat: 2")
        other.upload_task("mine.json", json.dumps(dict(REACH_THREE, title="mine")).encode())
        h.settle()
        assert "changed on another page" in page.status()
        assert page.task_fields()["modules"] == "robmat: 3"  # the fields show the task now
        assert "changed on another page" not in other.status()


# ------------------------------------------------------------ review fixes: results, warnings
POSE = [[1, 0, 0, 0.2], [0, 1, 0, 0.0], [0, 0, 1, 0.25], [0, 0, 0, 1]]


def _record(hash_, k):
    return {"hash": hash_, "modules": 2, "types": {"robmat": 2},
            "score": {"feasible": True, "reached": 2, "min_manipulability": 1.0 / k, "torque_margin": 0.5},
            "design": {}, "targets": []}


def _show_results(h, records):
    from designer.app._events import PageEvent

    ex = h.app.explorer
    with ex._lock:
        ex._state["results"] = tuple(records)
    h.app.events.submit(PageEvent("task", -1, run=h.app._show_explore, acknowledge=False))
    h.settle()


def test_a_chosen_result_that_falls_out_of_the_list_is_not_replaced_by_another():
    with DesignerHarness() as h:
        page = h.page()
        records = [_record(f"{k:02d}" + "a" * 14, k) for k in range(1, 4)]
        _show_results(h, records)
        label = page.client.gui_by_label("Result", type="dropdown").props["options"][2]
        page.choose("Result", label)  # rank 3, hash 03aaaaaa
        _show_results(h, [_record("00" + "b" * 14, 0.5)] + records[:2])  # a better one came; rank 3 fell out
        assert page.client.gui_value("Result") == NO_CHOICE
        assert "no longer listed" in page.press("Open result", expect_refusal=True)
        _show_results(h, [_record("00" + "b" * 14, 0.5)] + records)  # the list moves on: still the user's call
        assert page.client.gui_value("Result") == NO_CHOICE
        with pytest.raises(DesignerError, match="no longer listed"):
            h.app.explorer.result("ffffffff")  # the explorer refuses a hash it does not list


def test_an_untouched_page_is_not_warned_and_a_page_whose_start_was_refused_is():
    with DesignerHarness() as h:
        page, other, third = h.page(), h.page(), h.page()
        # the fields of a pose-target task are read differently: an untouched page is not warned
        other.upload_task("posed.json", json.dumps(dict(REACH_THREE, title="posed",
                                                         targets=[{"name": "p", "pose": POSE}])).encode())
        h.settle()
        assert all("changed on another page" not in p.status() for p in (page, other, third))
        other.explore_task("reach_three")
        h.settle()
        assert all("changed on another page" not in p.status() for p in (page, other, third))
        # a refused Start is no change of the task: this page's edits are still news when another changes it
        page.edit_task(modules="robmat: 2", targets="a 0.1 0.2")
        assert "got 2 numbers" in page.start_search(expect_refusal=True)
        page.edit_task(targets="a 0.1 0.0 0.25 0.005")
        other.upload_task("mine.json", json.dumps(dict(REACH_THREE, title="mine")).encode())
        h.settle()
        assert "changed on another page" in page.status()
        assert "changed on another page" not in third.status()


def test_a_new_search_says_it_replaced_the_results(endless_listing):
    with DesignerHarness() as h:
        page = h.page()
        _show_results(h, [_record("01" + "a" * 14, 1)])
        page.edit_task(max_modules=2)  # an edited task clears the results too: still said
        page.start_search(wait=False)
        assert "the previous results were replaced" in page.status()
        page.stop_search()
        page.wait_search(30)
        assert not page.client.gui_is_shown("Download results (JSON lines)")  # nothing was written


def test_closing_leaves_the_folder_of_a_search_that_did_not_end(tmp_path, monkeypatch):
    import threading

    from designer.app._explorer import Explorer
    from designer.core import builtin_catalog

    ex = Explorer(builtin_catalog, None)
    release = threading.Event()
    ex._thread = threading.Thread(target=release.wait, daemon=True)
    ex._thread.start()
    ex._folder = tmp_path / "search"
    ex._folder.mkdir()
    monkeypatch.setattr(Explorer, "CLOSE_WAIT_S", 0.05)
    ex.close()
    assert ex._folder.is_dir()  # the thread may still write there: not removed under it
    release.set()
    ex._thread.join()
    ex.close()
    assert not ex._folder.exists()
