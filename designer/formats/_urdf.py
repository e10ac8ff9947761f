"""URDF export of a design, following its compiled kinematic model.

A URDF is a tree rooted at one link. The export is the model's tree:

- every design link is a URDF link named by its AIM label (``L3``), with the
  catalog mesh (in the link frame) as visual and collision geometry and,
  when its type gives a mass (or a payload), an ``<inertial>``: mass, the
  centre of mass as origin, the inertia about it (link and payload combined
  by the parallel axis theorem, designer.physics._statics.link_inertial);
- a module's internal joint with k axes becomes k one-axis URDF joints named
  by the axis names (``J3_q1``, ``J3_q2``, ``J3_q3``) joined by massless links
  ``J3_a1``, ``J3_a2``; a module entered through its end link has the chain
  reversed (``J3_q3`` first, axes the negated screws), exactly as the model
  walks it, so a URDF joint value equals the design's axis value;
- joint limits are the catalog's: ``lower``/``upper``, and ``effort`` and
  ``velocity`` where the type gives them (else ``limit_effort`` and
  ``limit_velocity``);
- a connector becomes a fixed joint named by its label (``J2``);
- each molecule's root link hangs from a ``world`` link by a fixed joint
  ``world_to_<label>`` carrying the molecule's base pose.

Each one-axis factor ``exp([S] q)`` of ``pre @ exp([S1] q1) ... @ post`` is
placed URDF-style: for a revolute screw (unit w, pitch 0) the joint frame sits
at the point ``c = w x v`` on the axis, with the axis w in that frame; for a
prismatic screw (w = 0) it stays where it is, with the axis v. The last
joint's frame is the child link's frame when the last axis passes through
that frame's origin (always true for RobMAT's screws); otherwise a fixed
joint ``<joint label>_post`` carries the remaining offset.

Loops: a connection that closes a loop (a chord of the model) cannot be in a
URDF. It is cut; the cut is recorded in an XML comment, in a custom
``<loop_closure>`` element of ``<robot>`` (URDF parsers ignore unknown
elements) and in ``UrdfExport.cut_connections``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Callable
from xml.sax.saxutils import quoteattr

import numpy as np

from ..geometry import _se3
from ..model import Design, DesignerError, JointRef, LinkRef, PortRef, model_of
from ..physics._statics import link_inertial

PITCH_TOL = 1e-9
ON_AXIS_TOL = 1e-12


@dataclass(frozen=True)
class CutConnection:
    """A loop-closing connection left out of the URDF tree."""

    label: str  # the connector's joint label, e.g. "J7"
    connection: int  # index in design.connections
    a: PortRef
    b: PortRef
    twist: int
    link_a: str  # link labels of the two ends, e.g. "L4"
    link_b: str
    rigid: bool  # the loop holds only rigid links
    T_A_B: tuple  # docking transform from link_a's frame to link_b's (4x4, nested tuples)

    def describe(self) -> str:
        kind = "rigid loop" if self.rigid else "loop through joints"
        return (
            f"connector {self.label} ({self.a} <-> {self.b}, twist {self.twist}) between links "
            f"{self.link_a} and {self.link_b} closes a {kind}; cut"
        )

    def __str__(self) -> str:
        return self.describe()


@dataclass(frozen=True)
class UrdfExport:
    xml: str
    cut_connections: list = field(default_factory=list)  # list[CutConnection]

    def write(self, path: str | os.PathLike) -> None:
        with open(path, "w", encoding="utf-8") as f:
            f.write(self.xml)


class UrdfExportError(DesignerError):
    """The design has a joint that URDF cannot express (a screw of non-zero pitch)."""


# ----------------------------------------------------------------- numbers
def _num(x: float) -> str:
    x = float(x)
    if x == 0.0:
        return "0"
    return repr(x)  # shortest round-trip repr: parses back to the same double


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def rpy_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw with R = Rz(yaw) Ry(pitch) Rx(roll).

    Yaw and pitch first; roll is then taken from the residual rotation
    Ry(p)^T Rz(y)^T R, which absorbs any error in yaw near gimbal lock, so the
    rebuilt matrix matches R to rounding everywhere (including pitch = +-pi/2).
    """
    R = np.asarray(R, dtype=float)
    c = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], c)
    yaw = math.atan2(R[1, 0], R[0, 0])  # noisy near gimbal lock; roll below absorbs it
    Rres = _se3.rot_y(pitch)[:3, :3].T @ _se3.rot_z(yaw)[:3, :3].T @ R
    roll = math.atan2(Rres[2, 1], Rres[1, 1])
    return roll, pitch, yaw


