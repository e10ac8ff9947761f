"""The autosave file: atomic writes, a bounded history, one designer per file.

Rules (nothing the user made is ever lost, nothing the designer did not
write is ever moved or replaced):

- Every write goes to a temporary file beside the autosave
  (``.<name>.<random>.tmp``) and is renamed over it, so a killed process
  leaves either the old or the new file, never half of one. Temporary files
  left by a kill are removed at the next start (only ours: that prefix, in
  that folder, while we hold the lock).
- Before a design file replaces the autosaved work (``serve --design``),
  the old autosave is copied into ``<name>.history/`` with a time stamp;
  the newest ``history`` copies are kept.
- The autosave path must be a regular file the designer wrote (a design
  file) or not exist yet: a directory, or a file that is not a Modular
  Designer design, is refused, never renamed or overwritten.
- ``lock()`` takes an exclusive lock (``<name>.lock``) so two designers
  never write the same autosave.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import tempfile
import time
from pathlib import Path

from .model import DesignerError
from .model._files import open_regular

DESIGN_FORMAT = "modular-designer/design"
HISTORY_KEEP = 20


class AutosaveFile:
    def __init__(self, path: str | os.PathLike, *, history: int = HISTORY_KEEP):
        self.path = Path(path).expanduser()
        self.history = history
        self._lock_file = None

    # ------------------------------------------------------------ checks
    @property
    def history_dir(self) -> Path:
        return self.path.with_name(self.path.name + ".history")

    def _temp_prefix(self) -> str:
        return f".{self.path.name}."

    def check_usable(self) -> None:
        """Refuse paths the designer must not write: a directory, something
        that is not a regular file, or a file that is not a design file."""
        p = self.path
        if p.is_dir():
            raise DesignerError(f"--autosave {p}: is a directory; give the path of a file (for example {p / 'autosave.json'})")
        if p.exists() and not p.is_file():
            raise DesignerError(f"--autosave {p}: is not a regular file; give the path of a file")
        if p.parent.exists() and not p.parent.is_dir():
            raise DesignerError(f"--autosave {p}: its folder {p.parent} is not a directory")
        if p.is_file() and not self.is_design_file():
            raise DesignerError(f"--autosave {p}: the file exists and is not a Modular Designer design (an autosave "
                                "this designer wrote); the designer will not overwrite it. Choose another path or move it.")

    def is_design_file(self) -> bool:
        """True when the file at the path says it is a design file (its JSON
        has the design format marker), whether or not the design is valid."""
        try:
            with open_regular(self.path, str(self.path), OSError) as f:  # a FIFO: refused, never opened to block
                head = f.read(64 * 1024 * 1024)
            data = json.loads(head)
        except (OSError, ValueError, RecursionError):
            return False
        return isinstance(data, dict) and data.get("format") == DESIGN_FORMAT

    def lock(self) -> None:
        """One designer per autosave file (held until :meth:`close`)."""
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = self.path.with_name(self.path.name + ".lock")
        if os.path.lexists(lock) and not stat.S_ISREG(os.lstat(lock).st_mode):
            raise DesignerError(f"the autosave's lock file {lock} is not a regular file; remove it or pass --autosave PATH")
        try:  # never a FIFO (an open for writing would block) nor through a link
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_NOCTTY | os.O_CLOEXEC, 0o666)
        except OSError as e:
            raise DesignerError(f"the autosave's lock file {lock} cannot be opened ({e.strerror or e}); "
                                "remove it or pass --autosave PATH") from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise DesignerError(f"the autosave's lock file {lock} is not a regular file; remove it or pass --autosave PATH")
        f = os.fdopen(fd, "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            raise DesignerError(f"another designer is already using the autosave file {self.path}; "
                                "stop it or pass --autosave PATH") from None
        self._lock_file = f

    def close(self) -> None:
        if self._lock_file is not None:
            self._lock_file.close()
            self._lock_file = None

    # ----------------------------------------------------------- writing
    def clean_temp_files(self) -> list[Path]:
        """Remove temporary files a killed designer left beside the autosave."""
        gone = []
        folder = self.path.parent
        if not folder.is_dir():
            return gone
        for p in folder.glob(self._temp_prefix() + "*.tmp"):
            try:
                p.unlink()
                gone.append(p)
            except OSError:
                pass
        return gone

    def write(self, text: str) -> None:
        """Write ``text`` atomically (temporary file, fsync, rename)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.is_dir():
            raise IsADirectoryError(21, "Is a directory", str(self.path))
        fd, tmp = tempfile.mkstemp(prefix=self._temp_prefix(), suffix=".tmp", dir=self.path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def keep_in_history(self, reason: str = "") -> Path | None:
        """Copy the current autosave into the history folder (newest
        ``history`` copies kept). Returns the copy, or None if there was
        nothing to keep."""
        if not self.path.is_file():
            return None
        d = self.history_dir
        d.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%d-%H%M%S")
        stem = self.path.stem
        n = 0
        while True:
            target = d / (f"{stem}-{stamp}" + (f"-{n}" if n else "") + self.path.suffix)
            if not os.path.lexists(target):
                break
            n += 1
        with open_regular(self.path, str(self.path), DesignerError) as src:  # a regular file, or refused
            data = src.read()
        fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)  # a new file
        with os.fdopen(fd, "wb") as dst:
            dst.write(data)
        shutil.copystat(self.path, target)
        self.prune_history()
        return target

    def history_files(self) -> list[Path]:
        d = self.history_dir
        if not d.is_dir():
            return []
        return sorted((p for p in d.glob(f"{self.path.stem}-*{self.path.suffix}") if p.is_file()),
                      key=lambda p: (p.stat().st_mtime_ns, p.name))

    def prune_history(self) -> None:
        files = self.history_files()
        for p in files[: max(0, len(files) - self.history)]:
            p.unlink(missing_ok=True)
