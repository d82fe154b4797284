"""The HTML report: one self-contained page of everything a folder of results holds (slameval.runs_folder).

The page needs nothing but itself: figures are embedded as data: URIs, the style and the few lines of
script (click a column header to sort, image checks) are inline, and its Content-Security-Policy forbids
every network request. Every text taken from the files is escaped (html.escape). Sections: the SLAM
comparisons (cells with the seeds' spread and the verdicts against the reference, every trial, the
sequences' figures), the reconstruction reports, the SRT and dynamism sweeps, every run's metrics and
figures, other figures, and the files left out.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import groupby
from pathlib import Path
from typing import Any

from pydantic import BaseModel, Field, field_validator

from scanio.atomic_files import atomic_file
from scanio.errors import InputError
from scanio.progress import Progress
from slameval.comparison import AVERAGED, ROW_COLUMNS, CompareCell, interval_text, mean_sd_text
from slameval.errors import warn
from slameval.output_folder import require_writable_folder
from slameval.paired_stats import Spread
from slameval.runs_folder import (
    ComparisonResult,
    DynamismSweepFiles,
    Figure,
    ReconstructionReport,
    RunResult,
    RunsFolder,
    SrtSweepResult,
    read_runs_folder,
)
from slameval.sweeps import LEVEL_COLUMN, SCORES, SweepLevel, chamfer_label
from slameval.version import __version__

REPORT_FILE = "report.html"
# Figures are shown at this fraction of their pixel size: matplotlib's text stays readable, two square
# figures fit side by side.
FIGURE_SCALE = 0.6


class ReportConfig(BaseModel):
    """One report: the tree `slameval report --config` reads."""

    runs_dir: Path = Field(
        Path("runs"),
        description="The folder of results to report (what --out of run, compare and the sweeps wrote): "
        "comparisons, sweeps, run directories and `dslr eval --json` reports, found at any depth.",
    )
    out: Path | None = Field(
        None, description=f"The folder the page goes into, as OUT/{REPORT_FILE} (created). null: RUNS_DIR."
    )
    run_figures: bool = Field(
        True,
        description="Embed each run's own figures (trajectory.png ...) too, not only those of the "
        "comparisons and sweeps (a smaller page without).",
    )

    @field_validator("out")
    @classmethod
    def _a_folder(cls, out: Path | None) -> Path | None:
        # `-o report.html` named the file before --out named a folder: refused, not made a folder
        if out is not None and out.suffix.lower() in (".html", ".htm"):
            raise ValueError(f"names a folder (the page is OUT/{REPORT_FILE}), not the page file")
        return out

    def output_path(self) -> Path:
        """Where the page goes."""
        return (self.runs_dir if self.out is None else self.out) / REPORT_FILE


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
    """'mean ± sd' (comparison.mean_sd_text), sorted by the mean."""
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


def cells_table(cells: Sequence[CompareCell], leading: Sequence[tuple[str, Sequence[str]]] = ()) -> str:
    """Comparison cells as a table: N and seeds, the ATE, its comparison with the reference and the
    verdict first, then every other AVERAGED field's mean ± sd and the wrong closures. `leading`: (header,
    one text per cell) columns put first."""
    others = {field: spec for field, spec in AVERAGED.items() if field != "ate_m"}
    headers = [h for h, _ in leading] + ["seq", "backend", "preprocessor", "N", "seeds", AVERAGED["ate_m"][0]]
    headers += ["ATE ratio [95% CI]", "verdict", "ATE diff. (m) [95% CI]", "Wilcoxon p"]
    headers += [header for header, _ in others.values()] + ["wrong closures"]
    rows = []
    for i, cell in enumerate(cells):
        seeds = "-" if cell.traffic_seeds is None else " ".join(map(str, cell.traffic_seeds))
        row = [Cell(texts[i]) for _, texts in leading]
        row += [Cell(cell.sequence), Cell(cell.backend), Cell(cell.label, title=cell.run)]
        row += [number_cell(cell.n, "d"), Cell(seeds)]
        row.append(spread_cell(cell.values.get("ate_m"), AVERAGED["ate_m"][1]))
        paired = cell.versus_reference
        verdict = Cell(cell.verdict, css=f"verdict {verdict_css(cell.verdict)}")
        if paired is None:
            row += [Cell("-", ""), verdict, Cell("-", ""), Cell("-", "")]
        else:
            row += [
                Cell(interval_text(paired.ratio, paired.ratio_ci, ".3f"), paired.ratio, "num"),
                verdict,
                Cell(
                    interval_text(paired.difference, paired.difference_ci, "+.3f"), paired.difference, "num"
                ),
                number_cell(paired.wilcoxon_p, ".3g"),
            ]
        row += [spread_cell(cell.values.get(field), digits) for field, (_, digits) in others.items()]
        rows.append([*row, number_cell(cell.wrong_closures, "d")])
    return table_html(headers, rows)


def comparison_html(comparison: ComparisonResult) -> str:
    """One comparison: its cells, the method, every trial (folded) and its sequences' figures."""
    parts = [f"<h3>{esc((comparison.folder / 'compare.csv').as_posix())}</h3>", cells_table(comparison.cells)]
    if comparison.method:
        parts.append(f'<p class="note">Against the reference: {esc(comparison.method)}.</p>')
    if comparison.rows:
        headers = list(ROW_COLUMNS)
        rows = [[number_cell(getattr(r, c)) for c in headers] for r in comparison.rows]
        parts.append(
            f"<details><summary>every trial ({len(rows)} runs, compare-runs.csv)</summary>"
            f"{table_html(headers, rows)}</details>"
        )
    parts.append(figures_html(comparison.figures))
    return "".join(parts)


