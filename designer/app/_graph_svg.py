"""Draw the kinematic graph as an SVG picture, as the paper draws it.

Links are circles labelled ``L<i>`` (the module's id beside them); spherical
(and other internal) joints are single lines with an arrow from the -1 link
to the 1 link; connectors are double lines with the port number written at
each end.

Layout, sized to the panel (``PANEL_WIDTH``; the picture scales down in a
narrower one): each molecule's links in layers by breadth-first distance
from its root link, ordered within a layer as a depth-first walk of that
tree visits them (so the tree's edges never cross; only a loop's closing
edge can), each parent centred over its children. A molecule that is a
plain chain snakes in rows across the width instead of one tall column.
Labels are placed one by one where they overlap no circle and no label
placed before them.
"""

from __future__ import annotations

import math

import networkx as nx

from ..graph import kinematic_graph
from ..model import Design, LinkRef
from ._linking import data_attr
from ._markup import Html, html_esc

PANEL_WIDTH = 360.0
"""The picture's width in px (the control panel's content width)."""
PAD = 34.0
RADIUS = 13.0
ROW = 64.0
"""Vertical distance between layers (px)."""
MAX_GAP = 110.0
"""Most horizontal room between neighbours in a layer (px)."""
FONT = 10.0
_HIT = 'class="joint-hit" stroke="transparent" stroke-width="9" fill="none" pointer-events="stroke"'
"""An invisible wide stroke over a joint's line(s), where the pointer finds the joint (and the panel marks it)."""
CHAR_W = 5.8
"""Estimated width of a character at FONT px (sans-serif), for label placement."""


def _num(label: str) -> int:
    try:
        return int(label[1:])
    except ValueError:
        return 0


def _bfs_tree(simple: nx.Graph, root: str) -> tuple[dict[str, int], dict[str, list[str]]]:
    """Depth of each node and its BFS children (by label number)."""
    depth = {root: 0}
    children: dict[str, list[str]] = {root: []}
    frontier = [root]
    while frontier:
        nxt = []
        for u in frontier:
            for v in sorted(simple.neighbors(u), key=_num):
                if v not in depth:
                    depth[v] = depth[u] + 1
                    children[u].append(v)
                    children[v] = []
                    nxt.append(v)
        frontier = nxt
    return depth, children


def _path_order(simple: nx.Graph, nodes: set[str], root: str) -> list[str] | None:
    """The nodes as one path (from the end nearer the root), or None if they are not a simple path."""
    sub = simple.subgraph(nodes)
    if len(nodes) < 2 or not nx.is_tree(sub) or max(d for _n, d in sub.degree()) > 2:
        return None
    ends = [n for n, d in sub.degree() if d == 1]
    dist = nx.single_source_shortest_path_length(sub, root)
    start = min(ends, key=lambda n: (dist[n], _num(n)))
    order, prev = [start], None
    while len(order) < len(nodes):
        cur = order[-1]
        nxt = next(v for v in sub.neighbors(cur) if v != prev)
        prev = cur
        order.append(nxt)
    return order


