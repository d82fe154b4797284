"""The SLAM comparison table (`slameval compare`): cells sequence x preprocessor, each over one or several
traffic seeds; the config, the flow and the files it writes.

A trial is one run (slameval.evaluate, reused when finished; planned by slameval.grids.trials) of one
preprocessor on one sequence; with traffic seeds, the trials of a sequence are the same drive through other
moving traffic (its SimTown variants, slameval.data.simtown.variant_id). Per cell (slameval.grids.cells): N,
and the mean and sample sd over the trials of ATE (m), ATE of odometry alone (m), drift (m), RPE translation
(m) and rotation (deg), loop closures, the Chamfer distance to the static scene (m²), the cleaned map's SA /
DA / AA (%, slameval.dynamic_scores), the U-Net's IoU (Model-Seg rows) and the sequence's S% / SD% / MD%;
wrong closures are summed. Every preprocessor is compared with Pure-Dynamic on the same seeds
(slameval.grids.summary, slameval.grids.paired_stats): ATE ratio and difference with bootstrap intervals,
Wilcoxon p, and a verdict from the ratio interval. The trials run on an executor (slameval.grids.executors:
local processes or Ray); a trial that fails is a row with its error, its cell "failed", and the others go on.

Outputs (each written atomically): OUT/compare.md (the table and a note with N, the method and the verdict
rule, then the failed runs with their errors), OUT/compare.csv (one row per cell, full precision, the
method in a column), OUT/compare-runs.csv (one row per trial, its error for a failed one),
OUT/SEQ/compare-ate.png (ATE per preprocessor over the seeds: box and dots),
OUT/RUNSEQ/compare.png (the trajectories of each trial sequence over its ground truth, aligned as scored) and
OUT/RUNSEQ/compare-ape.png (their APE along the distance travelled; slameval.grids.compare_figures).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pydantic import BaseModel, Field

from scanio.progress import Progress
from simtown.catalogue import TrafficSeeds
from slameval.grids.cells import CELL_COLUMNS, CompareCell
from slameval.grids.compare_figures import ate_spread_figure, trajectory_figures
from slameval.grids.compare_table import markdown_table
from slameval.grids.executors import CellsFailed, ExecutorConfig
from slameval.grids.grid import grid_trials
from slameval.grids.paired_stats import method_text
from slameval.grids.rows import ROW_COLUMNS, CompareRow, failure_text
from slameval.grids.study_output import Table, write_study
from slameval.output_folder import require_writable_folder
from slameval.preprocess import ALL, PreprocessConfig, PreprocessorRows
from slameval.single_run.config import RunConfig

MARKDOWN_FILE = "compare.md"
CSV_FILE = "compare.csv"
RUNS_CSV_FILE = "compare-runs.csv"


class CompareConfig(PreprocessorRows):
    """One comparison: the tree `slameval compare --config` reads."""

    seqs: list[str] = Field(
        default_factory=lambda: ["05"], description="Sequence ids, one or several (KITTI or SimTown ids)."
    )
    traffic_seeds: TrafficSeeds = Field(
        None,
        description="Traffic seeds: each sequence is run once per seed K on its SimTown variant "
        "<id>[-<scenario>][-<density>]-t<K> (the same drive through other moving traffic; 0 is the sequence "
        "itself), generated on first use. null: each sequence once, as given.",
    )
    backends: list[str] | None = Field(
        None,
        description="Odometry backends (slam.odometry.backend names), one or several: every sequence x "
        "preprocessor is run on each, and compared with Pure-Dynamic on the same backend. null: the run's "
        "slam.odometry.backend alone.",
    )
    executor: ExecutorConfig = Field(default_factory=ExecutorConfig, description="Where the runs run.")
    run: RunConfig = Field(
        default_factory=RunConfig,
        description="The settings every run shares; its seq and its preprocess name and seg are each "
        "run's own.",
    )


def write_comparison(out: Path, cells: Sequence[CompareCell], rows: Sequence[CompareRow]) -> None:
    """Write the table as Markdown, the cells and the trials as CSV (full precision, empty cells for no
    value) into `out`, each atomically."""
    method = method_text()
    files = {
        MARKDOWN_FILE: markdown_table(cells, rows),
        CSV_FILE: Table([cell.csv_row(method) for cell in cells], CELL_COLUMNS),
        RUNS_CSV_FILE: Table(rows, ROW_COLUMNS),
    }
    write_study(out, files, together=False)


class Comparison(BaseModel):
    """What `compare` produced: the cells and trials and where the tables and figures went."""

    cells: list[CompareCell]
    rows: list[CompareRow] = Field(description="every trial")
    markdown: Path
    csv: Path
    runs_csv: Path
    figures: list[Path]
    skipped: list[str] = Field(description="'SEQ PREPROCESSOR: why' for runs left out of `all`")

    @property
    def failures(self) -> list[str]:
        """'SEQ PREPROCESSOR: error' of each run that failed."""
        return [failure_text(row) for row in self.rows if row.error is not None]


def compare_runs(
    seqs: Sequence[str],
    preprocessors: Sequence[PreprocessConfig],
    base: RunConfig,
    progress: Progress | None = None,
    skip_unlabelled: bool = False,
    seeds: Sequence[int] | None = None,
    executor: ExecutorConfig | None = None,
    backends: Sequence[str] | None = None,
) -> Comparison:
    """Run (or reuse) every sequence x traffic seed x preprocessor on `executor` (grid_trials), then write
    the tables and figures (see the module docstring).

    `seeds`: the traffic seeds of every sequence's trials (None: one run of each sequence as given). The
    reference, Pure-Dynamic, is run too when `preprocessors` lacks it (first row of each sequence). Runs
    that failed are rows with their error (`Comparison.failures`), their cells "failed"; the tables list
    them.
    """
    require_writable_folder(base.out, "--out")
    grid = grid_trials(seqs, preprocessors, base, seeds, executor, progress, skip_unlabelled, backends)
    cells: list[CompareCell] = []
    rows: list[CompareRow] = []
    figures: list[Path] = []
    skipped: list[str] = []
    for trials in grid:
        cells += trials.cells
        rows += trials.rows
        skipped += trials.skipped
        figures += trajectory_figures(base.out, [row for row in trials.rows if row.error is None])
        spread = ate_spread_figure(base.out, trials)
        figures += [] if spread is None else [spread]
    out = Path(base.out)
    write_comparison(out, cells, rows)
    return Comparison(
        cells=cells,
        rows=rows,
        markdown=out / MARKDOWN_FILE,
        csv=out / CSV_FILE,
        runs_csv=out / RUNS_CSV_FILE,
        figures=figures,
        skipped=skipped,
    )


def run_comparison(config: CompareConfig, progress: Progress | None = None) -> Comparison:
    """The comparison `config` describes (what `slameval compare` and `slameval.compare` run): its sequences
    and traffic seeds once each, its rows, unlabelled sequences skipped for `all`, on its executor.
    CellsFailed (the tables written) when every run failed: there is nothing to compare."""
    comparison = compare_runs(
        list(dict.fromkeys(config.seqs)),
        config.variants(config.run.preprocess),
        config.run,
        progress=progress,
        skip_unlabelled=ALL in config.preprocessors,
        seeds=list(dict.fromkeys(config.traffic_seeds)) if config.traffic_seeds else None,
        executor=config.executor,
        backends=list(dict.fromkeys(config.backends)) if config.backends else None,
    )
    if comparison.rows and len(comparison.failures) == len(comparison.rows):
        raise CellsFailed(comparison.failures, len(comparison.rows))
    return comparison
