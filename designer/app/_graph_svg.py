"""Draw the kinematic graph as an SVG picture, as the paper draws it.

Links are circles labelled ``L<i>``; spherical (and other internal) joints
are single lines with an arrow from the -1 link to the 1 link; connectors
are double lines with the port number written at each end. Layout: links in
layers by breadth-first distance from each molecule's root link (a tree
reads top-down; loop edges run across layers).
"""

from __future__ import annotations

import math

import networkx as nx

from ..graph import kinematic_graph
from ..model import Design, LinkRef
from ._markup import Html, html_esc


def layout(design: Design, g: nx.MultiGraph) -> dict[str, tuple[float, float]]:
    simple = nx.Graph(g)
    pos: dict[str, tuple[float, float]] = {}
    x0 = 0.0
    roots = [design.layout.link_labels[LinkRef(r, 0)] for r, _ in design.roots]
    for r in roots:
        if r not in simple:
            continue
        layers: dict[int, list[str]] = {}
        for n, d in nx.single_source_shortest_path_length(simple, r).items():
            layers.setdefault(d, []).append(n)
        width = max(len(v) for v in layers.values())
        for depth, nodes in layers.items():
            nodes.sort(key=lambda s: int(s[1:]))
            for k, n in enumerate(nodes):
                pos[n] = (x0 + (k + 0.5) * (width / len(nodes)), float(depth))
        x0 += width + 0.5
    for n in g.nodes:  # anything unreached (should not happen)
        pos.setdefault(n, (x0, 0.0))
    return pos


def graph_svg(design: Design, *, unit: float = 70.0, max_nodes: int = 400) -> Html:
    g = kinematic_graph(design)
    if g.number_of_nodes() == 0:
        return Html("<p><i>empty design</i></p>")
    if g.number_of_nodes() > max_nodes:
        return Html(f"<p><i>{g.number_of_nodes()} links: too many to draw legibly; see the AIM and metrics.</i></p>")
    pos = layout(design, g)
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    pad = 30.0
    W = (max(xs) - min(xs)) * unit + 2 * pad
    H = (max(ys) - min(ys)) * unit + 2 * pad
    P = {n: ((x - min(xs)) * unit + pad, (y - min(ys)) * unit + pad) for n, (x, y) in pos.items()}
    r = 13.0
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W:.0f}" height="{H:.0f}" viewBox="0 0 {W:.0f} {H:.0f}" '
           f'font-family="sans-serif" font-size="10" class="kinematic-graph">',
           '<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" markerHeight="7" '
           'orient="auto-start-reverse"><path d="M 0 0 L 10 5 L 0 10 z" fill="#333"/></marker></defs>']
    seen_pairs: dict[frozenset, int] = {}
    for u, v, key, d in g.edges(keys=True, data=True):
        (x1, y1), (x2, y2) = P[u], P[v]
        pair = frozenset((u, v))
        k = seen_pairs.get(pair, 0)
        seen_pairs[pair] = k + 1
        dx, dy = x2 - x1, y2 - y1
        length = math.hypot(dx, dy) or 1.0
        ux, uy = dx / length, dy / length
        nx_, ny_ = -uy, ux
        off = 8.0 * k  # parallel joints between the same links
        ax, ay = x1 + ux * r + nx_ * off, y1 + uy * r + ny_ * off
        bx, by = x2 - ux * r + nx_ * off, y2 - uy * r + ny_ * off
        label = html_esc(d["label"])
        if d["type"] == "c":
            for s in (-2.0, 2.0):
                out.append(f'<line x1="{ax + nx_ * s:.1f}" y1="{ay + ny_ * s:.1f}" x2="{bx + nx_ * s:.1f}" '
                           f'y2="{by + ny_ * s:.1f}" stroke="#555" stroke-width="1.2" data-joint="{label}"/>')
            ports = d["ports"]
            for node, (px, py) in ((u, (ax, ay)), (v, (bx, by))):
                pnum = ports.get(node)
                if isinstance(pnum, tuple):
                    pnum = "/".join(map(str, pnum))
                pnum = html_esc(pnum)
                sgn = 1 if node == u else -1
                out.append(f'<text x="{px + ux * 10 * sgn + nx_ * 9:.1f}" y="{py + uy * 10 * sgn + ny_ * 9 + 3:.1f}" '
                           f'fill="#b00" text-anchor="middle">{pnum}</text>')
        else:
            (sx, sy), (tx, ty) = ((ax, ay), (bx, by)) if d["source"] == u else ((bx, by), (ax, ay))
            out.append(f'<line x1="{sx:.1f}" y1="{sy:.1f}" x2="{tx:.1f}" y2="{ty:.1f}" stroke="#333" stroke-width="1.5" '
                       f'marker-end="url(#arrow)" data-joint="{label}"/>')
        mx, my = (ax + bx) / 2 + nx_ * 12, (ay + by) / 2 + ny_ * 12
        out.append(f'<text x="{mx:.1f}" y="{my:.1f}" fill="#236" text-anchor="middle">{label} {html_esc(d["type"])}</text>')
    for n, (x, y) in P.items():
        attrs = g.nodes[n]
        fill = "#fde" if attrs["end_effector"] else "#eef"
        out.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{r}" fill="{fill}" stroke="#224" data-link="{html_esc(n)}"/>')
        out.append(f'<text x="{x:.1f}" y="{y + 3.5:.1f}" text-anchor="middle" font-weight="bold">{html_esc(n)}</text>')
    out.append("</svg>")
    legend = ("<p style='font-size:11px'>Links L<i>i</i> (vertices); single arrow: internal joint from -1 to 1; "
              "double line: connector, red numbers are the ports.</p>")
    return Html("".join(out) + legend)
