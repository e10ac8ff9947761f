"""The panel's views of a design, as markdown and SVG: metrics, physics, the load chart, collisions, the worst case.

Pure functions of the design and its derived values; every value from a
file goes through ``_markup``. The app computes them once per change and
every page shows the same text.
"""

from __future__ import annotations

import numpy as np

from ..model import Design
from ._linking import data_attr, link_docs
from ._markup import Html, Md, cell, esc, html_esc

# What the Metrics tab calls each metric (designer.graph.metrics' keys, and the
# two the app adds), in the order shown: (name a student reads, one line on what
# it means). docs/metrics.md gives the definitions.
METRICS: dict[str, tuple[str, str]] = {
    "modules": ("Modules", "modules in the design"),
    "links": ("Links (N)", "rigid bodies: the graph's vertices"),
    "joints": ("Joints (M)", "internal joints and connectors: the graph's edges"),
    "joints_by_type": ("Joints by type", "s spherical, r revolute, p prismatic, c connector"),
    "dof": ("Joint freedoms (dof)", "sum over the joints: s = 3, r = p = 1, c = 0"),
    "loops": ("Closed loops", "independent cycles of the graph, M - N + molecules"),
    "mobility_gruebler": ("Mobility, Gruebler (dof)", "joint freedoms - 6 x loops (Gruebler-Kutzbach)"),
    "rigid_loops": ("Rigid loops", "loops of connectors only: they remove no freedom"),
    "mobility_effective": ("Mobility, effective (dof)", "joint freedoms - 6 x the loops that are not rigid"),
    "complexity": ("Graph complexity (N + M)", "the paper's measure: links plus joints"),
    "longest_chain": ("Longest chain (links)", "links on the longest path from a root to an end-effector"),
    "diameter": ("Graph diameter (joints)", "most joints between two links of one molecule"),
    "end_effectors": ("End-effectors", "leaf links and tool links, by AIM row label"),
    "branch_points": ("Branch points", "links with three or more joints"),
    "molecules": ("Molecules", "separate assemblies (the design is a colony of them)"),
    "repeated_pattern": ("Repeated pattern", "the smallest unit the design is copies of"),
    "robot_hash": ("Robot hash", "the same for the same robot, whatever the module ids and edit order"),
    "same_robot_as": ("Same robot as", "examples or search results that are this robot"),
}
METRICS_HEAD = "| Metric | Value |"


def metric_key(label: str) -> str:
    """The metric key of a name the Metrics tab shows (or ``label`` itself)."""
    return next((k for k, (name, _) in METRICS.items() if name == label), label)


def metrics_markdown(m: dict) -> Md:
    """The metrics as a table of readable names and values (each name's meaning on hover), then what each means."""
    rows = [METRICS_HEAD, "|---|---|"]
    legend = []
    for k, v in m.items():
        if k == "repeated_pattern":
            v = "none" if v is None else f"{v['copies']} copies of a {v['unit_modules']}-module unit ({', '.join(v['unit_types'])})"
        elif isinstance(v, dict):
            v = ", ".join(f"{a}: {b}" for a, b in v.items()) or "none"
        elif isinstance(v, list):
            v = ", ".join(map(str, v)) or "none"
        name, meaning = METRICS.get(k, (k, ""))
        # The name explains itself on hover (the browser's tooltip of a title; viser's hint= is for inputs only).
        shown = f'<span title="{html_esc(meaning)}">{cell(name)}</span>' if meaning else cell(name)
        rows.append(f"| {shown} | {cell(v)} |")
        if meaning:
            legend.append(f"- *{esc(name)}*: {esc(meaning)}")
    return link_docs(Md("\n".join(rows) + "\n\n**What they mean**\n\n" + "\n".join(legend)
                        + "\n\nDefinitions, with the paper's: docs/metrics.md"))


