"""`slameval report`: one self-contained HTML page of a folder of results."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from configtree import FieldFlag, tree_command
from scanio.progress import ProgressBars
from slameval.cli.app import app
from slameval.cli.options import SlamevalCommand
from slameval.report import ReportConfig, write_report

REPORT_FLAGS = (
    FieldFlag("--out", "out", aliases=("-o",)),
    FieldFlag("--run-figures/--no-run-figures", "run_figures"),
)


@app.command(cls=SlamevalCommand)
@tree_command(ReportConfig, REPORT_FLAGS)
def report(
    config: ReportConfig,
    runs_dir: Annotated[
        Path | None,
        typer.Argument(
            help=f"{ReportConfig.model_fields['runs_dir'].description} Default: runs.",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Write one HTML page of everything RUNS_DIR holds: the SLAM comparison tables (mean ± sd over the
    traffic seeds, ratio to Pure-Dynamic with its interval, the verdicts) and every trial, the `dslr eval
    --json` reconstruction tables, the SRT and dynamism sweeps, every run's metrics.json, and the figures.

    The page is self-contained (figures embedded, no network requests: open it anywhere, mail it);
    click a column header to sort a table. The data come from the machine-readable files (compare.csv,
    compare-runs.csv, sweep.json, dynamism.json, metrics.json, *.png); a file or run folder that cannot be
    read is listed at the end of the page and on stderr, with the reason. Written atomically to
    OUT/report.html (default RUNS_DIR). A folder that is missing, holds no results or none that can be read
    exits 2.
    """
    if runs_dir is not None:
        config = config.model_copy(update={"runs_dir": runs_dir})
    stderr = Console(stderr=True)
    with ProgressBars(stderr) as progress:
        path = write_report(config, progress)
    stderr.print(f"report: {path}")
