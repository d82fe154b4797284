"""The SLAM comparison table: cells sequence x preprocessor, each over one or several traffic seeds.

A trial is one run (slameval.single_run.evaluate, reused when finished) of one preprocessor on one
sequence; with
traffic seeds, the trials of a sequence are the same drive through other moving traffic (its SimTown
variants, simtown.catalogue.variant_id). Per cell: N, and the mean and sample sd over the trials of
ATE (m), ATE of odometry alone (m), drift (m), RPE translation (m) and rotation (deg), loop closures, the
Chamfer distance to the static scene (m²), the cleaned map's SA / DA / AA (%,
slameval.scoring.dynamic_scores), the
U-Net's IoU (Model-Seg rows) and the sequence's S% / SD% / MD%; wrong closures are summed.
Every preprocessor is compared with Pure-Dynamic on the same seeds (slameval.paired_stats): ATE ratio and
difference with bootstrap intervals, Wilcoxon p, and a verdict from the ratio interval. The trials run on
an executor (slameval.executors: local processes or Ray); a trial that fails is a row with its error, its
cell "failed", and the others go on.

Outputs (each written atomically): OUT/compare.md (the table and a note with N, the method and the verdict
rule, then the failed runs with their errors), OUT/compare.csv (one row per cell, full precision, the
method in a column), OUT/compare-runs.csv (one row per trial, its error for a failed one),
OUT/SEQ/compare-ate.png (ATE per preprocessor over the seeds: box and dots),
OUT/RUNSEQ/compare.png (the trajectories of each trial sequence over its ground truth, aligned as scored) and
OUT/RUNSEQ/compare-ape.png (their APE along the distance travelled).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, Field

from scanio.atomic_files import atomic_file
from scanio.kitti import normalize_sequence_id
from scanio.progress import Progress
from simtown.catalogue import TrafficSeeds, traffic_variant
from simtown.dynamism import Dynamism, sequence_dynamism
from slameval.executors import CellFailure, CellsFailed, ExecutorConfig, run_cells
from slameval.output_folder import require_writable_folder
from slameval.paired_stats import PairedComparison, Spread, method_text, paired_comparison, spread
from slameval.preprocess import (
    ALL,
    PreprocessConfig,
    PreprocessorRows,
    make_preprocessor,
    preprocessor_class,
    preprocessor_label,
)
from slameval.scoring.metrics import aligned_trajectory, distance_travelled
from slameval.single_run import rundir
from slameval.single_run.config import RunConfig, absolute_paths
from slameval.single_run.evaluate import evaluate
from slameval.single_run.inputs import check_names, open_run_sequence, run_frames
from slameval.single_run.results import RunMetrics, RunOutcome
from slameval.single_run.trajectory_files import read_tum_trajectory

REFERENCE = "pure-dynamic"  # every preprocessor is compared with this one
REFERENCE_VERDICT = "reference"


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


class CompareRow(BaseModel):
    """One trial: one sequence through one preprocessor (None where there is no ground truth, and for every
    score of a run that failed)."""

    sequence: str = Field(description="the trial's sequence id (a traffic variant: 05-t3)")
    traffic_seed: int | None = Field(description="the trial's traffic seed; None: compare without seeds")
    backend: str = Field("kiss-icp", description="the odometry backend")
    run: str = Field(description="run name: preprocessor and options ('' for a run that failed)")
    label: str = Field(description="the preprocessor as the paper names it: 'DSLR-Seg (GT-Seg)'")
    frames: int | None
    ate_m: float | None
    odometry_ate_m: float | None
    drift_m: float | None
    rpe_trans_m: float | None
    rpe_rot_deg: float | None
    loop_closures: int | None
    wrong_closures: int | None
    chamfer_m2: float | None = Field(description="Chamfer distance of the output to the static ground truth")
    sa_pct: float | None = Field(
        None, description="the cleaned map's static accuracy SA (RunMetrics.map_scores)"
    )
    da_pct: float | None = Field(None, description="the cleaned map's dynamic accuracy DA")
    aa_pct: float | None = Field(None, description="the cleaned map's associated accuracy AA = sqrt(SA * DA)")
    segmentation_iou: float | None = Field(None, description="the U-Net's point-wise IoU (--seg model)")
    static_pct: float | None
    stationary_dynamic_pct: float | None
    moving_dynamic_pct: float | None
    error: str | None = Field(None, description="why the run failed (one line); None: it ran")


ROW_COLUMNS = tuple(CompareRow.model_fields)
# What a run that failed has none of.
ROW_SCORES = (
    "frames",
    "ate_m",
    "odometry_ate_m",
    "drift_m",
    "rpe_trans_m",
    "rpe_rot_deg",
    "loop_closures",
    "wrong_closures",
    "chamfer_m2",
    "sa_pct",
    "da_pct",
    "aa_pct",
    "segmentation_iou",
)
# Averaged over a cell's trials (mean and sd), in table order, with their Markdown headers and digits.
AVERAGED = {
    "ate_m": ("ATE (m)", 3),
    "odometry_ate_m": ("ATE odom. (m)", 3),
    "drift_m": ("drift (m)", 3),
    "rpe_trans_m": ("RPE trans (m)", 4),
    "rpe_rot_deg": ("RPE rot (deg)", 4),
    "loop_closures": ("closures", 1),
    "chamfer_m2": ("CD to static (m²)", 3),
    "sa_pct": ("SA%", 1),
    "da_pct": ("DA%", 1),
    "aa_pct": ("AA%", 1),
    "segmentation_iou": ("seg. IoU", 3),
    "static_pct": ("S%", 1),
    "stationary_dynamic_pct": ("SD%", 1),
    "moving_dynamic_pct": ("MD%", 1),
}
_MAP_SCORES = {"sa_pct", "da_pct", "aa_pct"}
_WRONG_AFTER = list(AVERAGED).index("loop_closures") + 1  # the Markdown table's wrong-closures column
_REFERENCE_LABEL = preprocessor_label(PreprocessConfig(name=REFERENCE))
COMPARISON_COLUMNS = (
    "ate_ratio",
    "ate_ratio_ci_low",
    "ate_ratio_ci_high",
    "ate_diff_m",
    "ate_diff_ci_low_m",
    "ate_diff_ci_high_m",
    "wilcoxon_p",
)
# Columns of compare.csv files written before their rename, by their present name.
RENAMED_COLUMNS = {"preprocessor": "run"}
CELL_COLUMNS = (
    "sequence",
    "backend",
    "run",
    "label",
    "n",
    "traffic_seeds",
    "frames",
    *(c for field in AVERAGED for c in (field, f"{field}_sd")),
    "wrong_closures",
    *COMPARISON_COLUMNS,
    "verdict",
    "method",
)


class CompareCell(BaseModel):
    """One cell of the table: one sequence through one preprocessor over its trials."""

    sequence: str = Field(description="the sequence as asked for (the traffic variants' seed-0 id)")
    backend: str = Field("kiss-icp", description="the odometry backend")
    run: str = Field(description="run name: preprocessor and options")
    label: str = Field(description="the preprocessor as the paper names it: 'DSLR-Seg (GT-Seg)'")
    traffic_seeds: list[int] | None = Field(description="the trials' traffic seeds; None: one run, no seeds")
    frames: int | None
    values: dict[str, Spread | None] = Field(description="AVERAGED field -> spread over trials (None: none)")
    wrong_closures: int | None = Field(description="wrong closures summed over the trials")
    versus_reference: PairedComparison | None = Field(
        description=f"ATE against {REFERENCE} on the same seeds; None for the reference and without scores"
    )
    verdict: str

    @property
    def n(self) -> int:
        """The number of trials."""
        return 1 if self.traffic_seeds is None else len(self.traffic_seeds)

    def csv_row(self, method: str) -> dict[str, Any]:
        """The cell as a flat CSV row (CELL_COLUMNS)."""
        row: dict[str, Any] = {
            "sequence": self.sequence,
            "backend": self.backend,
            "run": self.run,
            "label": self.label,
            "n": self.n,
            "traffic_seeds": None if self.traffic_seeds is None else " ".join(map(str, self.traffic_seeds)),
            "frames": self.frames,
            "wrong_closures": self.wrong_closures,
            "verdict": self.verdict,
            "method": method,
        }
        for field, value in self.values.items():
            row[field] = None if value is None else value.mean
            row[f"{field}_sd"] = None if value is None else value.sd
        paired = self.versus_reference
        ratio_ci = (None, None) if paired is None or paired.ratio_ci is None else paired.ratio_ci
        diff_ci = (None, None) if paired is None or paired.difference_ci is None else paired.difference_ci
        comparison = (
            None if paired is None else paired.ratio,
            *ratio_ci,
            None if paired is None else paired.difference,
            *diff_ci,
            None if paired is None else paired.wilcoxon_p,
        )
        return row | dict(zip(COMPARISON_COLUMNS, comparison, strict=True))

    @classmethod
    def from_csv_row(cls, row: Mapping[str, str]) -> CompareCell:
        """The cell a compare.csv row (csv_row's, as csv.DictReader reads it) holds; an AVERAGED field
        missing from an older file is None. KeyError / ValueError for a row that is not one."""
        row = {RENAMED_COLUMNS.get(column, column): value for column, value in row.items()}

        def number(column: str) -> float | None:
            return float(row[column]) if row.get(column) else None

        def interval(low: str, high: str) -> tuple[float, float] | None:
            bounds = number(low), number(high)
            return None if None in bounds else bounds  # type: ignore[return-value]

        n = int(row["n"])
        values = {}
        for field in AVERAGED:
            mean = number(field)
            values[field] = None if mean is None else Spread(n=n, mean=mean, sd=number(f"{field}_sd"))
        ratio, difference, p = number("ate_ratio"), number("ate_diff_m"), number("wilcoxon_p")
        paired = None
        if ratio is not None and difference is not None and p is not None:
            paired = PairedComparison(
                n=n,
                ratio=ratio,
                ratio_ci=interval("ate_ratio_ci_low", "ate_ratio_ci_high"),
                difference=difference,
                difference_ci=interval("ate_diff_ci_low_m", "ate_diff_ci_high_m"),
                wilcoxon_p=p,
                verdict=row["verdict"],
            )
        seeds = [int(k) for k in row["traffic_seeds"].split()] if row.get("traffic_seeds") else None
        return cls(
            sequence=row["sequence"],
            backend=row.get("backend") or "kiss-icp",
            run=row["run"],
            label=row["label"],
            traffic_seeds=seeds,
            frames=int(row["frames"]) if row.get("frames") else None,
            values=values,
            wrong_closures=int(row["wrong_closures"]) if row.get("wrong_closures") else None,
            versus_reference=paired,
            verdict=row["verdict"],
        )


def _shares(dynamism: Dynamism | None) -> dict[str, float | None]:
    return dynamism.model_dump() if dynamism is not None else dict.fromkeys(Dynamism.model_fields)


def compare_row(
    metrics: RunMetrics, dynamism: Dynamism | None, traffic_seed: int | None, label: str
) -> CompareRow:
    """The trial row of one run (`label`: its preprocessor_label)."""
    slam, odometry = metrics.slam, metrics.odometry
    return CompareRow(
        sequence=metrics.sequence,
        traffic_seed=traffic_seed,
        backend=metrics.backend,
        run=metrics.run,
        label=label,
        frames=metrics.frames,
        ate_m=None if slam is None else slam.ate_m,
        odometry_ate_m=None if odometry is None else odometry.ate_m,
        drift_m=None if slam is None else slam.drift_m,
        rpe_trans_m=None if slam is None else slam.rpe_trans_m,
        rpe_rot_deg=None if slam is None else slam.rpe_rot_deg,
        loop_closures=metrics.closures_accepted,
        wrong_closures=metrics.closures_wrong,
        chamfer_m2=metrics.chamfer_m2,
        **({} if metrics.map_scores is None else metrics.map_scores.model_dump(include=_MAP_SCORES)),
        segmentation_iou=metrics.segmentation_iou,
        **_shares(dynamism),
    )


def failed_row(
    sequence: str,
    dynamism: Dynamism | None,
    traffic_seed: int | None,
    label: str,
    error: str,
    backend: str = "kiss-icp",
) -> CompareRow:
    """The trial row of a run that failed: no scores, its error."""
    scores = {field: None for field in ROW_SCORES}
    return CompareRow(
        sequence=sequence,
        traffic_seed=traffic_seed,
        backend=backend,
        run="",
        label=label,
        **scores,
        **_shares(dynamism),
        error=error,
    )


def trial_sequences(seq: str, seeds: Sequence[int] | None) -> list[tuple[int | None, str]]:
    """(traffic seed, sequence id) of each trial of `seq`: `seq` itself without seeds; else seq's drive,
    scenario and density through the traffic of each seed (a seed in `seq` itself is replaced). Seeds that
    give the same sequence (all of them at density none) are one trial, the first one's: the same scans
    again are not another sample of the traffic."""
    if seeds is None:
        return [(None, seq)]
    first_seed: dict[str, int] = {}
    for k in seeds:
        first_seed.setdefault(traffic_variant(seq, k), k)
    return [(k, sid) for sid, k in first_seed.items()]


def table_sequence(seq: str, seeds: Sequence[int] | None) -> str:
    """The id a sequence's cells carry: `seq`, or with seeds the seed-0 id of its traffic variants."""
    return normalize_sequence_id(seq if seeds is None else traffic_variant(seq, 0))


def _values_spread(values: Sequence[float | None]) -> Spread | None:
    return None if any(v is None for v in values) else spread([float(v) for v in values])  # type: ignore[arg-type]


def summarise(
    sequence: str,
    seeds: Sequence[int] | None,
    trials: Sequence[CompareRow],
    reference: Sequence[CompareRow] | None,
) -> CompareCell:
    """A cell from its trials (in seed order; its traffic_seeds are theirs) and the reference's trials on the
    same seeds (None: this is the reference). A cell with a failed trial has no scores (its sequence's S% /
    SD% / MD% stay) and the verdict "failed (K of N runs)"; one whose reference failed is not compared."""
    failed = sum(t.error is not None for t in trials)
    wrong = [t.wrong_closures for t in trials]
    ate = [t.ate_m for t in trials]
    paired = None
    reference_failed = reference is not None and any(r.error is not None for r in reference)
    if reference is not None and not failed and not reference_failed:
        reference_ate = [r.ate_m for r in reference]
        if None not in ate and None not in reference_ate:
            paired = paired_comparison(ate, reference_ate)  # type: ignore[arg-type]
    if failed:
        decided = f"failed ({failed} of {len(trials)} runs)"
    elif reference is None:
        decided = REFERENCE_VERDICT
    elif reference_failed:
        decided = f"no decision ({_REFERENCE_LABEL} failed)"
    elif paired is None:
        decided = "no decision (no ground truth)"
    else:
        decided = paired.verdict
    ran = [t for t in trials if t.run]
    return CompareCell(
        sequence=sequence,
        backend=trials[0].backend,
        run=ran[0].run if ran else "",
        label=trials[0].label,
        traffic_seeds=None if seeds is None else [t.traffic_seed for t in trials],  # type: ignore[misc]
        frames=ran[0].frames if ran else None,
        values={field: _values_spread([getattr(t, field) for t in trials]) for field in AVERAGED},
        wrong_closures=None if None in wrong else sum(wrong),  # type: ignore[arg-type]
        versus_reference=paired,
        verdict=decided,
    )


def mean_sd_text(value: Spread | None, digits: int) -> str:
    """'mean ± sd' with `digits` decimals ('mean' for one trial, '-' for no value)."""
    if value is None:
        return "-"
    if value.sd is None:
        return f"{value.mean:.{digits}f}"
    return f"{value.mean:.{digits}f} ± {value.sd:.{digits}f}"


def interval_text(estimate: float, interval: tuple[float, float] | None, fmt: str) -> str:
    """'estimate [low, high]' in format `fmt` (the estimate alone without an interval)."""
    text = format(estimate, fmt)
    return text if interval is None else f"{text} [{format(interval[0], fmt)}, {format(interval[1], fmt)}]"


def table_note(cells: Sequence[CompareCell]) -> str:
    """What the table's numbers are: N and the seeds, mean ± sd, the comparison method and verdict rule."""
    seeds = sorted({tuple(c.traffic_seeds) for c in cells if c.traffic_seeds is not None})
    if seeds:
        trials = "; ".join(f"N = {len(s)} traffic seeds ({' '.join(map(str, s))})" for s in seeds)
        spread_text = "cells: mean ± sample sd over the seeds; closures: mean, wrong: total"
    else:
        trials = "N = 1: one run per cell (no traffic seeds, so no interval; give --traffic-seeds or --seeds)"
        spread_text = "cells: the run's values"
    return f"{trials}; {spread_text}. Against {_REFERENCE_LABEL}: {method_text()}."


def failure_text(row: CompareRow) -> str:
    """A failed trial in one line: its sequence, preprocessor, backend and error."""
    return f"{row.sequence} {row.label} [{row.backend}]: {row.error}"


def markdown_table(cells: Sequence[CompareCell], rows: Sequence[CompareRow] = ()) -> str:
    """The cells as a GitHub-flavoured Markdown table (numbers right-aligned, '-' for no value), the note
    below it (table_note) and, when trials among `rows` failed, the list of them with their errors."""
    averaged = [h for h, _ in AVERAGED.values()]
    headers = ["seq", "backend", "preprocessor", "N", *averaged[:_WRONG_AFTER], "wrong"]
    headers += averaged[_WRONG_AFTER:]
    headers += [
        f"ATE ratio vs {_REFERENCE_LABEL} [95% CI]",
        "ATE diff. (m) [95% CI]",
        "Wilcoxon p",
        "verdict",
    ]
    left = {0, 1, 2, len(headers) - 1}  # seq, backend, preprocessor, verdict
    aligns = [":---" if i in left else "---:" for i in range(len(headers))]
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(aligns) + "|"]
    for cell in cells:
        paired = cell.versus_reference
        values = [mean_sd_text(cell.values[field], digits) for field, (_, digits) in AVERAGED.items()]
        compared = ["-", "-", "-"]
        if paired is not None:
            compared = [
                interval_text(paired.ratio, paired.ratio_ci, ".3f"),
                interval_text(paired.difference, paired.difference_ci, "+.3f"),
                f"{paired.wilcoxon_p:.3g}",
            ]
        wrong = "-" if cell.wrong_closures is None else str(cell.wrong_closures)
        row = [cell.sequence, cell.backend, cell.label, str(cell.n), *values[:_WRONG_AFTER], wrong]
        row += values[_WRONG_AFTER:]
        row += [*compared, cell.verdict]
        lines.append("| " + " | ".join(row) + " |")
    text = "\n".join(lines) + "\n\n" + table_note(cells) + "\n"
    failed = [f"- {failure_text(row)}\n" for row in rows if row.error is not None]
    if failed:
        text += f"\n**{len(failed)} of {len(rows)} runs failed** (a rerun recomputes them):\n\n"
        text += "".join(failed)
    return text


