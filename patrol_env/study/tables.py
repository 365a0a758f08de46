"""Report tables rendered as Markdown and HTML, with the best two values of a column marked."""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from typing import Any


@dataclass
class Table:
    """A report table: header, rows of cells, and per-cell marks (1 best, 2 second best)."""

    title: str
    columns: list[str]
    rows: list[list[str]]
    marks: dict[tuple[int, int], int] = field(default_factory=dict)
    note: str = ""

    def markdown(self) -> str:
        """GitHub-flavoured Markdown (best in bold, second best in italics)."""
        out = [f"### {self.title}", "", "| " + " | ".join(self.columns) + " |",
               "|" + "|".join("---" for _ in self.columns) + "|"]
        for i, row in enumerate(self.rows):
            cells = []
            for j, c in enumerate(row):
                m = self.marks.get((i, j))
                cells.append(f"**{c}**" if m == 1 else f"_{c}_" if m == 2 else c)
            out.append("| " + " | ".join(cells) + " |")
        if self.note:
            out += ["", self.note]
        return "\n".join(out) + "\n"

    def html(self) -> str:
        """An HTML table (best in bold, second best in italics)."""
        head = "".join(f"<th>{html.escape(c)}</th>" for c in self.columns)
        body = []
        for i, row in enumerate(self.rows):
            cells = []
            for j, c in enumerate(row):
                m, t = self.marks.get((i, j)), html.escape(c)
                cells.append(f"<td><strong>{t}</strong></td>" if m == 1 else
                             f"<td><em>{t}</em></td>" if m == 2 else f"<td>{t}</td>")
            body.append("<tr>" + "".join(cells) + "</tr>")
        note = f"<p class='note'>{html.escape(self.note)}</p>" if self.note else ""
        return (f"<h3>{html.escape(self.title)}</h3><table><thead><tr>{head}</tr></thead>"
                f"<tbody>{''.join(body)}</tbody></table>{note}")


def fmt_num(x: Any, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits; "n/a" for None, NaN and infinities."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def best_two(values: list[float], higher: bool) -> dict[int, int]:
    """Row -> mark (1 best, 2 second best) among the finite values, by competition ranking:
    a row's rank is 1 + the number of strictly better rows, and ranks 1 and 2 are marked.  Ties
    share a rank, so when several rows tie for best no worse row is marked "second"."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    out = {}
    for i, v in enumerate(values):
        if v is None or not math.isfinite(v):
            continue
        rank = 1 + sum(1 for w in finite if (w > v if higher else w < v))
        if rank <= 2:
            out[i] = rank
    return out


_CSS = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;"
        "padding:3px 8px;text-align:right}td:first-child,th:first-child{text-align:left}"
        "th{background:#f2f2f2}img{max-width:100%}figure{margin:1em 0}"
        ".note{color:#555;font-size:90%}")


def page(title: str, body: str) -> str:
    """A complete HTML document (inline CSS, no external resources)."""
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{_CSS}</style></head><body>{body}</body></html>\n")


