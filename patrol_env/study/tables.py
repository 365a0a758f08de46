"""Report tables rendered as Markdown and HTML, with the best value of a column marked.

The mark follows a 95 % interval overlap rule (:func:`interval_marks`): a value is **bold**
only when it is the best mean and its 95 % interval lies clear of every other row's interval
(or mean, for a row without one), so the difference is beyond the spread of the runs; a best
mean whose interval overlaps another row's is in *italics* (best mean, not distinguishable).
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from typing import Any

# the intervals live one layer down (agents' evaluate reports them too); re-exported here
from patrol_env.intervals import t_interval, wilson  # noqa: F401


@dataclass
class Table:
    """A report table: header, rows of cells, and per-cell marks (1 best beyond its interval:
    bold; 2 best mean within another's interval: italics; :func:`interval_marks`)."""

    title: str
    columns: list[str]
    rows: list[list[str]]
    marks: dict[tuple[int, int], int] = field(default_factory=dict)
    note: str = ""
    #: columns of text, aligned left in HTML (the others are numbers, aligned right)
    text_columns: tuple[int, ...] = (0,)

    def markdown(self) -> str:
        """GitHub-flavoured Markdown (mark 1 in bold, mark 2 in italics)."""
        out = [
            f"### {self.title}",
            "",
            "| " + " | ".join(self.columns) + " |",
            "|" + "|".join("---" for _ in self.columns) + "|",
        ]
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
        """An HTML table (mark 1 in bold, mark 2 in italics)."""

        def td(j: int, tag: str = "td") -> str:
            return f"<{tag} class='t'>" if j in self.text_columns else f"<{tag}>"

        head = "".join(f"{td(j, 'th')}{html.escape(c)}</th>" for j, c in enumerate(self.columns))
        body = []
        for i, row in enumerate(self.rows):
            cells = []
            for j, c in enumerate(row):
                m, t = self.marks.get((i, j)), html.escape(c)
                cells.append(
                    f"{td(j)}<strong>{t}</strong></td>"
                    if m == 1
                    else f"{td(j)}<em>{t}</em></td>"
                    if m == 2
                    else f"{td(j)}{t}</td>"
                )
            body.append("<tr>" + "".join(cells) + "</tr>")
        note = f"<p class='note'>{html.escape(self.note)}</p>" if self.note else ""
        return (
            f"<h3>{html.escape(self.title)}</h3><div class='scroll'><table><thead><tr>"
            f"{head}</tr></thead><tbody>{''.join(body)}</tbody></table></div>{note}"
        )


def fmt_num(x: Any, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits; "n/a" for None, NaN and infinities."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def decimals(values: Any, sig: int = 3) -> int:
    """Decimal places that give the largest finite magnitude among ``values`` ``sig``
    significant digits (0 for values >= 10**(sig-1), at most 6): one precision per column."""
    mags = [
        abs(float(v)) for v in values if v is not None and math.isfinite(float(v)) and float(v) != 0
    ]
    if not mags:
        return 0
    return int(min(6, max(0, sig - 1 - math.floor(math.log10(max(mags))))))


def fmt_fixed(x: Any, places: int) -> str:
    """``x`` with ``places`` decimals; "n/a" for None, NaN and infinities."""
    if x is None or not math.isfinite(float(x)):
        return "n/a"
    return f"{float(x):.{places}f}"


def fmt_ci(mean: Any, half: Any, places: int) -> str:
    """ "mean ± half" with ``places`` decimals ("mean ± n/a" with no interval, "n/a" with no
    mean)."""
    if mean is None or not math.isfinite(float(mean)):
        return "n/a"
    return f"{fmt_fixed(mean, places)} ± {fmt_fixed(half, places)}"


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


#: how the tables mark the best value (said in each table's note)
MARK_RULE = (
    "bold marks the best mean whose 95 % interval lies clear of every other row's (best beyond "
    "its interval); italics mark the best mean when its interval overlaps another's (or it has "
    "none), so the runs do not tell it apart."
)


def interval_marks(stats: list, higher: bool) -> dict[int, int]:
    """Row -> mark by the 95 % interval overlap rule: ``stats`` holds, per row, ``(mean, lo,
    hi)`` (``lo``/``hi`` None without an interval) or None.  The row with the best mean gets 1
    (bold) when it is the only one and its interval is clear of every other row's (``hi <
    lo`` of each other for lower-is-better; a row without an interval counts as its mean);
    otherwise every row at the best mean gets 2 (italics)."""
    rows = [
        (i, float(m), lo, hi)
        for i, st in enumerate(stats)
        if st is not None
        for m, lo, hi in [st]
        if m is not None and math.isfinite(float(m))
    ]
    if not rows:
        return {}
    sign = -1.0 if higher else 1.0
    best = min(sign * m for _, m, _, _ in rows)
    top = [r for r in rows if sign * r[1] == best]
    if len(top) == 1 and top[0][2] is not None and top[0][3] is not None:
        i, m, lo, hi = top[0]
        clear = True
        for j, mj, loj, hij in rows:
            if j == i:
                continue
            if higher:  # the other's upper end must lie below the best's lower end
                clear &= (hij if hij is not None else mj) < lo
            else:
                clear &= (loj if loj is not None else mj) > hi
        if clear:
            return {i: 1}
    return {r[0]: 2 for r in top}


def t_stats(mean: Any, half: Any) -> tuple | None:
    """``(mean, lo, hi)`` of a mean and a half-width (either may be None), for
    :func:`interval_marks`."""
    if mean is None or not math.isfinite(float(mean)):
        return None
    if half is None or not math.isfinite(float(half)):
        return (float(mean), None, None)
    return (float(mean), float(mean) - float(half), float(mean) + float(half))


_CSS = (
    "body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;"
    "line-height:1.4}.scroll{overflow-x:auto;max-width:100%}"
    "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;"
    "padding:3px 8px;text-align:right;white-space:nowrap}td.t,th.t{text-align:left}"
    "td.t{white-space:normal;max-width:40em}"
    "th{background:#f2f2f2;white-space:normal}img{max-width:100%;height:auto}"
    "figure{margin:1.5em 0}figcaption{font-size:92%;color:#333;max-width:60em}"
    "code{overflow-wrap:anywhere}p,li{overflow-wrap:anywhere}"
    ".note{color:#555;font-size:90%;max-width:60em}nav ul{padding:0}nav li{display:inline;"
    "margin-right:1.5em}"
)


def page(title: str, body: str) -> str:
    """A complete HTML document (inline CSS, no external resources)."""
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
        f"</title><style>{_CSS}</style></head><body>{body}</body></html>\n"
    )