def aim_markdown(aim) -> Md:
    """The AIM as the paper prints it, its non-zero entries in bold, then a legend."""
    # Row and column labels carry data-link / data-joint: the linked views find them (app/_linking.py).
    head = "| | " + " | ".join(f'<span data-joint="{html_esc(x)}">{cell(x)}</span>' for x in aim.joint_labels) + " | type |"
    sep = "|---" * (len(aim.joint_labels) + 2) + "|"
    rows = [f'| <span data-link="{html_esc(lab)}">**{cell(lab)}**</span> | '
            + " | ".join(f"**{int(v)}**" if v else "0" for v in row) + f" | {cell(t)} |"
            for lab, row, t in zip(aim.link_labels, aim.matrix, aim.link_types)]
    rows.append("| **type** | " + " | ".join(cell(x) for x in aim.joint_types) + " | 0 |")
    legend = ("**How to read it**: a row per link (L1, L2, ...: each module's base link first), a column per "
              "joint (J1, ...). An internal joint's column holds **-1** at the link it starts from and **1** at "
              "the link it moves; a connector's column holds, at each of its two links, the **port number** "
              "where they dock. Last row, the joint type: **s** spherical, **r** revolute, **p** prismatic, "
              "**c** connector (rigid). Last column, the link's type code from the catalog (such as **P**). "
              "Point at a row or column to see its link or joint in the 3-D view; a click keeps it there. "
              "Numbering and the paper's Section 3: docs/design-model.md.")
    return Md("\n".join([head, sep, *rows]) + "\n\n") + link_docs(Md(legend))


def slider_range(limits_deg, value_deg: float, step: float) -> tuple[float, float, float]:
    """A slider's (min, max, initial value) in degrees, on its step's grid:
    the limits rounded inwards (a slider never offers a value past a limit;
    "-170.002307" reads "-170"), the value to the nearest step inside them,
    so the page shows as many decimals as the step has."""
    lo, hi = float(limits_deg[0]), float(limits_deg[1])
    rlo, rhi = np.ceil(lo / step - 1e-9) * step, np.floor(hi / step + 1e-9) * step
    if rlo > rhi:  # a range narrower than a step: keep it as it is
        rlo, rhi = lo, hi
    v = float(np.clip(np.round(value_deg / step) * step, rlo, rhi))
    return float(rlo), float(rhi), v


COLLISIONS_SHOWN = 6
WORST_SAMPLES = 2000
CHART_AXES = 36


def physics_markdown(design: Design, summary: dict | None, n_contacts: int, error: str | None = None) -> Md:
    if error:
        return Md(f"**Physics**: could not be computed ({esc(error)})")
    if not design.modules or summary is None:
        return Md("**Physics**: the design is empty.")
    lines = [f"**Mass**: {summary['mass_kg']:.3f} kg"]
    worst, ratio = summary["worst_axis"], summary["max_load_ratio"]
    if worst is None:
        lines.append("**Load**: no joint axis gives a torque limit.")
    else:
        over = [a for a, r in summary["load_ratio"].items() if r is not None and r > 1]
        verdict = "it cannot hold this pose" if over else "it holds this pose"
        lines.append(f"**Worst axis**: {esc(worst)}, {ratio * 100:.0f} % of its torque limit "
                     f"({summary['gravity_torques'][worst]:+.3f} N m); {verdict}"
                     + (f" ({len(over)} axes over their limit)" if over else ""))
    lines.append(f"**Collisions**: {n_contacts or 'none'}")
    lines.append("How these are computed: docs/physics.md." + (" Point at a bar of the chart to see its joint in "
                                                                 "the 3-D view." if worst is not None else ""))
    return link_docs(Md("\n\n".join(lines)))


def _ratio_color(r: float) -> str:
    if r >= 1.0:
        return "#d62728"
    if r >= 0.8:
        return "#ff7f0e"
    if r >= 0.5:
        return "#e6c229"
    return "#2ca02c"


