"""The honest check of a move's torque bound: MuJoCo tracks it with position servos.

The design's MJCF export (given as text by the caller: designer.formats is
above this package) gets one position servo per axis that has an effort: a
``<general>`` actuator with an affine bias, so its force is
``kp (q_ref - q) + kv (qd_ref - qd)`` (MuJoCo's ``<position>`` with ``kv``
damps the absolute velocity, which would make a servo lag a moving
reference by ``kv qd / kp``), limited to the effort (``forcelimited``); no
feed-forward torque, so the servo must find the torque through its error. The catalogs
give no servo gains, so the gains are a documented default:

- ``kp = effort / SATURATION_ERROR``: the servo gives its full torque at an
  error of 0.05 rad (2.9 deg);
- ``kv = 2 sqrt(kp M_ii)``: critically damped about the axis, with ``M_ii``
  the diagonal of MuJoCo's mass matrix at the start pose (armature included).

The servos first hold the start pose for ``settle`` (1 s: they settle at
the error that balances gravity, as a servo holding a pose does), then
follow the timed samples (linear between them), with gravity, the loops' weld equalities and joint limits; contacts
are off (the planner checked clearance; docked and resting faces touch by
construction). MuJoCo's ``implicitfast`` integrator at ``timestep`` (1 ms).
Reported, over the move (after the hold): the largest and RMS tracking
error per axis, and every actuator whose force reaches its limit
(saturates), with when. ``ok``: none saturates.
"""

from __future__ import annotations

import re

import numpy as np

SATURATION_ERROR = 0.05  # rad (m): error at which a default-gain servo gives its full effort

__all__ = ["SATURATION_ERROR", "track_in_mujoco"]


def _with_servos(xml: str, axes: list[str], efforts: list[float], kp: list[float], kv: list[float]) -> str:
    lines = ["  <actuator>"]
    for a, e, p, v in zip(axes, efforts, kp, kv):
        # force = ctrl - kp q - kv qd, ctrl = kp q_ref + kv qd_ref: kp (q_ref - q) + kv (qd_ref - qd)
        lines.append(f'    <general name="servo_{a}" joint="{a}" gaintype="fixed" gainprm="1" biastype="affine" '
                     f'biasprm="0 {-p:.12g} {-v:.12g}" forcelimited="true" forcerange="{-e:.12g} {e:.12g}"/>')
    lines.append("  </actuator>")
    xml = re.sub(r"\s*<actuator>.*?</actuator>", "", xml, flags=re.S)
    i = xml.rindex("</mujoco>")
    return xml[:i] + "\n".join(lines) + "\n" + xml[i:]


