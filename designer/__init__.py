"""Modular Designer: configurations of modular robots as kinematic graphs.

Layers (each imports only the ones above it):

- ``designer.core``: the pure model (catalog, design and edits, AIM, graph
  and metrics, kinematics, URDF); no viser.
- ``designer.session``: a design session (undo/redo, autosave); no viser.
- ``designer.app``: thin viser bindings (``designer serve``).
- ``designer.testing``: drive a running designer over its websocket, as a
  browser would, and read back what the page shows.
"""

__version__ = "0.1.0"


def _lazy_facade(package: str, sources: dict[str, tuple[str, ...]]):
    """``(__getattr__, __dir__)`` for a package facade (PEP 562) whose public names are
    imported on first use: ``sources`` maps a module (relative to ``package``) to the names
    it gives. ``import designer.model`` then costs nothing, and ``designer --version`` or
    ``designer aim`` load only the modules they use (issue 19). A private name the map does
    not hold is tried as a submodule (``designer.model._catalog``), as an eager import made it
    an attribute before."""
    import importlib
    import sys

    where = {name: mod for mod, names in sources.items() for name in names}

    def __getattr__(name: str):
        mod = where.get(name)
        if mod is None:
            if name.startswith("_") and not name.startswith("__"):
                try:
                    return importlib.import_module(f"{package}.{name}")
                except ModuleNotFoundError as e:
                    if e.name != f"{package}.{name}":
                        raise
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(mod, package), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__


def usable_cpus(*, cgroup_root: str = "/sys/fs/cgroup", proc_cgroup: str = "/proc/self/cgroup",
                affinity: set[int] | None = None) -> int:
    """The CPUs this process may use, at least 1: those it may run on (``sched_getaffinity``, which
    ``docker run --cpuset-cpus`` sets), fewer when a cgroup quota allows less time (``docker run
    --cpus 1.5``: cgroup v2 ``cpu.max`` "150000 100000", or v1 ``cpu.cfs_quota_us`` /
    ``cpu.cfs_period_us``), rounded up. ``os.cpu_count()`` counts the host's CPUs instead, so a
    container given 2 of 64 started 63 Explore workers. The keywords exist for tests."""
    import math
    import os

    if affinity is None:
        try:
            affinity = os.sched_getaffinity(0)
        except (AttributeError, OSError):  # not on Linux
            affinity = set(range(os.cpu_count() or 1))
    n = max(1, len(affinity))

    def read(path: str) -> str | None:
        try:
            with open(path) as f:
                return f.read().strip()
        except OSError:
            return None

    quotas: list[float] = []
    where = ["/"]
    text = read(proc_cgroup) or ""
    for line in text.splitlines():  # "0::/user.slice/..." (v2) or "4:cpu,cpuacct:/docker/..." (v1)
        parts = line.split(":", 2)
        if len(parts) == 3 and (parts[0] == "0" or "cpu" in parts[1].split(",")):
            where.insert(0, parts[2] or "/")
    for rel in where:
        base = os.path.join(cgroup_root, rel.lstrip("/"))
        v2 = read(os.path.join(base, "cpu.max"))
        if v2:
            q, _, period = v2.partition(" ")
            if q != "max" and q.isdigit() and period.isdigit() and int(period) > 0:
                quotas.append(int(q) / int(period))
        for v1_base in (base, os.path.join(cgroup_root, "cpu", rel.lstrip("/")),
                        os.path.join(cgroup_root, "cpu,cpuacct", rel.lstrip("/"))):
            q, period = read(os.path.join(v1_base, "cpu.cfs_quota_us")), read(os.path.join(v1_base, "cpu.cfs_period_us"))
            if q and period and q.lstrip("-").isdigit() and period.isdigit() and int(q) > 0 and int(period) > 0:
                quotas.append(int(q) / int(period))
    if quotas:
        n = min(n, max(1, math.ceil(min(quotas) - 1e-9)))
    return n
