"""The SLAM comparison table: rows sequence x preprocessor, scores from the runs' metrics.json.

Columns: ATE (m), ATE of odometry alone (m), drift (m), RPE translation (m) and rotation (deg), loop
closures accepted and wrong ones, and the sequence's dynamism (percent of points that are static,
stationary-dynamic and moving-dynamic), written as Markdown and CSV.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydantic import BaseModel, Field
from rich.console import Console

from dslr.atomic_files import atomic_file
from slameval import rundir
from slameval.data.dynamism import Dynamism, sequence_dynamism
from slameval.data.sources import open_sequence
from slameval.evaluate import RunConfig, RunMetrics, evaluate
from slameval.output_folder import require_writable_folder
from slameval.plots import compare_figure
from slameval.preprocess import PreprocessConfig, make_preprocessor
from slameval.trajectory_files import read_tum_trajectory


class CompareRow(BaseModel):
    """One row of the table: one sequence through one preprocessor (None where there is no ground truth)."""

    sequence: str
    preprocessor: str = Field(description="run name: preprocessor and options")
    frames: int
    ate_m: float | None
    odometry_ate_m: float | None
    drift_m: float | None
    rpe_trans_m: float | None
    rpe_rot_deg: float | None
    loop_closures: int
    wrong_closures: int | None
    chamfer_m2: float | None = Field(description="Chamfer distance of the output to the static ground truth")
    static_pct: float | None
    stationary_dynamic_pct: float | None
    moving_dynamic_pct: float | None


COLUMNS = tuple(CompareRow.model_fields)
HEADERS = {
    "sequence": "seq",
    "preprocessor": "preprocessor",
    "frames": "frames",
    "ate_m": "ATE (m)",
    "odometry_ate_m": "ATE odom. (m)",
    "drift_m": "drift (m)",
    "rpe_trans_m": "RPE trans (m)",
    "rpe_rot_deg": "RPE rot (deg)",
    "loop_closures": "closures",
    "wrong_closures": "wrong",
    "chamfer_m2": "CD to static (m²)",
    "static_pct": "S%",
    "stationary_dynamic_pct": "SD%",
    "moving_dynamic_pct": "MD%",
}
DIGITS = {"chamfer_m2": 3, "ate_m": 3, "odometry_ate_m": 3, "drift_m": 3, "rpe_trans_m": 4, "rpe_rot_deg": 4}


def compare_row(metrics: RunMetrics, dynamism: Dynamism | None) -> CompareRow:
    """The table row of one run."""
    slam, odometry = metrics.slam, metrics.odometry
    shares = dynamism.model_dump() if dynamism is not None else dict.fromkeys(Dynamism.model_fields)
    return CompareRow(
        sequence=metrics.sequence,
        preprocessor=metrics.run,
        frames=metrics.frames,
        ate_m=None if slam is None else slam.ate_m,
        odometry_ate_m=None if odometry is None else odometry.ate_m,
        drift_m=None if slam is None else slam.drift_m,
        rpe_trans_m=None if slam is None else slam.rpe_trans_m,
        rpe_rot_deg=None if slam is None else slam.rpe_rot_deg,
        loop_closures=metrics.closures_accepted,
        wrong_closures=metrics.closures_wrong,
        chamfer_m2=metrics.static_chamfer_m2,
        **shares,
    )


def _cell(field: str, value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{DIGITS.get(field, 1)}f}"
    return str(value)


def markdown_table(rows: Sequence[CompareRow]) -> str:
    """The rows as a GitHub-flavoured Markdown table (numbers right-aligned, '-' for no value)."""
    lines = [
        "| " + " | ".join(HEADERS[c] for c in COLUMNS) + " |",
        "|" + "|".join(":---" if c in ("sequence", "preprocessor") else "---:" for c in COLUMNS) + "|",
    ]
    for row in rows:
        values = row.model_dump()
        lines.append("| " + " | ".join(_cell(c, values[c]) for c in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def write_comparison(markdown_path: Path, csv_path: Path, rows: Sequence[CompareRow]) -> None:
    """Write the table as Markdown and as CSV (full precision, empty cells for no value), each atomically."""
    with atomic_file(markdown_path) as tmp:
        tmp.write_text(markdown_table(rows))
    with atomic_file(csv_path) as tmp:
        rundir.write_csv(tmp, rows, COLUMNS)


class Comparison(BaseModel):
    """What `compare` produced: the rows and where the table and the per-sequence figures went."""

    rows: list[CompareRow]
    markdown: Path
    csv: Path
    figures: list[Path]
    skipped: list[str] = Field(description="'SEQ PREPROCESSOR: why' for runs left out of `all`")


def _trajectory(path: Path) -> np.ndarray | None:
    return read_tum_trajectory(path)[0] if path.is_file() else None


def compare_runs(
    seqs: Sequence[str],
    preprocessors: Sequence[PreprocessConfig],
    base: RunConfig,
    console: Console | None = None,
    skip_unlabelled: bool = False,
) -> Comparison:
    """Run (or reuse) every sequence x preprocessor, then write OUT/compare.md, OUT/compare.csv and one
    overlay figure per sequence, OUT/SEQ/compare.png.

    `base` gives everything but the sequence and the preprocessor config. With `skip_unlabelled`,
    preprocessors that need labels are left out (and listed in `skipped`) for sequences without labels
    instead of failing.
    """
    rows: list[CompareRow] = []
    figures: list[Path] = []
    skipped: list[str] = []
    require_writable_folder(base.out, "--out")
    sequences = [open_sequence(seq, base.data) for seq in seqs]  # every input checked before the work
    for seq, sequence in zip(seqs, sequences, strict=True):
        shares = sequence_dynamism(sequence)
        trajectories: dict[str, np.ndarray] = {}
        gt = None
        for preprocess in preprocessors:
            config = base.model_copy(update={"seq": seq, "preprocess": preprocess})
            needs_labels = make_preprocessor(preprocess).needs_labels
            if skip_unlabelled and needs_labels and not sequence.has_labels:
                skipped.append(f"{sequence.seq} {preprocess.name}: the sequence has no labels")
                continue
            outcome = evaluate(config, console)
            rows.append(compare_row(outcome.metrics, shares))
            trajectories[outcome.metrics.run] = read_tum_trajectory(outcome.path / "poses_tum.txt")[0]
            gt = _trajectory(outcome.path / "gt_tum.txt")
        if trajectories:
            figure = rundir.run_dir_path(base.out, sequence.seq, "compare.png")
            compare_figure(figure, f"sequence {sequence.seq}: SLAM per preprocessor", trajectories, gt)
            figures.append(figure)
    markdown, csv = Path(base.out) / "compare.md", Path(base.out) / "compare.csv"
    write_comparison(markdown, csv, rows)
    return Comparison(rows=rows, markdown=markdown, csv=csv, figures=figures, skipped=skipped)
