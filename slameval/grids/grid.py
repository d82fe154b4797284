"""Running a grid: every planned trial (slameval.grids.trials) on an executor (slameval.grids.executors),
the longest expected first, each outcome a trial row (slameval.grids.rows), each sequence's rows summarised
in its cells (slameval.grids.summary). A trial that fails is a row with its error; the others go on."""

from __future__ import annotations

from collections.abc import Sequence

from pydantic import BaseModel, Field

from scanio.progress import Progress
from slameval.grids.cells import CompareCell
from slameval.grids.executors import CellFailure, ExecutorConfig, run_cells
from slameval.grids.rows import CompareRow, compare_row, failed_row
from slameval.grids.summary import summarise
from slameval.grids.trials import Trial, plan_trials, table_sequence, with_backend
from slameval.preprocess import PreprocessConfig
from slameval.single_run.config import RunConfig
from slameval.single_run.evaluate import evaluate
from slameval.single_run.inputs import check_names
from slameval.single_run.results import RunOutcome


class SequenceTrials(BaseModel):
    """One sequence's trials through the preprocessors, and their cells (reference first)."""

    cells: list[CompareCell]
    rows: list[CompareRow] = Field(description="every trial, seed by seed")
    skipped: list[str] = Field(description="'SEQ PREPROCESSOR: why' for runs left out")


def trial_row(trial: Trial, outcome: RunOutcome | CellFailure) -> CompareRow:
    """The row of a trial that ran, or failed."""
    if isinstance(outcome, CellFailure):
        return failed_row(
            trial.sequence, trial.dynamism, trial.traffic_seed, trial.label, outcome.error, trial.backend
        )
    return compare_row(outcome.metrics, trial.dynamism, trial.traffic_seed, trial.label)


def sequence_trials(
    seq: str, seeds: Sequence[int] | None, rows: Sequence[tuple[Trial, CompareRow]], skipped: Sequence[str]
) -> SequenceTrials:
    """The cells of one sequence from its trials' rows: each preprocessor's trials, compared with the
    reference's on the same seeds."""
    by_preprocessor: dict[int, list[CompareRow]] = {}
    for trial, row in rows:
        by_preprocessor.setdefault(trial.preprocessor, []).append(row)
    reference = by_preprocessor[0]
    table_seq = table_sequence(seq, seeds)
    cells = [
        summarise(table_seq, seeds, runs, None if index == 0 else reference)
        for index, runs in by_preprocessor.items()
    ]
    return SequenceTrials(cells=cells, rows=[row for _, row in rows], skipped=list(skipped))


def grid_trials(
    seqs: Sequence[str],
    preprocessors: Sequence[PreprocessConfig],
    base: RunConfig,
    seeds: Sequence[int] | None = None,
    executor: ExecutorConfig | None = None,
    progress: Progress | None = None,
    skip_unlabelled: bool = False,
    backends: Sequence[str] | None = None,
) -> list[SequenceTrials]:
    """Run (or reuse) every trial of every sequence of `seqs` on every backend of `backends` (None: base's
    own; plan_trials: every sequence opened first) on `executor` (None: the local default), the longest
    expected first, and summarise each sequence's trials on each backend in its cells (sequence-major). A
    failed run is a row with its error and fails its cell; the others go on. `progress` hears of sequences
    generated, of the runs done and of the frames done across the grid."""
    groups = [(seq, with_backend(base, backend)) for seq in seqs for backend in (backends or [None])]
    for _, run in groups:  # every name before the first sequence is opened (or generated)
        check_names(run, preprocessors)
    plans = [plan_trials(seq, preprocessors, run, seeds, progress, skip_unlabelled) for seq, run in groups]
    trials = [trial for planned, _ in plans for trial in planned]
    cells = [(trial.config,) for trial in trials]
    costs, frames = [trial.cost for trial in trials], [trial.frames for trial in trials]
    executor = executor or ExecutorConfig()
    outcomes = iter(run_cells(evaluate, cells, executor, progress=progress, costs=costs, frames=frames))
    return [
        sequence_trials(seq, seeds, [(t, trial_row(t, next(outcomes))) for t in planned], skipped)
        for (seq, _), (planned, skipped) in zip(groups, plans, strict=True)
    ]