def write_comparison(
    markdown_path: Path,
    csv_path: Path,
    runs_csv_path: Path,
    cells: Sequence[CompareCell],
    rows: Sequence[CompareRow],
) -> None:
    """Write the table as Markdown, the cells and the trials as CSV (full precision, empty cells for no
    value), each atomically."""
    with atomic_file(markdown_path) as tmp:
        tmp.write_text(markdown_table(cells, rows))
    method = method_text()
    with atomic_file(csv_path) as tmp:
        rundir.write_csv(tmp, [cell.csv_row(method) for cell in cells], CELL_COLUMNS)
    with atomic_file(runs_csv_path) as tmp:
        rundir.write_csv(tmp, rows, ROW_COLUMNS)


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


def _trajectory(path: Path) -> np.ndarray | None:
    return read_tum_trajectory(path)[0] if path.is_file() else None


def with_reference(preprocessors: Sequence[PreprocessConfig]) -> list[PreprocessConfig]:
    """The preprocessors with the reference (REFERENCE) first; added when missing."""
    reference = [p for p in preprocessors if p.name == REFERENCE][:1]
    if not reference:
        reference = [PreprocessConfig(name=REFERENCE)]
    return [*reference, *(p for p in preprocessors if p.name != REFERENCE)]


def _spread_note(cell: CompareCell) -> str:
    paired = cell.versus_reference
    if paired is None:
        return cell.verdict
    return f"×{interval_text(paired.ratio, paired.ratio_ci, '.2f')}\n{cell.verdict}"