def reconstruction_html(report: ReconstructionReport) -> str:
    """One `dslr eval --json` report: method x score, then its other entries."""
    scores = list(dict.fromkeys(name for row in report.table.values() for name in row))
    rows = [[Cell(name), *(number_cell(row.get(s)) for s in scores)] for name, row in report.table.items()]
    extra = "".join(f"<li>{esc(name)}: {esc(value)}</li>" for name, value in report.extra.items())
    return (
        f"<h3>{esc(report.path.as_posix())}</h3>"
        + table_html(["method", *scores], rows)
        + (f'<ul class="note">{extra}</ul>' if extra else "")
    )


def level_spread(level: SweepLevel, field: str) -> Spread | None:
    """A sweep level's mean and sd of `field` (None: no value)."""
    mean = level.mean.get(field)
    return None if mean is None else Spread(n=level.n, mean=mean, sd=level.sd.get(field))


def srt_sweep_html(sweep: SrtSweepResult) -> str:
    """One sweep: what it swept, its threshold, one row per level (mean ± sd over the trials), its figure."""
    config, threshold = sweep.config, sweep.threshold
    mode = config.get("mode", "noise")
    noise = mode == "noise"
    run = config.get("run", {})
    seeds = config.get("traffic_seeds")
    what = (
        f"sequence {run.get('seq', '?')}, {mode} sweep, "
        + ("one trial per level" if seeds is None else f"traffic seeds {' '.join(map(str, seeds))}")
        + f", k = {config.get('k', '?')}"
    )
    if threshold.crossed:
        found = (
            f"SRT = {threshold.value:.4g} m²"
            if noise
            else f"ATE exceeds the threshold below {threshold.value:.3f} of static points kept"
        )
    else:
        found = f"no crossing: ATE stays at or below {threshold.threshold_ate_m:.3f} m over the swept levels"
    headers = [LEVEL_COLUMN.get(mode, "level"), "N"]
    headers += [chamfer_label(config.get("chamfer_reduction", "mean"))] if noise else []
    headers += [*SCORES, "wrong_closures"]
    rows = []
    for level in sweep.levels:
        row = [number_cell(level.level, "g"), number_cell(level.n, "d")]
        row += [spread_cell(level_spread(level, "chamfer"), 4)] if noise else []
        row += [spread_cell(level_spread(level, s), 1 if s == "closures" else 4) for s in SCORES]
        rows.append([*row, number_cell(level.wrong_closures, "d")])
    marks = config.get("marks") or {}
    marked = "".join(f"<li>{esc(name)}: CD {cd:.4g} m²</li>" for name, cd in marks.items())
    return (
        f"<h3>{esc(sweep.folder.as_posix())}</h3><p>{esc(what)}. <b>{esc(found)}</b></p>"
        f'<p class="note">rule: {esc(threshold.rule)}</p>'
        + table_html(headers, rows)
        + (f'<ul class="note">{marked}</ul>' if marked else "")
        + figures_html(sweep.figures)
    )


def dynamism_sweep_html(sweep: DynamismSweepFiles) -> str:
    """One dynamism sweep: its crossings, every cell (density x preprocessor) and its figure."""
    k = sweep.config.get("k", 2.0)
    crossing_rows = [
        [
            Cell(c.label, title=c.run),
            number_cell(c.reference_ate_m, ".3f"),
            number_cell(c.threshold_ate_m, ".3f"),
            number_cell(c.md_pct, ".1f") if c.md_pct is not None else Cell("never", ""),
            Cell("-" if c.between is None else f"{c.between[0]} .. {c.between[1]}"),
            number_cell(c.max_ratio, ".2f"),
        ]
        for c in sweep.crossings
    ]
    crossings = table_html(
        [
            "preprocessor",
            "ATE at none (m)",
            f"{k:g} x ATE at none (m)",
            f"MD% where ATE first exceeds {k:g} x",
            "between",
            "largest ATE / ATE at none",
        ],
        crossing_rows,
    )
    cells = [cell for level in sweep.levels for cell in level.cells]
    density = [f"{lv.density} ({lv.movers_per_100m:g}/100 m)" for lv in sweep.levels for _ in lv.cells]
    return (
        f"<h3>{esc(sweep.folder.as_posix())}</h3>{crossings}"
        + cells_table(cells, [("density", density)])
        + figures_html(sweep.figures)
    )


