"""Mesh files, opened only inside folders the designer trusts.

A module type names its links' meshes (``"mesh": "robmat_base.stl"``), and
module types arrive in files: a user's ``--catalog`` file, or the catalog
section of any design someone uploads. A mesh name is therefore untrusted
input: :class:`MeshLibrary` resolves it inside its trusted folders only
(the designer's own ``static_meshes/``, the folders of its built-in module
sets such as ``designer/catalogs/improv/``, and the folders of catalog files
given on the command line), after following symbolic links, and refuses
anything else with the same message whether or not such a file exists, so
a design can neither read nor probe files elsewhere on the server.
"""

from __future__ import annotations

import io
import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ._errors import CatalogError
from ._files import read_regular
from ._paths import _plain_relative

MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf")
MAX_MESH_BYTES = 64 * 1024 * 1024


def mesh_name_problem(name: str) -> str | None:
    """Why ``name`` cannot be a mesh name (a relative path inside a mesh
    folder), or None when its form is fine. The form is the catalog's own
    rule (``LinkSpec.mesh``); names that reach here by other ways (a
    program's own MeshLibrary call) get the same check."""
    if not isinstance(name, str) or not _plain_relative(name):
        return f"mesh {name!r} must be a file name relative to a trusted mesh folder (no absolute paths, no '..')"
    if not name.lower().endswith(MESH_SUFFIXES):
        return f"mesh {name!r} is not a mesh file (expected one of {', '.join(MESH_SUFFIXES)})"
    return None


def read_mesh_bytes(path: Path, source: str) -> bytes:
    """A mesh file's bytes, read only if it is a regular file of at most
    ``MAX_MESH_BYTES`` (a FIFO or device is never opened for reading). The
    mesh is then parsed from these bytes, never reopened by name (so a
    .gltf or .obj reads no other file beside it)."""
    return read_regular(path, source, CatalogError, MAX_MESH_BYTES, what="the mesh")


@dataclass(frozen=True)
class MeshData:
    vertices: np.ndarray  # (n, 3) float32, metres, link frame
    faces: np.ndarray  # (m, 3) uint32


