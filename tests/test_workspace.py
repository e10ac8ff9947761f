"""Monte Carlo workspace: geometry of one module, batching, hull, PLY, loops."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from designer.core import Design, LinkRef, _se3, builtin_catalog, model_of, tol
from designer.motion import Workspace, sample_workspace, write_ply
from designer.motion._workspace import convex_hull_volume

from .strategies import loop_design


def wrist_and_radius(type_name="robmat"):
    """From the catalog: the wrist centre (point of axes 2 and 3) and |p_home - wrist|,
    the radius of the sphere the end-frame origin moves on."""
    j = builtin_catalog()[type_name].joints[0]
    c = np.array(j.axes[1].q, dtype=float)
    assert np.allclose(j.axes[2].q, c)
    return c, float(np.linalg.norm(j.home_matrix[:3, 3] - c))


def test_single_module_end_origin_lies_on_the_wrist_sphere():
    c, r = wrist_and_radius()
    L = builtin_catalog()["robmat"].parameters["L"]
    assert r == pytest.approx(L / 2)  # H_e^0 translation (L/2, 0, L/2), wrist (0, 0, L/2)
    root = _se3.translation([0.2, 0.1, -0.3]) @ _se3.rot_y(0.6)
    d = Design().place("robmat", T_world_root=root)
    model = model_of(d)
    end = model.index[LinkRef("m1", 1)]
    ws = sample_workspace(model, end, 5000, rng=0)
    c_world = root[:3, :3] @ c + root[:3, 3]
    np.testing.assert_allclose(np.linalg.norm(ws.points - c_world, axis=1), r, atol=1e-12)
    assert ws.points.shape == (5000, 3) and ws.n_points == 5000
    # The full range of the wrist covers the whole sphere: hull close to the ball.
    ball = 4.0 / 3.0 * np.pi * r**3
    assert 0.9 * ball < ws.hull_volume <= ball
    assert set(ws.sampled_axes) == set(d.layout.axis_names)


def test_batches_equal_one_at_a_time_fk():
    d = Design().place("robmat").attach("robmat", 1, ("m1", 4)).attach("tool", 1, ("m2", 4))
    model = model_of(d)
    tool = model.n_links - 1
    a = sample_workspace(model, tool, 1000, rng=5, batch=7, keep_q=True)
    b = sample_workspace(model, tool, 1000, rng=5, batch=4096, keep_q=True)
    np.testing.assert_array_equal(a.q_samples, b.q_samples)
    np.testing.assert_allclose(a.points, b.points, atol=1e-14)
    for i in range(0, 1000, 37):
        np.testing.assert_allclose(a.points[i], model.fk(a.q_samples[i])[tool][:3, 3], atol=1e-14)
    assert np.all(a.q_samples >= model.limits[:, 0]) and np.all(a.q_samples <= model.limits[:, 1])


def test_hull_volume_positive_and_within_bounding_box():
    d = Design().place("robmat").attach("robmat", 1, ("m1", 4)).attach("tool", 1, ("m2", 4))
    model = model_of(d)
    ws = sample_workspace(model, model.n_links - 1, 3000, rng=1)
    box = float(np.prod(ws.bbox_max - ws.bbox_min))
    assert 0.0 < ws.hull_volume <= box
    np.testing.assert_allclose(ws.bbox_min, ws.points.min(axis=0))
    np.testing.assert_allclose(ws.bbox_max, ws.points.max(axis=0))


def test_only_path_axes_are_sampled_and_others_keep_q_base():
    d = Design().place("platform").attach("robmat", 1, ("m1", 2)).attach("robmat", 1, ("m1", 4))
    model = model_of(d)
    q_base = np.linspace(-0.5, 0.5, model.n_axes)
    end2 = model.index[LinkRef("m2", 1)]
    ws = sample_workspace(model, end2, 200, rng=0, q_base=q_base, keep_q=True)
    s3 = d.layout.axis_slices["m3"]
    np.testing.assert_array_equal(ws.q_samples[:, s3], np.broadcast_to(q_base[s3], (200, 3)))
    assert ws.sampled_axes == tuple(d.layout.axis_names[d.layout.axis_slices["m2"]])


def test_progress_callback_and_summary_json():
    model = model_of(Design().place("robmat"))
    calls = []
    ws = sample_workspace(model, 1, 1000, rng=0, batch=300, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(300, 1000), (600, 1000), (900, 1000), (1000, 1000)]
    s = ws.summary()
    json.dumps(s, allow_nan=False)
    assert s["n_samples"] == 1000 and s["n_points"] == 1000 and s["link"] == model.labels[1]
    assert s["hull_volume_m3"] == pytest.approx(ws.hull_volume)
    assert isinstance(ws, Workspace)


def test_link_without_axes_is_one_point_with_zero_volume():
    model = model_of(Design().place("robmat"))
    ws = sample_workspace(model, 0, 50, rng=0)
    assert np.allclose(ws.points, ws.points[0]) and ws.hull_volume == 0.0
    assert convex_hull_volume(np.zeros((2, 3))) == 0.0
    flat = np.c_[np.random.default_rng(0).uniform(size=(100, 2)), np.zeros(100)]
    assert convex_hull_volume(flat) == 0.0


@pytest.mark.parametrize("binary", [False, True])
def test_ply_round_trip(tmp_path, binary):
    model = model_of(Design().place("robmat"))
    ws = sample_workspace(model, 1, 500, rng=3)
    path = write_ply(ws.points, tmp_path / "ws.ply", binary=binary)
    loaded = trimesh.load(path)
    assert isinstance(loaded, trimesh.PointCloud)
    np.testing.assert_array_equal(np.asarray(loaded.vertices), ws.points)


# ------------------------------------------------------------ loops

def test_loops_hold_keeps_every_sample_closed():
    d = loop_design()
    model = model_of(d)
    tool = model.index[LinkRef("m5", 0)]
    ws = sample_workspace(model, tool, 300, rng=0, q_base=d.q_vector(), keep_q=True)
    assert ws.loops == "hold"
    assert ws.sampled_axes == tuple(d.layout.axis_names[d.layout.axis_slices["m4"]])
    for q in ws.q_samples[::10]:
        assert np.linalg.norm(model.closure_residual(model.fk(q))) <= 10 * tol.closure
    # A q_base that does not close the loop is refused.
    with pytest.raises(AssertionError, match="close"):
        sample_workspace(model, tool, 10, q_base=np.zeros(model.n_axes))


def test_loops_project_reports_only_closed_samples():
    d = loop_design()
    model = model_of(d)
    tool = model.index[LinkRef("m5", 0)]
    ws = sample_workspace(model, tool, 12, rng=1, q_base=d.q_vector(), loops="project", keep_q=True)
    assert ws.loops == "project"
    assert ws.n_points + ws.n_rejected == 12
    for q, p in zip(ws.q_samples, ws.points):
        poses = model.fk(q)
        assert np.linalg.norm(model.closure_residual(poses)) <= 10 * tol.closure
        np.testing.assert_allclose(poses[tool][:3, 3], p)
