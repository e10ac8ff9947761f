"""Screenshot of the web designer in headless chromium (for docs/screenshot.png).

Starts a designer in-process on the embedded default design (the paper's
Fig. 3(b) ring), opens it in Debian's chromium (``/usr/bin/chromium``; never a
downloaded browser), waits for the scene to render, optionally opens a tab of
the control panel and saves a PNG::

    python scripts/screenshot.py --tab AIM --out docs/screenshot.png

``--camera`` / ``--look-at`` override the camera the app sets on connect, to
try other framings. docs/screenshot.png is made with a closer camera than
the app's default (which leaves the 0.17 m molecule small in the view)::

    python scripts/screenshot.py --tab AIM --camera 0.32,-0.26,0.24 \
        --look-at 0.12,0.045,0.03 --out docs/screenshot.png
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

from designer.testing._browser import CHROMIUM, CHROMIUM_ARGS

ANALYSIS_TABS = ("AIM", "Graph", "Metrics", "Physics")


def _vec(text: str) -> tuple[float, float, float]:
    v = tuple(float(x) for x in text.split(","))
    if len(v) != 3:
        raise argparse.ArgumentTypeError("expected x,y,z")
    return v  # type: ignore[return-value]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="docs/screenshot.png", help="PNG to write (default: %(default)s)")
    ap.add_argument("--tab", default=None, help="panel tab to open first: Build, Joints, Pose, Analysis (or its AIM, Graph, Metrics, "
                                                   "Physics), Surroundings, Explore, Files")
    ap.add_argument("--width", type=int, default=1400)
    ap.add_argument("--height", type=int, default=900)
    ap.add_argument("--settle", type=float, default=4.0, help="seconds to let the scene render after it appears")
    ap.add_argument("--camera", type=_vec, default=None, metavar="X,Y,Z", help="camera position (m)")
    ap.add_argument("--look-at", type=_vec, default=None, metavar="X,Y,Z", help="camera target (m)")
    ap.add_argument("--example", default=None, help="open this example design instead of the default")
    ap.add_argument("--random-pose", action="store_true", help="press 'Random pose' before the screenshot")
    args = ap.parse_args(argv)

    from playwright.sync_api import sync_playwright

    from designer.testing import DesignerHarness

    t0 = time.monotonic()
    console: list[tuple[str, str]] = []
    user_data = tempfile.mkdtemp(prefix="designer-chromium-")
    h = DesignerHarness(timeout=30.0)
    try:
        if args.example:
            h.app.open_example(args.example)
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(
                user_data, executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True,
                viewport={"width": args.width, "height": args.height})
            try:
                ctx.set_default_timeout(60_000)
                page = ctx.new_page()
                page.on("console", lambda m: console.append((m.type, m.text)))
                page.on("pageerror", lambda e: console.append(("pageerror", str(e))))
                page.goto(h.url)
                ref = h.page()  # the scene's names, as a second tab sees them
                links = ref.link_nodes() or ["/design"]
                ref.client.close()
                page.wait_for_function(
                    "(names) => window.__viserMutable && names.every(n => window.__viserMutable.nodeRefFromName[n])",
                    arg=links, timeout=60_000)
                if args.camera or args.look_at:
                    for client in h.app.server.get_clients().values():
                        if args.camera:
                            client.camera.position = args.camera
                        if args.look_at:
                            client.camera.look_at = args.look_at
                if args.random_pose:
                    page.get_by_role("tab", name="Joints").click()
                    page.get_by_role("button", name="Random pose").click()
                if args.tab:
                    if args.tab in ANALYSIS_TABS:  # inside the Analysis tab
                        page.get_by_role("tab", name="Analysis").click()
                    page.get_by_role("tab", name=args.tab).click()
                # viser warns that WebGL is software-rendered (SwiftShader); close it.
                note = page.locator(".mantine-Notification-root").filter(has_text="Software WebGL")
                try:
                    note.locator("button").first.click(timeout=5_000)
                except Exception:
                    pass
                time.sleep(args.settle)
                out = Path(args.out)
                out.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(out))
            finally:
                ctx.close()
    finally:
        h.close()
        shutil.rmtree(user_data, ignore_errors=True)
    print(f"wrote {args.out} in {time.monotonic() - t0:.1f} s")
    for t, text in console:
        if t in ("error", "pageerror", "warning"):
            print(f"browser {t}: {text}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
