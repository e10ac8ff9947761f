"""Evaluating one candidate for a task: IK for every target, checked by FK, and a score.

Pure: a candidate (its design document and hash) and the task give the same
record on any worker, in any order; the IK's random starts are seeded from
the candidate's hash, the target's index and the task's seed.

For each target and each end-effector link of the candidate (the links
``metrics`` calls end-effectors: leaves other than the root, and tool links):

1. a reach bound: the link origin stays within ``B`` of the root link's
   origin, where B adds, along the tree path, the distances between
   consecutive points that no joint moves apart (a revolute axis keeps every
   point's distance to the axis; a prismatic axis moves a point at most its
   travel). A target farther than B + tolerance is out of reach: no IK;
2. IK (``designer.core.solve_ik``, damped least squares within the joint
   limits) from the home pose, then from random starts, up to ``ik.seeds``;
3. a result counts only if the candidate's own FK at the returned joint
   values is within the target's tolerance, the values are within the
   limits, and (``collision_free``) the pose has no self-collision and no
   contact with the task's floor and obstacles (the design's environment).

The score: reached targets; modules; the smallest manipulability over the
targets (Yoshikawa's sqrt(det(J J^T)) of the translational Jacobian for a
position target, of the 6-row geometric Jacobian for a pose target); the
torque margin, 1 - the largest load ratio |tau| / effort over the axes and
the targets' poses (``designer.core.load_ratios``; None when no axis gives
an effort or the types give no masses).
"""

from __future__ import annotations

import hashlib
import json
import math
import pickle
from typing import Any, Callable

import numpy as np

from ..geometry import _se3

_TASKS: dict[str, Any] = {}


# The task's fields that decide a candidate's record. The others decide which candidates there are (modules,
# max_modules, root_types, twists), how they rank (objective) or how many are evaluated (exhaustive), or
# nothing (title, notes): records stay valid when they change, and a rerun resumes (and re-ranks) them.
RECORD_FIELDS = ("format", "version", "base", "targets", "moves", "obstacles", "floor", "ik", "collision_free", "catalog")


