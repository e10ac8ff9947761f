"""The generated link meshes: present, closed, reproducible, and they fit the
catalog's geometry (a module's prisms apart, docked modules touching)."""

from __future__ import annotations

import importlib.util
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
import trimesh

from designer.core import Design, builtin_catalog, model_of

ROOT = Path(__file__).resolve().parents[1]
MESH_DIR = ROOT / "static_meshes"


def _script():
    spec = importlib.util.spec_from_file_location("make_meshes", ROOT / "scripts" / "make_meshes.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _catalog_meshes() -> set[str]:
    return {l.mesh for t in builtin_catalog().types() for l in t.links if l.mesh}


def _load(name: str) -> trimesh.Trimesh:
    return trimesh.load(MESH_DIR / name, force="mesh")


# ------------------------------------------------- convex-shell geometry
# Each mesh is a few closed shells; each shell's convex hull is a polytope
# {x : n_i . x <= d_i}. The deepest point common to two polytopes (a small
# LP) tells overlap (> 0), touching (= 0) or separation (< 0) exactly; the
# hull of a non-convex shell (the base's neck and ball) is conservative.
def _halfspaces(mesh: trimesh.Trimesh) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for shell in mesh.split(only_watertight=False):
        hull = shell.convex_hull
        n = hull.face_normals
        d = np.einsum("ij,ij->i", n, hull.triangles[:, 0, :])
        out.append((n, d))
    return out


def _depth(h1, h2) -> float:
    """max t such that some x lies at depth >= t inside both polytopes."""
    from scipy.optimize import linprog

    (n1, d1), (n2, d2) = h1, h2
    A = np.vstack([np.hstack([n1, np.ones((len(n1), 1))]), np.hstack([n2, np.ones((len(n2), 1))])])
    b = np.concatenate([d1, d2])
    res = linprog(c=[0, 0, 0, -1], A_ub=A, b_ub=b, bounds=[(None, None)] * 3 + [(None, 1.0)], method="highs")
    assert res.status == 0, res.message
    return float(res.x[3])


def _posed_halfspaces(name: str, T: np.ndarray):
    m = _load(name).copy()
    m.apply_transform(T)
    return _halfspaces(m)


def _max_depth(ha, hb) -> float:
    return max(_depth(a, b) for a in ha for b in hb)


def _link_shells(design: Design):
    model = model_of(design)
    poses = model.fk(design.q_vector())
    out = {}
    for i, ref in enumerate(model.links):
        spec = design.type_of(ref.module).links[ref.index]
        out[model.labels[i]] = (spec.mesh, _posed_halfspaces(spec.mesh, poses[i]))
    return out


EPS = 1e-6  # STL stores float32: vertices are good to ~1e-8 m


# ---------------------------------------------------------------- tests
def test_every_catalog_mesh_exists_and_is_watertight():
    names = _catalog_meshes()
    assert names, "the built-in catalog names no meshes"
    for name in sorted(names):
        path = MESH_DIR / name
        assert path.is_file(), f"{name} is named by the catalog but missing from static_meshes/ (run scripts/make_meshes.py)"
        m = _load(name)
        assert m.is_watertight, f"{name} is not watertight"
        assert m.is_winding_consistent, f"{name} has inconsistent winding"
        assert m.volume > 0, f"{name} has non-positive volume (faces point inward)"
        assert len(m.faces) <= 800, f"{name} has {len(m.faces)} faces; keep meshes small (sent over a websocket)"


def test_regenerating_gives_identical_bytes(tmp_path):
    written = _script().generate(tmp_path)
    assert {p.name for p in written} == _catalog_meshes()
    for p in written:
        assert p.read_bytes() == (MESH_DIR / p.name).read_bytes(), (
            f"static_meshes/{p.name} differs from a fresh run of scripts/make_meshes.py"
        )
    again = _script().generate(tmp_path / "again")
    for a, b in zip(written, again):
        assert a.read_bytes() == b.read_bytes()


def test_meshes_match_the_catalog_dimensions():
    cat = builtin_catalog()
    rm, pl, tl = cat["robmat"], cat["platform"], cat["tool"]
    L, w = rm.parameters["L"], rm.parameters["w"]
    b = _load("robmat_base.stl").bounds
    np.testing.assert_allclose(b[0], [-w / 2, -w / 2, -w / 2], atol=EPS)
    assert b[1][2] > L / 2, "the base mesh must reach the wrist centre"
    e = _load("robmat_end.stl").bounds
    np.testing.assert_allclose(e[1], [w / 2, w / 2, w / 2], atol=EPS)
    a = pl.parameters["a"]
    np.testing.assert_allclose(_load("platform.stl").bounds, [[-a, -a, -pl.parameters["w"] / 2], [a, a, pl.parameters["w"] / 2]], atol=EPS)
    t = _load("tool.stl").bounds
    assert abs(t[0][2]) < EPS and 0.5 * tl.parameters["w"] < t[1][2] <= 1.5 * tl.parameters["w"]


@pytest.mark.parametrize("type_name", ["robmat", "platform", "tool"])
def test_port_frames_sit_on_the_mesh_surface(type_name):
    """Each port of a face-centred type is on its link's mesh, z pointing out."""
    t = builtin_catalog()[type_name]
    for p in t.ports:
        link = next(l for l in t.links if l.name == p.link)
        shells = _halfspaces(_load(link.mesh))
        T = p.matrix
        origin, z = T[:3, 3], T[:3, 2]

        def depth(x):
            return max(float(np.min(d - n @ x)) for n, d in shells)

        assert abs(depth(origin)) < EPS, f"{type_name} port {p.number} is not on the surface of {link.mesh}"
        assert depth(origin + 1e-3 * z) < -5e-4, f"{type_name} port {p.number}: z does not point out of {link.mesh}"
        assert depth(origin - 1e-3 * z) > 0, f"{type_name} port {p.number}: no material behind the port"


def test_prisms_of_a_module_do_not_intersect_at_home():
    shells = _link_shells(Design().place("robmat"))
    (_, base), (_, end) = shells["L1"], shells["L2"]
    assert _max_depth(base, end) < -EPS, "the base and end prism meshes meet at q = 0"


@pytest.mark.parametrize("twist", [0, 1, 2, 3])
def test_modules_docked_4_to_4_touch_without_overlap(twist):
    d = Design().place("robmat").attach("robmat", 4, ("m1", 4), twist=twist)
    shells = _link_shells(d)
    ends = {d.link_label("m1", "end"), d.link_label("m2", "end")}
    for (la, (_, ha)), (lb, (_, hb)) in combinations(shells.items(), 2):
        depth = _max_depth(ha, hb)
        if {la, lb} == ends:
            assert abs(depth) < EPS, f"docked end prisms {la}, {lb}: depth {depth:.3g} (want touching faces)"
        else:
            assert depth < EPS, f"{la} and {lb} overlap by {depth:.3g} m"


def test_chain_and_platform_do_not_overlap_at_home():
    d = Design().place("platform")
    for port in (2, 3, 4, 5, 6):
        d = d.attach("robmat", 1, ("m1", port))
    d = d.attach("tool", 1, ("m2", 4))
    shells = _link_shells(d)
    for (la, (_, ha)), (lb, (_, hb)) in combinations(shells.items(), 2):
        assert _max_depth(ha, hb) < EPS, f"{la} and {lb} overlap"
