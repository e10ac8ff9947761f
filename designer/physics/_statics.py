"""Statics of a design: gravity torques, load ratios, the worst case over the
workspace (docs/physics.md, "Statics").

Every molecule's root link is welded to the world at its ``T_world_root``;
gravity pulls along -z of the world with ``g`` (default 9.81 m/s^2). Each
link carries its type's mass at its centre of mass plus its payload (a point
mass); links whose type gives no mass are massless.

Generalized gravity. The potential energy is ``V(q) = g sum_i m_i z_i(q)``
over the point masses; the torque each actuator must apply to hold the pose
is ``G(q) = dV/dq`` (pinocchio's ``computeGeneralizedGravity``, MuJoCo's
``qfrc_bias`` at zero velocity). With the world screw ``S_a = (w_a, v_a)``
of axis ``a`` (a column of the space Jacobian) a point p moves at
``v_a + w_a x p`` per unit of ``q_a``, so

    G_a = g * (M_a * v_a,z + (w_a x c_a)_z)

where ``M_a`` is the mass the axis moves (its link's subtree) and ``c_a``
the first moment ``sum m_i p_i`` of that subtree, in the world. One FK, one
walk for the world screws and one pass up the tree per pose: batched over
any number of poses.

Closed chains. A loop cut at a connection (a chord of the model) between
links a and b constrains their space twists to be equal: ``A qdot = 0`` with
``A = J_a - J_b`` (space Jacobians, 6 rows per chord; zero for a loop of
rigid links). Any ``tau = G - A^T lambda`` holds the pose (``lambda`` is the
wrench the closed connector carries); the least-norm choice is the
projection of G onto the null space of A,

    tau = (I - A^+ A) G,   lambda = (A^T)^+ G.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import tol
from ..kinematics._model import _kernels, joint_array
from ..model import Design, model_of

__all__ = ["STANDARD_GRAVITY", "axis_efforts", "constraint_jacobian", "gravity_torques", "gravity_torques_batch",
           "link_inertial", "load_ratios", "statics_summary", "total_mass", "worst_load"]

STANDARD_GRAVITY = 9.81  # m/s^2, pinocchio's and MuJoCo's default
RANK_RTOL = 1e-10  # singular values of the loop constraint Jacobian below this (relative) count as zero


# ------------------------------------------------------------- mass model
def link_inertial(spec) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(mass, com, inertia about the com) of a catalog link with its payload
    (a point mass), in the link frame; None for a massless link. The
    inertia of the two about their joint com follows by the parallel axis
    theorem (what the URDF and MJCF exports write)."""
    parts = []
    if spec.mass is not None:
        parts.append((float(spec.mass), np.asarray(spec.com, dtype=float), spec.inertia_matrix))
    if spec.payload is not None:
        parts.append((float(spec.payload.mass), np.asarray(spec.payload.com, dtype=float), np.zeros((3, 3))))
    m = sum(p[0] for p in parts)
    if not parts or m <= 0.0:
        return None
    com = sum(p[0] * p[1] for p in parts) / m
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in parts:
        d = ci - com
        inertia += Ii + mi * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return m, com, inertia


class _MassModel:
    """Per model link: total mass (link plus payload) and its first moment
    in the link frame; the axes each link owns; subtree masks; efforts."""

    def __init__(self, design: Design):
        model = model_of(design)
        n = model.n_links
        self.mass = np.zeros(n)
        self.first = np.zeros((n, 3))  # sum m * com, link frame
        for i, ref in enumerate(model.links):
            spec = design.type_of(ref.module).links[ref.index]
            if spec.mass is not None:
                self.mass[i] += spec.mass
                self.first[i] += spec.mass * np.asarray(spec.com, dtype=float)
            if spec.payload is not None:
                self.mass[i] += spec.payload.mass
                self.first[i] += spec.payload.mass * np.asarray(spec.payload.com, dtype=float)
        self.total = float(self.mass.sum())
        # The link whose relative transform holds each axis' exponential.
        self.axis_link = np.full(model.n_axes, -1, dtype=np.int64)
        for i in range(n):
            for a in model.qidx[i]:
                if a >= 0:
                    self.axis_link[a] = i
        # in_subtree[i, j]: link j is link i or below it.
        sub = np.eye(n, dtype=bool)
        for j in range(n - 1, -1, -1):  # children after parents: fold each row into its parent's
            p = int(model.parent[j])
            if p >= 0:
                sub[p] |= sub[j]
        self.parent = model.parent.tolist()
        self.fold_order = [j for j in range(n - 1, -1, -1) if model.parent[j] >= 0]
        # on_path[i, a]: axis a is on the root-to-link-i path (its space Jacobian column is non-zero).
        self.on_path = sub[self.axis_link].T if model.n_axes else np.zeros((n, 0), dtype=bool)
        self.screw_links = np.array([i for i in range(n) if (model.qidx[i] >= 0).any()], dtype=np.int64)
        eff = np.full(model.n_axes, np.nan)
        for m in design.modules:
            eff[design.layout.axis_slices[m.id]] = design.catalog[m.type].axis_efforts
        self.effort = eff
        self.chord_ends = [(c.link_a, c.link_b) for c in model.chords]


