"""The report page's building blocks: escaped text, sortable tables, embedded figures, and the page's inline
style and script (the page needs nothing but itself: its Content-Security-Policy forbids every request)."""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from slameval.grids.compare_table import mean_sd_text
from slameval.grids.paired_stats import Spread
from slameval.runs_folder import Figure

# Figures are shown at this fraction of their pixel size: matplotlib's text stays readable, two square
# figures fit side by side.
FIGURE_SCALE = 0.6
STYLE = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em auto; max-width: 1600px; padding: 0 1em;
       color: #222; background: #fff; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; } h3 { margin-top: 1.5em; }
nav a { margin-right: 1em; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; margin: 0.5em 0; font-variant-numeric: tabular-nums; }
th, td { border: 1px solid #ddd; padding: 2px 6px; white-space: nowrap; }
td.num { text-align: right; }
th { background: #f3f3f3; position: sticky; top: 0; }
table.sortable th { cursor: pointer; }
table.sortable th[data-order="ascending"]::after { content: " \\25B2"; }
table.sortable th[data-order="descending"]::after { content: " \\25BC"; }
td.verdict-better { background: #d9f2d9; } td.verdict-worse { background: #f8d7d7; }
td.verdict-reference { background: #e4ecf7; } td.verdict-no-decision { color: #666; }
p.note { color: #555; max-width: 110em; }
.figures { display: flex; flex-wrap: wrap; gap: 1em; }
figure { margin: 0; max-width: 100%; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; cursor: zoom-in; }
figure img.zoomed { width: auto; cursor: zoom-out; }
figcaption { font-size: 0.85em; color: #555; }
figure.broken figcaption::after { content: " (the image could not be decoded)"; color: #b00; }
"""
# Sorts a table by the clicked column (each cell's data-sort, else its text; numbers as numbers, empty
# values last), zooms a figure on click, and records on each image whether it decoded (data-natural-width).
SCRIPT = """
document.querySelectorAll("table.sortable th").forEach((th) => th.addEventListener("click", () => {
  const body = th.closest("table").tBodies[0], col = th.cellIndex;
  const order = th.dataset.order === "ascending" ? "descending" : "ascending";
  th.closest("tr").querySelectorAll("th").forEach((h) => delete h.dataset.order);
  th.dataset.order = order;
  const key = (row) => { const c = row.cells[col]; return c.dataset.sort ?? c.textContent.trim(); };
  const rank = (a, b) => {
    if (a === "" || b === "") return (a === "") - (b === "");
    const x = Number(a), y = Number(b);
    const d = isNaN(x) || isNaN(y) ? a.localeCompare(b, undefined, {numeric: true}) : x - y;
    return order === "ascending" ? d : -d;
  };
  [...body.rows].sort((r, s) => rank(key(r), key(s))).forEach((row) => body.append(row));
}));
document.querySelectorAll("figure img").forEach((img) => img.addEventListener("click", () =>
  img.classList.toggle("zoomed")));
window.addEventListener("load", () => document.querySelectorAll("img").forEach((img) => {
  img.dataset.naturalWidth = img.naturalWidth;
  if (!img.naturalWidth) img.closest("figure")?.classList.add("broken");
}));
"""
# Only what the page holds itself: no request leaves it.
CONTENT_POLICY = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'"


@dataclass(frozen=True)
class Cell:
    """One table cell: its text, the value it sorts by (None: the text), a CSS class and a tooltip."""

    text: str
    sort: float | str | None = None
    css: str | None = None
    title: str | None = None


def esc(text: Any) -> str:
    """`text` as HTML text (quotes escaped too: safe in attributes)."""
    return html.escape(str(text), quote=True)


def number_cell(value: Any, fmt: str = ".4g") -> Cell:
    """A number formatted with `fmt` ('-' for None / NaN), sorted by its value; other values as text."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return Cell("-" if value is None else str(value), "" if value is None else None)
    if isinstance(value, float) and not math.isfinite(value):
        return Cell("-", "")
    return Cell(format(value, fmt), value, "num")


def spread_cell(value: Spread | None, digits: int) -> Cell:
    """'mean ± sd' (slameval.grids.compare_table.mean_sd_text), sorted by the mean."""
    if value is None:
        return Cell("-", "")
    return Cell(mean_sd_text(value, digits), value.mean, "num")


def verdict_css(verdict: str) -> str:
    """The CSS class of a verdict: verdict-better, -worse, -reference or -no-decision."""
    word = verdict.split(" (")[0].strip().replace(" ", "-")
    return f"verdict-{word if word in ('better', 'worse', 'reference') else 'no-decision'}"


def table_html(headers: Sequence[str], rows: Sequence[Sequence[Cell]], caption: str | None = None) -> str:
    """A sortable table (click a header) in a horizontally scrolling box."""
    head = "".join(f"<th>{esc(h)}</th>" for h in headers)
    body = []
    for row in rows:
        cells = []
        for cell in row:
            attributes = "" if cell.sort is None else f' data-sort="{esc(cell.sort)}"'
            attributes += "" if cell.css is None else f' class="{esc(cell.css)}"'
            attributes += "" if cell.title is None else f' title="{esc(cell.title)}"'
            cells.append(f"<td{attributes}>{esc(cell.text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    title = "" if caption is None else f"<caption>{esc(caption)}</caption>"
    return (
        f'<div class="scroll"><table class="sortable">{title}<thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table></div>"
    )


def png_size(png: bytes) -> tuple[int, int] | None:
    """(width, height) in pixels from a PNG's header; None when the bytes are not a PNG."""
    if len(png) < 24 or not png.startswith(b"\x89PNG\r\n\x1a\n"):
        return None
    return int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")


def figure_html(figure: Figure) -> str:
    """The PNG embedded as a data: URI at FIGURE_SCALE of its pixel size (a click shows it whole),
    captioned with its path."""
    data = base64.b64encode(figure.png).decode("ascii")
    size = png_size(figure.png)
    shown = "" if size is None else f' width="{round(size[0] * FIGURE_SCALE)}"'
    shown += "" if size is None else f' height="{round(size[1] * FIGURE_SCALE)}"'
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{esc(figure.path)}"{shown}>'
        f"<figcaption>{esc(figure.path)}</figcaption></figure>"
    )


def figures_html(figures: Sequence[Figure]) -> str:
    """The figures side by side (wrapping); nothing without figures."""
    if not figures:
        return ""
    return '<div class="figures">' + "".join(figure_html(f) for f in figures) + "</div>"
