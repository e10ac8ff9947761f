"""Reachable workspace of a link by Monte Carlo sampling of the joint space.

Joint values are drawn uniformly within ``model.limits`` on the axes that
move the link (the root-to-link tree path, see
:func:`~designer.kinematics._jacobian.path_axes`); every other axis keeps its value
from ``q_base``. The samples go through the batched ``model.fk`` ``batch`` at
a time, and the link origins (translation of T_world_link) are the points.

Loops through joints: a sample must satisfy every loop closure to be a
reachable pose. Two ways, chosen with ``loops``:

- ``"hold"`` (default): axes that lie on a loop through joints (any axis of a
  non-rigid chord) are held at their ``q_base`` values, which must close the
  loops, and only the other axes on the path are sampled. The closure
  residual of a chord depends only on the axes around its loop, so every
  sample is exactly as closed as ``q_base``. Cheap and fully batched, but it
  under-reports: the workspace is that of the loops frozen in one closed
  configuration.
- ``"project"``: all path axes are sampled, then each sample is projected
  onto the closure by ``solve_closure`` (moving the loop axes, within
  limits). Samples whose closure residual stays above ``10 * tol.closure``
  are dropped (counted in ``n_rejected``). Samples the closed loops' own
  mobility too, but costs a numerical solve per sample.

Collision-free sampling (``collision_model=``, a
:class:`~designer.physics._collision.CollisionModel` of the same design): samples
at which links interpenetrate are dropped and counted in ``n_colliding``.

The hull volume uses ``trimesh`` (which needs scipy for the convex hull);
degenerate point sets (a point, a curve, a flat patch) have volume 0.

Memory stays bounded whatever the count (issue 25): the samples go through
in batches, the bounding box is kept as it goes, and with
``keep_points=False`` only the vertices of the convex hull so far are kept
(a point inside the hull cannot change it), so ``points`` then holds those
vertices and ``n_points`` counts every reachable sample; ``on_points`` sees
each batch's points, e.g. to stream them into a PLY file (:class:`PlyWriter`).

``random_pose`` draws one pose the same way (loop axes held), refusing
draws at which links interpenetrate until one is free, at most
``MAX_DRAWS``: the page's Random pose and ``designer check --random``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from ..geometry import tol
from ..kinematics import path_axes, solve_closure
from ..kinematics._jacobian import _check_link, _check_q
from ..model import EditError

if TYPE_CHECKING:
    from ..model import Design

__all__ = ["MAX_WORKSPACE_SAMPLES", "NoFreePoseError", "PlyWriter", "RandomPose", "Workspace", "convex_hull_volume", "random_pose", "sample_workspace",
           "write_ply"]


@dataclass(frozen=True)
class Workspace:
    """Sampled workspace of one link (positions of its frame origin)."""

    points: np.ndarray  # (n, 3) reachable link origins, world frame, metres
    bbox_min: np.ndarray  # (3,)
    bbox_max: np.ndarray  # (3,)
    hull_volume: float | None  # m^3; None if trimesh/scipy cannot build a hull
    n_samples: int  # samples drawn (points plus rejected)
    link: int  # index into model.links
    link_label: str
    sampled_axes: tuple[str, ...]  # names of the axes that were sampled
    loops: str = "hold"  # how loop closures were treated ("hold", "project", "none")
    n_rejected: int = 0  # samples dropped because a loop would not close
    n_colliding: int | None = None  # samples dropped because links interpenetrate (None: not checked)
    q_samples: np.ndarray | None = field(default=None, repr=False)  # (n, n_axes) joint values of the points
    n_reached: int | None = None  # reachable samples when ``points`` holds only hull vertices (keep_points=False)

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0]) if self.n_reached is None else int(self.n_reached)

    def summary(self) -> dict:
        """JSON-friendly description (plain floats, ints, strings, lists)."""
        ext = (self.bbox_max - self.bbox_min).tolist() if self.n_points else None
        return {
            "link": self.link_label,
            "n_samples": int(self.n_samples),
            "n_points": self.n_points,
            "n_rejected": int(self.n_rejected),
            "n_colliding": None if self.n_colliding is None else int(self.n_colliding),
            "joint_loops": self.loops,  # how closed chains were sampled ("none": the design has none)
            "sampled_axes": list(self.sampled_axes),
            "bbox_min_m": [float(x) for x in self.bbox_min] if self.n_points else None,
            "bbox_max_m": [float(x) for x in self.bbox_max] if self.n_points else None,
            "extent_m": [float(x) for x in ext] if self.n_points else None,
            "hull_volume_m3": None if self.hull_volume is None else float(self.hull_volume),
        }


def convex_hull_volume(points: np.ndarray) -> float | None:
    """Volume of the convex hull of (n, 3) points via trimesh; 0.0 for a
    degenerate set (fewer than 4 points or all in a plane), None when the
    hull cannot be built at all (scipy missing)."""
    points = np.asarray(points, dtype=float)
    assert points.ndim == 2 and points.shape[1] == 3, f"expected (n, 3) points, got {points.shape}"
    if points.shape[0] < 4:
        return 0.0
    centred = points - points.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s[0] <= 0 or s[2] <= 1e-9 * s[0]:
        return 0.0
    try:
        import trimesh

        hull = trimesh.convex.convex_hull(points)
    except ImportError:
        return None
    except Exception:  # qhull refuses a (numerically) flat set
        return 0.0
    return float(abs(hull.volume))


# ``designer workspace --samples`` refuses more at once (docs/limits.md): memory stays bounded
# whatever the count, but at the few thousand collision-checked samples a second of a small design
# ten million take about an hour.
MAX_WORKSPACE_SAMPLES = 10_000_000


class _HullKeeper:
    """The points that can still be on the convex hull of everything seen: the hull's vertices,
    recomputed once more than ``slack`` new points have come. A set qhull cannot wrap (flat, a
    curve) is kept up to ``cap`` points (its volume is 0 whichever are kept)."""

    def __init__(self, slack: int = 65536, cap: int = 200_000):
        self.slack, self.cap = slack, cap
        self.kept = np.zeros((0, 3))
        self.pending: list[np.ndarray] = []
        self.n_pending = 0

    def add(self, P: np.ndarray) -> None:
        if P.shape[0]:
            self.pending.append(np.asarray(P, dtype=float))
            self.n_pending += P.shape[0]
            if self.n_pending > self.slack:
                self.reduce()

    def reduce(self) -> np.ndarray:
        pts = np.concatenate([self.kept, *self.pending]) if self.pending else self.kept
        self.pending, self.n_pending = [], 0
        if pts.shape[0] > 4:
            try:
                from scipy.spatial import ConvexHull

                pts = pts[ConvexHull(pts).vertices]
            except Exception:  # qhull refuses a (numerically) flat or degenerate set
                pts = pts[: self.cap]
        self.kept = pts
        return pts


def _loop_axes(model) -> np.ndarray:
    return np.array(sorted({a for c in model.chords if not c.rigid for a in c.axes}), dtype=int)


def sample_workspace(
    model,
    link: int,
    n_samples: int,
    *,
    rng: np.random.Generator | int | None = None,
    q_base: np.ndarray | None = None,
    batch: int = 4096,
    progress: Callable[[int, int], None] | None = None,
    loops: str = "hold",
    keep_q: bool = False,
    collision_model=None,
    keep_points: bool = True,
    on_points: Callable[[np.ndarray], None] | None = None,
) -> Workspace:
    """Sample the positions the origin of ``link`` (index into ``model.links``) can reach.

    Args:
        n_samples: joint samples to draw.
        rng: generator or seed (reproducible sampling).
        q_base: (n_axes,) values of the axes that are not sampled (default
            zeros); with loops through joints it must close them.
        batch: samples per ``model.fk`` call.
        progress: called as ``progress(done, total)`` after each batch.
        loops: ``"hold"`` or ``"project"`` (module doc); ignored without
            loops through joints.
        keep_q: also keep the joint values of the points in ``q_samples``.
        collision_model: the design's collision model: drop samples at which
            links interpenetrate (counted in ``n_colliding``).
        keep_points: keep every point (default); False keeps only the
            convex hull's vertices, so memory stays bounded (module doc).
        on_points: called with each batch's (m, 3) reachable points.
    """
    link = _check_link(model, link)
    n_samples = int(n_samples)
    batch = int(batch)
    assert n_samples >= 0 and batch >= 1, "n_samples must be >= 0 and batch >= 1"
    assert keep_points or not keep_q, "keep_q needs keep_points"
    assert loops in ("hold", "project"), f"loops must be 'hold' or 'project', got {loops!r}"
    q_base = np.zeros(model.n_axes) if q_base is None else _check_q(model, q_base).astype(float)
    assert q_base.shape == (model.n_axes,), f"q_base must be ({model.n_axes},), got {q_base.shape}"
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    lo, hi = model.limits[:, 0], model.limits[:, 1]

    axes = path_axes(model, link)
    loop_axes = _loop_axes(model)
    chords = [c for c in model.chords if not c.rigid]
    mode = "none"
    if chords:
        mode = loops
        if loops == "hold":
            res = model.closure_residual(model.fk(q_base), chords)
            err = float(np.linalg.norm(res))
            assert err <= 10 * tol.closure, (
                f"q_base does not close the design's loops (residual {err:.3g}); close them first "
                "(Design.set_joint_values does) or use loops='project'"
            )
            axes = np.setdiff1d(axes, loop_axes)

    pts, qs = [], []
    hull = None if keep_points else _HullKeeper()
    bmin, bmax = np.full(3, np.inf), np.full(3, -np.inf)
    reached = 0
    rejected = 0
    colliding = 0
    done = 0
    while done < n_samples:
        m = min(batch, n_samples - done)
        Q = np.broadcast_to(q_base, (m, model.n_axes)).copy()
        Q[:, axes] = gen.uniform(lo[axes], hi[axes], size=(m, axes.size))
        if mode == "project" and np.intersect1d(axes, loop_axes).size:
            ok = np.ones(m, dtype=bool)
            for i in range(m):
                Q[i], err = solve_closure(model, Q[i])
                ok[i] = err <= 10 * tol.closure
            rejected += int((~ok).sum())
            Q = Q[ok]
        if Q.shape[0] and collision_model is not None:
            poses = model.fk(Q)
            free = np.array([not collision_model.any_contact(T) for T in poses], dtype=bool)
            colliding += int((~free).sum())
            Q, P = Q[free], poses[free][:, link, :3, 3]
        else:
            P = model.fk(Q)[:, link, :3, 3] if Q.shape[0] else np.zeros((0, 3))
        P = np.ascontiguousarray(P)
        if P.shape[0]:
            bmin, bmax = np.minimum(bmin, P.min(axis=0)), np.maximum(bmax, P.max(axis=0))
            reached += P.shape[0]
            if on_points is not None:
                on_points(P)
        if hull is None:
            pts.append(P)
        else:
            hull.add(P)
        if keep_q:
            qs.append(Q)
        done += m
        if progress is not None:
            progress(done, n_samples)
    points = (np.concatenate(pts) if pts else np.zeros((0, 3))) if hull is None else hull.reduce()
    if not reached:
        bmin = bmax = np.full(3, np.nan)
    return Workspace(
        points=points,
        bbox_min=bmin,
        bbox_max=bmax,
        hull_volume=convex_hull_volume(points),
        n_samples=n_samples,
        link=link,
        link_label=model.labels[link],
        sampled_axes=tuple(model.axis_names[a] for a in axes),
        loops=mode,
        n_rejected=rejected,
        n_colliding=colliding if collision_model is not None else None,
        q_samples=(np.concatenate(qs) if qs else np.zeros((0, model.n_axes))) if keep_q else None,
        n_reached=None if hull is None else reached,
    )


def write_ply(points: np.ndarray, path: str | Path, *, binary: bool = False) -> Path:
    """Write (n, 3) points as a PLY point cloud (ASCII, or binary little-endian)."""
    points = np.asarray(points, dtype=float)
    assert points.ndim == 2 and points.shape[1] == 3, f"expected (n, 3) points, got {points.shape}"
    assert np.all(np.isfinite(points)), "points must be finite"
    path = Path(path)
    fmt = "binary_little_endian" if binary else "ascii"
    header = (
        f"ply\nformat {fmt} 1.0\ncomment modular-designer workspace samples (metres)\n"
        f"element vertex {points.shape[0]}\nproperty double x\nproperty double y\nproperty double z\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        if binary:
            f.write(points.astype("<f8").tobytes())
        else:
            np.savetxt(f, points, fmt="%.17g")
    return path


class PlyWriter:
    """A PLY point cloud written as the points come (ASCII), so that no more than one batch is in
    memory: the rows go to ``PATH.part`` beside it, and ``close`` writes the header (which needs
    the count) and the rows into ``path``, then removes the part file. ``abort`` removes it alone."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.part = self.path.with_name(self.path.name + ".part")
        self.path.parent.mkdir(parents=True, exist_ok=True)  # as every -o of the command line
        self._f = open(self.part, "wb")
        self.n = 0

    def add(self, points: np.ndarray) -> None:
        points = np.asarray(points, dtype=float)
        assert points.ndim == 2 and points.shape[1] == 3 and np.all(np.isfinite(points)), "points must be finite (n, 3)"
        np.savetxt(self._f, points, fmt="%.17g")
        self.n += points.shape[0]

    def close(self) -> Path:
        import shutil

        self._f.close()
        header = (f"ply\nformat ascii 1.0\ncomment modular-designer workspace samples (metres)\n"
                  f"element vertex {self.n}\nproperty double x\nproperty double y\nproperty double z\nend_header\n")
        with open(self.path, "wb") as out, open(self.part, "rb") as rows:
            out.write(header.encode("ascii"))
            shutil.copyfileobj(rows, out, 1 << 20)
        self.part.unlink()
        return self.path

    def abort(self) -> None:
        self._f.close()
        self.part.unlink(missing_ok=True)


