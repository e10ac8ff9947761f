"""Real-browser settings: Debian's chromium driven by playwright (never a
downloaded browser), with the flags that make it render WebGL in software
on a machine with no GPU and no network."""

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

TEST_DPR = 0.25
"""Canvas pixels per CSS pixel in the browser tests (viser's ``fixedDpr`` URL parameter).

SwiftShader renders WebGL in software, and the cost is per pixel: at the
screen's 1, each frame of a 1600x1000 page took about 450 ms on this 2-core
machine, and playwright waits for two frames before each click or hover (an
element must be "stable"), so switching a tab took 4.6 s and the browser tests
were most of the suite's time (issue 23). At 0.25 a frame takes about 40 ms
and the same click 0.17 s. The page's layout, its DOM and its scene state are
the same at any ratio; only the canvas is coarser, and no test reads its
pixels (scripts/screenshot.py renders at full resolution)."""


def light_page_url(url: str, dpr: float = TEST_DPR) -> str:
    """``url`` (the designer's address, with its token) with the canvas ratio the tests render at."""
    from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

    parts = urlsplit(url)
    query = [(k, v) for k, v in parse_qsl(parts.query, keep_blank_values=True) if k != "fixedDpr"]
    query.append(("fixedDpr", f"{dpr:g}"))
    return urlunsplit(parts._replace(query=urlencode(query)))