def layout(design: Design, g: nx.MultiGraph, width: float = PANEL_WIDTH) -> dict[str, tuple[float, float]]:
    """Pixel positions of the graph's nodes (before padding), molecule after molecule, top to bottom."""
    simple = nx.Graph(g)
    simple.remove_edges_from(nx.selfloop_edges(simple))
    pos: dict[str, tuple[float, float]] = {}
    inner = width - 2 * PAD
    y0 = 0.0
    roots = [design.layout.link_labels[LinkRef(r, 0)] for r, _ in design.roots]
    roots += sorted((n for n in g.nodes if n not in roots), key=_num)  # anything not reached from a root
    for r in roots:
        if r not in simple or r in pos:
            continue
        depth, children = _bfs_tree(simple, r)
        nodes = set(depth)
        path = _path_order(simple, nodes, r)
        per_row = max(2, int(inner // 72.0) + 1)
        if path is not None and len(path) > per_row:
            gap = inner / (per_row - 1)
            for k, n in enumerate(path):
                row, col = divmod(k, per_row)
                col = col if row % 2 == 0 else per_row - 1 - col
                pos[n] = (col * gap, y0 + row * ROW)
            y0 += ((len(path) - 1) // per_row + 1) * ROW + ROW * 0.6
            continue
        # Tidy tree: leaves in depth-first order get consecutive slots; a parent sits over its children.
        slot: dict[str, float] = {}
        counter = [0]

        def place(u: str) -> float:
            kids = children[u]
            if not kids:
                slot[u] = float(counter[0])
                counter[0] += 1
            else:
                xs = [place(v) for v in kids]
                slot[u] = (xs[0] + xs[-1]) / 2
            return slot[u]

        place(r)
        n_slots = max(counter[0], 1)
        gap = min(MAX_GAP, inner / max(n_slots - 1, 1))
        offset = (inner - gap * (n_slots - 1)) / 2
        for n in nodes:
            pos[n] = (offset + slot[n] * gap, y0 + depth[n] * ROW)
        y0 += (max(depth.values()) + 1) * ROW + ROW * 0.6
    return pos


class _Placer:
    """Boxes already on the picture (in a grid of CELL px, so a check looks
    only at its neighbours); ``place`` puts a label at the first free candidate."""

    CELL = 40.0

    def __init__(self, width: float, height: float):
        self.grid: dict[tuple[int, int], list[tuple[float, float, float, float]]] = {}
        self.width, self.height = width, height

    def _cells(self, box):
        c = self.CELL
        for i in range(int(box[0] // c), int(box[2] // c) + 1):
            for j in range(int(box[1] // c), int(box[3] // c) + 1):
                yield i, j

    def add(self, box) -> None:
        for k in self._cells(box):
            self.grid.setdefault(k, []).append(box)

    def free(self, box) -> bool:
        x0, y0, x1, y1 = box
        if x0 < 1 or y0 < 1 or x1 > self.width - 1 or y1 > self.height - 1:
            return False
        return all(x1 <= a or x0 >= c or y1 <= b or y0 >= d
                   for k in self._cells(box) for a, b, c, d in self.grid.get(k, ()))

    def place(self, text: str, candidates, size: float = FONT) -> tuple[float, float]:
        """Centre of the chosen spot (the first free candidate, else the first)."""
        w, h = len(text) * CHAR_W * size / FONT + 2, size + 2
        chosen = None
        for cx, cy in candidates:
            box = (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)
            if self.free(box):
                chosen = (cx, cy)
                break
        if chosen is None:
            chosen = candidates[0]
        cx, cy = chosen
        self.add((cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2))
        return chosen


def _text(x: float, y: float, text: str, *, fill: str = "#236", size: float = FONT, weight: str = "",
          cls: str = "") -> str:
    # (x, y) is the label's centre: SVG puts the baseline about a third of the size below it.
    extra = f' font-weight="{weight}"' if weight else ""
    extra += f' font-size="{size:g}"' if size != FONT else ""
    extra += f' class="{cls}"' if cls else ""
    return (f'<text x="{x:.1f}" y="{y + size * 0.35:.1f}" text-anchor="middle" fill="{fill}"{extra}>'
            f'{html_esc(text)}</text>')


def graph_svg(design: Design, *, width: float = PANEL_WIDTH, max_nodes: int = 400) -> Html:
    g = kinematic_graph(design)
    if g.number_of_nodes() == 0:
        return Html("<p><i>empty design</i></p>")
    if g.number_of_nodes() > max_nodes:
        return Html(f"<p><i>{g.number_of_nodes()} links: too many to draw legibly; see the AIM and metrics.</i></p>")
    raw = layout(design, g, width)
    xs = [p[0] for p in raw.values()]
    ys = [p[1] for p in raw.values()]
    P = {n: (x - min(xs) + PAD + (width - 2 * PAD - (max(xs) - min(xs))) / 2, y - min(ys) + PAD)
         for n, (x, y) in raw.items()}
    W = width
    H = (max(ys) - min(ys)) + 2 * PAD
    r = RADIUS
    placer = _Placer(W, H)
    for x, y in P.values():
        placer.add((x - r - 1, y - r - 1, x + r + 1, y + r + 1))
    lines: list[str] = []
    labels: list[str] = []
    seen_pairs: dict[frozenset, int] = {}
    for u, v, _key, d in sorted(g.edges(keys=True, data=True), key=lambda e: _num(e[3]["label"])):
        (x1, y1), (x2, y2) = P[u], P[v]
        label = d["label"]
        if u == v:  # a connector from a link to itself: a small loop above it
            lines.append(f'<g data-joint="{html_esc(label)}"><circle cx="{x1:.1f}" cy="{y1 - r - 6:.1f}" r="6" '
                         f'fill="none" stroke="#555" data-joint="{html_esc(label)}"/>'
                         f'<circle cx="{x1:.1f}" cy="{y1 - r - 6:.1f}" r="6" {_HIT}/></g>')
            tx, ty = placer.place(f"{label} c", [(x1 + 24, y1 - r - 8), (x1 - 24, y1 - r - 8)])
            labels.append(_text(tx, ty, f"{label} {d['type']}"))
            continue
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
        jl = html_esc(label)
        lines.append(f'<g data-joint="{jl}">')
        if d["type"] == "c":
            for s in (-2.0, 2.0):
                lines.append(f'<line x1="{ax + nx_ * s:.1f}" y1="{ay + ny_ * s:.1f}" x2="{bx + nx_ * s:.1f}" '
                             f'y2="{by + ny_ * s:.1f}" stroke="#555" stroke-width="1.2" '
                             f'data-joint="{html_esc(label)}"/>')
            ports = d["ports"]
            for node, (px, py), sgn in ((u, (ax, ay), 1), (v, (bx, by), -1)):
                pnum = ports.get(node)
                if isinstance(pnum, tuple):
                    pnum = "/".join(map(str, pnum))
                pnum = str(pnum)
                along = [(px + ux * t * sgn, py + uy * t * sgn) for t in (8, 14)]
                cands = [(qx + nx_ * s, qy + ny_ * s) for qx, qy in along for s in (8, -8, 13, -13)]
                tx, ty = placer.place(pnum, cands)
                labels.append(_text(tx, ty, pnum, fill="#b00", cls="port-number"))
        else:
            (sx, sy), (tx_, ty_) = ((ax, ay), (bx, by)) if d["source"] == u else ((bx, by), (ax, ay))
            lines.append(f'<line x1="{sx:.1f}" y1="{sy:.1f}" x2="{tx_:.1f}" y2="{ty_:.1f}" stroke="#333" '
                         f'stroke-width="1.5" marker-end="url(#arrow)" data-joint="{html_esc(label)}"/>')
        # A wide, invisible line over the joint: the pointer finds it (linked views, app/_linking.py).
        lines.append(f'<line x1="{ax:.1f}" y1="{ay:.1f}" x2="{bx:.1f}" y2="{by:.1f}" {_HIT}/></g>')
        text = f"{label} {d['type']}"
        w = len(text) * CHAR_W / 2 + 4
        cands = []
        for t in (0.5, 0.35, 0.65, 0.2, 0.8):
            mx, my = ax + (bx - ax) * t, ay + (by - ay) * t
            for s in (1, -1):
                # beside the line: far enough along the normal that the box clears it
                reach = abs(nx_) * w + abs(ny_) * (FONT / 2 + 1) + 4
                cands.append((mx + nx_ * reach * s, my + ny_ * reach * s))
        tx, ty = placer.place(text, cands)
        labels.append(f'<g data-joint="{jl}">' + _text(tx, ty, text, cls="joint-label") + "</g>")
    nodes: list[str] = []
    for n, (x, y) in P.items():
        attrs = g.nodes[n]
        fill = "#fde" if attrs["end_effector"] else "#eef"
        tip = html_esc(f"{n}: {attrs['module']} {attrs['link']}")
        # A node is a group the pointer finds (linked views): hovering highlights the link, a click selects its module.
        nodes.append(f'<g{data_attr("link", n)}{data_attr("select", attrs["module"])} style="cursor:pointer">'
                     f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{r}" fill="{fill}" stroke="#224" '
                     f'data-link="{html_esc(n)}" data-module="{html_esc(attrs["module"])}"><title>{tip}</title></circle>'
                     + _text(x, y, n, fill="#000", weight="bold", cls="link-label") + "</g>")
    first: dict[str, str] = {}
    for n in sorted(P, key=_num):
        first.setdefault(g.nodes[n]["module"], n)
    for m, n in first.items():  # each module's id once, beside its first link
        x, y = P[n]
        cands = [(x + sx * (r + 4 + len(m) * CHAR_W * 0.45), y + sy) for sy in (0, -12, 12) for sx in (-1, 1)]
        cands += [(x, y - r - 7), (x, y + r + 7)]
        tx, ty = placer.place(m, cands, size=9)
        labels.append(_text(tx, ty, m, fill="#777", size=9, cls="module-label"))
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="100%" viewBox="0 0 {W:.0f} {H:.0f}" '
           f'style="max-width:{W:.0f}px" font-family="sans-serif" font-size="{FONT:g}" class="kinematic-graph">',
           '<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" markerHeight="7" '
           'orient="auto-start-reverse"><path d="M 0 0 L 10 5 L 0 10 z" fill="#333"/></marker></defs>',
           *lines, *nodes, *labels, "</svg>"]
    legend = ("<p style='font-size:11px'>Links L<i>i</i> (circles, their module in grey); single arrow: internal "
              "joint from -1 to 1 (s spherical, r revolute, p prismatic); double line: connector (c), red numbers "
              "are the ports. Point at a link or joint to see it in the 3-D view (a click keeps it there); click a "
              "link, or choose a module below, to select its module.</p>")
    return Html("".join(out) + legend)
