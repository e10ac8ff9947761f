"""Checking that a mesh can be read without parsing it (designer validate, issue 19).

``MeshLibrary.check`` refuses what ``load`` refuses; a binary STL is checked by
its structure with numpy, so ``designer validate`` does not import trimesh.
"""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from designer.model import CatalogError
from designer.model._meshes import MeshLibrary

ROOT = Path(__file__).resolve().parent.parent


def _stl(tris: np.ndarray) -> bytes:
    out = bytearray(b"\0" * 80 + struct.pack("<I", len(tris)))
    for t in tris:
        out += struct.pack("<3f", 0, 0, 0) + np.asarray(t, "<f4").tobytes() + b"\0\0"
    return bytes(out)


GOOD = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 0], [0, 1, 0], [0, 0, 1]]], float)


@pytest.mark.parametrize("content", [
    _stl(GOOD),
    (ROOT / "static_meshes" / "robmat_base.stl").read_bytes(),
])
def test_a_readable_stl_passes_both(tmp_path, content):
    (tmp_path / "m.stl").write_bytes(content)
    lib = MeshLibrary([tmp_path])
    lib.check("m.stl")
    assert len(lib.load("m.stl").faces) > 0


@pytest.mark.parametrize("content", [
    _stl(np.array([[[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]]])),  # a NaN vertex
    _stl(np.zeros((0, 3, 3))),  # no triangles
    _stl(GOOD)[:-7],  # cut short
    b"solid x\nendsolid x\n",  # an empty ASCII STL
    b"\0" * 10,
])
def test_what_load_refuses_check_refuses(tmp_path, content):
    (tmp_path / "m.stl").write_bytes(content)
    lib = MeshLibrary([tmp_path])
    with pytest.raises(CatalogError) as load_err:
        MeshLibrary([tmp_path]).load("m.stl")
    with pytest.raises(CatalogError) as check_err:
        lib.check("m.stl")
    assert "cannot be read as a mesh" in str(load_err.value) and "cannot be read as a mesh" in str(check_err.value)


def test_validate_does_not_import_trimesh():
    code = ("import sys; from designer.cli import main; rc = main(['validate', 'fig3b_ring']); "
            "print('TRIMESH' if 'trimesh' in sys.modules else 'NONE'); sys.exit(rc)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "valid design" in p.stdout and p.stdout.strip().endswith("NONE"), p.stdout
