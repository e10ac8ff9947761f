"""The Build tab offers what the open design's module types allow (issue 25.7): the Twist dropdown
holds only the twists a type allows, and Module type follows the kind of design that was opened."""

from __future__ import annotations

from designer.testing import DesignerHarness


def offered(page, label: str) -> tuple[str, ...]:
    return tuple(page.client.gui_by_label(label, type="dropdown").props.get("options", ()))


def test_module_type_and_twists_follow_the_opened_design():
    with DesignerHarness() as h:
        page = h.page()
        assert page.client.gui_by_label("Module type").value == "robmat"  # the default design is RobMAT
        assert offered(page, "Twist (quarter turns)") == ("0", "1", "2", "3")
        page.open_example("improv_arm")
        chosen = page.client.gui_by_label("Module type").value
        assert chosen.startswith("improv_"), chosen
        assert offered(page, "Twist (quarter turns)") == ("0",)  # IMPROV connectors allow twist 0 only
        page.choose("Module type", "robmat")  # the user's choice stays, and robmat's twists come back
        assert offered(page, "Twist (quarter turns)") == ("0", "1", "2", "3")
        page.open_example("fig3b_ring")
        assert page.client.gui_by_label("Module type").value == "robmat"
