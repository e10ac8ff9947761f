"""Moves: a collision-free joint-space path between two poses, timed to the
servos, and every joint's torque along it (docs/motion.md).

1. **Path.** OMPL's RRT-Connect (the ``ompl`` wheel, 2.0) in the joint space
   within the limits; a state is valid when no two checked links, nor a link
   and the floor or an obstacle, interpenetrate (designer.physics'
   collision model, as ``designer check``). OMPL checks every motion at
   steps of at most ``step`` rad (max norm; ``resolution`` of the space's
   extent). Its PathSimplifier shortcuts the path (``simplifyMax``:
   shortcuts, collapsing, B-spline smoothing, each move re-checked).

   Loops through joints: every state is projected onto the closure
   (``designer.kinematics.solve_closure`` from the state, the loop axes
   moving) before it is checked, so the path is the projection of OMPL's
   piecewise-linear one; a state whose loop will not close is invalid. Axes
   off the loops do not change a closure, so a tree or rigid loops need no
   projection.

2. **Dense path.** The simplified path is cut into pieces of at most
   ``step`` rad on any axis, each sample projected (loops) and checked
   again; this list is what is timed.

3. **Timing.** toppra (time-optimal path parametrisation, 0.6) through the
   dense samples (a cubic spline of the path parameter), within each axis'
   velocity and acceleration limits times ``margin`` (toppra meets them at
   its grid points; the margin keeps the samples between within them), at
   rest at both ends; sampled every ``dt`` seconds.

4. **Torques.** RNEA (``_dynamics.inverse_dynamics_batch``, least-norm in
   closed chains) at every timed sample; per axis the peak |tau| and the
   peak fraction of the servo's effort; the first sample at which an axis
   exceeds its effort (which axis, when, by how much); the minimum
   clearance (collision model's ``min_clearance``) along the samples.

Limits: velocity and effort are the catalog's (``AxisSpec.velocity``,
``effort``). Acceleration limits come from
``designer/model/catalog/acceleration_limits.json`` where a type's source
gives them (IMPROV: Timor's module files); elsewhere the documented default
``DEFAULT_ACCEL_TIME``: the servo reaches its top speed in 0.25 s
(a = v_max / 0.25 s). A type without a velocity gets ``DEFAULT_VELOCITY``
(3 rad/s, the URDF export's stand-in). Every default used is named in the
result (``limits[axis]["source"]``).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from ..geometry import tol
from ..kinematics import solve_closure
from ..model import Design, DesignerError, model_of
from ..physics import collision_model_of
from ..physics._statics import _mass_model
from ._dynamics import inverse_dynamics_batch

__all__ = ["DEFAULT_ACCEL_TIME", "DEFAULT_VELOCITY", "Motion", "MotionError", "axis_motion_limits", "goal_for_targets",
           "plan_move", "plan_path", "time_path"]

DEFAULT_VELOCITY = 3.0  # rad/s (m/s): where a type gives no velocity (the URDF export's limit_velocity)
DEFAULT_ACCEL_TIME = 0.25  # s: where no source gives an acceleration limit, a = v_max / this
ACCEL_FILE = "acceleration_limits.json"


class MotionError(DesignerError):
    """A move that cannot be planned as asked (bad start or goal, no path)."""


# ------------------------------------------------------------------ limits
def _accel_table() -> dict:
    text = (resources.files("designer.model") / "catalog" / ACCEL_FILE).read_text()
    return json.loads(text)["types"]


def axis_motion_limits(design: Design) -> dict:
    """Per axis: ``{"velocity", "acceleration", "effort" (None without one),
    "source"}``, in axis order; ``source`` says where the velocity and
    acceleration come from (the catalog, the acceleration file, a default)."""
    model = model_of(design)
    table = _accel_table()
    out = {}
    for m in design.modules:
        spec = design.catalog[m.type]
        axes = [a for j in spec.joints for a in j.axes]
        names = [model.axis_names[i] for i in range(model.n_axes)][design.layout.axis_slices[m.id]]
        given = table.get(m.type)
        for k, (name, ax) in enumerate(zip(names, axes)):
            src = []
            v = ax.velocity
            if v is None:
                v = DEFAULT_VELOCITY
                src.append(f"velocity: default {DEFAULT_VELOCITY} (the type gives none)")
            else:
                src.append(f"velocity: catalog type {m.type}")
            if given is not None:
                a = float(given["acceleration"][k])
                src.append(f"acceleration: {given['source']}")
            else:
                a = v / DEFAULT_ACCEL_TIME
                src.append(f"acceleration: default, top speed in {DEFAULT_ACCEL_TIME} s (no source gives one)")
            out[name] = {"velocity": float(v), "acceleration": float(a),
                         "effort": None if ax.effort is None else float(ax.effort), "source": "; ".join(src)}
    return {n: out[n] for n in model.axis_names}


# -------------------------------------------------------------------- path
class _Space:
    """The checks the planner calls: projection onto the closure, collisions."""

    def __init__(self, design: Design, meshes=None):
        self.design = design
        self.model = model_of(design)
        self.cm = collision_model_of(design, meshes)
        self.chords = [c for c in self.model.chords if not c.rigid]
        self.lo, self.hi = self.model.limits[:, 0].copy(), self.model.limits[:, 1].copy()
        self.checks = 0

    def project(self, q: np.ndarray) -> np.ndarray | None:
        """q on the closure (loop axes moved), None if the loops will not close."""
        if not self.chords:
            return q
        qq, err = solve_closure(self.model, q, max_iter=40)
        return qq if err <= 10 * tol.closure else None

    def free(self, q: np.ndarray) -> bool:
        self.checks += 1
        return not self.cm.any_contact(self.model.fk(q))

    def valid(self, q: np.ndarray) -> bool:
        if np.any(q < self.lo - 1e-12) or np.any(q > self.hi + 1e-12):
            return False
        p = self.project(q)
        return p is not None and self.free(p)


def _ompl():
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as e:  # pragma: no cover - the wheel is a dependency
        raise MotionError(f"planning needs OMPL's Python wheel (pip install ompl): {e}") from None
    ou.setLogLevel(ou.LogLevel.LOG_WARN)
    return ob, og


def _describe_contact(space: _Space, q) -> str:
    cs = space.cm.contacts(space.model.fk(q))
    return "; ".join(c.describe(space.design) for c in cs[:3]) if cs else "no contact"


def plan_path(design: Design, q0, q1, *, step: float = 0.02, time_limit: float = 10.0, seed: int | None = 0,
              meshes=None, simplify: bool = True, straight_first: bool = True) -> dict:
    """A collision-free path from q0 to q1: ``{"waypoints" (k, n) the
    simplified path, "dense" (m, n) samples at most ``step`` rad apart
    (projected onto the closure), "planning_s", "checks", "planner"}``.
    Raises MotionError naming what is wrong (start or goal colliding or
    outside the limits, a loop that will not close, no path in time).
    ``straight_first``: take the straight line when it is free (else, or
    with False, OMPL plans)."""
    space = _Space(design, meshes)
    model = space.model
    n = model.n_axes
    q0, q1 = (np.asarray(q, dtype=float).reshape(n) for q in (q0, q1))
    for name, q in (("start", q0), ("goal", q1)):
        bad = np.flatnonzero((q < space.lo - 1e-9) | (q > space.hi + 1e-9))
        if bad.size:
            a = int(bad[0])
            raise MotionError(f"the {name} puts {model.axis_names[a]} at {q[a]:.4g} rad, outside its limits "
                              f"[{space.lo[a]:.4g}, {space.hi[a]:.4g}]")
        if space.chords and space.project(q) is None:
            raise MotionError(f"the {name} does not close the design's loops")
        if not space.free(q):
            raise MotionError(f"the {name} collides: {_describe_contact(space, q)}")
    t0 = time.perf_counter()
    planner = "OMPL RRTConnect + PathSimplifier.simplifyMax"
    if n == 0 or np.allclose(q0, q1, atol=1e-12):
        wp, planner = np.array([q0, q1]), "none (start is the goal)"
    else:
        if straight_first and _straight(space, q0, q1, step):
            wp, planner = np.array([q0, q1]), "straight line (free)"
        else:
            wp = _rrt_connect(space, q0, q1, step=step, time_limit=time_limit, seed=seed, simplify=simplify)
    dense = _densify(space, wp, step)
    return {"waypoints": wp, "dense": dense, "planning_s": time.perf_counter() - t0, "checks": space.checks,
            "planner": planner}


_SEEDED = []


def _seed_once(seed) -> None:
    """OMPL's random generator takes a seed once per process, before its first use
    (later calls only warn): the first plan of a process is reproducible."""
    if seed is not None and not _SEEDED:
        from ompl import util as ou

        ou.RNG.setSeed(int(seed) + 1)  # OMPL refuses seed 0
        _SEEDED.append(seed)


def _straight(space: _Space, q0, q1, step: float) -> bool:
    """Whether the straight line (projected onto the closure) is free at steps of ``step``."""
    k = max(1, int(math.ceil(np.abs(q1 - q0).max() / step)))
    return all(space.valid(q0 + (q1 - q0) * (j / k)) for j in range(1, k))


def _rrt_connect(space: _Space, q0, q1, *, step, time_limit, seed, simplify) -> np.ndarray:
    ob, og = _ompl()
    n = space.model.n_axes
    _seed_once(seed)
    ss = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        lo, hi = float(space.lo[i]), float(space.hi[i])
        if hi <= lo:  # a fixed axis: OMPL needs a non-empty interval
            hi = lo + 1e-9
        bounds.setLow(i, lo)
        bounds.setHigh(i, hi)
    ss.setBounds(bounds)
    si = ob.SpaceInformation(ss)

    def valid(s) -> bool:
        return space.valid(np.fromiter((s[i] for i in range(n)), float, n))

    si.setStateValidityChecker(valid)
    # OMPL's motion check steps by a fraction of the space's extent (Euclidean); step is per axis,
    # and an L2 step of `step` never moves one axis more than that.
    si.setStateValidityCheckingResolution(min(0.5, step / ss.getMaximumExtent()))
    si.setup()
    start, goal = ss.allocState(), ss.allocState()
    for i in range(n):
        start[i], goal[i] = float(q0[i]), float(q1[i])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal)
    planner = og.RRTConnect(si)
    planner.setProblemDefinition(pdef)
    planner.setup()
    try:
        status = planner.solve(float(time_limit))
        if not pdef.hasExactSolution():
            raise MotionError(f"no collision-free path found in {time_limit:g} s ({status}, {space.checks} checks)")
        path = pdef.getSolutionPath()
        if simplify:
            og.PathSimplifier(si).simplifyMax(path)
        wp = np.array([[path.getState(k)[i] for i in range(n)] for k in range(path.getStateCount())])
        del path
    finally:
        # The checker is a Python closure OMPL holds: a cycle nanobind would report as leaked at exit.
        planner.clear()
        pdef.clearSolutionPaths()
        si.setStateValidityChecker(ob.AllValidStateValidityChecker(si))
        del planner, pdef, start, goal
    wp[0], wp[-1] = q0, q1
    return wp


def _densify(space: _Space, wp: np.ndarray, step: float) -> np.ndarray:
    """Samples of the piecewise-linear path at most ``step`` apart per
    axis, projected onto the closure; each is checked (raise if one is not
    free: OMPL's motion check and ours disagree)."""
    out = [wp[0]]
    for a, b in zip(wp[:-1], wp[1:]):
        k = max(1, int(math.ceil(np.abs(b - a).max() / step)))
        for j in range(1, k + 1):
            q = a + (b - a) * (j / k)
            p = space.project(q)
            if p is None or not space.free(p):
                raise MotionError(f"the simplified path collides at a dense sample ({_describe_contact(space, q)})")
            out.append(p)
    return np.array(out)


# ------------------------------------------------------------------ timing
def time_path(dense: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray, *, dt: float = 0.01,
              margin: float = 0.98, gridpoints: int | None = None):
    """(t, Q, Qd, Qdd) sampled every ``dt`` along the path ``dense`` (m, n),
    time-optimal within ``margin`` times the limits (toppra), at rest at
    both ends."""
    seg = np.abs(np.diff(dense, axis=0)).max(axis=1) if len(dense) > 1 else np.zeros(0)
    keep = np.r_[True, seg > 1e-12]
    dense = dense[keep]
    if len(dense) < 2:
        q = dense[:1]
        return np.zeros(1), q.copy(), np.zeros_like(q), np.zeros_like(q)
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    ta.setup_logging("WARNING")
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))]
    s /= s[-1]
    path = ta.SplineInterpolator(s, dense)  # not-a-knot: "clamped" would stop the path parameter at its ends
    vlim = np.c_[-velocity, velocity] * margin
    alim = np.c_[-acceleration, acceleration] * margin
    cons = [constraint.JointVelocityConstraint(vlim),
            constraint.JointAccelerationConstraint(alim, discretization_scheme=constraint.DiscretizationType.Interpolation)]
    N = gridpoints or int(min(400, max(100, len(dense))))
    inst = algo.TOPPRA(cons, path, gridpoints=np.linspace(0, 1, N + 1), parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise MotionError("toppra found no timing within the velocity and acceleration limits")
    T0 = float(traj.duration)
    # toppra meets the limits at its grid points; between them a sample may pass them a little.
    # Slowing the whole move by f scales velocities by 1/f and accelerations by 1/f^2.
    f = 1.0
    for _ in range(5):
        t = _times(T0 * f, dt)
        s_ = t / f
        Qd, Qdd = traj(s_, 1) / f, traj(s_, 2) / f ** 2
        r = max(float((np.abs(Qd) / velocity).max()), math.sqrt(float((np.abs(Qdd) / acceleration).max())))
        if r <= 1.0:
            break
        f *= r * (1 + 1e-9)
    Q = traj(s_)
    Qd[0] = Qd[-1] = 0.0
    return t, Q, Qd, Qdd


def _times(T: float, dt: float) -> np.ndarray:
    t = np.arange(0.0, T, dt)
    return np.r_[t, T] if T - t[-1] > 1e-9 else np.r_[t[:-1], T]


# ------------------------------------------------------------------ a move
@dataclass
class Motion:
    """A planned, timed and checked move; ``report()`` is motion.json."""

    design: Design
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    limits: dict
    clearance: np.ndarray  # m per sample (nan where not measured)
    clearance_pair: tuple | None
    waypoints: np.ndarray
    planning_s: float
    timing_s: float
    planner: str
    notes: list = field(default_factory=list)
    checks: int = 0  # collision checks the planner made

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def violations(self) -> list[dict]:
        """Per axis that exceeds its effort: the first time, the torque, the
        limit, the peak fraction (and velocity / acceleration excess, which
        the timing should never give)."""
        names = model_of(self.design).axis_names
        out = []
        for i, n in enumerate(names):
            lim = self.limits[n]
            eff = lim["effort"]
            if eff is not None:
                frac = np.abs(self.tau[:, i]) / eff
                over = np.flatnonzero(frac > 1.0)
                if over.size:
                    k = int(over[0])
                    peak = int(np.argmax(frac))
                    out.append({"axis": n, "kind": "torque", "first_t": float(self.t[k]),
                                "torque_nm": float(self.tau[k, i]), "limit": eff,
                                "peak_fraction": float(frac[peak]), "peak_t": float(self.t[peak]),
                                "by_nm": float(np.abs(self.tau[peak, i]) - eff)})
            for kind, arr, key in (("velocity", self.qd, "velocity"), ("acceleration", self.qdd, "acceleration")):
                over = np.flatnonzero(np.abs(arr[:, i]) > lim[key] * (1 + 1e-6))
                if over.size:
                    k = int(over[0])
                    out.append({"axis": n, "kind": kind, "first_t": float(self.t[k]), "value": float(arr[k, i]),
                                "limit": lim[key], "by": float(np.abs(arr[:, i]).max() - lim[key])})
        return out

    @property
    def feasible(self) -> bool:
        return not self.violations()

    def message(self) -> str:
        v = self.violations()
        if not v:
            return f"feasible: {self.duration:.3f} s"
        w = max(v, key=lambda x: x.get("peak_fraction", 0.0))
        if w["kind"] == "torque":
            return (f"infeasible: {w['axis']} needs {abs(w['torque_nm']):.4g} N m at t = {w['first_t']:.3f} s, "
                    f"above its {w['limit']:.4g} N m (peak {w['peak_fraction']:.3g} x the limit, "
                    f"by {w['by_nm']:.4g} N m at t = {w['peak_t']:.3f} s)")
        return f"infeasible: {w['axis']} {w['kind']} {w['value']:.4g} above {w['limit']:.4g} at t = {w['first_t']:.3f} s"

    def report(self) -> dict:
        names = model_of(self.design).axis_names
        per = {}
        for i, n in enumerate(names):
            eff = self.limits[n]["effort"]
            k = int(np.argmax(np.abs(self.tau[:, i])))
            per[n] = {"peak_torque_nm": float(np.abs(self.tau[k, i])), "peak_t": float(self.t[k]),
                      "effort_nm": eff,
                      "peak_fraction": None if eff is None else float(np.abs(self.tau[k, i]) / eff),
                      "peak_velocity": float(np.abs(self.qd[:, i]).max()),
                      "peak_acceleration": float(np.abs(self.qdd[:, i]).max()),
                      **{k2: self.limits[n][k2] for k2 in ("velocity", "acceleration", "source")}}
        fr = [p["peak_fraction"] for p in per.values() if p["peak_fraction"] is not None]
        ok = np.isfinite(self.clearance)
        cl = float(self.clearance[ok].min()) if ok.any() else None
        model = model_of(self.design)
        chords = [c for c in model.chords if not c.rigid]
        closure = max((float(np.linalg.norm(model.closure_residual(P, chords))) for P in model.fk(self.q)),
                      default=0.0) if chords else None
        return {
            "format": "modular-designer/motion", "version": 1,
            "feasible": self.feasible, "message": self.message(), "violations": self.violations(),
            "duration_s": self.duration, "max_peak_fraction": max(fr) if fr else None,
            "min_clearance_mm": None if cl is None else cl * 1000.0,
            "clearance_pair": self.clearance_pair, "max_closure_residual": closure,
            "planning_s": self.planning_s, "timing_s": self.timing_s, "planner": self.planner,
            "collision_checks": self.checks,
            "axes": list(names), "joints": per, "notes": list(self.notes),
            "waypoints": self.waypoints.tolist(),
            "samples": {"t": self.t.tolist(), "q": self.q.tolist(), "qd": self.qd.tolist(),
                        "qdd": self.qdd.tolist(), "tau": self.tau.tolist()},
        }


def plan_move(design: Design, q0, q1, *, speed: float = 1.0, dt: float = 0.01, step: float = 0.02,
              time_limit: float = 10.0, seed: int | None = 0, meshes=None, clearance_every: int = 1,
              progress=None, straight_first: bool = True) -> Motion:
    """Plan, time and check a move from q0 to q1 (module docstring).
    ``speed`` scales every velocity and acceleration limit (0 < speed <= 1
    for a slower move); ``progress(stage, fraction)`` is called between the
    stages."""
    if not 0.0 < speed <= 10.0:
        raise MotionError(f"speed must be in (0, 10], got {speed}")
    say = progress or (lambda stage, f: None)
    model = model_of(design)
    limits = axis_motion_limits(design)
    names = model.axis_names
    vel = np.array([limits[n]["velocity"] for n in names]) * speed
    acc = np.array([limits[n]["acceleration"] for n in names]) * speed
    say("planning", 0.0)
    path = plan_path(design, q0, q1, step=step, time_limit=time_limit, seed=seed, meshes=meshes,
                     straight_first=straight_first)
    say("timing", 0.5)
    t0 = time.perf_counter()
    t, Q, Qd, Qdd = time_path(path["dense"], vel, acc, dt=dt)
    timing_s = time.perf_counter() - t0
    Q = np.clip(Q, model.limits[:, 0], model.limits[:, 1])
    say("torques", 0.7)
    tau = inverse_dynamics_batch(design, Q, Qd, Qdd)
    say("clearance", 0.8)
    cm = collision_model_of(design, meshes)
    clearance = np.full(len(t), np.nan)
    best, pair = np.inf, None
    poses = model.fk(Q)
    for k in range(0, len(t), max(1, clearance_every)):
        c, p = cm.min_clearance(poses[k])
        if c is not None:
            clearance[k] = c
            if c < best:
                best, pair = c, p
    from ..physics._collision import link_dict

    pair_out = None if pair is None else [link_dict(design, r) for r in pair]
    lim = {n: dict(limits[n], velocity=float(v), acceleration=float(a)) for n, v, a in zip(names, vel, acc)}
    notes = []
    if speed != 1.0:
        notes.append(f"velocity and acceleration limits scaled by speed {speed:g}")
    if any("default" in lim[n]["source"] for n in names):
        notes.append(f"some limits are defaults: velocity {DEFAULT_VELOCITY} rad/s where the type gives none, "
                     f"acceleration = velocity / {DEFAULT_ACCEL_TIME} s where no source gives one (joints[*].source)")
    if any(np.isnan(_mass_model(design).effort)):
        notes.append("axes without an effort in their type are not checked for torque")
    say("done", 1.0)
    return Motion(design, t, Q, Qd, Qdd, tau, lim, clearance, pair_out, path["waypoints"], path["planning_s"],
                  timing_s, path["planner"], notes, path["checks"])


# ------------------------------------------------------------------ goals
def goal_for_targets(design: Design, targets: dict, q0=None, *, seed: int = 0, meshes=None) -> np.ndarray:
    """Joint values that put each named link's origin at its point
    (``{"L9": (x, y, z)}``, world, m), collision-free, starting from q0:
    position-only IK (``solve_ik``) for each target in turn, repeated until
    all hold (a later target may move an axis an earlier one uses)."""
    from ._ik import solve_ik

    model = model_of(design)
    q = design.q_vector() if q0 is None else np.asarray(q0, dtype=float).copy()
    cm = collision_model_of(design, meshes)
    links = {}
    for name in targets:
        if name not in model.labels:
            raise DesignerError(f"--target {name}: no such link (links: {', '.join(model.labels)})")
        links[name] = model.labels.index(name)
    errs = {}
    for _round in range(4):
        for name, p in targets.items():
            r = solve_ik(model, q, links[name], np.asarray(p, dtype=float), position_only=True, restarts=8,
                         rng=seed, collision_free=True, collision_model=cm)
            if r.success:
                q = r.q
        P = model.fk(q)
        errs = {n: float(np.linalg.norm(P[links[n], :3, 3] - np.asarray(p, dtype=float))) for n, p in targets.items()}
        if all(e <= 1e-4 for e in errs.values()):
            return q
    bad = ", ".join(f"{n} {e * 1000:.3g} mm off" for n, e in errs.items() if e > 1e-4)
    raise MotionError(f"no collision-free pose reaches the targets: {bad}")
