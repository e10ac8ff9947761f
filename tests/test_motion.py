"""Moves (designer.motion._plan, designer move): a planned path is collision
free by MuJoCo's own contacts at dense samples; the timing respects every
limit at every sample; the reported torques are RNEA's; a move that needs
more torque than a servo has is refused naming the joint; closed chains stay
closed; motion.json follows its schema; MuJoCo's servos track the move."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest

import designer.core as core
from designer.cli import main
from designer.core import Design, model_of
from designer.formats import export_mjcf
from designer.model import Obstacle
from designer.motion import inverse_dynamics_batch
from designer.motion._plan import (
    DEFAULT_ACCEL_TIME,
    MotionError,
    _Space,
    _straight,
    axis_motion_limits,
    plan_move,
)
from designer.motion._simulate import track_in_mujoco
from designer.physics import collision_model_of

from .oracles import mujoco_model, mujoco_pairs, set_qpos

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = json.loads((ROOT / "schemas" / "motion.schema.json").read_text())
# A two-module arm with a ball in the way of the straight line between two poses.
Q0 = np.array([-0.225, 0.857, 0.0, -0.282, 0.227, 1.866])
Q1 = np.array([1.692, -0.075, 0.972, -0.01, 0.055, 1.077])
BALL = (0.0724, -0.1322, 0.1921)
FOUR_GOAL = {"J1_q1": 1.5, "J1_q2": 0.9, "J3_q2": -0.9, "J5_q1": 2.0}


def ball_design() -> Design:
    d = Design().place("robmat").attach("robmat", 1, ("m1", 4)).attach("tool", 1, ("m2", 4)).set_floor("auto")
    T = np.eye(4)
    T[:3, 3] = BALL
    return d.add_obstacle(Obstacle(name="ball", shape={"type": "sphere", "radius": 0.03}, T_world=T.tolist()))


@pytest.fixture(scope="module")
def ball_motion():
    return plan_move(ball_design(), Q0, Q1, speed=0.5, time_limit=30.0)


def _dense(Q, k=4):
    """Q with k - 1 points between each two samples."""
    f = np.linspace(0.0, 1.0, k, endpoint=False)
    out = [a + (b - a) * x for a, b in zip(Q[:-1], Q[1:]) for x in f]
    return np.array(out + [Q[-1]])


def _mujoco_deepest(design, Q):
    m, data = mujoco_model(design)
    import mujoco

    worst = 0.0
    for q in Q:
        set_qpos(m, data, design, q)
        mujoco.mj_forward(m, data)
        pairs = mujoco_pairs(m, data, 0.0)
        if pairs:
            worst = max(worst, max(pairs.values()))
    return worst


# ------------------------------------------------------------- paths
def test_the_straight_line_collides_so_the_planner_goes_round(ball_motion):
    d = ball_design()
    space = _Space(d)
    assert space.valid(Q0) and space.valid(Q1)
    assert not _straight(space, Q0, Q1, 0.02)
    line = np.linspace(Q0, Q1, 60)
    assert _mujoco_deepest(d, line) > 2e-3  # MuJoCo agrees: the line passes through the ball
    assert ball_motion.planner.startswith("OMPL RRTConnect")
    assert len(ball_motion.waypoints) >= 3


def test_planned_path_is_collision_free_by_mujoco_at_dense_samples(ball_motion):
    d = ball_motion.design
    Q = _dense(ball_motion.q)
    assert _mujoco_deepest(d, Q) < 1e-3  # tol.contact-sized touching at most, never through the ball
    cm = collision_model_of(d)
    model = model_of(d)
    assert not any(cm.any_contact(P) for P in model.fk(Q))
    assert ball_motion.report()["min_clearance_mm"] >= 0.0


def test_limits_hold_at_every_sample(ball_motion):
    mo = ball_motion
    d = mo.design
    model = model_of(d)
    names = model.axis_names
    vel = np.array([mo.limits[n]["velocity"] for n in names])
    acc = np.array([mo.limits[n]["acceleration"] for n in names])
    assert np.all(np.abs(mo.qd) <= vel * (1 + 1e-9))
    assert np.all(np.abs(mo.qdd) <= acc * (1 + 1e-9))
    assert np.all(mo.q >= model.limits[:, 0]) and np.all(mo.q <= model.limits[:, 1])
    np.testing.assert_allclose(mo.q[0], Q0, atol=1e-9)
    np.testing.assert_allclose(mo.q[-1], Q1, atol=1e-9)
    np.testing.assert_array_equal(mo.qd[[0, -1]], 0.0)
    # speed 0.5 halves the catalog's limits (robmat: 4.8 rad/s, default acceleration)
    lim = axis_motion_limits(d)
    assert vel[0] == pytest.approx(0.5 * lim[names[0]]["velocity"])
    assert acc[0] == pytest.approx(0.5 * lim[names[0]]["velocity"] / DEFAULT_ACCEL_TIME)
    # time-optimal: some axis works at its velocity or acceleration limit
    assert max((np.abs(mo.qd) / vel).max(), (np.abs(mo.qdd) / acc).max()) > 0.9
    # the samples are one continuous motion: positions integrate the velocities
    dt = np.diff(mo.t)
    np.testing.assert_allclose(np.diff(mo.q, axis=0), 0.5 * (mo.qd[1:] + mo.qd[:-1]) * dt[:, None], atol=2e-3)


def test_reported_torques_are_rnea_at_the_samples(ball_motion):
    mo = ball_motion
    np.testing.assert_allclose(mo.tau, inverse_dynamics_batch(mo.design, mo.q, mo.qd, mo.qdd), atol=1e-12)
    rep = mo.report()
    for i, n in enumerate(rep["axes"]):
        j = rep["joints"][n]
        assert j["peak_torque_nm"] == pytest.approx(np.abs(mo.tau[:, i]).max())
        assert j["peak_fraction"] == pytest.approx(j["peak_torque_nm"] / 4.1)
    assert rep["feasible"] and rep["violations"] == []
    jsonschema.validate(json.loads(json.dumps(rep)), SCHEMA)


def test_acceleration_limits_come_from_the_source_where_it_gives_them():
    lim = axis_motion_limits(core.load(ROOT / "examples/improv_arm.json"))
    assert {v["acceleration"] for v in lim.values()} == {2.618}
    assert all("Timor IMPROV" in v["source"] for v in lim.values())
    robmat = axis_motion_limits(Design().place("robmat"))
    assert all(v["acceleration"] == pytest.approx(4.8 / DEFAULT_ACCEL_TIME) and "default" in v["source"]
               for v in robmat.values())


def test_a_colliding_goal_or_no_path_is_refused():
    d = ball_design()
    model = model_of(d)
    bad = Q1.copy()
    for trial in np.random.default_rng(0).uniform(model.limits[:, 0], model.limits[:, 1], (200, model.n_axes)):
        if collision_model_of(d).any_contact(model.fk(trial)):
            bad = trial
            break
    with pytest.raises(MotionError, match="the goal collides"):
        plan_move(d, Q0, bad)
    outside = Q1.copy()
    outside[1] = 3.0
    with pytest.raises(MotionError, match="outside its limits"):
        plan_move(d, Q0, outside)


# ------------------------------------------------------ closed chains
def test_a_move_of_a_closed_chain_keeps_the_loop_closed():
    d = Design().place("robmat").attach("robmat", 1, ("m1", 1)).attach("robmat", 1, ("m1", 4))
    d = d.connect(("m2", 4), ("m3", 4)).set_joint_values({"J1_q1": 0.2})
    q1 = d.set_joint_values({"J1_q1": 0.5}).q_vector()
    mo = plan_move(d, d.q_vector(), q1)
    rep = mo.report()
    assert rep["max_closure_residual"] < 1e-6
    moved = np.abs(mo.q[-1] - mo.q[0]) > 1e-3
    assert moved.sum() >= 2  # the closure moved other loop axes with J1_q1
    jsonschema.validate(json.loads(json.dumps(rep)), SCHEMA)


# ---------------------------------------------------------- the command
def _move(tmp_path, *args):
    out = tmp_path / "motion.json"
    p = subprocess.run([sys.executable, "-m", "designer", "move", *map(str, args), "-o", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    return p.returncode, p.stdout, p.stderr, out


def test_move_feasible_then_refused_when_too_fast(tmp_path):
    """fig4_four_chain to the same pose: at the servos' speed it is feasible
    (peak 0.93 of J1_q2's 4.1 N m); twice as fast it needs more torque than
    J1_q2 has, and the command says which joint, when and by how much."""
    goal = tmp_path / "goal.json"
    goal.write_text(json.dumps(FOUR_GOAL))
    rc, out, err, path = _move(tmp_path, ROOT / "examples/fig4_four_chain.json", "--to", goal)
    assert rc == 0, err
    rep = json.loads(path.read_text())
    jsonschema.validate(rep, SCHEMA)
    assert rep["feasible"] and 0.5 < rep["max_peak_fraction"] <= 1.0
    summary = json.loads(out)
    assert "samples" in summary and summary["samples"] == len(rep["samples"]["t"])
    assert "leaked" not in err  # OMPL's bindings let go of the checker
    rc, out, err, path = _move(tmp_path, ROOT / "examples/fig4_four_chain.json", "--to", goal, "--speed", "2")
    assert rc == 1
    rep = json.loads(path.read_text())
    assert not rep["feasible"]
    v = [x for x in rep["violations"] if x["kind"] == "torque"]
    assert v and v[0]["axis"] == "J1_q2" and v[0]["by_nm"] > 0 and v[0]["limit"] == 4.1
    assert "J1_q2" in err and "N m" in err and "t =" in err


def test_move_to_a_target_point(tmp_path):
    rc, out, err, path = _move(tmp_path, ROOT / "examples/improv_arm.json", "--target", "L14=-0.4,-0.38,0.65")
    assert rc == 0, err
    rep = json.loads(path.read_text())
    d = core.load(ROOT / "examples/improv_arm.json")
    model = model_of(d)
    end = model.fk(np.array(rep["samples"]["q"][-1]))[model.labels.index("L14"), :3, 3]
    np.testing.assert_allclose(end, [-0.4, -0.38, 0.65], atol=1e-4)
    assert all("Timor IMPROV" in j["source"] for j in rep["joints"].values())


@pytest.mark.parametrize("args, what", [
    (["--target", "L14=1,2"], "NAME=x,y,z"),
    (["--target", "L99=0,0,0.3"], "no such link"),
    (["--to", "{missing}"], "missing"),
    (["--target", "L14=0,0,0.5", "--speed", "0"], "--speed"),
])
def test_bad_input_exits_2(tmp_path, args, what):
    args = [str(tmp_path / "missing.json") if a == "{missing}" else a for a in args]
    rc, out, err, _ = _move(tmp_path, ROOT / "examples/improv_arm.json", *args)
    assert rc == 2 and what in err and "Traceback" not in err


def test_unreachable_target_exits_1(capsys):
    rc = main(["move", str(ROOT / "examples/improv_arm.json"), "--target", "L14=5,0,0"])
    assert rc == 1
    assert "L14" in capsys.readouterr().err


# ----------------------------------------------------------- MuJoCo
def _mjcf(design):
    from designer.model import default_mesh_library

    lib = default_mesh_library()
    return export_mjcf(design, mesh_filename=lambda n: str(lib.path(n))).xml


def test_mujoco_servos_track_a_feasible_move_without_saturating(ball_motion):
    pytest.importorskip("mujoco")
    sim = track_in_mujoco(ball_motion, _mjcf(ball_motion.design))
    assert sim["ok"] and not sim["saturated"]
    # The servo's error is about the torque it gives over kp: below SATURATION_ERROR (0.05 rad).
    assert 1e-4 < sim["max_tracking_error_rad"] < 0.05
    for n, row in sim["per_axis"].items():  # the servos give about the torque RNEA says the move needs
        peak = ball_motion.report()["joints"][n]["peak_torque_nm"]
        assert abs(row["peak_force"] - peak) <= 0.1 * peak + 0.015 * row["effort"], (n, row, peak)


def test_mujoco_servos_saturate_where_the_torque_check_refuses():
    pytest.importorskip("mujoco")
    d = core.load(ROOT / "examples/fig4_four_chain.json")
    q1 = d.set_joint_values(FOUR_GOAL).q_vector()
    mo = plan_move(d, d.q_vector(), q1, speed=2.0)
    assert not mo.feasible
    sim = track_in_mujoco(mo, _mjcf(d))
    assert not sim["ok"] and "J1_q2" in sim["saturated"]


def test_move_simulate_adds_the_tracking_check(tmp_path):
    pytest.importorskip("mujoco")
    rc, out, err, path = _move(tmp_path, ROOT / "examples/improv_arm.json", "--target", "L14=-0.4,-0.38,0.65",
                               "--simulate")
    assert rc == 0, err
    rep = json.loads(path.read_text())
    jsonschema.validate(rep, SCHEMA)
    sim = rep["simulation"]
    assert sim["ok"] and sim["saturated"] == [] and 0.0 < sim["max_tracking_error_rad"] < 0.05
    assert "kp = effort / 0.05 rad" in sim["gains"]
    assert json.loads(out)["simulation"]["message"].startswith("simulation: no servo saturates")
