"""What the tests share for waiting and for the processes they start.

Every wait in a test is a wait for a condition, with a timeout that leaves
room on a loaded machine (issue 23); a child a test will signal starts with
the signals at their defaults, whatever the suite inherited.
"""

from __future__ import annotations

import signal
import time
from typing import Any, Callable


def wait_until(pred: Callable[[], Any], timeout: float, message: str | Callable[[], str], *,
               poll: float = 0.05) -> Any:
    """``pred()``'s first truthy value, polled until ``timeout`` seconds have
    passed (then AssertionError with ``message``, or what ``message()`` says then)."""
    end = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() > end:
            raise AssertionError(f"{message() if callable(message) else message} (waited {timeout:g} s)")
        time.sleep(poll)


def default_signals() -> None:
    """``preexec_fn`` for a child a test will interrupt: SIGINT and SIGTERM at
    their defaults. A suite started as a background job (``cmd &``, nohup,
    some CI runners) hands its children SIGINT ignored, and Python keeps an
    ignored SIGINT instead of raising KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
