"""An acknowledged edit is on disk (issue 24, item 1).

The page's acknowledgement of a structural edit (the counter a harness and
a browser wait on) is sent only once the autosave has written it: read the
autosave file the moment each of 30 attaches is acknowledged, without
waiting for anything else, and it holds the new module. Killed right then
(kill -9), the designer would restore it. Joint moves are throttled and may
lose their last moments (README: Serving, Autosave); a structural edit never.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

from designer.testing import DesignerHarness

from .waiting import default_signals


def _modules_on_disk(path) -> int:
    return len(json.loads(path.read_text())["modules"])


def _one_module(tmp_path):
    from designer.core import Design, design_document, dumps

    path = tmp_path / "one.json"
    path.write_text(dumps(design_document(Design().place("robmat"))))
    return path


def test_every_acknowledged_attach_is_already_in_the_autosave_file(tmp_path):
    from designer.core import load

    autosave = tmp_path / "autosave.json"
    with DesignerHarness(load(_one_module(tmp_path)), autosave=autosave) as h:
        page = h.page()
        attach = page.client.gui_by_label("Attach", type="button")
        lost = []
        for k in range(30):  # a straight chain: each new module by its port 1 to the last one's port 4
            page.click_port(h.session.design.modules[-1].id, 4)
            acks = page._acks()
            page.client.click_button(attach)
            page.client.wait_for(lambda: page._acks() > acks, message="the attach to be acknowledged")
            on_disk = _modules_on_disk(autosave)  # read at once: the acknowledgement says it is there
            assert len(h.session.design.modules) == k + 2, page.errors()
            if on_disk != k + 2:
                lost.append((k, on_disk))
            h.settle(page)  # the scene (another stream than the acknowledgement) has arrived too
        assert not lost, f"acknowledged attaches not yet on disk (attach, modules in the file): {lost}"


def test_a_designer_killed_right_after_an_acknowledged_attach_restores_it(tmp_path):
    """The same through a real kill -9 of a served designer, a few times."""
    from designer.testing import ViserTestClient

    autosave = tmp_path / "autosave.json"
    design = _one_module(tmp_path)
    for cycle in range(3):
        args = ["--design", str(design)] if cycle == 0 else []
        p = subprocess.Popen([sys.executable, "-m", "designer", "serve", "--port", "0", "--autosave", str(autosave),
                              *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             preexec_fn=default_signals, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        try:
            port = None
            deadline = time.monotonic() + 180
            while port is None and time.monotonic() < deadline:
                line = p.stdout.readline()
                if m := re.search(r"running at (http://127\.0\.0\.1:\d+/\S*)", line):
                    port = m.group(1)  # the address with its token
                if not line:
                    break
            assert port, "the designer did not start"
            with ViserTestClient.connect(port) as c:
                c.wait_for(lambda: c.gui_by_label("Attach"), timeout=120)
                c.wait_for(lambda: _counter(c) >= 0, timeout=120)
                n = cycle + 1  # modules before this cycle's attach
                last = f"m{n}"
                marker = c.wait_for(lambda: next((x for x in c.scene_names("/design")
                                                  if re.search(rf"/{last}:[^/]+/port4$", x)), None), timeout=60)
                acks = _counter(c)
                c.click_scene_node(marker)
                c.wait_for(lambda: _counter(c) > acks, timeout=60)
                acks = _counter(c)
                c.click_button("Attach")
                c.wait_for(lambda: _counter(c) > acks, timeout=60)
                p.send_signal(signal.SIGKILL)  # right after the acknowledgement
                p.wait(30)
            assert _modules_on_disk(autosave) == n + 1, (cycle, _modules_on_disk(autosave))
        finally:
            if p.poll() is None:
                p.kill()
                p.wait(30)


def _counter(c) -> int:
    for e in c.gui_elements("markdown"):
        text = e.content or ""
        if text.startswith("ack "):
            return int(text.split()[1])
    return -1
