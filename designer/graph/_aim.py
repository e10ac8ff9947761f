"""The Assembly Incidence Matrix (paper Section 3.2; Chen & Yang).

For N links and M joints the AIM is (N+1) x (M+1): entry (i, j) is the port
number where link i meets connector j; for a module's internal joint, -1 on
the link it starts from (its parent) and 1 on the link it ends at; 0
elsewhere. The extra column holds the link types, the extra row the joint
types. Rows and columns follow ``Design.layout`` (L1.., J1..). Its JSON
file (read and written) is ``designer.formats``'s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..model import Design, LinkRef


@dataclass(frozen=True)
class AIM:
    matrix: np.ndarray  # (N, M) int
    link_labels: tuple[str, ...]
    link_types: tuple[str, ...]
    joint_labels: tuple[str, ...]
    joint_types: tuple[str, ...]

    def table(self) -> list[list[str]]:
        """The full (N+1) x (M+1) matrix as strings, as the paper prints it."""
        rows = [[str(int(v)) for v in row] + [t] for row, t in zip(self.matrix, self.link_types)]
        rows.append(list(self.joint_types) + ["0"])
        return rows

    def to_text(self) -> str:
        """Plain-text rendering with J labels on top and L labels at the right."""
        table = self.table()
        head = list(self.joint_labels) + [""]
        cols = len(head)
        width = [max(len(head[j]), *(len(r[j]) for r in table)) for j in range(cols)]
        fmt = lambda cells: "  ".join(c.rjust(width[j]) for j, c in enumerate(cells))
        lines = ["      " + fmt(head)]
        for i, row in enumerate(table):
            label = self.link_labels[i] if i < len(self.link_labels) else ""
            lines.append("AIM = " + fmt(row) + "  " + label if i == len(table) // 2 else "      " + fmt(row) + "  " + label)
        return "\n".join(l.rstrip() for l in lines)

    def to_markdown(self, cell: Callable[[str], str] = str) -> str:
        """The matrix as a markdown table; ``cell`` escapes each label and type
        (the page passes its escaping: link types and labels come from files)."""
        head = "| | " + " | ".join(cell(x) for x in self.joint_labels) + " | type |"
        sep = "|---" * (len(self.joint_labels) + 2) + "|"
        rows = [
            f"| **{cell(lab)}** | " + " | ".join(str(int(v)) for v in row) + f" | {cell(t)} |"
            for lab, row, t in zip(self.link_labels, self.matrix, self.link_types)
        ]
        rows.append("| **type** | " + " | ".join(cell(x) for x in self.joint_types) + " | 0 |")
        return "\n".join([head, sep, *rows])


def build_aim(design: Design) -> AIM:
    lay = design.layout
    cat = design.catalog
    row = {l: i for i, l in enumerate(lay.links)}
    M = np.zeros((len(lay.links), len(lay.joints)), dtype=int)
    jtypes = []
    for j, jr in enumerate(lay.joints):
        if jr.kind == "internal":
            t = cat[design.module(jr.module).type]
            js = t.joints[jr.index]
            M[row[LinkRef(jr.module, t.link_index(js.parent))], j] = -1
            M[row[LinkRef(jr.module, t.link_index(js.child))], j] = 1
            jtypes.append(js.type)
        else:
            c = design.connections[jr.index]
            for end in (c.a, c.b):
                t = cat[design.module(end.module).type]
                M[row[LinkRef(end.module, t.link_index(t.port(end.port).link))], j] = end.port
            jtypes.append("c")
    ltypes = tuple(cat[design.module(l.module).type].links[l.index].type for l in lay.links)
    return AIM(M, tuple(lay.link_labels[l] for l in lay.links), ltypes,
               tuple(lay.joint_labels[j] for j in lay.joints), tuple(jtypes))