# ------------------------------------------------------------ random poses
MAX_DRAWS = 500  # random_pose gives up after this many draws


class NoFreePoseError(EditError):
    """No random draw was collision-free within the bound; the design is unchanged."""


@dataclass(frozen=True)
class RandomPose:
    """A pose drawn by :func:`random_pose`: the design at it, and how it was found."""

    design: "Design"
    draws: int  # poses drawn until this one (1: the first was kept)
    collision_free: bool  # whether draws at which links interpenetrate were refused
    held: tuple[str, ...] = ()  # axes on loops through joints, kept at their values

    def describe(self) -> str:
        """``random pose: collision-free at draw 3``, for a status line."""
        if not self.collision_free:
            return "random pose (collisions allowed)"
        return f"random pose: collision-free at draw {self.draws}" + (
            f" (the {len(self.held)} axes on loops held)" if self.held else "")


def random_pose(
    design: "Design",
    rng: np.random.Generator | int | None = None,
    *,
    collision_free: bool = True,
    max_draws: int = MAX_DRAWS,
    meshes=None,
) -> RandomPose:
    """A random pose of ``design``: every axis uniform within its limits,
    except the axes on loops through joints, which keep their values (the
    design's close its loops, so every draw is as closed as it is; the pose
    is set as every edit sets one, ``Design.set_joint_values``).

    With ``collision_free`` (the default) draws at which links interpenetrate
    each other, the floor or an obstacle (deeper than ``tol.contact``) are
    refused and another is drawn, at most ``max_draws`` in all; then
    :class:`NoFreePoseError` says so, naming a contact of the last draw.
    """
    from ..model import model_of
    from ..physics import collision_model_of

    assert max_draws >= 1, "max_draws must be at least 1"
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    model = model_of(design)
    names = model.axis_names
    held = _loop_axes(model)
    free = np.setdiff1d(np.arange(model.n_axes), held)
    lo, hi = model.limits[:, 0], model.limits[:, 1]
    q0 = design.q_vector()
    cm = collision_model_of(design, meshes) if collision_free else None
    loops = held.size > 0

    def posed(q: np.ndarray) -> "Design":
        if loops:  # close_loops, as every edit does (the held axes close them already)
            return design.set_joint_values({names[i]: float(q[i]) for i in free})
        return design.with_q_vector(q)

    draws, last = 0, None
    while draws < max_draws:
        m = min(64, max_draws - draws)
        Q = np.broadcast_to(q0, (m, model.n_axes)).copy()
        Q[:, free] = gen.uniform(lo[free], hi[free], size=(m, free.size))
        P = model.fk(Q) if cm is not None and not loops else None
        for k in range(m):
            draws += 1
            d = posed(Q[k])
            if cm is None:
                return RandomPose(d, draws, False, tuple(names[i] for i in held))
            poses = P[k] if P is not None else model.fk(d.q_vector())
            if not cm.any_contact(poses):
                return RandomPose(d, draws, True, tuple(names[i] for i in held))
            last = poses
    from ..physics._collision import weld_groups

    found = cm.contacts(last)
    group = weld_groups(model)

    def weld(ref) -> int:  # the floor and obstacles are the world's, -1
        return int(group[model.index[ref]]) if ref in model.index else -1

    stuck = [c for c in found if weld(c.a) == weld(c.b)]  # no joint moves one against the other
    if stuck:
        example = f" ({stuck[0].describe(design)} at every pose: no joint moves one against the other)"
    else:
        example = f" (the last: {found[0].describe(design)})" if found else ""
    loop_note = f", the {held.size} axes on loops held" if loops else ""
    draws_text = f"{max_draws} random draws" if max_draws > 1 else "1 random draw"
    raise NoFreePoseError(
        f"no collision-free pose in {draws_text} (every axis uniform within its limits{loop_note}): at each, "
        f"links interpenetrate each other, the floor or an obstacle{example}. Such poses are rare or there are "
        "none: pose the design by hand, or draw with collisions allowed")