def _mass_model(design: Design) -> _MassModel:
    mm = design.__dict__.get("_mass_model")
    if mm is None:
        mm = design.__dict__["_mass_model"] = _MassModel(design)
    return mm


def total_mass(design: Design) -> float:
    """Mass of the design (kg): every link's mass plus its payload."""
    return _mass_model(design).total


def axis_efforts(design: Design) -> np.ndarray:
    """Each axis' torque limit (N m; N for prismatic), NaN where the type gives none."""
    return _mass_model(design).effort.copy()


# -------------------------------------------------------------- kernels
def _world_screws(model, Q: np.ndarray, poses: np.ndarray, links: np.ndarray) -> np.ndarray:
    """World screws (w, v) of every axis: (B, 6, n_axes), the columns of the
    space Jacobians, from the compiled walk over the links that carry axes."""
    B = Q.shape[0]
    S = np.zeros((B, 6, model.n_axes))
    if links.size and B:
        _kernels(model.n_links).walk(np.ascontiguousarray(Q), links, False, *model._program, np.ascontiguousarray(poses), S)
    return S


def _statics_batch(design: Design, Q: np.ndarray, g: float, poses: np.ndarray | None = None):
    """(tau, G, poses) for poses Q (B, n_axes): tau the least-norm holding
    torques (G itself without loops through joints)."""
    model = model_of(design)
    mm = _mass_model(design)
    B = Q.shape[0]
    if poses is None:
        poses = model.fk(Q)
    if model.n_axes == 0:
        z = np.zeros((B, 0))
        return z, z, poses
    S = _world_screws(model, Q, poses, mm.screw_links)
    R, t = poses[..., :3, :3], poses[..., :3, 3]
    s = np.einsum("bnij,nj->bni", R, mm.first) + mm.mass[None, :, None] * t  # world first moments (B, n, 3)
    M_sub, s_sub = mm.mass.copy(), s
    for j in mm.fold_order:  # children before parents: each subtree's sums into its parent's
        p = mm.parent[j]
        M_sub[p] += M_sub[j]
        s_sub[:, p] += s_sub[:, j]
    al = mm.axis_link
    Ga = g * (M_sub[al][None, :] * S[:, 5, :] + S[:, 0, :] * s_sub[:, al, 1] - S[:, 1, :] * s_sub[:, al, 0])
    tau = Ga
    if mm.chord_ends:
        A = constraint_jacobian_from_screws(mm, S)
        if np.any(A):
            tau = _least_norm(A, Ga)
    return tau, Ga, poses


def constraint_jacobian_from_screws(mm: _MassModel, S: np.ndarray) -> np.ndarray:
    """(B, 6 * chords, n_axes): rows J_a - J_b of each chord (space Jacobians)."""
    rows = []
    for a, b in mm.chord_ends:
        mask = mm.on_path[a].astype(float) - mm.on_path[b].astype(float)
        rows.append(S * mask[None, None, :])
    return np.concatenate(rows, axis=1)


def _least_norm(A: np.ndarray, Gv: np.ndarray) -> np.ndarray:
    """G minus its projection onto the row space of A (per batch item)."""
    _, sv, Vt = np.linalg.svd(A, full_matrices=False)  # A = U diag(sv) Vt
    keep = sv > RANK_RTOL * np.maximum(sv[:, :1], np.finfo(float).tiny)
    V = Vt * keep[:, :, None]  # rows of Vt that span the row space
    return Gv - np.einsum("bkn,bk->bn", V, np.einsum("bkn,bn->bk", V, Gv))


