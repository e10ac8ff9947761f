"""Timor/CoBRA module sets (``modules.json``) as module types of our catalog.

Timor (TUM's ``timor-python``, MIT licence) describes a module set as a JSON
object ``{"modules": [...], "ignore_collisions": ...}``; each module has a
``header`` (ID, name, authors, ...), ``bodies`` (mass, ``r_com``, inertia about
the centre of mass, ``connectors``, ``collision`` and ``visual`` geometry) and
``joints`` (``parent``/``child`` bodies, ``type``, ``poseParent``/``poseChild``,
``limits``). The conventions below are read from timor-python 1.1.1's own code
(``Bodies.py``, ``Joints.py``, ``Geometry.py``, ``Module.py``):

- A joint places its child body as ``T_parent_child(q) = poseParent @ J(q) @
  poseChild`` with ``J(q) = Rz(q)`` (revolute, pinocchio's JointModelRZ) or a
  translation ``q`` along z (prismatic, JointModelPZ): the axis is z of the
  joint frame. Ours is ``exp([S] q) @ home`` with ``home = poseParent @
  poseChild`` and S the joint frame's z axis (w = R z through p, or v = R z).
- A connector's ``pose`` is its frame in its body, pointing away from the body;
  two mated connectors are placed by ``T_conA_conB = Rx(pi)``
  (``ModuleAssembly.assembly_graph``). That is our docking matrix D with twist
  0, so connector poses become port frames unchanged and a Timor assembly is
  rebuilt with twist 0. The assembly's world frame sits at ``base_placement @
  Rx(pi)`` of the base connector (``to_pin_robot``): see ``timor_root_pose``.
- Connectors mate when their types and sizes are equal and their genders fit
  (m with f, h with h): our ports' connector, size, gender and the catalog's
  default ``mates`` rule.

What the designer cannot hold is named in ``TimorImport.notes`` (and in each
type's description), never dropped silently; a module that cannot be made a
type at all is listed in ``TimorImport.skipped`` with the reason. The whole
mapping is in docs/timor.md.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..model import (
    Catalog,
    CatalogError,
    ModuleType,
    builtin_catalog,
    limits,
    load_catalog_file,
)
from ..model._catalog import DEFAULT_MATES
from ..model._files import OutputFolder, read_regular
from ..model._limits import json_depth, read_text
from ..model._meshes import read_mesh_bytes
from ..model._paths import _plain_relative

__all__ = [
    "IMPROV_ARM", "IMPROV_ARM_POSE", "IMPROV_CATALOG", "MeshOut", "TimorImport", "compact_json", "convert_timor",
    "improv_arm", "improv_arm_document", "improv_catalog", "import_timor", "read_timor", "read_wrl",
    "timor_root_pose",
]

IMPROV_DIR = Path(__file__).resolve().parents[1] / "catalogs" / "improv"
IMPROV_CATALOG = IMPROV_DIR / "catalog.json"
IMPROV_PREFIX = "improv_"

GENDERS = {"f": "female", "female": "female", "m": "male", "male": "male",
           "h": "genderless", "hermaphroditic": "genderless"}
# Timor's TimorJointType names (Joints.py); passive joints Timor itself refuses.
JOINT_TYPES = {"revolute": "r", "continuous": "r", "revolute_active": "r", "JointModelRZ": "r",
               "prismatic": "p", "prismatic_active": "p", "JointModelPZ": "p",
               "fixed": "fixed", "revolute_passive": "passive", "prismatic_passive": "passive"}
IGNORE_COLLISIONS = {"rigid": 0, "via_joint": 0, "rigid_via_joint": 1}
TIMOR_DEFAULT_IGNORE = "via_joint"  # Module.to_pin_robot's default
RX_PI = np.diag([1.0, -1.0, -1.0, 1.0])
GENERATED = "generated"  # meshes the import makes, beside the catalog (copies keep the set's own names)
_PORT_ORDER = {"base": 0, "female": 1, "genderless": 2, "male": 3}
_EEF_ORDER = 4
COLORS = {"base": (90, 90, 100), "actuator": (70, 110, 170), "link": (180, 180, 190), "eef": (210, 80, 80)}
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf")
MAX_MESH_BYTES = 64 * 1024 * 1024


class _Skip(Exception):
    """A module that cannot become a module type (named in ``skipped``)."""


# ------------------------------------------------------------------ helpers
def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _clean(x: float, digits: int = 12) -> float:
    """A number rounded to ``digits`` decimals, without negative zero (poses:
    Timor writes 1.22e-16 for the zeros of a half turn)."""
    v = round(float(x), digits)
    return 0.0 if v == 0 else v


def _matrix(T: np.ndarray) -> list[list[float]]:
    return [[_clean(v) for v in row] for row in np.asarray(T, dtype=float)]


def _vec(v, digits: int = 12) -> list[float]:
    return [_clean(x, digits) for x in np.asarray(v, dtype=float)]


def _round_relative(values, digits: int = 12) -> list[float]:
    """Numbers rounded to ``digits`` significant digits of the largest."""
    top = max((abs(v) for v in values), default=0.0)
    if top == 0:
        return [0.0 for _ in values]
    return [_clean(v, digits - 1 - math.floor(math.log10(top))) for v in values]


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    R = T[:3, :3]
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def _slug(text: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("._") or "x"
    return s[:80]


def _number(x: Any, where: str, *, allow_inf: bool = False) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise CatalogError(f"{where}: expected a number, got {json.dumps(x)[:40]}")
    v = float(x)
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise CatalogError(f"{where}: expected a finite number, got {v}")
    return v


def _pose(x: Any, where: str) -> np.ndarray:
    """A 4x4 rigid transform (Timor's Transformation); near-rigid rotations
    (rounding in the file) are re-orthonormalised, others refused."""
    if x is None:
        return np.eye(4)
    if not (isinstance(x, list) and len(x) == 4 and all(isinstance(r, list) and len(r) == 4 for r in x)):
        raise CatalogError(f"{where}: expected a 4x4 matrix (a list of 4 rows of 4 numbers)")
    T = np.array([[_number(v, where) for v in row] for row in x])
    R = T[:3, :3]
    if not (np.allclose(T[3], [0, 0, 0, 1], atol=1e-9) and np.allclose(R.T @ R, np.eye(3), atol=1e-6)
            and abs(np.linalg.det(R) - 1) < 1e-6):
        raise CatalogError(f"{where}: not a rigid transform (the rotation must be orthonormal with determinant 1, "
                           "the last row 0 0 0 1)")
    U, _, Vt = np.linalg.svd(R)
    T[:3, :3] = U @ Vt
    T[3] = [0, 0, 0, 1]
    return T


def _as_list(v: Any) -> list:
    """Timor's possibly_nest_as_list: a single object stands for a list of one."""
    if v is None:
        return []
    return v if isinstance(v, list) else [v]


def _key(d: dict, *names: str, default: Any = None) -> Any:
    """The first of ``names`` in ``d`` (case-insensitive, as Timor's
    fuzzy_dict_key_matching), or ``default``."""
    lower = {k.lower(): k for k in d if isinstance(k, str)}
    for n in names:
        if n.lower() in lower:
            return d[lower[n.lower()]]
    return default


def _used(d: dict, *names: str) -> set[str]:
    lower = {n.lower() for n in names}
    return {k for k in d if isinstance(k, str) and k.lower() in lower}


def _inertia_about_com(I: np.ndarray) -> np.ndarray:
    return 0.5 * (I + I.T)


def _physical_inertia(I: np.ndarray) -> tuple[np.ndarray, str | None]:
    """The nearest inertia a rigid body can have, and what was wrong (None
    if ``I`` is physical): negative principal moments are raised to 0, and a
    largest moment above the sum of the other two (the triangle inequality)
    is projected onto it (the excess shared: the other two up by a third of
    it, the largest down by a third)."""
    ev, V = np.linalg.eigh(I)
    why = None
    if ev.min() < -1e-12:
        why = "a principal moment is negative"
        ev = np.maximum(ev, 0.0)
    excess = ev[2] - ev[0] - ev[1]
    if excess > 1e-12:
        why = why or (f"its principal moments {', '.join(_fmt(x) for x in ev)} break the triangle inequality "
                      "(the largest exceeds the sum of the other two)")
        ev = ev + excess / 3 * np.array([1.0, 1.0, -1.0])
    if why is None:
        return I, None
    return V @ np.diag(ev) @ V.T, why


def _combine(m1, c1, I1, m2, c2, I2):
    """Two rigid bodies (mass, com, inertia about the com; same axes) as one:
    parallel-axis rule."""
    m = m1 + m2
    c = (m1 * c1 + m2 * c2) / m if m > 0 else c1  # two massless bodies: the first one's (unused) centre
    out = np.zeros((3, 3))
    for mi, ci, Ii in ((m1, c1, I1), (m2, c2, I2)):
        d = ci - c
        out += Ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    return m, c, out


def compact_json(value: Any, indent: int = 0) -> str:
    """JSON with objects indented and lists of numbers (vectors, the rows of
    a matrix) on one line each."""
    pad, inner = " " * indent, " " * (indent + 2)
    if isinstance(value, dict):
        if not value:
            return "{}"
        items = [f"{inner}{json.dumps(k)}: {compact_json(v, indent + 2)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(value, list):
        if all(not isinstance(v, (dict, list)) for v in value):
            return json.dumps(value)
        if all(isinstance(v, list) and all(not isinstance(x, (dict, list)) for x in v) for v in value):
            return "[" + ", ".join(json.dumps(v) for v in value) + "]"
        return "[\n" + ",\n".join(inner + compact_json(v, indent + 2) for v in value) + "\n" + pad + "]"
    return json.dumps(value)


# -------------------------------------------------------------- wrl meshes
_POINTS = re.compile(r"point\s*\[([^\]]*)\]")
_INDEX = re.compile(r"coordIndex\s*\[([^\]]*)\]")


def read_wrl(path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The sub-meshes of a VRML 2.0 file of IndexedFaceSets, as Timor's
    ``Mesh.read_wrl`` reads them (its convex decompositions, made with
    boundingmesh): one (vertices, triangles) pair per Shape; polygons are
    split into fans."""
    text = read_regular(path, str(path), CatalogError, limits.file_bytes).decode("utf-8", errors="replace")
    if not text.startswith("#VRML V2.0"):
        raise CatalogError(f"{path.name}: not a VRML 2.0 file (expected '#VRML V2.0 utf8' on its first line)")
    out = []
    for shape in re.split(r"\bShape\s*\{", text)[1:]:
        pts, idx = _POINTS.search(shape), _INDEX.search(shape)
        if pts is None or idx is None:
            raise CatalogError(f"{path.name}: a Shape without 'point [...]' and 'coordIndex [...]'")
        try:
            v = np.array([float(x) for x in re.split(r"[\s,]+", pts.group(1).strip()) if x], dtype=float)
            ix = [int(x) for x in re.split(r"[\s,]+", idx.group(1).strip()) if x]
        except ValueError:
            raise CatalogError(f"{path.name}: a point or index that is not a number") from None
        if v.size % 3 or not np.all(np.isfinite(v)):
            raise CatalogError(f"{path.name}: the points are not triples of finite numbers")
        v = v.reshape(-1, 3)
        faces, poly = [], []
        for i in ix + [-1]:
            if i == -1:
                faces.extend([poly[0], poly[k], poly[k + 1]] for k in range(1, len(poly) - 1))
                poly = []
            elif 0 <= i < len(v):
                poly.append(i)
            else:
                raise CatalogError(f"{path.name}: face index {i} outside the {len(v)} points")
        if faces:
            out.append((v, np.array(faces, dtype=np.int64)))
    if not out:
        raise CatalogError(f"{path.name}: no triangles in it")
    return out


# ------------------------------------------------------------ data classes
@dataclass
class MeshOut:
    """A mesh file the import writes: a copy of a source file (``source``) or
    generated triangles (``vertices``, ``faces``)."""

    name: str  # relative to the catalog's folder
    source: Path | None = None
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None

    def write(self, out: OutputFolder, sources: frozenset = frozenset()) -> Path:
        """Write the mesh into ``out`` (a new file: no link followed)."""
        if self.source is not None:
            here = out.has_regular(self.name)
            if here is not None and os.path.samefile(here, self.source):
                return here  # the set's own file, in place already
            return out.copy_from(self.name, self.source, CatalogError, MAX_MESH_BYTES)
        here = out.has_regular(self.name)
        if here is not None and here.resolve() in sources:
            raise CatalogError(f"{here}: the import would write a mesh it makes over one of the set's own files")
        import trimesh

        data = trimesh.Trimesh(self.vertices, self.faces, process=False).export(file_type="stl")
        return out.write_bytes(self.name, data)


@dataclass
class TimorImport:
    """The result of converting a Timor module set."""

    document: dict  # a catalog file (modular-designer/catalog)
    meshes: list[MeshOut]
    notes: list[str] = field(default_factory=list)  # merges, approximations, what is not represented
    skipped: list[str] = field(default_factory=list)  # modules that could not become types, with the reason
    ports: dict[str, dict[int, str]] = field(default_factory=dict)  # type -> port number -> Timor connector ID
    links: dict[str, dict[str, str]] = field(default_factory=dict)  # type -> Timor body ID -> our link name

    @property
    def types(self) -> list[ModuleType]:
        return [ModuleType.model_validate(t) for t in self.document["types"]]

    def write(self, output: str | Path) -> list[Path]:
        """Write the catalog to ``output`` and the meshes beside it: copies
        under the set's own names (relative to its mesh folder), the meshes
        the import makes under ``generated/``."""
        output = Path(output)
        out = OutputFolder(output.parent, CatalogError)
        out.check([output.name, *(m.name for m in self.meshes)])  # a link at any name: refused, nothing written
        sources = frozenset(m.source.resolve() for m in self.meshes if m.source is not None)
        written = [m.write(out, sources) for m in self.meshes]
        out.write_text(output.name, compact_json(self.document) + "\n")
        return written


@dataclass
class _Geom:
    kind: str  # box, cylinder, sphere, mesh
    size: tuple = ()  # box (x, y, z); cylinder (r, z); sphere (r,)
    file: Path | None = None  # mesh: the source file
    rel: str = ""  # mesh: its name relative to the mesh folder
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))  # in its body (later: its link)


@dataclass
class _Conn:
    id: str
    pose: np.ndarray
    gender: str
    type: str
    size: Any
    body: str


@dataclass
class _Body:
    id: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    connectors: list[_Conn]
    collision: list[_Geom] | None  # None: no 'collision' key (Timor: not checked)
    visual: list[_Geom] | None  # None: defaults to the collision geometry (Timor)


# ------------------------------------------------------------------ reading
def read_timor(path: str | Path) -> Any:
    """The JSON of a Timor modules.json, within the designer's file limits;
    Timor writes ``Infinity`` for "no limit", which is read as such."""
    path = Path(path)
    text = read_text(path, str(path), CatalogError)
    depth = json_depth(text)
    if depth > limits.json_depth:
        raise CatalogError(f"{path}: arrays and objects nested {depth} deep; at most {limits.json_depth} levels are read")

    def constant(s: str) -> float:
        if s == "NaN":
            raise ValueError("NaN is not a number")
        return float(s)

    try:
        return json.loads(text, parse_constant=constant)
    except json.JSONDecodeError as e:
        raise CatalogError(f"{path}: not valid JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
    except (ValueError, RecursionError) as e:
        raise CatalogError(f"{path}: not valid JSON: {e}") from None


class _Converter:
    def __init__(self, source: str, mesh_dir: Path | None, prefix: str):
        self.source = source
        self.mesh_dir = mesh_dir.resolve() if mesh_dir is not None else None
        self.prefix = prefix
        self.notes: list[str] = []
        self.meshes: dict[str, MeshOut] = {}
        self._loaded: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    # ------------------------------------------------------------ meshes
    def _mesh_file(self, params: dict, where: str) -> tuple[Path, str]:
        name = _key(params, "file")
        if not isinstance(name, str) or not name:
            raise CatalogError(f"{where}: a mesh needs a 'file' name")
        rel = re.sub(r"^package://", "", name)
        if self.mesh_dir is None:
            raise CatalogError(f"{where}: mesh {name!r} needs the folder it is relative to (--mesh-dir)")
        if not _plain_relative(rel):
            raise CatalogError(f"{where}: mesh {name!r} must be a relative name inside the mesh folder "
                               "(no absolute paths, no '..')")
        p = (self.mesh_dir / rel).resolve()
        if not p.is_relative_to(self.mesh_dir) or not p.is_file():
            raise CatalogError(f"{where}: mesh {name!r} is not a file in {self.mesh_dir}")
        if p.stat().st_size > MAX_MESH_BYTES:
            raise CatalogError(f"{where}: mesh {name!r} is larger than {MAX_MESH_BYTES // 2**20} MiB")
        return p, rel

    def _triangles(self, g: _Geom, where: str) -> list[tuple[np.ndarray, np.ndarray]]:
        """A mesh geometry's triangles in its own frame, scaled: one piece, or
        the sub-meshes of a .wrl file."""
        key = (g.file, tuple(g.scale))
        if key not in self._loaded:
            if g.file.suffix.lower() == ".wrl":
                pieces = read_wrl(g.file)
            else:
                import trimesh

                data = read_mesh_bytes(g.file, f"{where}: mesh {g.rel!r}")
                try:
                    m = trimesh.load(io.BytesIO(data), file_type=g.file.suffix.lower()[1:], force="mesh",
                                     process=False)
                    pieces = [(np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64))]
                except Exception as e:  # trimesh raises many kinds for a file it cannot read
                    raise CatalogError(f"{where}: mesh {g.rel!r} cannot be read ({type(e).__name__}: {e})") from None
                if not len(pieces[0][1]):
                    raise CatalogError(f"{where}: mesh {g.rel!r} has no triangles")
            self._loaded[key] = [(v * g.scale, f) for v, f in pieces]
        return self._loaded[key]

    def _add_mesh(self, out: MeshOut) -> str:
        if not _plain_relative(out.name):
            raise CatalogError(f"mesh name {out.name!r} cannot be written (it must be a plain relative path)")
        had = self.meshes.get(out.name)
        if (had is not None and out.source is None  # two different meshes made under one name (slugs that meet)
                and not (had.source is None and np.array_equal(had.vertices, out.vertices)
                         and np.array_equal(had.faces, out.faces))):
            stem, n = out.name[:-len(".stl")], 2
            while f"{stem}-{n}.stl" in self.meshes:
                n += 1
            out.name = f"{stem}-{n}.stl"
        self.meshes[out.name] = out
        return out.name

    # ------------------------------------------------------------ reading
    def geometry(self, spec: Any, where: str) -> list[_Geom]:
        out = []
        for i, g in enumerate(_as_list(spec)):
            w = f"{where}.{i}"
            if not isinstance(g, dict):
                raise CatalogError(f"{w}: expected a geometry object")
            kind = str(_key(g, "type", default="")).lower()
            params = _key(g, "parameters", default={}) or {}
            if not isinstance(params, dict):
                raise CatalogError(f"{w}: 'parameters' must be an object")
            pose = _pose(_key(g, "pose"), f"{w}.pose")
            extra = set(g) - _used(g, "type", "parameters", "pose")
            known = {"box": ("x", "y", "z"), "cylinder": ("r", "z", "radius", "length"), "sphere": ("r",),
                     "mesh": ("file", "scale")}.get(kind, ())
            extra |= {f"parameters.{k}" for k in set(params) - _used(params, *known)}
            if extra:
                self.notes.append(f"{w}: not represented: {', '.join(sorted(extra))}")
            if kind == "empty":
                continue
            if kind == "box":
                size = tuple(_number(_key(params, k), f"{w}.parameters.{k}") for k in ("x", "y", "z"))
                out.append(_Geom("box", size, pose=pose))
            elif kind == "cylinder":
                r = _number(_key(params, "r", "radius"), f"{w}.parameters.r")
                z = _number(_key(params, "z", "length"), f"{w}.parameters.z")
                out.append(_Geom("cylinder", (r, z), pose=pose))
            elif kind == "sphere":
                out.append(_Geom("sphere", (_number(_key(params, "r"), f"{w}.parameters.r"),), pose=pose))
            elif kind == "mesh":
                p, rel = self._mesh_file(params, w)
                scale = _key(params, "scale", default=1.0)
                s = np.array([_number(v, f"{w}.parameters.scale") for v in _as_list(scale)], dtype=float)
                if s.size == 1:
                    s = np.repeat(s, 3)
                if s.size != 3 or np.any(s == 0):
                    raise CatalogError(f"{w}.parameters.scale: expected one number or three (x, y, z), none zero")
                out.append(_Geom("mesh", file=p, rel=rel, scale=s, pose=pose))
            else:
                raise CatalogError(f"{w}: unknown geometry type {kind!r} (Timor knows box, cylinder, sphere, mesh, "
                                   "empty)")
        return out

    def body(self, d: Any, where: str) -> _Body:
        if not isinstance(d, dict) or "ID" not in d:
            raise CatalogError(f"{where}: a body is an object with an 'ID'")
        bid = str(d["ID"])
        w = f"{where} {bid!r}"
        mass = _number(d.get("mass", 0.0), f"{w}: mass")
        if mass < 0:
            raise CatalogError(f"{w}: mass {mass} is negative")
        com = np.array([_number(v, f"{w}: r_com") for v in _as_list(d.get("r_com", [0, 0, 0]))])
        rows = d.get("inertia", [[0, 0, 0]] * 3)
        if com.shape != (3,) or not (isinstance(rows, list) and len(rows) == 3
                                     and all(isinstance(r, list) and len(r) == 3 for r in rows)):
            raise CatalogError(f"{w}: r_com must be 3 numbers and inertia a 3x3 matrix")
        I = np.array([[_number(v, f"{w}: inertia") for v in row] for row in rows])
        if np.abs(I - I.T).max() > 1e-9:
            self.notes.append(f"{w}: the inertia is not symmetric; its symmetric part is used")
        conns = []
        for i, c in enumerate(_as_list(d.get("connectors"))):
            cw = f"{w}, connector {i}"
            if not isinstance(c, dict) or "ID" not in c:
                raise CatalogError(f"{cw}: a connector is an object with an 'ID'")
            g = str(c.get("gender", "hermaphroditic"))
            if g not in GENDERS:
                raise CatalogError(f"{cw}: unknown gender {g!r} (Timor's are f, m, h)")
            extra = set(c) - {"ID", "pose", "gender", "type", "size"}
            if extra:
                self.notes.append(f"{cw} ({c['ID']}): not represented: {', '.join(sorted(extra))}")
            conns.append(_Conn(str(c["ID"]), _pose(c.get("pose"), f"{cw}.pose"), GENDERS[g],
                               str(c.get("type", "") or ""), c.get("size"), bid))
        collision = self.geometry(d["collision"], f"{w}.collision") if "collision" in d else None
        visual = self.geometry(d["visual"], f"{w}.visual") if "visual" in d else None
        extra = set(d) - {"ID", "mass", "r_com", "inertia", "connectors", "collision", "visual"}
        if extra:
            self.notes.append(f"{w}: not represented: {', '.join(sorted(extra))}")
        return _Body(bid, mass, com, _inertia_about_com(I), conns, collision, visual)

    # ------------------------------------------------------------ modules
    def module(self, d: Any, index: int, names: dict[str, int], ignore: str) -> tuple[dict, dict, dict]:
        if not isinstance(d, dict) or not isinstance(d.get("header"), dict):
            raise CatalogError(f"{self.source}: modules.{index}: a module is an object with a 'header'")
        h = d["header"]
        if "ID" not in h or "name" not in h:
            raise CatalogError(f"{self.source}: modules.{index}: the header needs an 'ID' and a 'name'")
        mid, mname = str(h["ID"]), str(h["name"])
        where = f"module {mname!r} (ID {mid})"
        extra = set(d) - {"header", "bodies", "joints"}
        if extra:  # Timor refuses these too
            raise CatalogError(f"{where}: unknown keys {', '.join(sorted(extra))}")
        bodies = [self.body(b, f"{where}, body") for b in _as_list(d.get("bodies"))]
        if not bodies:
            raise _Skip(f"{where}: it has no bodies")
        by_id = {b.id: b for b in bodies}
        if len(by_id) != len(bodies):
            raise CatalogError(f"{where}: body IDs repeat")
        cids = [c.id for b in bodies for c in b.connectors]
        if len(set(cids)) != len(cids):
            raise CatalogError(f"{where}: connector IDs repeat within the module (Timor refuses this too)")
        joints = [self.joint(j, f"{where}, joint", by_id) for j in _as_list(d.get("joints"))]
        return self.build(h, mid, mname, where, bodies, joints, names, ignore)

    def joint(self, d: Any, where: str, bodies: dict) -> dict:
        if not isinstance(d, dict) or "ID" not in d:
            raise CatalogError(f"{where}: a joint is an object with an 'ID'")
        jid = str(d["ID"])
        w = f"{where} {jid!r}"
        for end in ("parent", "child"):
            if str(d.get(end)) not in bodies:
                raise CatalogError(f"{w}: its {end} {d.get(end)!r} is not a body of the module")
        if str(d["parent"]) == str(d["child"]):
            raise CatalogError(f"{w}: parent and child are the same body")
        jtype = str(d.get("type", ""))
        if jtype not in JOINT_TYPES:
            raise CatalogError(f"{w}: unknown joint type {jtype!r} (Timor's: {', '.join(JOINT_TYPES)})")
        if d.get("passive", False) in (True, "True", "true") or JOINT_TYPES[jtype] == "passive":
            raise _Skip(f"{w}: passive joints are not supported (timor-python 1.1.1 refuses them too)")
        lim = d.get("limits", {}) or {}
        if not isinstance(lim, dict):
            raise CatalogError(f"{w}: 'limits' must be an object")
        allk = {**d, **lim}

        def get(*names, default):
            v = _key(allk, *names, default=default)
            return _number(v, f"{w}: {names[0]}", allow_inf=True)

        out = {
            "id": jid, "parent": str(d["parent"]), "child": str(d["child"]), "type": JOINT_TYPES[jtype],
            "source_type": jtype,
            "P": _pose(_key(d, "poseParent", "parent2joint"), f"{w}.poseParent"),
            "C": _pose(_key(d, "poseChild", "joint2child"), f"{w}.poseChild"),
            "lower": get("positionLower", "lower", default=-math.inf),
            "upper": get("positionUpper", "upper", default=math.inf),
            "effort": get("peakTorque", "torque_limit", default=math.inf),
            "velocity": get("velocity", "velocity_limit", default=math.inf),
            "acceleration": get("acceleration", "acceleration_limit", default=math.inf),
            "gear_ratio": get("gearRatio", "gear_ratio", default=1.0),
            "motor_inertia": get("motorInertia", "motor_inertia", default=0.0),
            "friction_coulomb": get("frictionCoulomb", "friction_coulomb", default=0.0),
            "friction_viscous": get("frictionViscous", "friction_viscous", default=0.0),
        }
        known = _used(d, "ID", "parent", "child", "type", "passive", "poseParent", "parent2joint", "poseChild",
                      "joint2child", "limits", "gearRatio", "gear_ratio", "motorInertia", "motor_inertia",
                      "frictionCoulomb", "friction_coulomb", "frictionViscous", "friction_viscous", "velocity",
                      "velocity_limit", "acceleration", "acceleration_limit", "peakTorque", "torque_limit",
                      "positionLower", "positionUpper", "lower", "upper")
        known_lim = _used(lim, "positionLower", "positionUpper", "lower", "upper", "peakTorque", "torque_limit",
                          "velocity", "velocity_limit", "acceleration", "acceleration_limit")
        extra = sorted((set(d) - known) | {f"limits.{k}" for k in set(lim) - known_lim})
        if extra:
            self.notes.append(f"{w}: not represented: {', '.join(extra)}")
        if out["lower"] > out["upper"]:
            raise CatalogError(f"{w}: limits are reversed ({out['lower']} > {out['upper']})")
        return out

    def build(self, h, mid, mname, where, bodies, joints, names, ignore) -> tuple[dict, dict, dict]:
        by_id = {b.id: b for b in bodies}
        # The tree: the first body that is no joint's child is the root; joints
        # are oriented away from it (a joint pointing the other way is reversed).
        children = {j["child"] for j in joints}
        roots = [b.id for b in bodies if b.id not in children]
        if not roots:
            raise _Skip(f"{where}: its joints form a closed loop (every body is some joint's child)")
        root = roots[0]
        adj: dict[str, list[dict]] = {b.id: [] for b in bodies}
        for j in joints:
            adj[j["parent"]].append(j)
            adj[j["child"]].append(j)
        order, seen, tree = [root], {root}, []
        k = 0
        while k < len(order):
            x = order[k]
            k += 1
            for j in adj[x]:
                y = j["child"] if j["parent"] == x else j["parent"]
                if j.get("_used"):
                    continue
                j["_used"] = True
                if y in seen:
                    raise _Skip(f"{where}: its joints form a closed loop (through joint {j['id']!r})")
                seen.add(y)
                order.append(y)
                tree.append((x, y, j, j["parent"] == x))
        if len(seen) != len(bodies):
            cut = [b.id for b in bodies if b.id not in seen]
            raise _Skip(f"{where}: bodies {', '.join(cut)} are not joined to {root!r} by joints")
        # Owners: a body joined to its parent by a fixed joint is merged into it.
        owner = {root: root}
        T_owner = {root: np.eye(4)}
        our_joints = []
        for x, y, j, forward in tree:
            if forward:
                P, C = j["P"], j["C"]
            else:
                # Timor's model walks a joint in whichever direction the
                # assembly reaches it, placing inv(poseChild) @ J(q) @
                # inv(poseParent) when it comes from the child: walked from
                # the type's first link, the joint is that.
                P, C = _inv(j["C"]), _inv(j["P"])
                self.notes.append(f"{where}, joint {j['id']!r}: walked from its child {j['child']!r} (nearer the "
                                  f"module's first body {root!r}), as Timor's model walks it from there: "
                                  "inv(poseChild) @ J(q) @ inv(poseParent)")
            if j["type"] == "fixed":
                owner[y] = owner[x]
                T_owner[y] = T_owner[x] @ P @ C
                self.notes.append(f"{where}: body {y!r} is merged into {owner[y]!r} (fixed joint {j['id']!r}): "
                                  "masses, centres of mass and inertias combined by the parallel-axis rule, "
                                  "geometry and connectors moved into its frame")
                continue
            owner[y], T_owner[y] = y, np.eye(4)
            our_joints.append((owner[x], y, j, T_owner[x] @ P, C))
        link_ids = [b for b in order if owner[b] == b]
        # Links: mass, geometry and connectors of each owner and its merged bodies.
        links = {}
        for lid in link_ids:
            members = [b for b in order if owner[b] == lid]
            first = by_id[lid]
            m, c, I = first.mass, first.com, first.inertia  # the owner's own frame: no arithmetic
            conns, coll, vis, any_coll, own_visual = [], [], [], False, True
            for b in members:
                body, T = by_id[b], T_owner[b]
                R = T[:3, :3]
                if b != lid:
                    m, c, I = _combine(m, c, I, body.mass, R @ body.com + T[:3, 3], R @ body.inertia @ R.T)
                conns += [_Conn(cn.id, T @ cn.pose, cn.gender, cn.type, cn.size, b) for cn in body.connectors]
                geoms_c = body.collision or []
                any_coll |= body.collision is not None
                coll += [_Geom(g.kind, g.size, g.file, g.rel, g.scale, T @ g.pose) for g in geoms_c]
                geoms_v = body.visual if body.visual is not None else geoms_c
                own_visual &= body.visual is not None or not geoms_c
                vis += [_Geom(g.kind, g.size, g.file, g.rel, g.scale, T @ g.pose) for g in geoms_v]
            I, why = _physical_inertia(_inertia_about_com(I))
            if why:
                ev = np.linalg.eigvalsh(I)
                self.notes.append(f"{where}, body {lid!r}: the inertia is not physical: {why}; the nearest physical "
                                  f"one is used (principal moments {', '.join(_fmt(x) for x in ev)})")
            links[lid] = dict(mass=m, com=c, inertia=I, conns=conns, coll=coll, vis=vis, has_coll=any_coll,
                              members=members, fixed=why is not None,
                              own_visual=own_visual)
        return self.module_type(h, mid, mname, where, link_ids, links, our_joints, names, ignore)

    def module_type(self, h, mid, mname, where, link_ids, links, our_joints, names, ignore):
        name = self.prefix + (mname if names[mname] == 1 else f"{mname} ({mid})")
        has_joints = bool(our_joints)
        eef = any(c.type == "eef" for lk in links.values() for c in lk["conns"])
        out_links, port_rows, port_map = [], [], {}
        for lid in link_ids:
            lk = links[lid]
            kinds = {c.type for c in lk["conns"]}
            code = "B" if "base" in kinds else "T" if "eef" in kinds else "L"
            color = COLORS["base" if code == "B" else "eef" if code == "T" else "actuator" if has_joints else "link"]
            spec: dict[str, Any] = {"name": lid, "type": code, "color": list(color)}
            mesh = self.visual_mesh(mid, lid, lk["vis"], f"{where}, body {lid!r}", lk["own_visual"])
            if mesh:
                spec["mesh"] = mesh
            if code == "T":
                spec["end_effector"] = True
            if any(links[o]["has_coll"] for o in link_ids):
                spec["collision"] = self.collision(lk["coll"], f"{where}, body {lid!r}")
            spec["mass"] = float(lk["mass"])
            spec["com"] = _vec(lk["com"], 15)
            I = lk["inertia"]
            spec["inertia"] = [float(I[0, 0]), float(I[1, 1]), float(I[2, 2]), float(I[0, 1]), float(I[0, 2]),
                               float(I[1, 2])]
            if len(lk["members"]) > 1 or lk["fixed"]:  # computed: round away the arithmetic's last bits
                spec["inertia"] = _round_relative(spec["inertia"])
                spec["com"] = _vec(lk["com"], 12)
                spec["mass"] = _round_relative([spec["mass"]])[0]
            out_links.append(spec)
            rank = {id(c): (_PORT_ORDER["base"] if c.type == "base" else _EEF_ORDER if c.type == "eef"
                            else _PORT_ORDER[c.gender]) for c in lk["conns"]}
            for c in sorted(lk["conns"], key=lambda c: rank[id(c)]):  # stable: the file's order within a rank
                port_rows.append((lid, c))
        if not port_rows:
            raise _Skip(f"{where}: it has no connectors (a module type needs at least one port)")
        ports = []
        for n, (lid, c) in enumerate(port_rows, start=1):
            connector, size = self.connector(c, f"{where}, connector {c.id!r}")
            p = {"number": n, "link": lid, "T_link_port": _matrix(c.pose), "gender": c.gender}
            if connector is not None:
                p["connector"] = connector
            if size is not None:
                p["size"] = size
            ports.append(p)
            port_map[n] = c.id
        joints_out, lost = [], []
        for parent, child, j, P, C in our_joints:
            joints_out.append(self.joint_spec(j, parent, child, P, C, where))
            lost.append(self.joint_lost(j))
        lost = [x for x in lost if x]
        if lost:
            self.notes.append(f"{where}: not represented (kept in the type's description): {'; '.join(lost)}")
        desc = self.description(h, mid, mname, port_rows, port_map, lost)
        t: dict[str, Any] = {
            "name": name, "description": desc,
            "role": "tool" if eef else "module" if has_joints else "accessory",
            "links": out_links, "joints": joints_out, "ports": ports, "twists": [0],
            "collision_exclusions": {"joints_apart": IGNORE_COLLISIONS[ignore]},
        }
        return t, port_map, {b: lid for lid in link_ids for b in links[lid]["members"]}

    def connector(self, c: _Conn, where: str) -> tuple[str | None, float | None]:
        """Our (connector, size) for a Timor connector: its type ('' is our
        generic connector) and its size (one positive number; none for [];
        other sizes are folded into the connector name, so that equal sizes
        still mate and others do not)."""
        ctype = c.type or None
        size = c.size
        vals = [size] if isinstance(size, (int, float)) and not isinstance(size, bool) else size
        if vals is None:
            vals = []
        if not isinstance(vals, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                  for v in vals):
            raise CatalogError(f"{where}: size must be a number or a list of numbers, got {json.dumps(size)[:40]}")
        if len(vals) == 0:
            out = (ctype, None)
        elif len(vals) == 1 and vals[0] > 0 and math.isfinite(vals[0]):
            out = (ctype, float(vals[0]))
        else:
            folded = f"{c.type}[{', '.join(_fmt(v) for v in vals)}]"
            self.notes.append(f"{where}: size {json.dumps(vals)} is not one positive number; it is kept in the "
                              f"connector type {folded!r}")
            out = (folded, None)
        if out[0] is not None and len(out[0]) > 64:
            raise CatalogError(f"{where}: connector type {out[0][:40]!r}... is longer than 64 characters")
        return out

    def joint_spec(self, j, parent, child, P, C, where) -> dict:
        z = P[:3, 2]  # the joint frame's z axis, in the parent link
        home = P @ C
        lower, upper = j["lower"], j["upper"]
        w = f"{where}, joint {j['id']!r}"
        if j["type"] == "r":
            if not (math.isfinite(lower) and math.isfinite(upper)):
                self.notes.append(f"{w}: no position limit ({_fmt(lower)} .. {_fmt(upper)}); the designer's slider "
                                  "spans -180 .. 180 degrees, every angle once")
                lower, upper = max(lower, -math.pi), min(upper, math.pi)
            axis = {"w": _vec(z), "q": _vec(P[:3, 3])}
        else:
            if not (math.isfinite(lower) and math.isfinite(upper)):
                raise _Skip(f"{w}: a prismatic joint without finite position limits has no range to show")
            axis = {"w": [0.0, 0.0, 0.0], "v": _vec(z)}
        axis["limits"] = [float(lower), float(upper)]
        for key, ours in (("effort", "effort"), ("velocity", "velocity")):
            v = j[key]
            if math.isfinite(v) and v > 0:
                axis[ours] = float(v)
            elif not math.isinf(v):
                self.notes.append(f"{w}: {key} limit {_fmt(v)} is not positive; left out")
        return {"name": j["id"], "type": j["type"], "parent": parent, "child": child, "axes": [axis],
                "home": _matrix(home)}

    @staticmethod
    def joint_lost(j) -> str | None:
        """The joint's values the designer has no field for (those that differ
        from Timor's defaults: no acceleration limit, gear ratio 1, no motor
        inertia, no friction), or None."""
        parts = []
        if math.isfinite(j["acceleration"]):
            parts.append(f"acceleration limit {_fmt(j['acceleration'])} rad/s^2")
        for key, label, default, unit in (("gear_ratio", "gear ratio", 1.0, ""),
                                          ("motor_inertia", "motor inertia", 0.0, " kg m^2"),
                                          ("friction_coulomb", "Coulomb friction", 0.0, ""),
                                          ("friction_viscous", "viscous friction", 0.0, "")):
            if j[key] != default:
                parts.append(f"{label} {_fmt(j[key])}{unit}")
        return f"{j['id']}: {', '.join(parts)}" if parts else None

    def description(self, h, mid, mname, port_rows, port_map, lost) -> str:
        who = ", ".join(str(a) for a in _as_list(h.get("author"))) or "unknown authors"
        aff = ", ".join(str(a) for a in _as_list(h.get("affiliation")))
        mail = ", ".join(str(a) for a in _as_list(h.get("email")))
        head = (f"Timor module {mname!r} (ID {mid}) from {self.source}, by {who}" + (f" ({aff})" if aff else "")
                + (f" <{mail}>" if mail else ""))
        if h.get("date"):
            head += f", {h['date']}"
        ports = "; ".join(f"{n} = {c.id} ({c.gender} {c.type or 'untyped'}"
                          f"{' ' + json.dumps(c.size) if c.size not in (None, []) else ''})"
                          for n, (_, c) in zip(port_map, port_rows))
        out = f"{head}. Ports: {ports}."
        if "cost" in h:
            out += f" Cost {h['cost']}."
        if lost:
            out += f" Not represented: {'; '.join(lost)}."
        extra = set(h) - {"ID", "name", "author", "email", "affiliation", "date", "cost"}
        if extra:
            out += f" Header fields not represented: {', '.join(sorted(map(str, extra)))}."
        return out

    # ---------------------------------------------------------- geometry
    def visual_mesh(self, mid: str, lid: str, geoms: list[_Geom], where: str, visual: bool = True) -> str | None:
        """The link's mesh name: a source mesh copied unchanged when it is the
        link's one visual, in the link frame, unscaled, in a format the
        designer reads; else one STL made of all its visuals, in the link frame."""
        if not geoms:
            return None
        g = geoms[0]
        if (len(geoms) == 1 and g.kind == "mesh" and np.allclose(g.pose, np.eye(4), atol=1e-12)
                and np.all(g.scale == 1) and g.file.suffix.lower() in MESH_SUFFIXES):
            self._triangles(g, where)  # readable
            return self._add_mesh(MeshOut(g.rel, source=g.file))
        import trimesh

        parts = []
        for g in geoms:
            if g.kind == "mesh":
                for v, f in self._triangles(g, where):
                    parts.append(trimesh.Trimesh(v, f, process=False))
            else:
                parts.append(_primitive_mesh(g))
            parts[-1].apply_transform(g.pose)
        m = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
        name = self._add_mesh(MeshOut(f"{GENERATED}/{_slug(mid)}/{_slug(lid)}.stl",
                                      vertices=np.asarray(m.vertices, dtype=np.float64),
                                      faces=np.asarray(m.faces, dtype=np.int64)))
        what = ", ".join(f"mesh {g.rel!r}" + ("" if np.all(g.scale == 1) else f" scaled {_vec(g.scale, 9)}")
                         if g.kind == "mesh" else f"a {g.kind}" for g in geoms)
        self.notes.append(f"{where}: visual ({what}{'' if visual else ', Timor shows the collision geometry'}) "
                          f"written in the link frame as {name}")
        return name

    def collision(self, geoms: list[_Geom], where: str) -> list[dict]:
        out = []
        for g in geoms:
            T = _matrix(g.pose)
            if any(x <= 0 for x in g.size):
                self.notes.append(f"{where}: a {g.kind} of size {list(g.size)} has no volume; left out")
                continue
            if g.kind == "box":
                out.append({"type": "box", "size": list(g.size), "T_link_shape": T})
            elif g.kind == "cylinder":
                out.append({"type": "cylinder", "radius": g.size[0], "length": g.size[1], "T_link_shape": T})
            elif g.kind == "sphere":
                out.append({"type": "sphere", "radius": g.size[0], "T_link_shape": T})
            else:
                out.extend(self.collision_mesh(g, T, where))
        return out

    def collision_mesh(self, g: _Geom, T, where: str) -> list[dict]:
        """A collision mesh as mesh shapes: each sub-mesh of a .wrl convex
        decomposition its own shape (checked as its convex hull, which it
        is); another mesh file as one shape, its convex hull."""
        import trimesh

        pieces = self._triangles(g, where)
        scaled = "" if np.all(g.scale == 1) else ".x" + "_".join(_fmt(s) for s in g.scale)
        out = []
        if g.file.suffix.lower() != ".wrl":
            if not scaled and g.file.suffix.lower() in MESH_SUFFIXES:
                name = self._add_mesh(MeshOut(g.rel, source=g.file))
            else:
                v, f = pieces[0]
                name = self._add_mesh(MeshOut(f"{GENERATED}/{g.rel}{scaled}.stl", vertices=v, faces=f))
            self.notes.append(f"{where}: collision mesh {g.rel!r} is checked as its convex hull (Timor checks "
                              "its triangles)")
            return [{"type": "mesh", "file": name, "T_link_shape": T}]
        for i, (v, f) in enumerate(pieces, start=1):
            piece = trimesh.Trimesh(v, f, process=False)
            hull = piece.convex_hull
            if piece.is_watertight and abs(abs(piece.volume) - hull.volume) > 0.01 * hull.volume:
                self.notes.append(f"{where}: part {i} of {g.rel!r} is not convex; it is checked as its convex hull")
            name = self._add_mesh(MeshOut(f"{GENERATED}/{g.rel}{scaled}.{i}.stl", vertices=v, faces=f))
            out.append({"type": "mesh", "file": name, "T_link_shape": T})
        return out


def _primitive_mesh(g: _Geom):
    import trimesh

    if g.kind == "box":
        return trimesh.creation.box(extents=g.size)
    if g.kind == "cylinder":
        return trimesh.creation.cylinder(radius=g.size[0], height=g.size[1], sections=48)
    return trimesh.creation.icosphere(subdivisions=3, radius=g.size[0])


# ------------------------------------------------------------------ public
def convert_timor(data: Any, source: str = "modules.json", *, mesh_dir: str | Path | None = None,
                  prefix: str = "") -> TimorImport:
    """A Timor module set (the parsed JSON of a modules.json) as a catalog
    document of module types, the meshes to write beside it, and notes on
    everything not represented. ``mesh_dir`` is the folder the set's mesh
    names are relative to (Timor's package_dir); ``prefix`` is put before
    every type name. A malformed set raises CatalogError naming the place."""
    if not isinstance(data, dict) or not isinstance(data.get("modules"), list):
        raise CatalogError(f"{source}: expected a Timor module set: an object with a 'modules' list")
    conv = _Converter(source, Path(mesh_dir) if mesh_dir is not None else None, prefix)
    ignore = data.get("ignore_collisions", TIMOR_DEFAULT_IGNORE)
    if ignore not in IGNORE_COLLISIONS:
        raise CatalogError(f"{source}: ignore_collisions {ignore!r} is not one of Timor's modes "
                           f"({', '.join(IGNORE_COLLISIONS)})")
    if "ignore_collisions" not in data:
        conv.notes.append(f"{source}: no ignore_collisions given: Timor's default {TIMOR_DEFAULT_IGNORE!r} is used")
    if ignore == "rigid":
        conv.notes.append(f"{source}: ignore_collisions 'rigid' also checks the two bodies of a joint; the designer "
                          "never checks those (it applies 'via_joint')")
    extra = set(data) - {"modules", "ignore_collisions"}
    if extra:
        conv.notes.append(f"{source}: not represented: {', '.join(sorted(map(str, extra)))}")
    if len(data["modules"]) > limits.catalog_types:
        raise CatalogError(f"{source}: {len(data['modules'])} modules; a catalog holds at most {limits.catalog_types}")
    names: dict[str, int] = {}
    for m in data["modules"]:
        if isinstance(m, dict) and isinstance(m.get("header"), dict):
            n = str(m["header"].get("name"))
            names[n] = names.get(n, 0) + 1
    types, skipped, ports, links, ids = [], [], {}, {}, set()
    for i, m in enumerate(data["modules"]):
        try:
            t, port_map, link_map = conv.module(m, i, names, ignore)
        except _Skip as e:
            skipped.append(f"not imported: {e}")
            continue
        mid = str(m["header"]["ID"])
        if mid in ids:
            raise CatalogError(f"{source}: module ID {mid!r} repeats")
        ids.add(mid)
        try:
            ModuleType.model_validate(t)
        except ValueError as e:
            skipped.append(f"not imported: module {t['name']!r}: {str(e).splitlines()[0]}: "
                           + "; ".join(line.strip() for line in str(e).splitlines()[1:3]))
            continue
        types.append(t)
        ports[t["name"]] = port_map
        links[t["name"]] = link_map
    doc = {"format": "modular-designer/catalog", "version": 1, "mates": [list(m) for m in DEFAULT_MATES],
           "types": types}
    used = {s["file"] for t in types for link in t["links"] for s in (link.get("collision") or [])
            if isinstance(s, dict) and s.get("type") == "mesh"}
    used |= {link["mesh"] for t in types for link in t["links"] if link.get("mesh")}
    meshes = [conv.meshes[n] for n in sorted(conv.meshes) if n in used]
    return TimorImport(doc, meshes, conv.notes, skipped, ports, links)


def import_timor(path: str | Path, output: str | Path | None = None, *, mesh_dir: str | Path | None = None,
                 prefix: str = "") -> TimorImport:
    """Read a Timor modules.json and convert it (meshes relative to
    ``mesh_dir``, default the file's folder); with ``output``, write the
    catalog there and its meshes in ``meshes/`` beside it."""
    path = Path(path)
    source = f"{path.parent.name}/{path.name}" if path.parent.name else path.name
    res = convert_timor(read_timor(path), source, mesh_dir=mesh_dir if mesh_dir is not None else path.parent,
                        prefix=prefix)
    if output is not None:
        res.write(output)
    return res


def timor_root_pose(module_type: ModuleType, base_port: int, base_placement=None) -> np.ndarray:
    """T_world_root for a design rooted at ``module_type`` whose Timor base
    connector is port ``base_port``, placed as Timor's ``base_placement``
    (identity: the base stands upright at the origin): Timor puts the base
    connector at ``base_placement @ Rx(pi)``, so the root link sits at
    ``base_placement @ Rx(pi) @ inv(T_root_port)`` (home pose)."""
    B = np.eye(4) if base_placement is None else np.asarray(base_placement, dtype=float)
    p = module_type.port(base_port)
    T_root_link = {module_type.links[0].name: np.eye(4)}
    pending = list(module_type.joints)
    while pending:
        for j in list(pending):
            if j.parent in T_root_link:
                T_root_link[j.child] = T_root_link[j.parent] @ j.home_matrix
                pending.remove(j)
    return B @ RX_PI @ _inv(T_root_link[p.link] @ p.matrix)


# --------------------------------------------------------------- IMPROV set
def improv_catalog(base: Catalog | None = None) -> Catalog:
    """The built-in catalog plus the IMPROV set (designer/catalogs/improv)."""
    return load_catalog_file(IMPROV_CATALOG, base if base is not None else builtin_catalog())


IMPROV_ARM = (("pb1", "PB21"), ("l1", "L1"), ("pb2", "PB21"), ("l2", "L2"), ("pb3", "PB23"), ("l5", "L5"),
              ("tool", "L3"))
# One of the poses Timor's own collision test knows to be free of collisions
# (tests/test_collisions.py of timor-python 1.1.1), in radians.
IMPROV_ARM_POSE = (0.0, -math.pi / 4, math.pi / 8, math.pi / 8, -math.pi / 6, 0.0)


def improv_arm(pose=IMPROV_ARM_POSE):
    """The IMPROV 6-axis arm of Timor's own tests (``('1', '21', '4', '21',
    '5', '23', '7', '12')``): base, PB21, L1, PB21, L2, PB23, L5 and the L3
    tool, each attached by its proximal port 1 to the previous module's
    distal port 2 at twist 0; the base stands at the origin as Timor's
    identity base_placement puts it; joints at ``pose``."""
    from ..model import Design

    cat = improv_catalog()
    p = IMPROV_PREFIX
    base = cat[p + "base"]
    d = Design(catalog=cat).place(p + "base", module_id="base", T_world_root=timor_root_pose(base, 1))
    prev = "base"
    for mid, t in IMPROV_ARM:
        d = d.attach(p + t, 1, (prev, 2), module_id=mid)
        prev = mid
    return d.set_joint_values(dict(zip(d.layout.axis_names, map(float, pose))))


def improv_arm_document() -> dict:
    """examples/improv_arm.json: the arm with its module types embedded."""
    from ..model import new_design_environment
    from ._design_file import design_document

    # Standing on the floor under its base, as every shipped example (issue 17).
    return design_document(improv_arm().with_environment(new_design_environment()), title="IMPROV 6-axis arm (Timor module set)", notes=(
        "TUM's IMPROV modules imported from timor-python 1.1.1 (MIT licence; designer/catalogs/improv): base, "
        "PB21, L1, PB21, L2, PB23, L5 and the L3 tool, the chain of Timor's own tests, each attached by its "
        "proximal port 1 to the previous distal port 2 at twist 0. Pose: one Timor knows to be collision-free. "
        "Rebuilt by designer.formats._timor.improv_arm_document(); see docs/timor.md."))
