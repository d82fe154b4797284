"""The HTML report: one self-contained page of everything a folder of results holds (slameval.runs_folder).

The page needs nothing but itself: figures are embedded as data: URIs, the style and the few lines of
script (click a column header to sort, image checks) are inline, and its Content-Security-Policy forbids
every network request (slameval.report.blocks). Every text taken from the files is escaped (html.escape).
Sections: the SLAM comparisons (cells with the seeds' spread and the verdicts against the reference, every
trial, the sequences' figures), the reconstruction reports, the SRT and dynamism sweeps, every run's metrics
and figures, other figures, and the files left out.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import groupby
from pathlib import Path

from pydantic import BaseModel, Field, field_validator

from scanio.atomic_files import atomic_file
from scanio.errors import InputError
from scanio.progress import Progress
from slameval.errors import warn
from slameval.grids.cells import AVERAGED, CompareCell
from slameval.grids.compare_table import interval_text
from slameval.grids.paired_stats import Spread
from slameval.grids.rows import ROW_COLUMNS
from slameval.grids.srt_chamfer import chamfer_label
from slameval.grids.srt_sweep import LEVEL_COLUMN, SCORES, SweepLevel
from slameval.output_folder import require_writable_folder
from slameval.report.blocks import (
    CONTENT_POLICY,
    SCRIPT,
    STYLE,
    Cell,
    esc,
    figures_html,
    number_cell,
    spread_cell,
    table_html,
    verdict_css,
)
from slameval.runs_folder import (
    ComparisonResult,
    DynamismSweepFiles,
    ReconstructionReport,
    RunResult,
    RunsFolder,
    SrtSweepResult,
    read_runs_folder,
)
from slameval.version import __version__

REPORT_FILE = "report.html"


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
