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
