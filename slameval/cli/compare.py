"""`slameval compare`: the paper's SLAM table for any sequences and preprocessors, plus overlay figures."""

from __future__ import annotations

from rich.console import Console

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
from slameval.comparison import CompareConfig, markdown_table, run_comparison
from slameval.executors import CellsFailed

COMPARE_FLAGS = (
    FieldFlag("--seq", "seqs", aliases=("-s",)),
    FieldFlag("--preproc", "preprocessors", aliases=("-p",)),
    FieldFlag("--seg", "segs"),
    FieldFlag("--backend", "backends"),
    *SEED_FLAGS,
    *EXECUTOR_FLAGS,
    *prefixed("run", (*RUN_FLAGS, *RECONSTRUCTION_FLAGS)),
)


@app.command(cls=SlamevalCommand)
@tree_command(CompareConfig, COMPARE_FLAGS)
def compare(config: CompareConfig) -> None:
    """Run every sequence (x traffic seed) through every preprocessor (reusing finished runs) and print the
    SLAM table.

    The comparison is the config tree (`slameval config dump compare`): the defaults, then --config FILE,
    then the flags, then --set. Rows sequence x preprocessor; columns N (trials), ATE (m), ATE of odometry
    alone (m), drift (m), RPE translation (m) and rotation (deg), loop closures accepted, the Chamfer
    distance to the static scene (m²), the sequence's dynamism S% / SD% / MD% (each the mean ± sd over the
    traffic seeds), wrong closures (> 1 m or 3 deg off the ground truth, total), and the comparison with
    pure-dynamic (always run, the reference) on the same seeds: the ATE ratio (geometric mean) and
    difference with 95% percentile-bootstrap intervals, the Wilcoxon signed-rank p, and the verdict: better
    / worse when the whole ratio interval lies below / above 1, else no decision (always with fewer than 4
    seeds; without seeds "no decision (1 trial)"). Writes OUT/compare.md, OUT/compare.csv (one row per
    cell), OUT/compare-runs.csv (one row per run), OUT/SEQ/compare-ate.png (ATE spread per preprocessor)
    and OUT/RUNSEQ/compare.png (trajectories, aligned as scored) and compare-ape.png (APE along the drive).
    The runs go to --executor: local (--jobs processes) or ray (--address). A run that fails does not stop
    the others: the table lists it and the command exits 1. A rerun after an interruption resumes; --force
    recomputes. Bad input exits with code 2.
    """
    stderr = Console(stderr=True)
    with ProgressBars(stderr) as progress:
        comparison = run_comparison(config, progress)
    for note in comparison.skipped:
        stderr.print(f"skipped {note}")
    print(markdown_table(comparison.cells, comparison.rows), end="")
    stderr.print(f"table: {comparison.markdown}, {comparison.csv}, {comparison.runs_csv}")
    for figure in comparison.figures:
        stderr.print(f"figure: {figure}")
    if comparison.failures:
        raise CellsFailed(comparison.failures, len(comparison.rows))
