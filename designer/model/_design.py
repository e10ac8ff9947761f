"""The design: the one canonical state (modules, connections, roots, joint values).

A ``Design`` is an immutable value. Every edit returns a new design or raises
an ``EditError`` naming what is wrong; the original is never changed, which
makes undo/redo a list of values. Everything else (AIM, graph, kinematics,
metrics) is derived from it.

Numbering (documented in docs/design-model.md): links and joints get labels
``L1..LN`` and ``J1..JM`` by walking the modules in design order (the order
they were placed). Each module's links are numbered in its type's order;
joints are numbered, for each module in turn, first the connections that
join it to modules already walked (in the order they were made), then its
internal joints. For the paper's Fig. 3(b) built module by module this
reproduces the paper's joint numbers J1..J8.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
from typing import Iterable, Mapping

import numpy as np

from ..geometry import _se3
from ..geometry._tolerance import tol
from . import _loops
from ._catalog import Catalog, ModuleType, builtin_catalog
from ._environment import Environment, Floor, Obstacle
from ._errors import EditError
from ._parts import (
    Connection,
    JointRef,
    LinkRef,
    Matrix,
    Module,
    PortRef,
    as_matrix_tuple,
)


@dataclass(frozen=True)
class Layout:
    """Deterministic numbering of links and joints (L1.., J1..) and axis names."""

    links: tuple[LinkRef, ...]
    joints: tuple[JointRef, ...]
    link_labels: Mapping[LinkRef, str]
    joint_labels: Mapping[JointRef, str]
    axis_names: tuple[str, ...]
    axis_slices: Mapping[str, slice]  # module id -> slice of the flat joint vector


@dataclass(frozen=True)
class Design:
    """A colony of molecules: the one canonical state of the designer."""

    modules: tuple[Module, ...] = ()
    connections: tuple[Connection, ...] = ()
    roots: tuple[tuple[str, Matrix], ...] = ()  # (root module id, T_world_root)
    joint_values: tuple[tuple[str, tuple[float, ...]], ...] = ()
    catalog: Catalog = field(default_factory=builtin_catalog, compare=False, repr=False)
    environment: Environment | None = None  # floor and obstacles (designer.model._environment)

    # ------------------------------------------------------------ lookups
    @cached_property
    def _by_id(self) -> dict[str, Module]:
        return {m.id: m for m in self.modules}

    def module(self, module_id: str) -> Module:
        try:
            return self._by_id[module_id]
        except KeyError:
            ids = [m.id for m in self.modules]
            shown = ", ".join(ids[:12]) + (f", ... ({len(ids)} in all)" if len(ids) > 12 else "")
            raise EditError(f"unknown module {module_id!r} (modules: {shown or 'none'})") from None

    def type_of(self, module_id: str) -> ModuleType:
        return self.catalog[self.module(module_id).type]

    def has_module(self, module_id: str) -> bool:
        return module_id in self._by_id

    @cached_property
    def root_poses(self) -> dict[str, np.ndarray]:
        return {m: np.array(T) for m, T in self.roots}

    @cached_property
    def q_by_module(self) -> dict[str, tuple[float, ...]]:
        return dict(self.joint_values)

    @cached_property
    def _port_use(self) -> dict[PortRef, Connection]:
        use = {}
        for c in self.connections:
            use[c.a] = c
            use[c.b] = c
        return use

    def connection_at(self, ref: PortRef) -> Connection | None:
        return self._port_use.get(ref)

    def free_ports(self, module_id: str) -> list[int]:
        t = self.type_of(module_id)
        return [p for p in t.port_numbers if PortRef(module_id, p) not in self._port_use]

    @cached_property
    def molecules(self) -> list[list[str]]:
        """Module ids of each molecule (connected component), in design order."""
        seen: set[str] = set()
        out = []
        adj: dict[str, list[str]] = {m.id: [] for m in self.modules}
        for c in self.connections:
            adj[c.a.module].append(c.b.module)
            adj[c.b.module].append(c.a.module)
        order = {mm.id: i for i, mm in enumerate(self.modules)}  # once: per molecule it cost n^2 (4096 alone: 1.5 s)
        for m in self.modules:
            if m.id in seen:
                continue
            comp, stack = [], [m.id]
            seen.add(m.id)
            while stack:
                x = stack.pop()
                comp.append(x)
                for y in adj[x]:
                    if y not in seen:
                        seen.add(y)
                        stack.append(y)
            out.append(sorted(comp, key=order.__getitem__))
        return out

    def root_of(self, module_id: str) -> str:
        for mol in self.molecules:
            if module_id in mol:
                for r, _ in self.roots:
                    if r in mol:
                        return r
        raise EditError(f"module {module_id!r} belongs to no molecule with a root")

    def new_module_id(self) -> str:
        n = len(self.modules) + 1
        while f"m{n}" in self._by_id:
            n += 1
        return f"m{n}"

    # ---------------------------------------------------------- numbering
    @cached_property
    def layout(self) -> Layout:
        links: list[LinkRef] = []
        joints: list[JointRef] = []
        axis_names: list[str] = []
        slices: dict[str, slice] = {}
        # A connection is numbered when the later of its two modules is walked
        # (in connection order): group them by that module, in one pass.
        order = {m.id: k for k, m in enumerate(self.modules)}
        closes_at: dict[str, list[int]] = {}
        for ci, c in enumerate(self.connections):
            last = c.a.module if order.get(c.a.module, -1) >= order.get(c.b.module, -1) else c.b.module
            closes_at.setdefault(last, []).append(ci)
        for m in self.modules:
            t = self.catalog[m.type]
            links.extend(LinkRef(m.id, i) for i in range(len(t.links)))
            joints.extend(JointRef("connector", None, ci) for ci in closes_at.get(m.id, ()))
            for ji in range(len(t.joints)):
                joints.append(JointRef("internal", m.id, ji))
        link_labels = {l: f"L{i + 1}" for i, l in enumerate(links)}
        joint_labels = {j: f"J{i + 1}" for i, j in enumerate(joints)}
        # Axis order: modules in design order, each module's axes in type order.
        for m in self.modules:
            t = self.catalog[m.type]
            start = len(axis_names)
            for ji, js in enumerate(t.joints):
                label = joint_labels[JointRef("internal", m.id, ji)]
                axis_names.extend(f"{label}_q{k + 1}" for k in range(len(js.axes)))
            slices[m.id] = slice(start, len(axis_names))
        return Layout(tuple(links), tuple(joints), link_labels, joint_labels, tuple(axis_names), slices)

    def link_label(self, module_id: str, link_name: str) -> str:
        t = self.type_of(module_id)
        return self.layout.link_labels[LinkRef(module_id, t.link_index(link_name))]

    @property
    def n_axes(self) -> int:
        return len(self.layout.axis_names)

    def q_vector(self) -> np.ndarray:
        """The design's joint values as one flat vector in axis order (a fresh copy)."""
        q = self.__dict__.get("_q_vector")
        if q is None:
            q = np.zeros(self.n_axes)
            qm = self.q_by_module
            for m in self.modules:
                s = self.layout.axis_slices[m.id]
                vals = qm.get(m.id)
                if vals is not None:
                    q[s] = vals
            q.flags.writeable = False
            self.__dict__["_q_vector"] = q  # the design is immutable: computed once
        return q.copy()

    def axis_limits(self) -> np.ndarray:
        lim = np.zeros((self.n_axes, 2))
        for m in self.modules:
            lim[self.layout.axis_slices[m.id]] = self.catalog[m.type].axis_limits
        return lim

    # ------------------------------------------------------------ checks
    def _check_port(self, ref: PortRef, *, free: bool = True) -> None:
        t = self.type_of(ref.module)
        if ref.port not in t.port_numbers:
            raise EditError(
                f"module {ref.module} ({t.name}) has no port {ref.port} (ports: {', '.join(map(str, t.port_numbers))})"
            )
        if free:
            c = self.connection_at(ref)
            if c is not None:
                o = c.other(ref.module)
                raise EditError(f"port {ref.port} of module {ref.module} is already used (docked to port {o.port} of {o.module})")

    def _check_mate(self, ta: ModuleType, pa: int, tb: ModuleType, pb: int, twist: int, where: str) -> None:
        sa, sb = ta.port(pa), tb.port(pb)
        if (sa.connector, sa.size) != (sb.connector, sb.size):
            def kind(s):
                return (s.connector or "the generic connector") + (f" of size {s.size:g}" if s.size is not None else "")

            raise EditError(f"{where}: connectors do not fit: port {pa} of {ta.name} is {kind(sa)}, "
                            f"port {pb} of {tb.name} is {kind(sb)}")
        ga, gb = sa.gender, sb.gender
        if not self.catalog.genders_mate(ga, gb):
            raise EditError(
                f"{where}: connectors do not mate: port {pa} of {ta.name} is {ga}, port {pb} of {tb.name} is {gb}"
            )
        if not isinstance(twist, (int, np.integer)) or twist not in (0, 1, 2, 3):
            raise EditError(f"{where}: twist must be 0, 1, 2 or 3 (quarter turns), got {twist!r}")
        for t in (ta, tb):
            if twist not in t.twists:
                raise EditError(
                    f"{where}: twist {twist} is not allowed by {t.name} (allowed: {', '.join(map(str, t.twists))})"
                )

    def _check_new_id(self, module_id: str) -> None:
        import re

        if not isinstance(module_id, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", module_id):
            raise EditError(f"a module id is letters, digits, '_', '.' or '-', got {module_id!r}")
        if module_id in self._by_id:
            raise EditError(f"module id {module_id!r} is already used")

    def _check_type(self, type_name: str) -> ModuleType:
        if type_name not in self.catalog:
            raise EditError(f"unknown module type {type_name!r} (catalog: {', '.join(self.catalog.names)})")
        return self.catalog[type_name]

    # Derived values that depend on structure only (modules, connections,
    # roots, catalog), not on joint values: a joint move keeps them.
    _STRUCTURAL_CACHE = ("_by_id", "_port_use", "molecules", "layout", "root_poses", "_kinematic_model",
                         "_collision_model", "_mass_model")

    def _replace(self, **kw) -> "Design":
        new = dataclasses.replace(self, **kw)
        if set(kw) <= {"joint_values", "environment"}:
            for name in self._STRUCTURAL_CACHE:
                if name in self.__dict__ and not (name == "_collision_model" and "environment" in kw):
                    new.__dict__[name] = self.__dict__[name]
        return new

    # ------------------------------------------------------------- edits
    def place(self, type_name: str, *, module_id: str | None = None, T_world_root=None) -> "Design":
        """Place a module as the root of a new molecule."""
        t = self._check_type(type_name)
        module_id = module_id or self.new_module_id()
        self._check_new_id(module_id)
        T = np.eye(4) if T_world_root is None else np.asarray(T_world_root, dtype=float)
        if not _se3.is_rigid(T):
            raise EditError("the base pose of a new molecule must be a rigid 4x4 transform")
        return self._replace(
            modules=self.modules + (Module(module_id, t.name),),
            roots=self.roots + ((module_id, as_matrix_tuple(T)),),
            joint_values=self.joint_values + ((module_id, (0.0,) * t.n_axes),) if t.n_axes else self.joint_values,
        )

    def attach(
        self,
        type_name: str,
        port: int,
        to: PortRef | tuple[str, int],
        *,
        twist: int = 0,
        module_id: str | None = None,
    ) -> "Design":
        """Attach a new module by its ``port`` to the free port ``to`` of a placed one."""
        to = PortRef.of(to)
        t = self._check_type(type_name)
        self.module(to.module)
        self._check_port(to)
        if port not in t.port_numbers:
            raise EditError(f"module type {t.name} has no port {port} (ports: {', '.join(map(str, t.port_numbers))})")
        module_id = module_id or self.new_module_id()
        self._check_new_id(module_id)
        self._check_mate(self.type_of(to.module), to.port, t, port, twist, f"attach {t.name} port {port} to {to}")
        return self._replace(
            modules=self.modules + (Module(module_id, t.name),),
            connections=self.connections + (Connection(to, PortRef(module_id, port), int(twist)),),
            joint_values=self.joint_values + ((module_id, (0.0,) * t.n_axes),) if t.n_axes else self.joint_values,
        )

    def connect(self, a: PortRef | tuple[str, int], b: PortRef | tuple[str, int], *, twist: int = 0) -> "Design":
        """Connect two free ports of placed modules.

        Within one molecule this closes a loop: a loop of rigid links is
        accepted only if the port frames meet (else LoopClosureError with the
        distance, angle and the twists that would close it); a loop through
        joints is solved for joint values that close it. Across two molecules
        the second is moved onto the first.
        """
        a, b = PortRef.of(a), PortRef.of(b)
        self.module(a.module)
        self.module(b.module)
        self._check_port(a)
        self._check_port(b)
        if a == b:
            raise EditError(f"cannot connect port {a} to itself")
        where = f"connect {a} to {b}"
        self._check_mate(self.type_of(a.module), a.port, self.type_of(b.module), b.port, twist, where)
        if a.module == b.module and len(self.type_of(a.module).links) == 1:
            raise EditError(f"{where}: both ports are on the same rigid link")
        candidate = self._replace(connections=self.connections + (Connection(a, b, int(twist)),))
        return _loops.check_new_connection(self, candidate)

    def removal_plan(self, module_id: str) -> list[str]:
        """Modules that ``remove(module_id)`` would take away: it and whatever
        would be left floating (no longer joined to its molecule's root).

        Removing a root keeps the largest remaining piece (re-rooted where it
        stands) and removes the rest.
        """
        self.module(module_id)
        root = self.root_of(module_id)
        mol = next(m for m in self.molecules if module_id in m)
        rest = self._replace(connections=tuple(c for c in self.connections if not c.touches(module_id)))
        pieces = [p for p in rest.molecules if module_id not in p and p[0] in mol]
        if root != module_id:
            keep = next(p for p in pieces if root in p)
        else:
            keep = max(pieces, key=len) if pieces else []
        order = [m for m in mol if m not in keep]
        return order

    def remove(self, module_id: str) -> "Design":
        """Remove a module and whatever would float away (see removal_plan)."""
        gone = set(self.removal_plan(module_id))
        root = self.root_of(module_id)
        roots = [(r, T) for r, T in self.roots if r not in gone]
        if root in gone:
            kept = [m for m in next(mm for mm in self.molecules if module_id in mm) if m not in gone]
            if kept:
                # New root where it stands: its first link keeps its world pose.
                new_root = kept[0]
                poses = _loops.forward_kinematics_design(self)
                roots.append((new_root, as_matrix_tuple(poses[(new_root, 0)])))
        new = self._replace(
            modules=tuple(m for m in self.modules if m.id not in gone),
            connections=tuple(c for c in self.connections if c.a.module not in gone and c.b.module not in gone),
            roots=tuple(roots),
            joint_values=tuple((m, v) for m, v in self.joint_values if m not in gone),
        )
        return new

    # ------------------------------------------------------- environment
    @property
    def env(self) -> Environment:
        """The environment (empty if the design has none)."""
        return self.environment if self.environment is not None else Environment()

    def with_environment(self, environment: Environment | None) -> "Design":
        return self._replace(environment=None if environment is None or environment.empty else environment)

    def set_floor(self, z: float | str | None) -> "Design":
        """A floor at height ``z`` (m), ``"auto"`` (under the first root module), or none."""
        if z is None:
            return self.with_environment(self.env.model_copy(update={"floor": None}))
        try:
            floor = Floor(z=z)
        except ValueError as e:
            raise EditError(f"floor: {e}") from None
        return self.with_environment(Environment(floor=floor, obstacles=self.env.obstacles))

    def add_obstacle(self, obstacle: Obstacle) -> "Design":
        if any(o.name == obstacle.name for o in self.env.obstacles):
            raise EditError(f"an obstacle named {obstacle.name!r} exists already")
        return self.with_environment(Environment(floor=self.env.floor, obstacles=self.env.obstacles + (obstacle,)))

    def _obstacle_index(self, name: str) -> int:
        for i, o in enumerate(self.env.obstacles):
            if o.name == name:
                return i
        names = ", ".join(o.name for o in self.env.obstacles[:12]) or "none"
        raise EditError(f"unknown obstacle {name!r} (obstacles: {names})")

    def replace_obstacle(self, name: str, **changes) -> "Design":
        """The obstacle ``name`` with ``T_world=`` and/or ``shape=`` changed (validated)."""
        i = self._obstacle_index(name)
        old = self.env.obstacles[i]
        try:
            new = Obstacle.model_validate({**old.model_dump(), **{k: (v.model_dump() if hasattr(v, "model_dump")
                                                                      else np.asarray(v).tolist() if k == "T_world" else v)
                                                                   for k, v in changes.items()}})
        except ValueError as e:
            raise EditError(f"obstacle {name!r}: {e}") from None
        obs = list(self.env.obstacles)
        obs[i] = new
        return self.with_environment(Environment(floor=self.env.floor, obstacles=tuple(obs)))

    def remove_obstacle(self, name: str) -> "Design":
        i = self._obstacle_index(name)
        obs = self.env.obstacles[:i] + self.env.obstacles[i + 1:]
        return self.with_environment(Environment(floor=self.env.floor, obstacles=obs))

    def set_root_pose(self, module_id: str, T_world_root) -> "Design":
        if module_id not in dict(self.roots):
            raise EditError(f"module {module_id} is not the root of a molecule (roots: {', '.join(r for r, _ in self.roots)})")
        T = np.asarray(T_world_root, dtype=float)
        if not _se3.is_rigid(T):
            raise EditError("a base pose must be a rigid 4x4 transform")
        return self._replace(roots=tuple((r, as_matrix_tuple(T) if r == module_id else P) for r, P in self.roots))

    def with_q_vector(self, q: np.ndarray) -> "Design":
        """The same design with all joint values replaced (no checks, no closure)."""
        q = np.asarray(q, dtype=float)
        assert q.shape == (self.n_axes,), f"expected {self.n_axes} joint values, got {q.shape}"
        vals = []
        for m in self.modules:
            s = self.layout.axis_slices[m.id]
            if s.stop > s.start:
                vals.append((m.id, tuple(float(x) for x in q[s])))
        return self._replace(joint_values=tuple(vals))

    def set_joint_values(self, values: Mapping[str, float] | None = None, *, module: str | None = None,
                         module_values: Iterable[float] | None = None) -> "Design":
        """Set joint values by axis name (``{"J3_q2": 0.4}``) or for one module.

        Values outside an axis' limits are refused. In a design with loops
        through joints, the axes given are held and the others on the loops
        are solved so the loops stay closed; a pose that cannot close is
        refused with the residual.
        """
        q = self.q_vector()
        names = self.layout.axis_names
        index = {n: i for i, n in enumerate(names)}
        held: list[int] = []
        if module is not None:
            s = self.layout.axis_slices.get(module)
            if s is None:
                self.module(module)
            vals = list(module_values or [])
            if len(vals) != s.stop - s.start:
                raise EditError(f"module {module} has {s.stop - s.start} joint axes, got {len(vals)} values")
            q[s] = vals
            held.extend(range(s.start, s.stop))
        for name, v in (values or {}).items():
            if name not in index:
                shown = ", ".join(names[:12]) + (f", ... ({len(names)} in all)" if len(names) > 12 else "")
                raise EditError(f"unknown joint axis {name!r} (axes: {shown or 'none'})")
            q[index[name]] = float(v)
            held.append(index[name])
        if not np.all(np.isfinite(q)):
            raise EditError("joint values must be finite numbers")
        lim = self.axis_limits()
        for i in held:
            if q[i] < lim[i, 0] - tol.angle or q[i] > lim[i, 1] + tol.angle:
                raise EditError(
                    f"{names[i]} = {np.degrees(q[i]):.2f} deg is outside its limits "
                    f"[{np.degrees(lim[i, 0]):.1f}, {np.degrees(lim[i, 1]):.1f}] deg"
                )
        return _loops.close_loops(self.with_q_vector(q), held)
