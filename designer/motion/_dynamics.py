"""Inverse dynamics of a design: the recursive Newton-Euler algorithm (RNEA)
over its compiled KinematicModel, trees and closed chains (docs/motion.md).

Every quantity is a spatial vector in world coordinates (Featherstone's
"ground coordinates"): a twist ``V = (w, v)`` with ``v`` the velocity of
the body-fixed point at the world origin (the ordering and sign of the
project's screws, ``v = -w x q``), a wrench ``F = (n, f)`` with the moment
``n`` about the world origin. The world screw ``S_a`` of every axis (a
column of the space Jacobian) comes from the FK walk
(designer.kinematics._kernels.walk); the kernel (``_rnea_kernel.rnea``,
compiled and cached as the FK kernels are) then runs, per configuration,

forward, links in topological order (an internal joint of k axes is one
link whose k frames in between are massless)::

    V_i = V_parent + sum_a S_a qd_a
    A_i = A_parent + sum_a (S_a qdd_a + V_before_a x S_a qd_a)

where ``V_before_a`` is the twist of the frame axis ``a`` is fixed in (the
parent's plus the link's earlier axes), and the root's acceleration is
``(0, 0, 0, 0, 0, g)``: gravity as an upward acceleration of the world;

each link's net wrench ``f_i = I_i A_i + V_i x* (I_i V_i)`` with ``I_i``
its spatial inertia about the world origin (mass, centre of mass and
rotational inertia of the catalog link and its payload, ``link_inertial``);

backward, children before parents: ``F_i = f_i + sum F_children`` and
``tau_a = S_a . F_i`` for every axis on link ``i``.

With zero velocity and acceleration this is the generalized gravity of
designer.physics._statics (the same sign as pinocchio's ``rnea`` and
MuJoCo's ``mj_inverse`` without contacts).

Closed chains. A loop cut at a chord constrains ``A qd = 0`` (and
``A qdd + Adot qd = 0``); the equations of motion hold with any
``tau = tau_tree - A^T lambda`` (lambda the wrench the closed connector
carries). As for statics, the least-norm choice is

    tau = (I - A^+ A) tau_tree,

computed with statics' constraint Jacobian and projection (``_least_norm``).
``(q, qd, qdd)`` should be consistent with the loops (a path projected onto
the closure is).
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics._model import joint_array, kernel_array
from ..model import Design, model_of
from ..physics._statics import (
    STANDARD_GRAVITY,
    _least_norm,
    _mass_model,
    _world_screws,
    constraint_jacobian_from_screws,
    link_inertial,
)

__all__ = ["inverse_dynamics", "inverse_dynamics_batch"]


class _Inertias:
    """Per model link: mass, centre of mass (link frame), rotational inertia
    about the centre of mass (link frame); zeros for a massless link."""

    def __init__(self, design: Design):
        model = model_of(design)
        n = model.n_links
        self.mass = np.zeros(n)
        self.com = np.zeros((n, 3))
        self.inertia = np.zeros((n, 3, 3))
        for i, ref in enumerate(model.links):
            got = link_inertial(design.type_of(ref.module).links[ref.index])
            if got is not None:
                self.mass[i], self.com[i], self.inertia[i] = got
        self.mass, self.com, self.inertia = (kernel_array(a) for a in (self.mass, self.com, self.inertia))


def _inertias(design: Design) -> _Inertias:
    got = design.__dict__.get("_inertias")
    if got is None:
        got = design.__dict__["_inertias"] = _Inertias(design)
    return got


_KERNEL = None


def _rnea_kernel():
    """designer.motion._rnea_kernel.rnea, imported on first use (it imports
    numba: ``designer.core`` and the commands without dynamics need not pay)."""
    global _KERNEL
    if _KERNEL is None:
        from ._rnea_kernel import rnea

        _KERNEL = rnea
    return _KERNEL


# --------------------------------------------------------------------- API
def inverse_dynamics_batch(design: Design, Q, Qd, Qdd, *, g: float = STANDARD_GRAVITY,
                           loops: bool = True) -> np.ndarray:
    """The torques (N m; N for a prismatic axis) that move the design
    through (q, qd, qdd): Q, Qd, Qdd (..., n_axes) -> (..., n_axes), in
    ``design.layout.axis_names`` order. ``loops=False`` gives the tree's
    torques (pinocchio's ``rnea`` on the exported URDF) even where loops
    through joints share the load; with loops, the least-norm torques
    (module docstring)."""
    model = model_of(design)
    n = model.n_axes
    Q, Qd, Qdd = (joint_array(x, n) for x in (Q, Qd, Qdd))
    batch = np.broadcast_shapes(Q.shape, Qd.shape, Qdd.shape)[:-1]
    B = math.prod(batch)
    Q, Qd, Qdd = (kernel_array(np.broadcast_to(x, batch + (n,)).reshape(B, n)) for x in (Q, Qd, Qdd))
    tau = np.zeros((B, n))
    if n and B:
        mm = _mass_model(design)
        inert = _inertias(design)
        prog = model._program
        poses = model.fk(Q)
        S = _world_screws(model, Q, poses, mm.screw_links)
        _rnea_kernel()(poses, S, Qd, Qdd, prog.parent, prog.lo, prog.axis, inert.mass, inert.com, inert.inertia,
             float(g), tau)
        if loops and mm.chord_ends:
            Ac = constraint_jacobian_from_screws(mm, S)
            if np.any(Ac):
                tau = _least_norm(Ac, tau)
    return tau.reshape(batch + (n,))


def inverse_dynamics(design: Design, q=None, qd=None, qdd=None, *, g: float = STANDARD_GRAVITY,
                     loops: bool = True) -> np.ndarray:
    """RNEA torques at one (q, qd, qdd) (defaults: the design's values, at
    rest); see :func:`inverse_dynamics_batch`."""
    n = model_of(design).n_axes
    q = design.q_vector() if q is None else q
    qd = np.zeros(n) if qd is None else qd
    qdd = np.zeros(n) if qdd is None else qdd
    return inverse_dynamics_batch(design, q, qd, qdd, g=g, loops=loops)
