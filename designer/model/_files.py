"""The one place the designer opens files by name: regular files only, and
outputs written as new files that follow no link.

Reading (examples, tasks, design and catalog files, meshes, the autosave
and its history): a path is checked with ``stat`` before it is opened and
must be a regular file; it is then opened with ``O_NONBLOCK | O_NOCTTY``
(a FIFO or device swapped in after the check cannot block the open, nor
become the controlling terminal) and checked again on the open descriptor
(``fstat``): a FIFO, socket, device or directory is refused with a message
naming it and never read. :func:`regular_files` lists a folder's regular
files (what the Files and Explore tabs offer).

Writing (``catalog import-timor``, the mesh copies of ``export-urdf`` /
``export-mjcf``, the search's top folder): :class:`OutputFolder` writes
files inside one folder. Every folder below it is opened relative to its
parent with ``O_NOFOLLOW`` (made if absent), and every file is written as a
new temporary file there (``O_CREAT | O_EXCL | O_NOFOLLOW``) and renamed
over its name, so nothing is ever written through a symbolic link or into
a file that is a hard link of another. A symbolic link, or anything but a
regular file, already at a name the writer would write is refused with its
name, before anything is written (:meth:`OutputFolder.check`), and the file
it points to is left as it is. An existing regular file at such a name is
replaced (a re-run of the same command).
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import Iterable

__all__ = ["OutputFolder", "UnsafeOutput", "open_append", "open_regular", "read_regular", "regular_file_problem", "regular_files"]

_KINDS = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISDIR, "a folder"), (stat.S_ISLNK, "a symbolic link"))


def _kind(mode: int) -> str:
    return next((what for test, what in _KINDS if test(mode)), "not a regular file")


def regular_file_problem(path: str | os.PathLike) -> str | None:
    """Why ``path`` is not a regular file one may open (None when it is):
    "cannot read: No such file or directory", "is a FIFO (named pipe), ..." (``stat``, following links)."""
    try:
        st = os.stat(path)
    except OSError as e:
        return f"cannot read: {e.strerror or e}"
    return None if stat.S_ISREG(st.st_mode) else f"is {_kind(st.st_mode)}, not a regular file; it is not read"


def open_regular(path: str | os.PathLike, source: str, error: type[Exception]):
    """``path`` opened for reading (a binary file object), if it is a regular
    file: checked before the open, opened without blocking, checked again on
    the descriptor. Anything else raises ``error`` naming ``source``."""
    problem = regular_file_problem(path)
    if problem:
        raise error(f"{source}: {problem}")
    return _open_checked(path, os.O_RDONLY, source, error, ("read", "read"), lambda fd: os.fdopen(fd, "rb"))


def open_append(path: str | os.PathLike, source: str, error: type[Exception]):
    """``path`` opened for appending text (made if absent), if it is a
    regular file or absent: opened without blocking, checked on the
    descriptor; a FIFO, device or folder raises ``error``."""
    if os.path.lexists(path):
        problem = regular_file_problem(path)
        if problem:
            raise error(f"{source}: {problem}")
    return _open_checked(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, source, error, ("write", "written"),
                         lambda fd: os.fdopen(fd, "a", encoding="utf-8"))


def _open_checked(path, flags: int, source: str, error: type[Exception], verbs: tuple[str, str], wrap):
    """Open without blocking (a FIFO cannot hold us), check the descriptor is
    a regular file, then make it blocking and hand it to ``wrap``."""
    try:
        fd = os.open(path, flags | os.O_NONBLOCK | os.O_NOCTTY | getattr(os, "O_CLOEXEC", 0), 0o666)
    except OSError as e:
        raise error(f"{source}: cannot {verbs[0]}: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{source}: is {_kind(st.st_mode)}, not a regular file; it is not {verbs[1]}")
        os.set_blocking(fd, True)
        return wrap(fd)
    except BaseException:
        os.close(fd)
        raise


def read_regular(path: str | os.PathLike, source: str, error: type[Exception], max_bytes: int,
                 what: str = "the file") -> bytes:
    """The bytes of the regular file ``path``, refused (``error``) if larger
    than ``max_bytes`` (by ``fstat`` before reading, and by reading at most
    one byte more)."""
    with open_regular(path, source, error) as f:
        size = os.fstat(f.fileno()).st_size
        if size > max_bytes:
            raise error(f"{source}: {what} is {size} bytes; at most {max_bytes} bytes are read")
        try:
            data = f.read(max_bytes + 1)
        except OSError as e:
            raise error(f"{source}: cannot read: {e.strerror or e}") from None
    if len(data) > max_bytes:
        raise error(f"{source}: {what} is more than {max_bytes} bytes; at most {max_bytes} bytes are read")
    return data


def regular_files(folder: str | os.PathLike | None, pattern: str = "*.json") -> list[Path]:
    """The regular files of ``folder`` matching ``pattern``, sorted (FIFOs,
    devices, folders and links to them are left out); [] for no folder."""
    if folder is None:
        return []
    folder = Path(folder)
    try:
        if not folder.is_dir():
            return []
        return sorted(p for p in folder.glob(pattern) if regular_file_problem(p) is None)
    except OSError:
        return []


# ------------------------------------------------------------------ writing
class UnsafeOutput(OSError):
    """An output the designer refuses to write (a link or a special file at its name)."""


class OutputFolder:
    """Writes files inside ``root`` (made if absent; ``root`` itself is the
    user's choice and may be reached through links), following no link
    below it. Names are relative POSIX paths (``generated/T/t.stl``).

    ``error`` is the exception raised for a refusal (its message names the
    path); it defaults to :class:`UnsafeOutput`."""

    def __init__(self, root: str | os.PathLike, error: type[Exception] = UnsafeOutput):
        self.root = Path(root)
        self.error = error
        self.written: list[Path] = []

    def _parts(self, name: str) -> list[str]:
        parts = name.split("/")
        if not name or any(p in ("", ".", "..") or "\\" in p or "\0" in p for p in parts):
            raise self.error(f"{self.root / name}: an output name must be a relative path inside {self.root}")
        return list(parts)

    def _refuse(self, path: Path, mode: int, what: str = "file") -> Exception:
        return self.error(f"{path}: is {_kind(mode)}; the designer writes its output {what}s only as new files "
                          f"inside {self.root} and never through a link or into a special file. Remove it or "
                          "choose another output folder")

    def check(self, names: Iterable[str]) -> None:
        """Refuse, before anything is written, if any of ``names`` (or a
        folder on its way) is a link or not what the writer would make."""
        for name in names:
            parts = self._parts(name)
            p = self.root
            for i, seg in enumerate(parts):
                p = p / seg
                try:
                    st = os.lstat(p)
                except FileNotFoundError:
                    break
                except NotADirectoryError:
                    raise self.error(f"{p.parent}: is not a folder; the output {name} cannot be written") from None
                last = i == len(parts) - 1
                if last and not stat.S_ISREG(st.st_mode):
                    raise self._refuse(p, st.st_mode)
                if not last and not stat.S_ISDIR(st.st_mode):
                    raise self._refuse(p, st.st_mode, "folder")

    def _open_dir(self, parts: list[str]) -> int:
        """A descriptor of the folder ``root/parts...``, each level opened
        relative to the one above with O_NOFOLLOW and made if absent."""
        self.root.mkdir(parents=True, exist_ok=True)
        flags = os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_CLOEXEC", 0)
        fd = os.open(self.root, flags)
        p = self.root
        try:
            for seg in parts:
                p = p / seg
                try:
                    os.mkdir(seg, 0o777, dir_fd=fd)
                except FileExistsError:
                    pass
                try:
                    sub = os.open(seg, flags | os.O_NOFOLLOW, dir_fd=fd)
                except OSError as e:
                    if e.errno in (errno.ELOOP, errno.ENOTDIR):
                        raise self._refuse(p, os.lstat(seg, dir_fd=fd).st_mode, "folder") from None
                    raise
                os.close(fd)
                fd = sub
            return fd
        except BaseException:
            os.close(fd)
            raise

    def write_bytes(self, name: str, data: bytes) -> Path:
        """Write ``data`` as ``root/name``: a new temporary file beside it,
        renamed over the name (which must be absent or a regular file)."""
        parts = self._parts(name)
        path = self.root.joinpath(*parts)
        d = self._open_dir(parts[:-1])
        try:
            base = parts[-1]
            try:
                st = os.lstat(base, dir_fd=d)
                if not stat.S_ISREG(st.st_mode):
                    raise self._refuse(path, st.st_mode)
            except FileNotFoundError:
                pass
            tmp = f".{base}.{os.getpid()}.{os.urandom(4).hex()}.tmp"
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0),
                         0o666, dir_fd=d)
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(data)
                os.rename(tmp, base, src_dir_fd=d, dst_dir_fd=d)
            except BaseException:
                try:
                    os.unlink(tmp, dir_fd=d)
                except OSError:
                    pass
                raise
        finally:
            os.close(d)
        self.written.append(path)
        return path

    def write_text(self, name: str, text: str) -> Path:
        return self.write_bytes(name, text.encode("utf-8"))

    def copy_from(self, name: str, source: str | os.PathLike, error: type[Exception], max_bytes: int) -> Path:
        """Copy the regular file ``source`` (read with :func:`read_regular`) to ``root/name``."""
        return self.write_bytes(name, read_regular(source, str(source), error, max_bytes))

    def has_regular(self, name: str) -> Path | None:
        """``root/name`` if it is a regular file reached through no link below ``root``."""
        p = self.root
        for seg in self._parts(name):
            p = p / seg
            try:
                st = os.lstat(p)
            except OSError:
                return None
            if stat.S_ISLNK(st.st_mode):
                return None
        return p if stat.S_ISREG(st.st_mode) else None