def _comment(text: str) -> str:
    """An XML comment (comments may not hold '--' and are not unescaped)."""
    text = str(text)
    while "--" in text:
        text = text.replace("--", "- -")
    return f"<!-- {text.rstrip('-')} -->"


def _origin(T: np.ndarray) -> str:
    r, p, y = rpy_from_matrix(T[:3, :3])
    return f'<origin xyz="{_vec(T[:3, 3])}" rpy="{_vec((r, p, y))}"/>'


def _translation(c) -> np.ndarray:
    return _se3.translation(c)


# ----------------------------------------------------------- tree mapping
def _connector_between(design: Design, a: LinkRef, b: LinkRef, skip: set[int]) -> int:
    """Index of the (tree) connection joining links a and b."""
    for ci, c in enumerate(design.connections):
        if ci in skip:
            continue
        ends = []
        for end in (c.a, c.b):
            t = design.type_of(end.module)
            ends.append(LinkRef(end.module, t.link_index(t.port(end.port).link)))
        if set(ends) == {a, b} and (a != b):
            return ci
    raise AssertionError(f"no connection joins {a} and {b}")


def _internal_joint(design: Design, parent: LinkRef, child: LinkRef) -> int:
    t = design.type_of(child.module)
    names = {parent.index, child.index}
    for ji, j in enumerate(t.joints):
        if {t.link_index(j.parent), t.link_index(j.child)} == names:
            return ji
    raise AssertionError(f"no internal joint of {t.name} joins links {parent.index} and {child.index}")


def _mesh_filename(mesh: str, mesh_dir: str | os.PathLike | None, prefix: str | None) -> str:
    if prefix is not None:
        return f"{prefix}{mesh}"
    if mesh_dir is None or str(mesh_dir) == "":
        return mesh
    return f"{os.fspath(mesh_dir).rstrip('/')}/{mesh}"


# ------------------------------------------------------------------ export
def axis_ratings(design: Design) -> tuple[np.ndarray, np.ndarray]:
    """(effort, velocity) of every axis in axis order, NaN where the type gives none."""
    effort = np.full(design.n_axes, np.nan)
    velocity = np.full(design.n_axes, np.nan)
    for m in design.modules:
        t = design.catalog[m.type]
        sl = design.layout.axis_slices[m.id]
        axes = [a for j in t.joints for a in j.axes]
        effort[sl] = [np.nan if a.effort is None else a.effort for a in axes]
        velocity[sl] = [np.nan if a.velocity is None else a.velocity for a in axes]
    return effort, velocity