class MeshLibrary:
    """Resolves and loads mesh names inside trusted folders only."""

    def __init__(self, folders: Iterable[str | os.PathLike]):
        seen: list[Path] = []
        for f in folders:
            p = Path(f).resolve()
            if p not in seen:
                seen.append(p)
        self.folders: tuple[Path, ...] = tuple(seen)
        self._cache: dict[tuple[Path, int, int], MeshData] = {}
        self._lock = threading.Lock()

    def with_folder(self, folder: str | os.PathLike) -> "MeshLibrary":
        return MeshLibrary([*self.folders, folder])

    def _refusal(self, name: str) -> CatalogError:
        where = ", ".join(f"{f.name}/" for f in self.folders) or "none"
        return CatalogError(f"mesh {name!r} is not in the designer's trusted mesh folders ({where})")

    def path(self, name: str) -> Path:
        """The file ``name`` names, inside a trusted folder; else CatalogError."""
        problem = mesh_name_problem(name)
        if problem:
            raise CatalogError(problem)
        for folder in self.folders:
            try:
                p = (folder / name).resolve()
            except (OSError, RuntimeError):
                continue
            if p.is_relative_to(folder) and p.is_file():
                return p
        raise self._refusal(name)

    def load(self, name: str) -> MeshData:
        """Vertices and faces of mesh ``name`` (cached while the file is unchanged)."""
        p = self.path(name)
        st = p.stat()
        key = (p, st.st_mtime_ns, st.st_size)
        with self._lock:
            hit = self._cache.get(key)
        if hit is not None:
            return hit
        if st.st_size > MAX_MESH_BYTES:
            raise CatalogError(f"mesh {name!r} is {st.st_size / 2**20:.0f} MiB; the designer reads meshes of at most "
                               f"{MAX_MESH_BYTES // 2**20} MiB")
        data = read_mesh_bytes(p, f"mesh {name!r}")
        import trimesh

        try:
            m = trimesh.load(io.BytesIO(data), file_type=p.suffix.lower()[1:], force="mesh")
            v = np.asarray(m.vertices, dtype=np.float32)
            f = np.asarray(m.faces, dtype=np.uint32)
        except Exception as e:  # trimesh raises many kinds for a bad file
            raise CatalogError(f"mesh {name!r} cannot be read as a mesh ({type(e).__name__}: {e})") from None
        if v.ndim != 2 or v.shape[1:] != (3,) or f.ndim != 2 or f.shape[1:] != (3,) or len(f) == 0:
            raise CatalogError(f"mesh {name!r} cannot be read as a mesh (no triangles in it)")
        if not np.all(np.isfinite(v)) or (len(f) and f.max() >= len(v)):
            raise CatalogError(f"mesh {name!r} cannot be read as a mesh (bad vertices or faces)")
        data = MeshData(v, f)
        with self._lock:
            self._cache[key] = data
        return data

    def check(self, name: str) -> None:
        """Raise CatalogError unless mesh ``name`` can be read (what :meth:`load`
        refuses, this refuses). A binary STL is checked by its structure with numpy
        (84 + 50 n bytes, n > 0 triangles, finite vertices, one with an area) and not
        parsed by trimesh, whose import alone costs half a second of `designer validate`;
        any other file is loaded."""
        p = self.path(name)
        st = p.stat()
        with self._lock:
            if (p, st.st_mtime_ns, st.st_size) in self._cache:
                return
        if p.suffix.lower() != ".stl" or st.st_size > MAX_MESH_BYTES:
            self.load(name)
            return
        data = read_mesh_bytes(p, f"mesh {name!r}")
        n = int.from_bytes(data[80:84], "little") if len(data) >= 84 else -1
        if n <= 0 or len(data) != 84 + 50 * n:  # an ASCII STL, or not one trimesh would read as binary
            self.load(name)
            return
        rec = np.frombuffer(data, dtype=np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")]),
                            count=n, offset=84)
        v = rec["v"]
        if not np.all(np.isfinite(v)):
            raise CatalogError(f"mesh {name!r} cannot be read as a mesh (bad vertices or faces)")
        if not np.any(np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1) > 0):
            self.load(name)  # only degenerate triangles: trimesh's own verdict

    def check_types(self, types: Sequence) -> None:
        """Load every mesh the module types name (links' meshes and mesh
        collision shapes); the first that fails raises CatalogError naming
        the type and link."""
        for t in types:
            for link in t.links:
                names = [link.mesh] if link.mesh else []
                if isinstance(link.collision, tuple):
                    names += [s.file for s in link.collision if getattr(s, "type", None) == "mesh"]
                for name in names:
                    try:
                        self.check(name)
                    except CatalogError as e:
                        raise CatalogError(f"module type {t.name!r}, link {link.name!r}: {e}") from None


    def check_environment(self, env) -> None:
        """Load every mesh the obstacles of ``env`` (an Environment or None)
        name; the first that fails raises CatalogError naming the obstacle."""
        for name, mesh in (env.mesh_files if env is not None else ()):
            try:
                self.load(mesh)
            except CatalogError as e:
                raise CatalogError(f"obstacle {name!r}: {e}") from None

    def names(self, suffixes: tuple[str, ...] = (".stl", ".obj", ".ply", ".glb", ".off")) -> list[str]:
        """The mesh files in the trusted folders (names as a design gives
        them: relative to their folder), sorted; at most 500."""
        out: set[str] = set()
        for folder in self.folders:
            if not folder.is_dir():
                continue
            for p in sorted(folder.rglob("*")):
                if p.suffix.lower() in suffixes and p.is_file() and len(out) < 500:
                    out.add(p.relative_to(folder).as_posix())
        return sorted(out)


# Module sets shipped with the designer (designer/catalogs/<set>/catalog.json),
# whose mesh names are relative to their own folder: trusted like static_meshes/.
BUILTIN_SET_DIRS: tuple[Path, ...] = (Path(__file__).resolve().parents[1] / "catalogs" / "improv",)


def default_mesh_library(extra: Iterable[str | os.PathLike] = ()) -> MeshLibrary:
    """The designer's own mesh folders (static_meshes/ and the built-in module
    sets' folders) plus ``extra`` trusted folders."""
    from .._resources import MESH_DIR

    return MeshLibrary([MESH_DIR, *BUILTIN_SET_DIRS, *extra])