class SequenceTrials(BaseModel):
    """One sequence's trials through the preprocessors, and their cells (reference first)."""

    cells: list[CompareCell]
    rows: list[CompareRow] = Field(description="every trial, seed by seed")
    skipped: list[str] = Field(description="'SEQ PREPROCESSOR: why' for runs left out")


class Trial(BaseModel):
    """One run of a comparison grid as planned: its config (absolute paths), its sequence and preprocessor,
    and the sequence's dynamism."""

    config: RunConfig
    sequence: str = Field(description="the id of the sequence opened (a traffic variant: 05-t3)")
    traffic_seed: int | None
    backend: str = Field("kiss-icp", description="its odometry backend")
    preprocessor: int = Field(description="the index of its preprocessor, the reference 0")
    label: str
    dynamism: Dynamism | None
    frames: int = Field(description="the frames it runs")
    cost: float = Field(
        description="expected time: frames x the preprocessor's relative cost (Preprocessor.relative_cost)"
    )


def plan_trials(
    seq: str,
    preprocessors: Sequence[PreprocessConfig],
    base: RunConfig,
    seeds: Sequence[int] | None = None,
    progress: Progress | None = None,
    skip_unlabelled: bool = False,
) -> tuple[list[Trial], list[str]]:
    """Every trial of `seq` (trial_sequences) through the reference and `preprocessors`, and the notes
    'SEQ PREPROCESSOR: why' of those left out. Opens each trial's sequence (generating a missing built-in
    one, reported to `progress`): the runs then only read it.

    `base` gives everything but the sequence and the preprocessor config. With `skip_unlabelled`,
    preprocessors that need labels are left out for sequences without labels instead of failing."""
    trials: list[Trial] = []
    skipped: list[str] = []
    for seed, sid in trial_sequences(seq, seeds):
        sequence = open_run_sequence(base.model_copy(update={"seq": sid}), progress)
        shares = sequence_dynamism(sequence)
        frames = run_frames(base, sequence)
        for index, preprocess in enumerate(with_reference(preprocessors)):
            if skip_unlabelled and make_preprocessor(preprocess).needs_labels and not sequence.has_labels:
                skipped.append(f"{sequence.seq} {preprocess.name}: the sequence has no labels")
                continue
            config = absolute_paths(base.model_copy(update={"seq": sid, "preprocess": preprocess}))
            trials.append(
                Trial(
                    config=config,
                    sequence=sequence.seq,
                    traffic_seed=seed,
                    backend=base.slam.odometry.backend,
                    preprocessor=index,
                    label=preprocessor_label(preprocess),
                    dynamism=shares,
                    frames=frames,
                    cost=frames * preprocessor_class(preprocess.name).relative_cost(preprocess),
                )
            )
    return trials, skipped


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


