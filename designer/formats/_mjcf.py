"""MuJoCo (MJCF) export of a design, following its compiled kinematic model.

The mapping (docs/physics.md, "MuJoCo export"):

- one body per design link, named by its AIM label (``L3``), nested as the
  model's tree; each molecule's root body sits in ``<worldbody>`` at its
  ``T_world_root`` without a joint (welded to the world);
- a body's frame is its link frame; its pose in the parent body at q = 0
  is ``pre @ post`` of the model's ``pre @ exp([S1] q1) .. exp([Sk] qk) @ post``;
- a module's internal joint with k axes puts k joints in the child body,
  named by the axis names (``J3_q1``, as in the URDF). MuJoCo applies a
  body's joints in order, each about its axis in the body frame at q = 0,
  which is the product of exponentials ``post^-1`` moves into the body:
  ``pre exp(S1 q1)..exp(Sk qk) post = (pre post) exp(S1' q1)..exp(Sk' qk)``
  with ``S' = Ad(post^-1) S``. A revolute screw (pitch 0) becomes a
  ``hinge`` through the point ``w' x v'``, a prismatic one a ``slide`` along
  ``v'``; a screw with pitch has no MuJoCo joint and is refused;
- a joint's ``range`` is the catalog's limits; an axis that gives an effort
  gets ``actuatorfrcrange`` and a ``motor`` actuator of the same name whose
  control is the torque (N m), limited to the effort;
- ``<inertial>`` per body: mass, centre of mass, ``fullinertia`` (the link's
  and its payload's, combined); the compiler takes no inertia from geoms;
- geoms: the visual mesh (``contype=conaffinity=0``, group 1) and the
  collision shapes of the type (box, sphere, cylinder, capsule; ``"mesh"``
  is the mesh geom, whose collisions MuJoCo takes on the convex hull, as
  the designer's checks do), group 3;
- contacts as the designer checks them: ``filterparent`` is off (MuJoCo's
  default drops a body's contacts with its parent's weld group, e.g. one
  module's end prism against the next module's base across a connector),
  every collision geom is ``contype=conaffinity=1``, and the pairs the
  designer never checks are ``<contact><exclude>``: the two links of every
  internal joint, a type's ``collision_exclusions``
  (``_collision.excluded_pairs``), and the two links of every weld below
  (docked face to face: the designer counts them as touching). MuJoCo never
  collides two bodies welded together (no joint between them) nor a body
  fixed to the world with the world's geoms (floor, obstacles); such pairs
  do not move against each other, and the export says (a comment and a
  note) when one of them interpenetrates, since a simulation cannot show it;
- every connection the tree cuts to close a loop (a chord) is a ``<weld>``
  equality between its two links' bodies with ``relpose`` the docking
  transform (body2's pose in body1's frame), so a simulation keeps the loop
  closed. A connector is a rigid docking, six constraints, never a ball: no
  ``<connect>``;
- gravity along -z of the world.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from typing import Callable
from xml.sax.saxutils import quoteattr

import numpy as np

from ..geometry import _se3
from ..model import Design, DesignerError, JointRef, model_of
from ..model._shapes import BoxShape, CapsuleShape, CylinderShape, SphereShape
from ..physics._statics import STANDARD_GRAVITY, link_inertial
from ._urdf import CutConnection, _comment, _mesh_filename, _num, _vec, axis_ratings

__all__ = ["MjcfExport", "MjcfExportError", "export_mjcf", "quat_from_matrix"]

PITCH_TOL = 1e-9
# MuJoCo refuses a moving body whose mass or inertia is below mjMINVAL
# (1e-15): a massless link that moves gets this much instead (and a note).
PLACEHOLDER_MASS = 1e-12  # kg
PLACEHOLDER_INERTIA = 1e-12  # kg m^2
# Every collision geom (links, floor, obstacles) collides with every other;
# MuJoCo's default, written out so that nothing about contacts is implicit.
COLLIDES = 'contype="1" conaffinity="1"'


class MjcfExportError(DesignerError):
    """The design has a joint MuJoCo cannot express (a screw of non-zero pitch)."""


@dataclass(frozen=True)
class MjcfExport:
    xml: str
    cut_connections: list = field(default_factory=list)  # list[CutConnection], each kept as a <weld>
    notes: list = field(default_factory=list)  # list[str]: what the export approximated or left out

    def write(self, path: str | os.PathLike) -> None:
        with open(path, "w", encoding="utf-8") as f:
            f.write(self.xml)


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method:
    from the largest of the four squared components, accurate everywhere)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    k = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        s = 2.0 * math.sqrt(max(1.0 + R[0, 0] - R[1, 1] - R[2, 2], 0.0))
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        s = 2.0 * math.sqrt(max(1.0 - R[0, 0] + R[1, 1] - R[2, 2], 0.0))
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(max(1.0 - R[0, 0] - R[1, 1] + R[2, 2], 0.0))
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def _pose_attrs(T: np.ndarray) -> str:
    """``pos="..." quat="..."`` of a 4x4 pose (nothing for the identity)."""
    out = []
    if np.any(T[:3, 3] != 0.0):
        out.append(f'pos="{_vec(T[:3, 3])}"')
    if not np.array_equal(T[:3, :3], np.eye(3)):
        out.append(f'quat="{_vec(quat_from_matrix(T[:3, :3]))}"')
    return (" " + " ".join(out)) if out else ""


def _asset_name(mesh: str, taken: dict[str, str]) -> str:
    """A unique MJCF name for a mesh file (its stem, made safe)."""
    if mesh in taken:
        return taken[mesh]
    base = re.sub(r"[^A-Za-z0-9_]", "_", os.path.splitext(os.path.basename(mesh))[0]) or "mesh"
    name, k = base, 2
    while name in taken.values():
        name, k = f"{base}_{k}", k + 1
    taken[mesh] = name
    return name


def _shape_geom(shape) -> tuple[str, list[float]]:
    if isinstance(shape, BoxShape):
        return "box", [x / 2 for x in shape.size]
    if isinstance(shape, SphereShape):
        return "sphere", [shape.radius]
    if isinstance(shape, CylinderShape):
        return "cylinder", [shape.radius, shape.length / 2]
    if isinstance(shape, CapsuleShape):
        return "capsule", [shape.radius, shape.length / 2]
    raise TypeError(f"unknown collision shape {shape!r}")


def environment_geoms(design: Design, notes: list[str] | None = None, assets: dict[str, str] | None = None) -> list[str]:
    """The design's floor (a plane) and obstacles (static geoms of the world
    body, translucent), so a simulated robot meets the same surroundings.
    A mesh obstacle is a mesh geom (MuJoCo collides its convex hull, as our
    checks do); its file is added to ``assets``."""
    from ..physics import floor_height

    env = design.env
    out = []
    if env.floor is not None:
        z = env.floor.z if env.floor.z != "auto" else floor_height(design)
        if z is not None:
            out.append(f'    <geom name="floor" type="plane" size="0 0 0.05" pos="0 0 {_num(float(z))}" '
                       f'{COLLIDES} rgba="0.8 0.8 0.8 1"/>')
    for ob in env.obstacles:
        name = quoteattr("obstacle_" + ob.name)
        if ob.shape.type == "mesh":
            asset = _asset_name(ob.shape.file, assets if assets is not None else {})
            out.append(f'    <geom name={name} type="mesh" mesh="{asset}"{_pose_attrs(ob.matrix)} {COLLIDES} '
                       'rgba="0.9 0.5 0.2 0.4"/>')
            continue
        kind, size = _shape_geom(ob.shape)
        out.append(f'    <geom name={name} type="{kind}" size="{_vec(size)}"'
                   f'{_pose_attrs(ob.matrix)} {COLLIDES} rgba="0.9 0.5 0.2 0.4"/>')
    if out and notes is not None:
        notes.append(f"the environment is exported as static world geoms ({len(out)}: "
                     + ", ".join((["floor plane"] if env.floor is not None else []) + [o.name for o in env.obstacles])
                     + ")")
    return out


def rigid_contacts(design: Design, meshes=None) -> list:
    """The designer's contacts (``_collision.Contact``) that MuJoCo can never
    report in the export: between links welded together (no joint between
    them in the body tree) and between a link fixed to the world and the
    floor or an obstacle. Such a pair never moves against itself, so its
    contact is the same at every pose. Without any, a simulation of the
    export collides wherever the designer finds a collision."""
    from ..physics import collision_model_of
    from ..physics._collision import weld_groups

    model = model_of(design)
    if not model.n_links:
        return []
    cm = collision_model_of(design, meshes)
    group = weld_groups(model)
    index = model.index

    def weld(ref) -> int:
        return int(group[index[ref]]) if ref in index else -1  # the floor and obstacles: the world's

    return [c for c in cm.contacts(model.fk(design.q_vector())) if weld(c.a) == weld(c.b)]


def rigid_contacts_note(design: Design, contacts) -> str:
    """What the export says about ``rigid_contacts``."""
    named = "; ".join(c.describe(design) for c in contacts[:5])
    if len(contacts) > 5:
        named += f"; and {len(contacts) - 5} more"
    one = len(contacts) == 1
    return (f"{named}: MuJoCo never collides a link fixed to the world with the floor or an obstacle, nor two "
            f"links welded together (no joint between them), so it never reports {'this contact' if one else 'these contacts'}"
            f" (at any pose) and a simulation of this model cannot show that the design is infeasible")


def export_mjcf(
    design: Design,
    *,
    mesh_dir: str | os.PathLike | None = "static_meshes",
    mesh_filename: Callable[[str], str] | None = None,
    robot_name: str = "modular_design",
    gravity: float = STANDARD_GRAVITY,
    actuators: bool = True,
    meshes=None,
) -> MjcfExport:
    """The design as an MJCF model for MuJoCo (the module docstring gives the mapping).

    Mesh files are named ``<mesh_dir>/<file>`` (relative to the XML's folder
    when MuJoCo loads it from a file), or as ``mesh_filename(name)`` decides
    (the CLI copies them beside the XML). ``actuators=False`` leaves out the
    motors. ``meshes`` (a MeshLibrary, default the designer's) is where the
    collision check of the pairs MuJoCo cannot collide reads mesh shapes.
    Raises MjcfExportError for a screw joint with pitch.
    """
    model = model_of(design)
    layout = design.layout
    efforts, velocities = axis_ratings(design)
    notes: list[str] = []
    assets: dict[str, str] = {}  # mesh file -> asset name
    children: list[list[int]] = [[] for _ in range(model.n_links)]
    roots = []
    for i in range(model.n_links):
        p = int(model.parent[i])
        (children[p] if p >= 0 else roots).append(i)
    placeholder: list[str] = []
    with_effort = []

    def file_of(mesh: str) -> str:
        return mesh_filename(mesh) if mesh_filename is not None else _mesh_filename(mesh, mesh_dir, None)

    def body_open(i: int, indent: str) -> list[str]:
        ref = model.links[i]
        t = design.type_of(ref.module)
        spec = t.links[ref.index]
        label = model.labels[i]
        pre, post = model.pre[i], model.post[i]
        lines = [f"{indent}<body name={quoteattr(label)}{_pose_attrs(pre @ post)}>",
                 f"{indent}  {_comment(f'module {ref.module} ({t.name}), link {spec.name!r}')}"]
        inner = indent + "  "
        active = [k for k in range(model.qidx.shape[1]) if model.qidx[i, k] >= 0]
        Ad = _se3.adjoint(_se3.inv(post))
        for k in active:
            a = int(model.qidx[i, k])
            name = model.axis_names[a]
            S = Ad @ model.screws[i, k]
            w, v = S[:3], S[3:]
            nw = float(np.linalg.norm(w))
            lo, hi = model.limits[a]
            if nw > 1e-12:
                w = w / nw
                v = v / nw
                if abs(float(w @ v)) > PITCH_TOL:
                    raise MjcfExportError(
                        f"{name}: screw (w={model.screws[i, k, :3].tolist()}, v={model.screws[i, k, 3:].tolist()}) "
                        f"has pitch {float(w @ v):.3g}; MuJoCo joints are hinges or slides, a screw joint cannot "
                        "be expressed")
                kind, pos, axis = "hinge", np.cross(w, v), w
            else:
                kind, pos, axis = "slide", None, v / np.linalg.norm(v)
            attrs = [f"name={quoteattr(name)}", f'type="{kind}"']
            if pos is not None and np.any(pos != 0.0):
                attrs.append(f'pos="{_vec(pos)}"')
            attrs += [f'axis="{_vec(axis)}"', 'limited="true"', f'range="{_num(lo)} {_num(hi)}"']
            if not math.isnan(efforts[a]):
                attrs += ['actuatorfrclimited="true"', f'actuatorfrcrange="{_num(-efforts[a])} {_num(efforts[a])}"']
                with_effort.append(a)
            lines.append(f"{inner}<joint {' '.join(attrs)}/>")
        inertial = link_inertial(spec)
        if inertial is None and active:
            placeholder.append(label)
            inertial = (PLACEHOLDER_MASS, np.zeros(3), PLACEHOLDER_INERTIA * np.eye(3))
        if inertial is not None:
            mass, com, I = inertial
            if np.linalg.eigvalsh(I).min() < PLACEHOLDER_INERTIA:
                I = I + PLACEHOLDER_INERTIA * np.eye(3)  # a mass without inertia: MuJoCo needs some
                placeholder.append(label)
            lines.append(f'{inner}<inertial pos="{_vec(com)}" mass="{_num(mass)}" fullinertia="'
                         f'{_vec([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])}"/>')
        rgba = " ".join(_num(round(c / 255.0, 6)) for c in spec.color)
        if spec.mesh:
            asset = _asset_name(spec.mesh, assets)
            lines.append(f'{inner}<geom name="{label}_visual" type="mesh" mesh="{asset}" contype="0" '
                         f'conaffinity="0" group="1" rgba="{rgba} 1"/>')
        col = spec.collision
        if col == "mesh" and spec.mesh:
            lines.append(f'{inner}<geom name="{label}_collision" type="mesh" mesh="{_asset_name(spec.mesh, assets)}" '
                         f'{COLLIDES} group="3" rgba="{rgba} 0.3"/>')
        elif col is not None and col != "mesh":
            from ..model._shapes import MeshShape

            for n, shape in enumerate(col):
                if isinstance(shape, MeshShape):  # MuJoCo takes a mesh geom's convex hull, as our checks do
                    lines.append(f'{inner}<geom name="{label}_collision{n + 1}" type="mesh" '
                                 f'mesh="{_asset_name(shape.file, assets)}"{_pose_attrs(shape.matrix)} {COLLIDES} '
                                 f'group="3" rgba="{rgba} 0.3"/>')
                    continue
                kind, size = _shape_geom(shape)
                lines.append(f'{inner}<geom name="{label}_collision{n + 1}" type="{kind}" size="{_vec(size)}"'
                             f'{_pose_attrs(shape.matrix)} {COLLIDES} group="3" rgba="{rgba} 0.3"/>')
        if spec.end_effector:
            lines.append(f'{inner}<site name="{label}_tool" size="0.004" rgba="1 0 0 1"/>')
        return lines

    # The body tree, without recursion (long chains).
    body_xml: list[str] = []
    stack: list[tuple[int, int, bool]] = [(i, 2, False) for i in reversed(roots)]
    while stack:
        i, depth, closing = stack.pop()
        indent = "  " * depth
        if closing:
            body_xml.append(f"{indent}</body>")
            continue
        body_xml += body_open(i, indent)
        stack.append((i, depth, True))
        stack.extend((c, depth + 1, False) for c in reversed(children[i]))

    from ..physics._collision import excluded_pairs

    # The pairs the designer never checks (internal joints, the types' own rules), parent first.
    excludes = [f'    <exclude body1="{model.labels[a]}" body2="{model.labels[b]}"/>'
                for a, b in sorted(excluded_pairs(design, model))]

    cuts: list[CutConnection] = []
    welds = []
    for ch in model.chords:
        c = design.connections[ch.connection]
        label = layout.joint_labels[JointRef("connector", None, ch.connection)]
        cut = CutConnection(label=label, connection=ch.connection, a=c.a, b=c.b, twist=c.twist,
                            link_a=model.labels[ch.link_a], link_b=model.labels[ch.link_b], rigid=ch.rigid,
                            T_A_B=tuple(tuple(float(x) for x in row) for row in ch.T_A_B))
        cuts.append(cut)
        pair = f'    <exclude body1="{cut.link_a}" body2="{cut.link_b}"/>'
        if pair not in excludes:
            excludes.append(pair)  # the weld holds these faces together: touching, not colliding
        T = ch.T_A_B
        welds.append(f"    {_comment(cut.describe().replace('; cut', '; kept as a weld'))}")
        welds.append(f'    <weld name="{label}" body1="{cut.link_a}" body2="{cut.link_b}" '
                     f'relpose="{_vec(T[:3, 3])} {_vec(quat_from_matrix(T[:3, :3]))}"/>')

    if placeholder:
        notes.append(f"links {', '.join(sorted(set(placeholder), key=lambda s: int(s[1:])))} move but their type "
                     f"gives no mass (or no inertia): MuJoCo needs some, they get {PLACEHOLDER_MASS:g} kg and "
                     f"{PLACEHOLDER_INERTIA:g} kg m^2")
    if not np.all(np.isnan(velocities)):
        notes.append("joint velocity limits are not represented (MuJoCo joints have none)")
    env_xml = environment_geoms(design, notes, assets)  # before the assets are written: it may add meshes

    rigid = rigid_contacts(design, meshes)
    rigid_note = rigid_contacts_note(design, rigid) if rigid else None
    if rigid_note:
        notes.append(rigid_note)

    out = ['<?xml version="1.0"?>',
           _comment(f"Exported by Modular Designer: {model.n_links} bodies, {model.n_axes} joints, "
                    f"{len(cuts)} loop welds."),
           f"<mujoco model={quoteattr(robot_name)}>",
           '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
           "  " + _comment("Contacts: MuJoCo collides exactly the link pairs the designer checks. filterparent is off "
                    "(by default MuJoCo drops a body's contacts with its parent's weld group, such as a module "
                    "against the next one across a connector); the pairs the designer never checks are the "
                    "<exclude>s below. MuJoCo never collides two bodies welded together (no joint between them) "
                    "nor a body fixed to the world with the floor and obstacles: those pairs never move against "
                    "each other."),
           f'  <option gravity="0 0 {_num(-gravity)}">',
           '    <flag filterparent="disable"/>',
           "  </option>"]
    if rigid_note:
        out.insert(5, "  " + _comment("WARNING: " + rigid_note))
    if assets:
        out.append("  <asset>")
        for mesh, name in assets.items():
            out.append(f"    <mesh name={quoteattr(name)} file={quoteattr(file_of(mesh))}/>")
        out.append("  </asset>")
    out.append("  <worldbody>")
    out += env_xml
    out += body_xml
    out.append("  </worldbody>")
    if excludes:
        out += ["  <contact>", *excludes, "  </contact>"]
    if welds:
        out += ["  <equality>", *welds, "  </equality>"]
    if actuators and with_effort:
        out.append("  <actuator>")
        for a in sorted(with_effort):
            e = efforts[a]
            n = model.axis_names[a]
            out.append(f'    <motor name="{n}" joint="{n}" ctrllimited="true" ctrlrange="{_num(-e)} {_num(e)}"/>')
        out.append("  </actuator>")
    out.append("</mujoco>")
    return MjcfExport(xml="\n".join(out) + "\n", cut_connections=cuts, notes=notes)
