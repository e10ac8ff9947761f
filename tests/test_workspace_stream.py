"""designer workspace with any sample count (issue 25.2): bounded memory, a PLY streamed as it comes,
counts beyond the documented limit refused at once, and the output says the floor applies."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from designer.formats import load
from designer.model import model_of
from designer.motion._workspace import (
    MAX_WORKSPACE_SAMPLES,
    PlyWriter,
    _HullKeeper,
    sample_workspace,
)

ROOT = Path(__file__).resolve().parent.parent
RING = ROOT / "examples" / "fig3b_ring.json"


def ring_model():
    d = load(RING)
    m = model_of(d)
    return d, m, m.labels.index("L8")


def test_hull_vertices_alone_give_the_same_workspace_as_every_point():
    d, m, link = ring_model()
    full = sample_workspace(m, link, 30000, rng=1, q_base=d.q_vector(), batch=1000)
    lean = sample_workspace(m, link, 30000, rng=1, q_base=d.q_vector(), batch=1000, keep_points=False)
    assert lean.n_points == full.n_points == 30000
    assert lean.points.shape[0] < 5000  # only what can be on the hull
    np.testing.assert_array_equal(lean.bbox_min, full.bbox_min)
    np.testing.assert_array_equal(lean.bbox_max, full.bbox_max)
    assert lean.hull_volume == pytest.approx(full.hull_volume, rel=1e-9)
    assert lean.summary() == full.summary()


def test_hull_keeper_keeps_the_hull_of_everything_seen():
    rng = np.random.default_rng(3)
    keep = _HullKeeper(slack=500)
    chunks = [rng.normal(size=(700, 3)) * (1 + k) for k in range(6)]
    for c in chunks:
        keep.add(c)
    kept = keep.reduce()
    every = np.concatenate(chunks)
    assert ConvexHull(kept).volume == pytest.approx(ConvexHull(every).volume, rel=1e-12)
    assert len(kept) < len(every) / 10


def test_memory_stays_bounded_whatever_the_count():
    d, m, link = ring_model()

    def peak(n: int) -> int:
        tracemalloc.start()
        sample_workspace(m, link, n, rng=0, q_base=d.q_vector(), batch=4096, keep_points=False)
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return top

    small, large = peak(50_000), peak(400_000)
    assert large < 1.5 * small + 2e6, (small, large)  # eight times the samples, not eight times the memory
    assert large < 400_000 * 24  # less than the points alone would take


def test_the_ply_file_streamed_reads_back_as_every_reachable_point(tmp_path):
    d, m, link = ring_model()
    out = tmp_path / "cloud.ply"
    w = PlyWriter(out)
    ws = sample_workspace(m, link, 5000, rng=2, q_base=d.q_vector(), batch=700, keep_points=False, on_points=w.add)
    w.close()
    full = sample_workspace(m, link, 5000, rng=2, q_base=d.q_vector(), batch=700)
    cloud = trimesh.load(out)  # an independent reader
    np.testing.assert_allclose(np.asarray(cloud.vertices), full.points, rtol=0, atol=1e-12)
    assert ws.n_points == len(cloud.vertices)
    assert not (tmp_path / "cloud.ply.part").exists()
    w2 = PlyWriter(tmp_path / "gone.ply")
    w2.add(full.points[:3])
    w2.abort()
    assert list(tmp_path.iterdir()) == [out]


def run(*args: str, cwd=ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "designer", *args], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=600)


def test_a_count_beyond_the_limit_is_refused_before_any_work():
    r = run("workspace", "no/such/file.json", "--samples", str(MAX_WORKSPACE_SAMPLES + 1))
    assert r.returncode == 2
    assert "at most 10,000,000 samples (docs/limits.md)" in r.stderr
    assert "no/such/file" not in r.stderr  # refused before the file is even looked at
    assert "10,000,000" in (ROOT / "docs" / "limits.md").read_text()


def test_the_output_says_the_floor_applies_and_no_point_lies_below_it(tmp_path):
    r = run("workspace", str(RING), "--samples", "600", "--no-progress", "-o", str(tmp_path / "c.ply"))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert "the floor (z = -0.025 m)" in out["collisions"] and out["collisions"].startswith("dropped")
    assert out["n_colliding"] > 0
    pts = np.asarray(trimesh.load(tmp_path / "c.ply").vertices)
    assert len(pts) == out["n_points"] and pts[:, 2].min() > -0.025
    r = run("workspace", str(RING), "--samples", "600", "--no-progress", "--allow-collisions")
    kept = json.loads(r.stdout)
    assert kept["collisions"].startswith("kept") and kept["n_colliding"] is None
    assert kept["bbox_min_m"][2] < -0.025  # below the floor: only with --allow-collisions
