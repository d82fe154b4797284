"""The trial row: one run of a grid (a sequence through one preprocessor on one traffic seed) as a flat
record, the schema of compare-runs.csv and dynamism-trials.csv, made from the run's metrics or its error."""

from __future__ import annotations

from pydantic import BaseModel, Field

from simtown.dynamism import Dynamism
from slameval.single_run.results import RunMetrics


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
_MAP_SCORES = {"sa_pct", "da_pct", "aa_pct"}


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


def failure_text(row: CompareRow) -> str:
    """A failed trial in one line: its sequence, preprocessor, backend and error."""
    return f"{row.sequence} {row.label} [{row.backend}]: {row.error}"