def constraint_jacobian(design: Design, q=None) -> np.ndarray:
    """The loop constraint Jacobian A (6 rows per chord, n_axes columns) at q:
    A qdot = 0 keeps every loop closed. Zero rows for loops of rigid links."""
    model = model_of(design)
    mm = _mass_model(design)
    q = design.q_vector() if q is None else joint_array(q, model.n_axes)
    Q = np.atleast_2d(q).reshape(-1, model.n_axes)
    if not mm.chord_ends:
        return np.zeros(q.shape[:-1] + (0, model.n_axes))
    A = constraint_jacobian_from_screws(mm, _world_screws(model, Q, model.fk(Q), mm.screw_links))
    return A.reshape(q.shape[:-1] + A.shape[1:])


# ------------------------------------------------------------------ API
def gravity_torques_batch(design: Design, Q, *, g: float = STANDARD_GRAVITY, loops: bool = True) -> np.ndarray:
    """gravity_torques for many poses: Q (..., n_axes) -> (..., n_axes).
    ``loops=False`` gives the tree's generalized gravity G even where loops
    through joints would share the load."""
    model = model_of(design)
    Q = joint_array(Q, model.n_axes)
    batch = Q.shape[:-1]
    flat = np.ascontiguousarray(Q.reshape(math.prod(batch), model.n_axes))
    tau, Gv, _ = _statics_batch(design, flat, float(g))
    return (tau if loops else Gv).reshape(batch + (model.n_axes,))


def gravity_torques(design: Design, q=None, *, g: float = STANDARD_GRAVITY, loops: bool = True) -> np.ndarray:
    """The torque (N m; N for a prismatic axis) each actuator must apply to
    hold the design at q (default: its own values) against gravity, one per
    axis in ``design.layout.axis_names`` order.

    Without loops through joints this is the generalized gravity vector
    ``G(q) = dV/dq`` (same sign as pinocchio's computeGeneralizedGravity and
    MuJoCo's qfrc_bias at zero velocity). With them, the least-norm torques
    ``(I - A^+ A) G`` that hold the pose while the closed connectors carry
    the rest (module docstring); ``loops=False`` returns G itself. q should
    close the loops (the design's own values do)."""
    model = model_of(design)
    q = design.q_vector() if q is None else joint_array(q, model.n_axes)
    if q.ndim != 1:
        return gravity_torques_batch(design, q, g=g, loops=loops)
    return gravity_torques_batch(design, q[None], g=g, loops=loops)[0]


def load_ratios(design: Design, q=None, *, g: float = STANDARD_GRAVITY) -> np.ndarray:
    """|tau| / effort per axis at q (tau from :func:`gravity_torques`), NaN
    where the type gives no effort. Above 1 the actuator cannot hold the pose."""
    return np.abs(gravity_torques(design, q, g=g)) / _mass_model(design).effort


def _loop_axes(model) -> np.ndarray:
    return np.array(sorted({a for c in model.chords if not c.rigid for a in c.axes}), dtype=np.int64)