def export_urdf(
    design: Design,
    *,
    mesh_dir: str | os.PathLike | None = "static_meshes",
    mesh_uri_prefix: str | None = None,
    mesh_filename: Callable[[str], str] | None = None,
    robot_name: str = "modular_design",
    limit_effort: float = 10.0,
    limit_velocity: float = 3.0,
) -> UrdfExport:
    """The design as a URDF (see the module docstring for the mapping).

    Mesh filenames are ``<mesh_dir>/<file>`` (default ``static_meshes/robmat_base.stl``,
    relative to wherever the URDF is loaded from; pass an absolute folder to
    make it location-independent), or ``<mesh_uri_prefix><file>`` when a
    prefix such as ``"package://modular_designer/static_meshes/"`` or
    ``"file:///abs/path/"`` is given; ``mesh_filename(name)``, if given,
    decides each one (the CLI resolves names in the trusted mesh folders).
    ``limit_effort`` and ``limit_velocity`` stand in for axes whose type
    gives no effort or velocity.
    """
    model = model_of(design)
    layout = design.layout
    chord_conns = {c.connection for c in model.chords}

    links_xml: list[str] = ['  <link name="world"/>']
    joints_xml: list[str] = []
    materials: dict[str, tuple[int, int, int]] = {}

    def add_link(name: str, ref: LinkRef | None = None) -> None:
        if ref is None:
            links_xml.append(f'  <link name="{name}"/>')
            return
        t = design.type_of(ref.module)
        spec = t.links[ref.index]
        body = [f'  <link name="{name}">']
        comment = f"module {ref.module} ({t.name}), link {spec.name!r}"
        body.append(f"    {_comment(comment)}")
        inertial = link_inertial(spec)
        if inertial is not None:
            mass, com, I = inertial
            body += [
                "    <inertial>",
                f'      <origin xyz="{_vec(com)}" rpy="0 0 0"/>',
                f'      <mass value="{_num(mass)}"/>',
                f'      <inertia ixx="{_num(I[0, 0])}" ixy="{_num(I[0, 1])}" ixz="{_num(I[0, 2])}" '
                f'iyy="{_num(I[1, 1])}" iyz="{_num(I[1, 2])}" izz="{_num(I[2, 2])}"/>',
                "    </inertial>",
            ]
        if spec.mesh:
            mat = f"{t.name}_{spec.name}"
            materials[mat] = spec.color
            fn = quoteattr(mesh_filename(spec.mesh) if mesh_filename is not None
                           else _mesh_filename(spec.mesh, mesh_dir, mesh_uri_prefix))
            body += [
                "    <visual>",
                '      <origin xyz="0 0 0" rpy="0 0 0"/>',
                f"      <geometry><mesh filename={fn}/></geometry>",
                f'      <material name="{mat}"/>',
                "    </visual>",
                "    <collision>",
                '      <origin xyz="0 0 0" rpy="0 0 0"/>',
                f"      <geometry><mesh filename={fn}/></geometry>",
                "    </collision>",
            ]
        body.append("  </link>")
        links_xml.append("\n".join(body))

    def add_fixed(name: str, parent: str, child: str, T: np.ndarray, note: str | None = None) -> None:
        lines = [f'  <joint name="{name}" type="fixed">']
        if note:
            lines.append(f"    {_comment(note)}")
        lines += [
            f"    {_origin(T)}",
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            "  </joint>",
        ]
        joints_xml.append("\n".join(lines))

    efforts, velocities = axis_ratings(design)

    def add_moving(name: str, jtype: str, parent: str, child: str, T: np.ndarray, axis: np.ndarray, lim,
                   a: int) -> None:
        effort = limit_effort if math.isnan(efforts[a]) else efforts[a]
        velocity = limit_velocity if math.isnan(velocities[a]) else velocities[a]
        joints_xml.append(
            "\n".join(
                [
                    f'  <joint name="{name}" type="{jtype}">',
                    f"    {_origin(T)}",
                    f'    <parent link="{parent}"/>',
                    f'    <child link="{child}"/>',
                    f'    <axis xyz="{_vec(axis)}"/>',
                    f'    <limit lower="{_num(lim[0])}" upper="{_num(lim[1])}" '
                    f'effort="{_num(effort)}" velocity="{_num(velocity)}"/>',
                    "  </joint>",
                ]
            )
        )

    labels = model.labels
    for i, ref in enumerate(model.links):
        label = labels[i]
        add_link(label, ref)
        p = int(model.parent[i])
        pre, post = model.pre[i], model.post[i]
        if p < 0:
            add_fixed(f"world_to_{label}", "world", label, pre @ post, f"base pose of the molecule rooted at module {ref.module}")
            continue
        pref = model.links[p]
        active = [k for k in range(model.qidx.shape[1]) if model.qidx[i, k] >= 0]
        if pref.module != ref.module:
            ci = _connector_between(design, pref, ref, chord_conns)
            jl = layout.joint_labels[JointRef("connector", None, ci)]
            c = design.connections[ci]
            add_fixed(jl, labels[p], label, pre @ post, f"connector {c.a} <-> {c.b}, twist {c.twist}")
            continue
        assert active, f"link {label}: an internal joint without axes"
        ji = _internal_joint(design, pref, ref)
        jl = layout.joint_labels[JointRef("internal", ref.module, ji)]
        # Chain pre @ prod_k exp([S_k] q_k) @ post, one URDF joint per factor.
        frame_parent = labels[p]
        T_acc = pre.copy()  # offset from the current URDF frame to the next joint's reference
        c_prev = np.zeros(3)
        for n, k in enumerate(active):
            S = model.screws[i, k]
            w, v = S[:3], S[3:]
            a = int(model.qidx[i, k])
            axis_name = model.axis_names[a]
            lim = model.limits[a]
            nw = np.linalg.norm(w)
            if nw > 1e-12:
                if abs(nw - 1.0) > 1e-9:
                    w = w / nw
                if abs(float(w @ v)) > PITCH_TOL:
                    raise UrdfExportError(
                        f"{axis_name}: screw (w={w.tolist()}, v={v.tolist()}) has pitch {float(w @ v):.3g}; "
                        "URDF joints are pure revolute or prismatic"
                    )
                jtype, axis, c = "revolute", w, np.cross(w, v)
            else:
                jtype, axis, c = "prismatic", v / np.linalg.norm(v), c_prev
            last = n == len(active) - 1
            T_joint = T_acc @ _translation(c - c_prev)
            if last:
                G = _translation(-c) @ post  # what follows the last rotation
                off = G[:3, 3]
                through = jtype == "prismatic" or np.linalg.norm(np.cross(axis, off)) <= ON_AXIS_TOL * max(1.0, np.linalg.norm(off))
                if through:
                    # The child frame's origin is on the axis: make it the joint frame.
                    # T_joint @ exp(axis q) @ G = (T_joint @ G) @ exp(G^-1 axis q).
                    add_moving(axis_name, jtype, frame_parent, label, T_joint @ G, G[:3, :3].T @ axis, lim, a)
                else:
                    mid = f"{jl}_a{n + 1}"
                    add_link(mid)
                    add_moving(axis_name, jtype, frame_parent, mid, T_joint, axis, lim, a)
                    add_fixed(f"{jl}_post", mid, label, G)
            else:
                mid = f"{jl}_a{n + 1}"
                add_link(mid)
                add_moving(axis_name, jtype, frame_parent, mid, T_joint, axis, lim, a)
                frame_parent = mid
                T_acc = np.eye(4)
                c_prev = c

    cuts: list[CutConnection] = []
    for ch in model.chords:
        c = design.connections[ch.connection]
        cuts.append(
            CutConnection(
                label=layout.joint_labels[JointRef("connector", None, ch.connection)],
                connection=ch.connection,
                a=c.a,
                b=c.b,
                twist=c.twist,
                link_a=labels[ch.link_a],
                link_b=labels[ch.link_b],
                rigid=ch.rigid,
                T_A_B=tuple(tuple(float(x) for x in row) for row in ch.T_A_B),
            )
        )

    out = ['<?xml version="1.0"?>']
    out.append(_comment(f"Exported by Modular Designer: {len(model.links)} links, {model.n_axes} joint axes."))
    for cut in cuts:
        out.append(_comment(f"LOOP CUT: {cut.describe()}"))
    out.append(f"<robot name={quoteattr(robot_name)}>")
    for name, rgb in materials.items():
        rgba = " ".join(_num(round(x / 255.0, 6)) for x in rgb) + " 1"
        out.append(f'  <material name="{name}"><color rgba="{rgba}"/></material>')
    for cut in cuts:
        T = np.array(cut.T_A_B)
        out.append(
            f'  <loop_closure name="{cut.label}" connection="{cut.connection}" '
            f'link_a="{cut.link_a}" port_a={quoteattr(str(cut.a))} link_b="{cut.link_b}" port_b={quoteattr(str(cut.b))} '
            f'twist="{cut.twist}" rigid="{str(cut.rigid).lower()}">\n'
            f"    {_comment(f'pose of {cut.link_b} in {cut.link_a} when the loop is closed')}\n"
            f"    {_origin(T)}\n"
            f"  </loop_closure>"
        )
    out += links_xml
    out += joints_xml
    out.append("</robot>")
    return UrdfExport(xml="\n".join(out) + "\n", cut_connections=cuts)