def with_backend(base: RunConfig, backend: str | None) -> RunConfig:
    """`base` with its odometry backend set to `backend` (None: as it is)."""
    if backend is None or backend == base.slam.odometry.backend:
        return base
    slam = base.slam.model_copy(
        update={"odometry": base.slam.odometry.model_copy(update={"backend": backend})}
    )
    return base.model_copy(update={"slam": slam})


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


def figure_name(stem: str, backend: str) -> str:
    """A comparison figure's file name: STEM.png, STEM-BACKEND.png for a backend other than kiss-icp."""
    return f"{stem}.png" if backend == "kiss-icp" else f"{stem}-{backend}.png"


def trajectory_figures(out: Path, rows: Sequence[CompareRow]) -> list[Path]:
    """For each trial sequence among `rows`: OUT/RUNSEQ/compare.png, its runs' SLAM trajectories over the
    ground truth, each SE(3)-aligned onto it as ATE scores it (from the first pose without ground truth), and
    with ground truth OUT/RUNSEQ/compare-ape.png, each run's APE along the distance travelled (the names
    carry the backend unless it is kiss-icp: figure_name; `rows` are of one backend). Runs are named by
    their labels ('DSLR-Seg (GT-Seg)')."""
    # matplotlib is imported where figures are drawn
    from slameval.plots import anchored, ape_distance_figure, compare_figure, save_figure

    figures = []
    for sid in dict.fromkeys(row.sequence for row in rows):
        runs = {row.label: rundir.run_dir_path(out, sid, row.run) for row in rows if row.sequence == sid}
        trajectories = {
            label: read_tum_trajectory(rundir.trajectory_path(run, "poses", "tum"))[0]
            for label, run in runs.items()
        }
        gt = _trajectory(rundir.trajectory_path(next(iter(runs.values())), "gt", "tum"))
        if gt is None:
            drawn = {label: anchored(poses) for label, poses in trajectories.items()}
            title = f"sequence {sid}: SLAM per preprocessor, from the first pose (no ground truth)"
        else:
            scored = {label: aligned_trajectory(gt, poses) for label, poses in trajectories.items()}
            drawn = {label: s.poses for label, s in scored.items()}
            title = f"sequence {sid}: SLAM per preprocessor, SE(3)-aligned as ATE scores it"
        backend = next(row.backend for row in rows if row.sequence == sid)
        title = f"{title} ({backend})"
        figure = rundir.run_dir_path(out, sid, figure_name("compare", backend))
        save_figure(compare_figure(title, drawn, gt), figure)
        figures.append(figure)
        if gt is not None:
            distance = distance_travelled(gt)
            curves = {f"{label} (ATE {s.ate_m:.3f} m)": (distance, s.ape_m) for label, s in scored.items()}
            figure = rundir.run_dir_path(out, sid, figure_name("compare-ape", backend))
            title = f"sequence {sid}: SLAM APE along the drive ({backend})"
            save_figure(ape_distance_figure(title, curves), figure)
            figures.append(figure)
    return figures