def track_in_mujoco(motion, xml: str, *, timestep: float = 1e-3, settle: float = 1.0) -> dict:
    """Simulate ``motion`` (designer.motion._plan.Motion) on the MJCF ``xml``
    of its design (exported without actuators or with them: they are
    replaced), after holding the start for ``settle`` seconds. Returns ``{"ok", "message", "max_tracking_error_rad",
    "rms_tracking_error_rad", "per_axis" {axis: {"max_error", "rms_error",
    "peak_force", "effort", "saturated_at"}}, "saturated", "kp", "kv",
    "gains"}``."""
    try:
        import mujoco
    except ImportError as e:
        from ._plan import MotionError

        raise MotionError(f"the simulation check needs MuJoCo (pip install mujoco): {e}") from None
    from ..model import model_of

    names = list(model_of(motion.design).axis_names)
    eff = {n: motion.limits[n]["effort"] for n in names}
    servo = [n for n in names if eff[n] is not None]
    base = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(base)
    qadr = {n: int(base.jnt_qposadr[base.joint(n).id]) for n in names}
    vadr = {n: int(base.jnt_dofadr[base.joint(n).id]) for n in names}
    for n, v in zip(names, motion.q[0]):
        data.qpos[qadr[n]] = v
    mujoco.mj_forward(base, data)
    M = np.zeros((base.nv, base.nv))
    try:
        mujoco.mj_fullM(base, data, M)  # MuJoCo 4
    except TypeError:
        mujoco.mj_fullM(base, M, data.qM)  # MuJoCo 3
    kp = [eff[n] / SATURATION_ERROR for n in servo]
    kv = [2.0 * np.sqrt(k * M[vadr[n], vadr[n]]) for k, n in zip(kp, servo)]  # M holds the armature
    m = mujoco.MjModel.from_xml_string(_with_servos(xml, servo, [eff[n] for n in servo], kp, kv))
    m.opt.timestep = timestep
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    d = mujoco.MjData(m)
    qi = np.array([qadr[n] for n in names])
    for n, v in zip(names, motion.q[0]):
        d.qpos[qadr[n]] = v
    act = {n: m.actuator(f"servo_{n}").id for n in servo}
    t_ref, Q, Qd = motion.t, motion.q, motion.qd
    kp_of, kv_of = dict(zip(servo, kp)), dict(zip(servo, kv))
    col = {n: names.index(n) for n in servo}
    mujoco.mj_forward(m, d)
    # Hold the start first: a servo holding a pose sits at the error that balances gravity
    # (started at zero error, the arm would drop and overshoot before the move begins).
    hold = int(np.ceil(settle / timestep))
    hold_peak = np.zeros(len(servo))
    for _ in range(hold):
        for n in servo:
            d.ctrl[act[n]] = kp_of[n] * Q[0, col[n]]
        mujoco.mj_step(m, d)
        hold_peak = np.maximum(hold_peak, [abs(d.actuator_force[act[n]]) for n in servo])
    start = d.time
    steps = int(np.ceil(t_ref[-1] / timestep)) + 1
    err = np.zeros((steps, len(names)))
    force = np.zeros((steps, len(servo)))
    times = np.zeros(steps)
    for k in range(steps):
        t = d.time - start
        for n in servo:
            i = col[n]
            d.ctrl[act[n]] = kp_of[n] * np.interp(t, t_ref, Q[:, i]) + kv_of[n] * np.interp(t, t_ref, Qd[:, i])
        mujoco.mj_step(m, d)
        ref_after = np.array([np.interp(d.time - start, t_ref, Q[:, i]) for i in range(len(names))])
        err[k] = d.qpos[qi] - ref_after
        force[k] = [d.actuator_force[act[n]] for n in servo]
        times[k] = d.time - start
    per, saturated = {}, []
    for i, n in enumerate(names):
        row = {"max_error": float(np.abs(err[:, i]).max()), "rms_error": float(np.sqrt(np.mean(err[:, i] ** 2))),
               "effort": eff[n], "peak_force": None, "saturated_at": None}
        if n in servo:
            j = servo.index(n)
            row["peak_force"] = float(np.abs(force[:, j]).max())
            sat = np.flatnonzero(np.abs(force[:, j]) >= eff[n] * (1 - 1e-6))
            if sat.size:
                row["saturated_at"] = float(times[sat[0]])
                saturated.append(n)
        per[n] = row
    worst = max(per, key=lambda n: per[n]["max_error"]) if per else None
    max_err = per[worst]["max_error"] if worst else 0.0
    if saturated:
        first = min(saturated, key=lambda n: per[n]["saturated_at"])
        msg = (f"simulation: {', '.join(saturated)} saturate(s); first {first} at t = "
               f"{per[first]['saturated_at']:.3f} s; largest tracking error {max_err:.4g} rad ({worst})")
    else:
        msg = f"simulation: no servo saturates; largest tracking error {max_err:.4g} rad ({worst})"
    return {"ok": not saturated, "message": msg, "max_tracking_error_rad": float(max_err),
            "rms_tracking_error_rad": float(np.sqrt(np.mean(err ** 2))) if err.size else 0.0,
            "per_axis": per, "saturated": saturated,
            "kp": dict(zip(servo, map(float, kp))), "kv": dict(zip(servo, map(float, kv))),
            "gains": f"default: kp = effort / {SATURATION_ERROR} rad, kv = 2 sqrt(kp M_ii) at the start pose "
                     "(the catalogs give no servo gains)",
            "timestep_s": timestep, "settle_s": settle,
            "hold_peak_force": dict(zip(servo, map(float, hold_peak)))}
