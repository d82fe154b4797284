"""`slameval compare`: the paper's SLAM table for any sequences and preprocessors, plus overlay figures."""

from __future__ import annotations

from collections.abc import Sequence

from rich import box
from rich.console import Console
from rich.table import Table

from configtree import FieldFlag, prefixed, tree_command
from scanio.progress import ProgressBars
from slameval.cli.app import app
from slameval.cli.options import (
    EXECUTOR_FLAGS,
    RECONSTRUCTION_FLAGS,
    RUN_FLAGS,
    SEED_FLAGS,
    SlamevalCommand,
)
from slameval.grids.cells import CompareCell
from slameval.grids.compare import CompareConfig, run_comparison
from slameval.grids.compare_table import interval_text, mean_sd_text
from slameval.grids.executors import CellsFailed

COMPARE_FLAGS = (
    FieldFlag("--seq", "seqs", aliases=("-s",)),
    FieldFlag("--preproc", "preprocessors", aliases=("-p",)),
    FieldFlag("--seg", "segs"),
    FieldFlag("--backend", "backends"),
    *SEED_FLAGS,
    *EXECUTOR_FLAGS,
    *prefixed("run", (*RUN_FLAGS, *RECONSTRUCTION_FLAGS)),
)


def terminal_table(cells: Sequence[CompareCell]) -> Table:
    """The table's essentials for the terminal: sequence, preprocessor, backend (when there are several), N,
    ATE, the ATE ratio to Pure-Dynamic with its interval, the verdict (the files hold every column)."""
    backends = len({cell.backend for cell in cells}) > 1
    # no vertical rules: a row of Detect & Delete (GT-Seg), no decision (1 trial) fits 80 columns
    table = Table(box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, collapse_padding=True)
    for header in ("seq", "preprocessor", *(["backend"] * backends)):
        table.add_column(header)
    for header in ("N", "ATE (m)", "ratio [95% CI]"):  # numbers are not wrapped, the words are
        table.add_column(header, justify="right", no_wrap=True)
    table.add_column("verdict")
    for cell in cells:
        paired = cell.versus_reference
        ratio = "-" if paired is None else interval_text(paired.ratio, paired.ratio_ci, ".2f")
        ate = mean_sd_text(cell.values["ate_m"], 3)
        table.add_row(
            cell.sequence, cell.label, *([cell.backend] * backends), str(cell.n), ate, ratio, cell.verdict
        )
    return table


@app.command(cls=SlamevalCommand)
@tree_command(CompareConfig, COMPARE_FLAGS)
def compare(config: CompareConfig) -> None:
    """Run every sequence (x traffic seed) through every preprocessor (reusing finished runs), print the
    SLAM table's essentials (sequence, preprocessor, N, ATE, ATE ratio [CI], verdict) and write it in full.

    The comparison is the config tree (`slameval config dump compare`): the defaults, then --config FILE, then
    the flags, then --set. The full table: rows sequence x preprocessor; columns N (trials), ATE (m), ATE of
    odometry alone (m), drift (m), RPE translation (m) and rotation (deg), loop closures accepted, the Chamfer
    distance to the static scene (m²), the sequence's dynamism S% / SD% / MD% (each the mean ± sd over the
    traffic seeds), wrong closures (> 1 m or 3 deg off the ground truth, total), and the comparison with
    pure-dynamic (always run, the reference) on the same seeds: the ATE ratio (geometric mean) and difference
    with 95% percentile-bootstrap intervals, the Wilcoxon signed-rank p, and the verdict: better / worse when
    the whole ratio interval lies below / above 1, else no decision (always with fewer than 4 seeds; without
    seeds "no decision (1 trial)"). Writes OUT/compare.md, OUT/compare.csv (one row per cell),
    OUT/compare-runs.csv (one row per run), OUT/SEQ/compare-ate.png (ATE spread per preprocessor) and
    OUT/RUNSEQ/compare.png (trajectories, aligned as scored) and compare-ape.png (APE along the drive). The
    runs go to --executor: local (--jobs processes) or ray (--address). A run that fails does not stop the
    others: the table lists it and the command exits 1 (also when every run failed). A rerun after an
    interruption resumes; --force recomputes. Bad input exits with code 2.
    """
    stderr = Console(stderr=True)
    with ProgressBars(stderr) as progress:
        comparison = run_comparison(config, progress)
    for note in comparison.skipped:
        stderr.print(f"skipped {note}")
    Console().print(terminal_table(comparison.cells))
    stderr.print(f"full table: {comparison.markdown}, {comparison.csv}, {comparison.runs_csv}")
    for figure in comparison.figures:
        stderr.print(f"figure: {figure}")
    if comparison.failures:
        raise CellsFailed(comparison.failures, len(comparison.rows))
