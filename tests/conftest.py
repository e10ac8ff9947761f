"""Which tests are slow (issue 23): the fast path ``pytest -m "not slow and not install"``.

One list, kept from ``pytest --durations`` on the 2-core machine: every
real-browser test (Chromium starts and compiles its shaders for tens of
seconds) and every test that took about 5 s or more. The whole suite still
runs them; the fast path is for people changing the code.
"""

from __future__ import annotations

import pytest

from designer.testing import DesignerHarness

SLOW_FILES = ()  # besides every real-browser file, test_browser*.py
SLOW_TESTS = (
    "test_search.py::test_example_task_finds_a_three_module_arm_that_reaches_every_target_by_designer_fk",
    "test_search.py::test_results_do_not_depend_on_the_number_of_workers",
    "test_search.py::test_rerun_resumes_and_ends_with_the_same_results",
    "test_search.py::test_cli_search_and_ctrl_c_stops_cleanly",
    "test_search.py::test_cli_search_bad_input",
    "test_enumerate.py::test_collision_free_matches_the_brute_force",
    "test_enumerate.py::test_counts_for_four_modules_match_a_direct_count",
    "test_enumerate.py::test_counts_match_the_brute_force",
    "test_enumerate.py::test_cli_enumerate",
    "test_posing.py::test_the_page_does_not_wait_for_a_sampling_under_way",
    "test_fk_compiled.py::test_fk_equals_expm_product_on_random_trees",
    "test_fk_compiled.py::test_kernels_are_cached_between_processes",
    "test_serve.py::test_opening_designs_in_a_row_keeps_every_earlier_autosave_and_cleans_temp_files",
    "test_explore_page.py::test_the_page_stays_usable_while_a_search_runs_and_stop_keeps_what_was_found",
    "test_explore_page.py::test_a_search_ranks_results_and_one_opens_as_the_design_undoably",
    "test_web.py::test_autosave_survives_a_killed_server",
    "test_hardening2.py::test_the_searchs_top_folder_refuses_a_link_and_leaves_its_target",
    "test_hardening2.py::test_fifos_in_the_examples_do_not_block_serve_and_a_signal_stops_it",
    "test_hardening2.py::test_import_timor_refuses_a_linked_folder_in_its_output",
    "test_hardening2.py::test_import_timor_refuses_a_link_in_its_output_folder_and_leaves_its_target",
    "test_hardening2.py::test_export_mesh_copies_refuse_a_link_and_leave_its_target",
    "test_pages_consistency.py::test_two_browsers_moving_one_slider_end_on_the_designs_value",
    "test_durable.py::test_a_designer_killed_right_after_an_acknowledged_attach_restores_it",
    "test_readme.py::test_readme_cli_examples_run",
    "test_framing.py::test_a_page_of_another_origin_cannot_frame_the_designer_and_its_own_page_works",
    "test_mjcf.py::test_mujoco_finds_the_contacts_designer_check_reports_at_random_poses",
)


def pytest_collection_modifyitems(config, items):
    for item in items:
        path, _, name = item.nodeid.partition("::")
        file = path.rsplit("/", 1)[-1]
        base = f"{file}::{name.split('[', 1)[0]}"
        if file.startswith("test_browser") or file in SLOW_FILES or base in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
    # The longest first (the install tests, then the other slow ones; a stable sort, the same on every
    # xdist worker): started last, a 100 s test kept one worker busy while the other had finished.
    items.sort(key=lambda it: 0 if it.get_closest_marker("install") else 1 if it.get_closest_marker("slow") else 2)


@pytest.fixture
def harness():
    """A designer on the embedded default design (the paper's Fig. 3(b) ring), stopped after the test."""
    h = DesignerHarness(timeout=30.0)
    try:
        yield h
    finally:
        h.close()
