"""The Assembly Incidence Matrix (paper Section 3.2; Chen & Yang).

For N links and M joints the AIM is (N+1) x (M+1): entry (i, j) is the port
number where link i meets connector j; for a module's internal joint, -1 on
the link it starts from (its parent) and 1 on the link it ends at; 0
elsewhere. The extra column holds the link types, the extra row the joint
types. Rows and columns follow ``Design.layout`` (L1.., J1..). Its JSON
file (read and written) is ``designer.formats``'s.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import IO, Callable

import numpy as np

from ..model import Design, LinkRef


@dataclass(frozen=True)
class AIM:
    matrix: np.ndarray  # (N, M) int (int16 from build_aim)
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
        out = io.StringIO()
        self.write_text(out)
        return out.getvalue()

    def write_text(self, out: IO[str], *, rows_per_write: int = 256) -> None:
        """Write :meth:`to_text` to ``out`` (without a final newline), a few
        hundred rows at a time: the text is the size of the matrix (hundreds
        of MB at the module limit), so it is never held whole. The matrix
        entries are laid out with numpy (one pass per digit), the labels and
        types (strings from files) with Python; the text is the same as
        right-justifying every cell of :meth:`table` in its column."""
        M = np.asarray(self.matrix).reshape(len(self.link_types), len(self.joint_labels))
        n, m = M.shape

        def digits(a: np.ndarray) -> np.ndarray:  # decimal digits of |a|
            mag = np.abs(a.astype(np.int64))
            nd = np.ones(a.shape, dtype=np.int8)
            p = 10
            while mag.size and (mag >= p).any():
                nd += mag >= p
                p *= 10
            return nd

        width = [max(len(h), len(t)) for h, t in zip(self.joint_labels, self.joint_types)]
        if n and m:  # a cell's length grows with |v| on each side of 0: the column's max and min are its longest
            hi, lo = M.max(axis=0), M.min(axis=0)
            longest = np.maximum(digits(hi) + (hi < 0), digits(lo) + (lo < 0))
            width = np.maximum(np.asarray(width, dtype=np.int64), longest).tolist()
        wt = max(1, *(len(t) for t in self.link_types)) if n else 1  # the type column ("0" in the last row)
        ends = np.cumsum(np.asarray(width, dtype=np.int64) + 2) - 2 if m else np.zeros(0, dtype=np.int64)
        block = int(ends[-1]) if m else 0
        sep = "  " if m else ""
        zero_row = np.full(block, ord(" "), dtype=np.uint8)
        if n and m:  # (without rows, a column may be 0 wide)
            zero_row[ends - 1] = ord("0")
        middle = (n + 1) // 2  # the row that carries "AIM = "

        def line(prefix: str, joint_part: str, last: str, label: str) -> str:
            return (prefix + joint_part + sep + last.rjust(wt) + "  " + label).rstrip()

        out.write(line("      ", "  ".join(h.rjust(w) for h, w in zip(self.joint_labels, width)), "", ""))
        for r0 in range(0, n, rows_per_write):
            r1 = min(n, r0 + rows_per_write)
            buf = np.repeat(zero_row[None, :], r1 - r0, axis=0)  # every entry 0 ...
            if m:  # ... then the few that are not (a link meets a handful of joints)
                rr, cc = np.nonzero(M[r0:r1])
                v = M[r0:r1][rr, cc].astype(np.int64)
                mg, dig = np.abs(v), digits(v).astype(np.int64)
                length = dig + (v < 0)
                for k in range(int(length.max(initial=0))):  # the k-th character from the right
                    on = k < length
                    ch = np.where(k < dig, ord("0") + (mg // 10 ** k) % 10, ord("-"))
                    buf[rr[on], ends[cc[on]] - 1 - k] = ch[on]
            chunk = []
            for i in range(r0, r1):
                label = self.link_labels[i] if i < len(self.link_labels) else ""
                prefix = "AIM = " if i == middle else "      "
                chunk.append(line(prefix, buf[i - r0].tobytes().decode("ascii"), self.link_types[i], label))
            out.write("\n" + "\n".join(chunk))
        out.write("\n" + line("AIM = " if n == middle else "      ",
                                "  ".join(t.rjust(w) for t, w in zip(self.joint_types, width)), "0", ""))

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
    M = np.zeros((len(lay.links), len(lay.joints)), dtype=np.int16)  # -1, 0, 1, ports up to limits.port_number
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
