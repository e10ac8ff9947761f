"""Build instructions (issue 21): one offline HTML file, a bill of materials, one rendered picture per step
that differs from the step before, every piece of text escaped."""

from __future__ import annotations

import base64
import hashlib
import html.parser
import io
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from designer.explore._plan import plan
from designer.formats import load
from designer.formats._instructions import (
    bill_of_materials,
    instructions_html,
    render_states,
)

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"


def pictures_of(page: str) -> list[bytes]:
    return [base64.b64decode(b) for b in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)]


def image(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)


@pytest.fixture(scope="module")
def ring():
    d = load(EX / "fig3b_ring.json")
    p = plan(None, d)
    steps = [s.as_dict() for s in p.steps]
    return d, p, steps, render_states([s.design for s in p.steps], steps, size=(240, 180))


def test_every_step_has_a_picture_that_differs_from_the_one_before(ring):
    d, p, steps, pngs = ring
    assert len(pngs) == len(steps) == 5
    assert all(png.startswith(b"\x89PNG") for png in pngs)
    arrays = [image(png) for png in pngs]
    assert all(a.shape == (180, 240, 3) for a in arrays)
    assert len({hashlib.sha256(png).hexdigest() for png in pngs}) == len(pngs)
    for a, b in zip(arrays, arrays[1:]):
        assert (np.abs(a - b).sum(axis=2) > 30).mean() > 0.001  # more than a few pixels change
    # the robot is drawn (not a blank picture), and the new module in the highlight red
    for a in arrays:
        assert (a.sum(axis=2) < 600).mean() > 0.02
        red = (a[:, :, 0] > 180) & (a[:, :, 1] < 110) & (a[:, :, 2] < 110)
        assert red.mean() > 0.001


def test_the_picture_grows_with_the_robot(ring):
    """Attach steps add a module: more of the picture is covered by robot after each (non-white, non-floor)."""
    d, p, steps, pngs = ring
    covered = []
    for png in pngs:
        a = image(png)
        robot = ~(((a > 245).all(axis=2)) | ((np.abs(a - [201, 201, 190]).max(axis=2) < 25)))
        covered.append(robot.mean())
    attaches = [i for i, s in enumerate(steps) if s["action"] == "attach"]
    for i in attaches:
        assert covered[i] > covered[i - 1]


def test_bill_of_materials_counts_types_masses_and_genders():
    d = load(EX / "fig5_platforms.json")
    bom = bill_of_materials(d)
    rows = {r["type"]: r for r in bom["types"]}
    assert rows["robmat"]["count"] == 6 and rows["platform"]["count"] == 3
    assert rows["robmat"]["mass_kg"] == pytest.approx(0.5) and rows["platform"]["mass_kg"] == pytest.approx(0.25)
    assert bom["mass_kg"] == pytest.approx(6 * 0.5 + 3 * 0.25)
    assert bom["ports"] == {"male": 0, "female": 0, "genderless": 6 * 6 + 3 * 6}
    assert bom["connectors"] == {"genderless-genderless": 8}


def test_gendered_connectors_and_escaped_text():
    """A gendered catalog: the male side is named; a title and ids with markup come out as text."""
    from .test_plan import CAT_GENDER, make

    d = make(CAT_GENDER, ["tee", "stick", "stick"], [(0, 2, 1, 1, 0), (0, 3, 2, 1, 0)])
    p = plan(None, d, check=False)
    steps = [s.as_dict() for s in p.steps]
    steps[0]["text"] = "<script>alert(1)</script>"
    page = instructions_html(d, steps, [b"\x89PNG"] * len(steps), title='<img src=x onerror="alert(1)">')
    assert "<script>alert" not in page and "<img src=x" not in page
    assert "&lt;script&gt;" in page
    assert "Male side:" in page
    bom = bill_of_materials(d)
    assert bom["connectors"] == {"male-female": 2}
    assert bom["ports"] == {"male": 3, "female": 4, "genderless": 0}

    class Tags(html.parser.HTMLParser):
        def __init__(self):
            super().__init__()
            self.tags = []

        def handle_starttag(self, tag, attrs):
            self.tags.append(tag)

    t = Tags()
    t.feed(page)
    assert "script" not in t.tags


def test_the_command_writes_one_self_contained_file(tmp_path):
    out = tmp_path / "build.html"
    r = subprocess.run([sys.executable, "-m", "designer.cli", "instructions", str(EX / "fig4_four_chain.json"),
                        "-o", str(out), "--width", "200", "--height", "150"], capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    page = out.read_text()
    # offline: no reference to anything outside the file
    assert not re.search(r'(src|href)="(?!data:)', page)
    assert "http://" not in page and "https://" not in page
    pngs = pictures_of(page)
    assert len(pngs) == 4 and len(set(pngs)) == 4
    assert page.count('class="step"') == 4
    assert "Bill of materials" in page and "robmat" in page
