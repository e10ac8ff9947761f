"""The panel's views of a design, as markdown and SVG: metrics, physics, the load chart, collisions, the worst case.

Pure functions of the design and its derived values; every value from a
file goes through ``_markup``. The app computes them once per change and
every page shows the same text.
"""

from __future__ import annotations

from ..model import Design
from ._markup import Html, Md, cell, esc, html_esc


def metrics_markdown(m: dict) -> Md:
    rows = ["| metric | value |", "|---|---|"]
    for k, v in m.items():
        if k == "repeated_pattern":
            v = "none" if v is None else f"{v['copies']} copies of a {v['unit_modules']}-module unit ({', '.join(v['unit_types'])})"
        elif isinstance(v, dict):
            v = ", ".join(f"{a}: {b}" for a, b in v.items()) or "none"
        elif isinstance(v, list):
            v = ", ".join(map(str, v)) or "none"
        rows.append(f"| {cell(k)} | {cell(v)} |")
    return Md("\n".join(rows))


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
    return Md("\n\n".join(lines))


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
        rows.append(f'<text x="{left - 4}" y="{y + bar - 3}" text-anchor="end" font-size="11">{html_esc(a)}</text>'
                    f'<rect x="{left}" y="{y}" width="{w:.1f}" height="{bar}" fill="{_ratio_color(r)}"/>'
                    f'<text x="{left + w + 3:.1f}" y="{y + bar - 3}" font-size="10">{r * 100:.0f}%</text>')
    x1 = left + scale
    rows.append(f'<line x1="{x1:.1f}" y1="4" x2="{x1:.1f}" y2="{h - 14}" stroke="#444" stroke-dasharray="3,2"/>'
                f'<text x="{x1:.1f}" y="{h - 2}" text-anchor="middle" font-size="10">100% of the limit</text>')
    head = f'<div style="font-size:11px">Load ratio |tau| / tau_max{" (" + note + ")" if note else ""}</div>'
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
    for c in contacts[:COLLISIONS_SHOWN]:
        lines.append(f"- {esc(c.describe(design))}")
    if len(contacts) > COLLISIONS_SHOWN:
        lines.append(f"- ... and {len(contacts) - COLLISIONS_SHOWN} more")
    return Md("\n".join(lines))