def runs_html(runs: Sequence[RunResult], with_figures: bool) -> str:
    """Every run's metrics.json (one row per run, one column per value) and, grouped by their folder, their
    figures (folded)."""
    names = list(dict.fromkeys(name for run in runs for name in run.metrics))
    rows = [[Cell(run.folder.as_posix()), *(number_cell(run.metrics.get(n)) for n in names)] for run in runs]
    parts = [table_html(["run folder", *names], rows)]
    if with_figures:
        for parent, group in groupby(runs, key=lambda run: run.folder.parent):
            figures = [figure for run in group for figure in run.figures]
            if figures:
                parts.append(
                    f"<details><summary>{esc(parent.as_posix())}: {len(figures)} run figures</summary>"
                    f"{figures_html(figures)}</details>"
                )
    return "".join(parts)


def section(anchor: str, title: str, body: str) -> str:
    """An <h2> section with an id for the contents."""
    return f'<section id="{esc(anchor)}"><h2>{esc(title)}</h2>{body}</section>'


def report_html(found: RunsFolder, run_figures: bool = True, title: str | None = None) -> str:
    """The whole page of what `found` holds (`run_figures`: embed the runs' own figures)."""
    title = title or f"slameval report: {found.root.name or found.root}"
    sections = []
    if found.comparisons:
        body = "".join(comparison_html(c) for c in found.comparisons)
        sections.append(("slam", "SLAM comparisons", body))
    if found.reconstruction:
        body = "".join(reconstruction_html(r) for r in found.reconstruction)
        sections.append(("reconstruction", "Reconstruction (dslr eval)", body))
    if found.srt_sweeps:
        sections.append(("srt", "SRT sweeps", "".join(srt_sweep_html(s) for s in found.srt_sweeps)))
    if found.dynamism_sweeps:
        body = "".join(dynamism_sweep_html(s) for s in found.dynamism_sweeps)
        sections.append(("dynamism", "Dynamism sweeps", body))
    if found.runs:
        sections.append(("runs", f"Runs ({len(found.runs)})", runs_html(found.runs, run_figures)))
    if found.figures:
        sections.append(("figures", "Other figures", figures_html(found.figures)))
    if found.skipped:
        items = "".join(f"<li>{esc(s)}</li>" for s in found.skipped)
        sections.append(("skipped", "Files left out", f"<ul>{items}</ul>"))
    counts = (
        f"{len(found.comparisons)} comparisons, {len(found.reconstruction)} reconstruction reports, "
        f"{len(found.srt_sweeps)} SRT sweeps, {len(found.dynamism_sweeps)} dynamism sweeps, "
        f"{len(found.runs)} runs from {found.root}; slameval {__version__}. Click a column header to sort."
    )
    contents = "".join(f'<a href="#{esc(a)}">{esc(t)}</a>' for a, t, _ in sections)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{esc(CONTENT_POLICY)}">'
        f"<title>{esc(title)}</title><style>{STYLE}</style></head><body>"
        f"<h1>{esc(title)}</h1><p>{esc(counts)}</p><nav>{contents}</nav>"
        + "".join(section(a, t, b) for a, t, b in sections)
        + f"<script>{SCRIPT}</script></body></html>\n"
    )


def write_report(config: ReportConfig, progress: Progress | None = None) -> Path:
    """Read config.runs_dir (read_runs_folder), write the page atomically to config.output_path() and
    return that path. Each file or run left out is named on stderr too (a warning, with the reason);
    InputError when the folder is missing, holds no results or none that could be read."""
    path = config.output_path()
    require_writable_folder(path.parent, "--out")
    found = read_runs_folder(config.runs_dir, progress)
    for skipped in found.skipped:
        warn(f"left out of the report: {skipped}")
    readable = (found.comparisons, found.srt_sweeps, found.dynamism_sweeps, found.reconstruction, found.runs)
    if found.skipped and not any(readable):
        raise InputError(
            f"{config.runs_dir}: none of its results could be read ({len(found.skipped)} left out, named "
            "above); no report written"
        )
    with atomic_file(path) as tmp:
        tmp.write_text(report_html(found, config.run_figures), encoding="utf-8")
    return path
