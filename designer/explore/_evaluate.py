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
from typing import Any

import numpy as np

from ..geometry import _se3

_TASKS: dict[str, Any] = {}


def task_key(task_data: dict) -> str:
    return hashlib.sha256(json.dumps(task_data, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


def _task(task_data: dict):
    from ._task import TaskDocument

    key = task_key(task_data)
    t = _TASKS.get(key)
    if t is None:
        t = _TASKS[key] = TaskDocument.model_validate(task_data)
    return t


def reach_bound(model, link: int) -> tuple[np.ndarray, float]:
    """(anchor, B): the world point the bound is about (the root link's origin)
    and the largest distance link ``link``'s origin can be from it."""
    from ..kinematics import tree_path

    path = tree_path(model, link)
    root = path[0]
    anchor = (model.pre[root] @ model.post[root])[:3, 3]
    pivot = np.zeros(3)  # in the current link's frame
    total = 0.0
    for j in path[1:]:
        pre, post = model.pre[j], model.post[j]
        r = (_se3.inv(pre) @ np.append(pivot, 1.0))[:3]  # the pivot in the frame the screws are given in
        B = 0.0
        moved = False
        for k, a in enumerate(model.qidx[j]):
            if a < 0:
                continue
            moved = True
            S = model.screws[j, k]
            w, v = S[:3], S[3:]
            if np.linalg.norm(w) > 1e-12:
                c = np.cross(w, v) / float(w @ w)  # the point of the axis nearest the origin
                B += float(np.linalg.norm(c - r))
                r = c
            else:
                lo, hi = model.limits[a]
                B += float(max(abs(lo), abs(hi)) * np.linalg.norm(v))
        z = post[:3, 3]
        if moved:
            total += B + float(np.linalg.norm(z - r))
            pivot = np.zeros(3)
        else:
            pivot = (_se3.inv(pre @ post) @ np.append(pivot, 1.0))[:3]
    total += float(np.linalg.norm(pivot))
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


def evaluate(candidate: dict, task_data: dict) -> dict:
    """The record of one candidate: ``{"hash", "modules", "types", "task", "design",
    "targets": [...], "score": {...}}`` (JSON-ready)."""
    from ..formats import parse_design_document
    from ..graph import metrics
    from ..model import model_of
    from ..motion import solve_ik
    from ..physics import collision_model_of
    from ._task import task_catalog

    task = _task(task_data)
    cat = task_catalog(task, "task")
    design = parse_design_document(candidate["design"], f"candidate {candidate['hash']}", cat)
    model = model_of(design)
    labels = list(model.labels)
    ee = [labels.index(x) for x in metrics(design, pattern_budget=0)["end_effectors"]]
    cm = collision_model_of(design) if task.collision_free else None
    lo, hi = model.limits[:, 0], model.limits[:, 1]
    names = task.target_names()
    seed_base = int(candidate["hash"], 16) % (2**63)
    records = []
    qs = []
    for ti, target in enumerate(task.targets):
        pose = target.pose is not None
        T = np.asarray(target.pose, dtype=float) if pose else None
        p = target.point
        rec = {"target": names[ti], "reached": False, "link": None, "q": None, "position_error_m": None,
               "rotation_error_rad": None, "manipulability": None, "attempts": 0, "why": ""}
        best_err = math.inf
        rng = np.random.default_rng([seed_base, ti, task.ik.seed])
        starts = [np.zeros(model.n_axes)] + [rng.uniform(lo, hi) for _ in range(task.ik.seeds - 1)]
        reasons = []
        for link in ee:
            anchor, bound = reach_bound(model, link)
            far = float(np.linalg.norm(p - anchor))
            if far > bound + target.tolerance:
                reasons.append(f"{labels[link]} reaches at most {bound:.4f} m from the base, the target is {far:.4f} m")
                continue
            for q0 in starts:
                rec["attempts"] += 1
                res = solve_ik(model, q0, link, T if pose else p, position_only=not pose,
                               tol_pos=0.1 * target.tolerance, tol_rot=0.1 * target.angle_tolerance,
                               max_iter=task.ik.max_iter)
                q = res.q
                inside = bool(np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9))
                poses = model.fk(q)  # the candidate's own FK decides, not the solver's flag
                e_p = float(np.linalg.norm(poses[link][:3, 3] - p))
                e_r = float(np.linalg.norm(_se3.log_rotation(T[:3, :3] @ poses[link][:3, :3].T))) if pose else None
                ok = inside and e_p <= target.tolerance and (not pose or e_r <= target.angle_tolerance)
                err = e_p + (e_r or 0.0) * 0.1
                if ok and cm is not None and cm.any_contact(poses):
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
            rec["why"] = "; ".join(dict.fromkeys(reasons)) or f"no IK start reached it within {target.tolerance} m"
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
            "task": task_key(task_data), "design": candidate["design"], "targets": records, "score": score,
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


def evaluate_batch(candidates: list[dict], task_data: dict) -> list[dict]:
    """What a Dask task runs: a few candidates, one record each."""
    return [evaluate(c, task_data) for c in candidates]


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