def task_key(task_data: dict) -> str:
    """The identity of a task's records: a hash of its RECORD_FIELDS."""
    keyed = {k: task_data[k] for k in RECORD_FIELDS if k in task_data}
    return hashlib.sha256(json.dumps(keyed, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


def _to_frame(T, p):
    """inv(T) @ (p, 1), for T a rigid transform as nested lists: R^T (p - t)."""
    d0, d1, d2 = p[0] - T[0][3], p[1] - T[1][3], p[2] - T[2][3]
    return (T[0][0] * d0 + T[1][0] * d1 + T[2][0] * d2, T[0][1] * d0 + T[1][1] * d1 + T[2][1] * d2,
            T[0][2] * d0 + T[1][2] * d1 + T[2][2] * d2)


def reach_bound(model, link: int) -> tuple[np.ndarray, float]:
    """(anchor, B): the world point the bound is about (the root link's origin)
    and the largest distance link ``link``'s origin can be from it. Kept on the model (it is immutable)."""
    cache = model.__dict__.setdefault("_reach_bounds", {})
    got = cache.get(link)
    if got is None:
        got = cache[link] = _reach_bound(model, link)
    return got


def _reach_bound(model, link: int) -> tuple[np.ndarray, float]:
    from ..kinematics import tree_path

    path = tree_path(model, link)
    root = path[0]
    anchor = (model.pre[root] @ model.post[root])[:3, 3]
    pivot = (0.0, 0.0, 0.0)  # in the current link's frame
    total = 0.0
    qidx = model.qidx.tolist()
    for j in path[1:]:
        pre, post = model.pre[j].tolist(), model.post[j].tolist()
        r = _to_frame(pre, pivot)  # the pivot in the frame the screws are given in
        B = 0.0
        moved = False
        for k, a in enumerate(qidx[j]):
            if a < 0:
                continue
            moved = True
            w0, w1, w2, v0, v1, v2 = model.screws[j, k].tolist()
            if math.sqrt(w0 * w0 + w1 * w1 + w2 * w2) > 1e-12:
                ww = w0 * w0 + w1 * w1 + w2 * w2
                c = ((w1 * v2 - w2 * v1) / ww, (w2 * v0 - w0 * v2) / ww, (w0 * v1 - w1 * v0) / ww)  # nearest the origin
                B += math.dist(c, r)
                r = c
            else:
                lo, hi = model.limits[a].tolist()
                B += max(abs(lo), abs(hi)) * math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        z = (post[0][3], post[1][3], post[2][3])
        if moved:
            total += B + math.dist(z, r)
            pivot = (0.0, 0.0, 0.0)
        else:
            pivot = _to_frame((model.pre[j] @ model.post[j]).tolist(), pivot)
    total += math.hypot(*pivot)
    return anchor, total


def _manipulability(model, q, link, pose: bool) -> float:
    from ..kinematics import geometric_jacobian, path_axes

    axes = path_axes(model, link)
    if axes.size == 0:
        return 0.0
    G = geometric_jacobian(model, q, link)[:, axes]
    J = G if pose else G[3:]
    if J.shape[1] < J.shape[0]:
        return 0.0
    return float(math.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


def _torque_margin(design, q) -> float | None:
    try:
        from ..physics import load_ratios
    except ImportError:  # the physics is optional here
        return None
    try:
        r = np.asarray(load_ratios(design, q), dtype=float)
    except Exception:  # a type without masses, or statics not available for this design
        return None
    if r.size == 0 or not np.any(np.isfinite(r)):
        return None
    return float(1.0 - np.nanmax(r))


class _Context:
    """What every candidate of one task shares (built once per task and process)."""

    def __init__(self, task_data: dict, catalog=None):
        from ._task import TaskDocument, task_catalog

        self.task = TaskDocument.model_validate(task_data)
        self.key = task_key(task_data)
        self.catalog = catalog if catalog is not None else task_catalog(self.task, "task")
        self.environment = self.task.environment()
        self.names = self.task.target_names()
        self.targets = []
        for t in self.task.targets:
            pose = t.pose is not None
            self.targets.append((pose, np.asarray(t.pose, dtype=float) if pose else None, t.point, t.tolerance,
                                 t.angle_tolerance))


_CONTEXTS: dict[tuple[int, int], tuple[dict, object, _Context]] = {}


def _context(task_data: dict, catalog=None) -> _Context:
    """The task's context in this process, for this catalog (None: the built-in one with the task's types)."""
    fast = (id(task_data), id(catalog))
    got = _CONTEXTS.get(fast)
    if got is not None and got[0] is task_data and got[1] is catalog:
        return got[2]
    key = (task_key(task_data), id(catalog))
    ctx = _TASKS.get(key)
    if ctx is None or (catalog is not None and ctx.catalog is not catalog):
        if len(_TASKS) > 16:
            _TASKS.clear()
        ctx = _TASKS[key] = _Context(task_data, catalog)
    if len(_CONTEXTS) > 64:
        _CONTEXTS.clear()
    _CONTEXTS[fast] = (task_data, catalog, ctx)  # both kept, so their ids are not reused meanwhile
    return ctx


def end_effector_links(design) -> list[str]:
    """``metrics(design)["end_effectors"]`` without building the graph: leaf links other than a root link
    (a link with at most one joint, a self-connection counting twice), plus tool links; by label number."""
    from ..model._parts import LinkRef

    lay = design.layout
    degree: dict[LinkRef, int] = {}
    for jr in lay.joints:
        if jr.kind == "internal":
            t = design.type_of(jr.module)
            js = t.joints[jr.index]
            ends = (LinkRef(jr.module, t.link_index(js.parent)), LinkRef(jr.module, t.link_index(js.child)))
        else:
            c = design.connections[jr.index]
            ends = tuple(LinkRef(e.module, design.type_of(e.module).link_index(design.type_of(e.module).port(e.port).link))
                         for e in (c.a, c.b))
        for e in ends:
            degree[e] = degree.get(e, 0) + 1
    roots = {LinkRef(r, 0) for r, _ in design.roots}
    out = []
    for link in lay.links:
        leaf = degree.get(link, 0) <= 1 and link not in roots
        if leaf or design.type_of(link.module).links[link.index].end_effector:
            out.append(lay.link_labels[link])
    return sorted(out, key=lambda x: int(x[1:]))


def evaluate(candidate: dict, task_data: dict, *, should_stop: Callable[[], bool] | None = None,
             catalog=None) -> dict:
    """The record of one candidate: ``{"hash", "modules", "types", "task", "design",
    "targets": [...], "score": {...}}`` (JSON-ready). The candidate's design is, by preference, the
    ``Design`` under ``candidate["_design"]``, else built from the enumeration's labelled tree (``types``,
    ``conns``) with ``catalog`` (default: the built-in one with the task's own types), at the task's base
    and in its environment, else read from its document ``candidate["design"]``; all three are the same
    design. ``should_stop()`` is asked between IK starts: true raises ``Stopped`` (no record)."""
    from ..formats import parse_design_document
    from ..model import model_of
    from ..motion import solve_ik
    from ..motion._ik import TreeSolver
    from ..physics import collision_model_of

    ctx = _context(task_data, catalog)
    task = ctx.task
    design = candidate.get("_design")
    if design is None and "conns" in candidate:  # the enumeration's labelled tree (what workers get)
        from ._enumerate import assembly_design

        design = assembly_design(candidate["types"], candidate["conns"], ctx.catalog, task.base)
        if ctx.environment is not None:
            design = design.with_environment(ctx.environment)
    if design is None:
        design = parse_design_document(candidate["design"], f"candidate {candidate['hash']}", ctx.catalog)
    model = model_of(design)
    labels = list(model.labels)
    ee = [labels.index(x) for x in end_effector_links(design)]
    bounds = {link: reach_bound(model, link) for link in ee}
    solvers: dict = {}
    home = np.zeros(model.n_axes)
    cm = None
    lo, hi = model.limits[:, 0], model.limits[:, 1]
    names = ctx.names
    seed_base = int(candidate["hash"], 16) % (2**63)
    records = []
    qs = []
    for ti, (pose, T, p, tolerance, angle_tolerance) in enumerate(ctx.targets):
        rec = {"target": names[ti], "reached": False, "link": None, "q": None, "position_error_m": None,
               "rotation_error_rad": None, "manipulability": None, "attempts": 0, "why": ""}
        best_err = math.inf
        starts = None
        R_t = np.ascontiguousarray(T[:3, :3]) if pose else None
        reasons = []
        for link in ee:
            anchor, bound = bounds[link]
            far = float(np.linalg.norm(p - anchor))
            if far > bound + tolerance:
                reasons.append(f"{labels[link]} reaches at most {bound:.4f} m from the base, the target is {far:.4f} m")
                continue
            solver = solvers.get(link)
            if solver is None:
                solver = solvers[link] = TreeSolver(model, link)
            for k in range(task.ik.seeds):
                if should_stop is not None and should_stop():
                    raise Stopped
                if k == 0:
                    q0 = home
                else:
                    if starts is None:  # drawn when first needed: the home pose reaches most targets it can
                        starts = random_starts(seed_base, ti, task.ik.seed, lo, hi, task.ik.seeds - 1)
                    q0 = starts[k - 1]
                rec["attempts"] += 1
                if solver.usable:
                    q = solver.solve(q0, R_t, p, position_only=not pose, tol_pos=0.1 * tolerance,
                                     tol_rot=0.1 * angle_tolerance, max_iter=task.ik.max_iter)
                else:
                    q = solve_ik(model, q0, link, T if pose else p, position_only=not pose,
                                 tol_pos=0.1 * tolerance, tol_rot=0.1 * angle_tolerance,
                                 max_iter=task.ik.max_iter).q
                inside = bool(np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9))
                poses = model.fk(q)  # the candidate's own FK decides, not the solver's flag
                e_p = float(np.linalg.norm(poses[link][:3, 3] - p))
                e_r = float(np.linalg.norm(_se3.log_rotation(T[:3, :3] @ poses[link][:3, :3].T))) if pose else None
                ok = inside and e_p <= tolerance and (not pose or e_r <= angle_tolerance)
                err = e_p + (e_r or 0.0) * 0.1
                if ok and task.collision_free:
                    if cm is None:
                        cm = collision_model_of(design)
                    if cm.any_contact(poses):
                        ok = False
                        reasons.append(f"{labels[link]}: a pose that reaches it collides")
                if ok or err < best_err:
                    best_err = err
                    rec.update(link=labels[link], q=dict(zip(model.axis_names, map(float, q))), position_error_m=e_p,
                               rotation_error_rad=e_r)
                if ok:
                    rec["reached"] = True
                    rec["manipulability"] = _manipulability(model, q, link, pose)
                    qs.append(q)
                    break
            if rec["reached"]:
                break
        if not rec["reached"]:
            rec["why"] = "; ".join(dict.fromkeys(reasons)) or f"no IK start reached it within {tolerance} m"
        records.append(rec)
    reached = [r for r in records if r["reached"]]
    moves = _moves(design, task, records) if task.moves else None
    margins = [m for m in (_torque_margin(design, q) for q in qs) if m is not None] if qs else []
    score = {
        "feasible": len(reached) == len(records),
        "reached": len(reached),
        "modules": len(design.modules),
        "min_manipulability": min((r["manipulability"] for r in reached), default=None),
        "torque_margin": min(margins) if len(margins) == len(qs) and margins else None,
        "moves_failed": None if moves is None else sum(not m["feasible"] for m in moves),
        "move_peak_fraction": None if moves is None else max(
            (m["max_peak_fraction"] for m in moves if m["max_peak_fraction"] is not None), default=None),
        "residual_m": float(sum(r["position_error_m"] for r in records if r["position_error_m"] is not None)
                            + sum(1.0 for r in records if r["position_error_m"] is None)),
    }
    counts: dict[str, int] = {}
    for m in design.modules:
        counts[m.type] = counts.get(m.type, 0) + 1
    return {"hash": candidate["hash"], "modules": len(design.modules), "types": dict(sorted(counts.items())),
            "task": ctx.key, "design": candidate.get("design"), "targets": records, "score": score,
            **({} if moves is None else {"moves": moves})}


def _moves(design, task, records) -> list[dict]:
    """Each of the task's moves planned between the poses that reach its two
    targets (designer.motion._plan.plan_move: collision-free, timed within the
    servos' limits, RNEA torques); a move whose targets were not reached is
    not feasible."""
    from ..motion._plan import MotionError, plan_move

    by_name = {r["target"]: r for r in records}
    axes = list(design.layout.axis_names)
    out = []
    for a, b in task.moves:
        ra, rb = by_name[a], by_name[b]
        rec = {"from": a, "to": b, "feasible": False, "message": "", "duration_s": None, "max_peak_fraction": None}
        if not (ra["reached"] and rb["reached"]):
            rec["message"] = f"not planned: {', '.join(n for n, r in ((a, ra), (b, rb)) if not r['reached'])} not reached"
        else:
            qa = np.array([ra["q"][n] for n in axes])
            qb = np.array([rb["q"][n] for n in axes])
            try:
                mo = plan_move(design, qa, qb, time_limit=5.0, seed=0)
                rep = mo.report()
                rec.update(feasible=rep["feasible"], message=rep["message"], duration_s=rep["duration_s"],
                           max_peak_fraction=rep["max_peak_fraction"])
            except MotionError as e:
                rec["message"] = f"infeasible: {e}"
        out.append(rec)
    return out


def random_starts(seed_base: int, target: int, seed: int, lo: np.ndarray, hi: np.ndarray, n: int) -> np.ndarray:
    """The IK's random starts for one target: ``n`` rows uniform within the limits, from the generator
    seeded by (candidate hash, target index, task seed). The same numbers as ``n`` calls of
    ``default_rng([...]).uniform(lo, hi)`` (numpy draws low + (high - low) * next_double, row after row),
    without their per-call broadcasting cost."""
    u = np.random.default_rng([seed_base, target, seed]).random((n, lo.shape[0]))
    return lo + (hi - lo) * u


class Stopped(Exception):
    """Raised by ``evaluate`` when its ``should_stop()`` says so."""


def evaluate_batch(candidates: list[dict], data: dict) -> bytes:
    """What a Dask task runs: candidates (hash, modules, types, conns: no design document either way),
    one record each, without the design document (the driver has it: ``with_design`` puts it back),
    and the CPU seconds they took here, as one pickle (``unpack_batch`` reads it). ``data`` is
    ``{"task": task_data, "catalog": Catalog}``, sent to each worker once.

    One pickle, not the list: Dask serializes a list element by element (a header and frames each). The
    seconds are this thread's CPU time, so the driver sizes the next batches from what the work costs, not
    from a wall time that includes the wait in the queue and a busy machine."""
    import time

    t0 = time.thread_time()
    out = []
    for c in candidates:
        rec = evaluate(c, data["task"], catalog=data["catalog"])
        del rec["design"]
        out.append(rec)
    return pickle.dumps((out, time.thread_time() - t0), protocol=pickle.HIGHEST_PROTOCOL)


def unpack_batch(packed: bytes) -> tuple[list[dict], float]:
    """The records of an ``evaluate_batch`` result, and the CPU seconds the worker spent on them."""
    return pickle.loads(packed)


def with_design(record: dict, candidate: dict) -> dict:
    """A record from ``evaluate_batch`` with its design document, in ``evaluate``'s key order."""
    out = {}
    for k, v in record.items():
        out[k] = v
        if k == "task":
            out["design"] = candidate["design"]
    return out


def rank_key(record: dict, objective) -> tuple:
    """Sort key: candidates reaching every target first, then more targets, then fewer infeasible moves
    (a task's ``moves``), then the objective in order, then the smaller peak torque fraction along the
    moves, then the smaller residual, then the hash (a total order)."""
    s = record["score"]
    key: list = [0 if s["feasible"] else 1, -s["reached"], s.get("moves_failed") or 0]
    for o in objective:
        if o == "modules":
            key.append(s["modules"])
        elif o == "manipulability":
            key.append(-(s["min_manipulability"] or 0.0))
        elif o == "torque_margin":
            key.append(-s["torque_margin"] if s["torque_margin"] is not None else math.inf)
    peak = s.get("move_peak_fraction")
    return tuple(key) + (math.inf if peak is None and s.get("moves_failed") is not None else (peak or 0.0),
                         s["residual_m"], record["hash"])
