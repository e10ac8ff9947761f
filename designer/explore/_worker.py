"""Run in each local Dask worker process as it starts (a Dask preload: ``dask_setup``).

A Ctrl-C at the terminal reaches the whole process group, the workers too; only the search's own process
should act on it (it stops the workers itself). A worker that took it would end with a KeyboardInterrupt
traceback on the user's terminal, so each worker ignores SIGINT from its start.
"""

from __future__ import annotations

import signal


def dask_setup(worker=None) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