def ate_spread_figure(out: Path, trials: SequenceTrials) -> Path | None:
    """OUT/SEQ/compare-ate.png: each preprocessor's ATE over the seeds, its ratio to the reference and its
    verdict; None (nothing drawn) without ground truth or with a failed run."""
    from slameval.plots import save_figure, spread_figure

    if any(row.ate_m is None for row in trials.rows):
        return None
    cells = trials.cells
    figure = rundir.run_dir_path(out, cells[0].sequence, figure_name("compare-ate", cells[0].backend))
    n = cells[0].n
    drawn = "box: quartiles; dots: seeds" if n > 1 else "dot: the run"
    fig = spread_figure(
        f"sequence {cells[0].sequence} ({cells[0].backend}): SLAM ATE per preprocessor over {n} traffic "
        f"seed{'s' * (n > 1)} ({drawn}; below: ATE ratio to {_REFERENCE_LABEL} [95% CI], verdict)",
        {c.label: [r.ate_m for r in trials.rows if r.run == c.run] for c in cells},
        {c.label: _spread_note(c) for c in cells},
        ylabel="ATE after SE(3) alignment (m)",
    )
    save_figure(fig, figure)
    return figure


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
    markdown, csv, runs_csv = out / "compare.md", out / "compare.csv", out / "compare-runs.csv"
    write_comparison(markdown, csv, runs_csv, cells, rows)
    return Comparison(
        cells=cells,
        rows=rows,
        markdown=markdown,
        csv=csv,
        runs_csv=runs_csv,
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