def mesh_filename_handler(mesh_dir: str | os.PathLike):
    """A yourdfpy ``filename_handler`` that finds this export's meshes in ``mesh_dir``
    (by file name), whatever folder or prefix the URDF names."""
    mesh_dir = os.fspath(mesh_dir)

    def handler(fname: str) -> str:
        return os.path.join(mesh_dir, os.path.basename(fname))

    return handler


def export_environment_urdf(design: Design, robot_name: str = "environment", *,
                            mesh_dir: str | os.PathLike | None = "static_meshes",
                            mesh_filename: Callable[[str], str] | None = None) -> tuple[str, list[str]] | None:
    """The design's floor and obstacles as a URDF of fixed links (``environment.urdf``
    beside the robot's), or None without an environment; with notes on what
    URDF cannot say (a capsule becomes the cylinder around it). A mesh
    obstacle's file is named as the robot's meshes are (``mesh_dir`` or
    ``mesh_filename``)."""
    from ..model._shapes import (
        BoxShape,
        CapsuleShape,
        CylinderShape,
        MeshShape,
        SphereShape,
    )
    from ..physics import floor_height

    env = design.env
    if env.empty:
        return None
    notes: list[str] = []
    links = ['  <link name="world"/>']
    joints = []

    def geometry(shape) -> str:
        if isinstance(shape, BoxShape):
            return f'<box size="{_vec(shape.size)}"/>'
        if isinstance(shape, SphereShape):
            return f'<sphere radius="{_vec([shape.radius])}"/>'
        if isinstance(shape, CylinderShape):
            return f'<cylinder radius="{_vec([shape.radius])}" length="{_vec([shape.length])}"/>'
        if isinstance(shape, CapsuleShape):
            return f'<cylinder radius="{_vec([shape.radius])}" length="{_vec([shape.length + 2 * shape.radius])}"/>'
        if isinstance(shape, MeshShape):
            name = mesh_filename(shape.file) if mesh_filename is not None else _mesh_filename(shape.file, mesh_dir, None)
            return f'<mesh filename={quoteattr(name)}/>'
        raise TypeError(f"unknown shape {shape!r}")

    def add(name: str, shape, T: np.ndarray, rgba: str) -> None:
        g = geometry(shape)
        links.append(f'  <link name="{name}">\n'
                     f'    <visual>{_origin(np.eye(4))}<geometry>{g}</geometry>'
                     f'<material name="{name}_color"><color rgba="{rgba}"/></material></visual>\n'
                     f'    <collision>{_origin(np.eye(4))}<geometry>{g}</geometry></collision>\n  </link>')
        joints.append(f'  <joint name="world_to_{name}" type="fixed"><parent link="world"/><child link="{name}"/>'
                      f'{_origin(T)}</joint>')

    if env.floor is not None:
        z = env.floor.z if env.floor.z != "auto" else floor_height(design)
        if z is not None:
            T = np.eye(4)
            T[2, 3] = float(z) - 0.005
            add("floor", BoxShape(type="box", size=(10.0, 10.0, 0.01)), T, "0.8 0.8 0.8 1")
            notes.append("the floor is a 10 m x 10 m slab, 1 cm thick, its top at the floor's height (URDF has no plane)")
    for ob in env.obstacles:
        if isinstance(ob.shape, CapsuleShape):
            notes.append(f"obstacle {ob.name!r} is a capsule, which URDF cannot describe: written as the cylinder around it")
        if isinstance(ob.shape, MeshShape):
            notes.append(f"obstacle {ob.name!r} is written as its mesh; the designer's checks (and MuJoCo) use the "
                         "mesh's convex hull")
        add(f"obstacle_{ob.name}", ob.shape, ob.matrix, "0.9 0.5 0.2 0.4")
    xml = "\n".join(['<?xml version="1.0"?>', _comment("The robot's surroundings, exported by Modular Designer."),
                     f'<robot name="{robot_name}">', *links, *joints, "</robot>", ""])
    return xml, notes