def load_chart_svg(summary: dict | None) -> Html:
    """Bars of |tau| / tau_max per axis (the largest first when there are
    many), coloured by how close each is to its limit; a line at 100 %."""
    if not summary:
        return Html("")
    items = [(a, r) for a, r in summary["load_ratio"].items() if r is not None]
    if not items:
        return Html("")
    note = ""
    if len(items) > CHART_AXES:
        note = f"the {CHART_AXES} most loaded of {len(items)} axes"
        items = sorted(items, key=lambda x: -x[1])[:CHART_AXES]
    top = max(1.2, max(r for _, r in items) * 1.05)
    # Room for the longest axis name on the left and the longest percentage on
    # the right (11 px and 10 px type, about 0.62 em a character), so no label
    # is clipped; the picture is as wide as the panel (width 100 %, scaled).
    bar, gap, h = 14, 4, 18 * len(items) + 30
    width = 360
    left = 8 + int(max(len(a) for a, _ in items) * 11 * 0.62)
    right = 8 + int(max(len(f"{r * 100:.0f}%") for _, r in items) * 10 * 0.62)
    scale = (width - left - right) / top
    rows = []
    for k, (a, r) in enumerate(items):
        y = 10 + k * (bar + gap)
        w = max(1.0, min(r, top) * scale)
        # A row is a group the linked views find (app/_linking.py), over a full-width band the pointer meets.
        rows.append(f'<g{data_attr("axis", a)}><rect class="bar-hit" x="0" y="{y - gap / 2:.0f}" width="{width}" '
                    f'height="{bar + gap}" fill="transparent"/>'
                    f'<text x="{left - 4}" y="{y + bar - 3}" text-anchor="end" font-size="11">{html_esc(a)}</text>'
                    f'<rect x="{left}" y="{y}" width="{w:.1f}" height="{bar}" fill="{_ratio_color(r)}"/>'
                    f'<text x="{left + w + 3:.1f}" y="{y + bar - 3}" font-size="10">{r * 100:.0f}%</text></g>')
    x1 = left + scale
    rows.append(f'<line x1="{x1:.1f}" y1="4" x2="{x1:.1f}" y2="{h - 14}" stroke="#444" stroke-dasharray="3,2"/>'
                f'<text x="{x1:.1f}" y="{h - 2}" text-anchor="middle" font-size="10">100% of the limit</text>')
    head = (f'<div style="font-size:11px">Torque used at this pose, % of the servo\'s limit'
            f'{" (" + note + ")" if note else ""}</div>')
    return Html(f'{head}<svg class="load-chart" xmlns="http://www.w3.org/2000/svg" width="100%" '
                f'viewBox="0 0 {width} {h}" preserveAspectRatio="xMinYMin meet">{"".join(rows)}</svg>')


def worst_case_markdown(design: Design, result: dict | None, error: str | None, now: Design) -> Md:
    if error:
        return Md(f"Worst case: could not be sampled ({esc(error)})")
    if result is None or result.get("max_load_ratio") is None:
        return Md("Worst case: no joint axis gives a torque limit (or no collision-free sample).")
    stale = "" if (now.modules, now.connections) == (design.modules, design.connections) else \
        " (for the design as it was when you pressed the button)"
    skipped = result.get("n_colliding")
    how = ("*Show this pose* sets the design to it (Undo goes back)." if not stale else
           "The design has changed since: sample again to see its worst pose.")
    return Md(f"**Worst case{stale}**: {esc(result['axis'])} at {result['max_load_ratio'] * 100:.0f} % of its limit "
              f"({result['torque_nm']:+.3f} N m) over {result['n_evaluated']} poses"
              + (f" ({skipped} colliding ones skipped)" if skipped else "") + f". {how}")


def collisions_markdown(design: Design, contacts, unchecked: tuple[str, ...] = ()) -> Md:
    """The page's collision line: none, or the pairs (deepest first) with depths."""
    note = f" (not checked: {', '.join(esc(u) for u in unchecked)}, which give no collision shapes)" if unchecked else ""
    if not contacts:
        return Md(f"**Collisions**: none{note}")
    lines = [f"**Collisions**: {len(contacts)} pair{'s' if len(contacts) > 1 else ''} interpenetrate{note}"]
    labels = design.layout.link_labels
    for c in contacts[:COLLISIONS_SHOWN]:
        # The pair's link labels, for the linked views (app/_linking.py): pointing at the line highlights them.
        pair = " ".join(str(labels[r]) for r in (getattr(c, "a", None), getattr(c, "b", None)) if r in labels)
        lines.append(f'- <span data-links="{html_esc(pair)}">{esc(c.describe(design))}</span>')
    if len(contacts) > COLLISIONS_SHOWN:
        lines.append(f"- ... and {len(contacts) - COLLISIONS_SHOWN} more")
    return Md("\n".join(lines))