def worst_load(design: Design, samples: int, rng=None, q_base=None, collision_free: bool = False, *,
               g: float = STANDARD_GRAVITY, batch: int = 2048) -> dict:
    """The largest load ratio |tau| / effort over ``samples`` random poses
    within the joint limits, with the axis and the pose that give it.

    Poses are drawn as ``sample_workspace`` draws them (``loops="hold"``):
    every axis uniformly within its limits, except the axes on loops through
    joints, which keep their ``q_base`` values (default: the design's own,
    which close the loops), so every sample is as closed as ``q_base``.
    ``collision_free=True`` skips samples at which links interpenetrate
    (the collision model of designer.physics; counted in ``n_colliding``). Random sampling finds the
    worst case from below: the true maximum can only be larger.

    Returns (JSON-friendly) ``{"max_load_ratio", "axis", "torque_nm",
    "pose" (axis name -> rad), "per_axis" (axis -> largest ratio, None
    without effort), "n_samples", "n_evaluated", "n_colliding" (None if not
    checked), "sampled_axes", "held_axes"}``; ``max_load_ratio``, ``axis``
    and ``pose`` are None when no axis gives an effort or no sample is left.
    """
    model = model_of(design)
    mm = _mass_model(design)
    samples = int(samples)
    if samples < 0 or batch < 1:
        raise ValueError("samples must be >= 0 and batch >= 1")
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    q_base = design.q_vector() if q_base is None else joint_array(q_base, model.n_axes).astype(float)
    if q_base.shape != (model.n_axes,):
        raise ValueError(f"q_base must have shape ({model.n_axes},), got {q_base.shape}")
    held = _loop_axes(model)
    chords = [c for c in model.chords if not c.rigid]
    if chords:
        err = float(np.linalg.norm(model.closure_residual(model.fk(q_base), chords)))
        if err > 10 * tol.closure:
            raise ValueError(f"q_base does not close the design's loops (residual {err:.3g}); close them first "
                             "(Design.set_joint_values does)")
    axes = np.setdiff1d(np.arange(model.n_axes), held)
    lo, hi = model.limits[:, 0], model.limits[:, 1]
    has_effort = ~np.isnan(mm.effort)
    cm = None
    if collision_free:
        from ._collision import collision_model_of

        cm = collision_model_of(design)
    best = (-np.inf, -1, None, 0.0)  # ratio, axis, q, tau
    per_axis = np.full(model.n_axes, -np.inf)
    colliding = evaluated = 0
    done = 0
    while done < samples:
        m = min(batch, samples - done)
        done += m
        Q = np.broadcast_to(q_base, (m, model.n_axes)).copy()
        Q[:, axes] = gen.uniform(lo[axes], hi[axes], size=(m, axes.size))
        poses = model.fk(Q)
        if cm is not None:
            hit = getattr(cm, "any_contact", None) or (lambda T: bool(cm.contacts(T)))
            free = np.array([not hit(T) for T in poses], dtype=bool)
            colliding += int((~free).sum())
            Q, poses = Q[free], poses[free]
        if not Q.shape[0]:
            continue
        evaluated += Q.shape[0]
        tau, _, _ = _statics_batch(design, np.ascontiguousarray(Q), float(g), poses)
        if not has_effort.any():
            continue
        ratio = np.where(has_effort, np.abs(tau) / np.where(has_effort, mm.effort, 1.0), -np.inf)
        per_axis = np.maximum(per_axis, ratio.max(axis=0))
        k = int(np.argmax(ratio))
        b, a = divmod(k, model.n_axes)
        if ratio[b, a] > best[0]:
            best = (float(ratio[b, a]), a, Q[b].copy(), float(tau[b, a]))
    names = model.axis_names
    found = best[1] >= 0
    return {
        "max_load_ratio": best[0] if found else None,
        "axis": names[best[1]] if found else None,
        "torque_nm": best[3] if found else None,
        "pose": {n: float(v) for n, v in zip(names, best[2])} if found else None,
        "per_axis": {n: (float(per_axis[i]) if has_effort[i] and np.isfinite(per_axis[i]) else None)
                     for i, n in enumerate(names)},
        "n_samples": samples,
        "n_evaluated": evaluated,
        "n_colliding": colliding if collision_free else None,
        "sampled_axes": [names[a] for a in axes],
        "held_axes": [names[a] for a in held],
    }


def statics_summary(design: Design, q=None, *, g: float = STANDARD_GRAVITY) -> dict:
    """``{"mass_kg", "gravity_torques" {axis: N m}, "load_ratio" {axis: ratio
    or None}, "worst_axis", "max_load_ratio"}`` at q (default: the design's
    values); JSON-friendly (no NaN: None where a type gives no effort)."""
    model = model_of(design)
    tau = gravity_torques(design, q, g=g)
    eff = _mass_model(design).effort
    ratio = np.abs(tau) / eff
    names = model.axis_names
    ok = ~np.isnan(ratio)
    worst = int(np.argmax(np.where(ok, ratio, -np.inf))) if ok.any() else None
    return {
        "mass_kg": total_mass(design),
        "gravity_torques": {n: float(t) for n, t in zip(names, tau)},
        "load_ratio": {n: (float(r) if ok[i] else None) for i, (n, r) in enumerate(zip(names, ratio))},
        "worst_axis": names[worst] if worst is not None else None,
        "max_load_ratio": float(ratio[worst]) if worst is not None else None,
    }
